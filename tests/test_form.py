"""Form error measured, not trimmed (SPEC §3 "Form error"): oval, lobed, tapered and barrelled parts.

The bands come from ``independent_form`` (no code shared with ``metrology``): one part, a 30 mm band of
radius 39.8 mm, 2 µm noise, 2 % uniform strays, 1.5 m from the origin, the fit told its nominal radius.
Truth: the symmetric axis and the mean radius (every form term has zero mean over a full band).

* full band, 50 µm of ovality or lobing: axis and radius within 5 µm, every crest kept;
* partial arcs, where form and offset cannot be told apart: the error lies within 3σ (σ the fit's own)
  in at least 95 % of a seeded family;
* taper and barrel: measured and reported (the form terms), not refused as a cone or a sphere;
* ideal partial arcs: the form is not significant, so the cylinder keeps its own covariance.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import IDEAL_PARTS_MM, profile_form_prior_mm
from independent_form import Form, make_band

from metrology.fitting.fit import fit_cylinder

RADIUS_MM = 39.8
FORMS_AMPLITUDE_MM = 0.05  # the largest form drawn below: 50 µm of ovality or lobing


def _errors(fit, band):
    """(axis error components in the fit's basis (2,) mm, radius error mm)."""
    offset = band.axis_point_mm - fit.cylinder.point
    offset -= (offset @ fit.cylinder.direction) * fit.cylinder.direction
    return fit.basis @ offset, fit.cylinder.radius - band.radius_mm


def _fit(form, seed, form_prior_mm=None, **band_options):
    form_prior_mm = profile_form_prior_mm() if form_prior_mm is None else form_prior_mm
    band = make_band(form, seed, noise_mm=0.002, stray_fraction=0.02, **band_options)
    return fit_cylinder(band.points_mm, nominal_radius_mm=RADIUS_MM, form_prior_mm=form_prior_mm), band


@pytest.mark.parametrize("form", [Form(oval_mm=0.05), Form(lobe3_mm=0.05, phase_deg=40.0)])
def test_full_band_with_50um_of_form_gives_the_symmetric_axis_and_mean_radius(form):
    fit, band = _fit(form, seed=1, points=20_000)
    axis_error, radius_error = _errors(fit, band)
    assert np.linalg.norm(axis_error) < 0.005 and abs(radius_error) < 0.005
    # The crests are kept: every surface point is an inlier (the strays are 2 % of the cloud).
    assert fit.n_inliers >= 0.975 * band.points_mm.shape[0]
    order = 2 if form.oval_mm else 3
    amplitude = form.oval_mm or form.lobe3_mm
    reported = dict(zip(fit.form.harmonic_orders, fit.form.harmonic_amplitudes_mm))
    assert reported[order] == pytest.approx(amplitude, rel=0.05)
    assert fit.form_error_mm >= 2 * amplitude


def test_partial_arcs_with_form_are_within_3_sigma():
    # A seeded family: ovality or three lobes of 20–50 µm, arcs of 120°–240°, random phase against the arc.
    rng = np.random.default_rng(16)
    outside, cases = 0, 10
    for seed in range(cases):
        amplitude, arc = rng.uniform(0.02, 0.05), rng.uniform(120.0, 240.0)
        form = Form(oval_mm=amplitude) if seed % 2 else Form(lobe3_mm=amplitude)
        # The drawing allows the forms drawn (50 µm, beyond the shipped 20 µm): the prior the fit is given.
        fit, band = _fit(form, seed=100 + seed, points=8_000, arc_deg=arc, form_prior_mm=FORMS_AMPLITUDE_MM)
        axis_error, radius_error = _errors(fit, band)
        sigma_axis = np.sqrt(np.diag(fit.axis_covariance)[:2])
        outside += int(
            np.any(np.abs(axis_error) > 3 * sigma_axis) or abs(radius_error) > 3 * fit.sigma_radius_mm
        )
    assert outside <= 0.05 * cases


@pytest.mark.parametrize("form", [Form(taper_mm=0.03), Form(barrel_mm=0.02)])
def test_taper_and_barrel_are_measured_not_refused(form):
    fit, band = _fit(form, seed=2, points=12_000)
    axis_error, radius_error = _errors(fit, band)
    assert np.linalg.norm(axis_error) < 0.005 and abs(radius_error) < 0.005
    # The band's axial span is the 30 mm the generator drew.
    assert fit.form.taper_mm_per_mm * 30.0 == pytest.approx(form.taper_mm, abs=0.002)
    assert fit.form.barrel_mm == pytest.approx(form.barrel_mm, abs=0.002)
    assert fit.cylindricity_mm == pytest.approx(form.cylindricity_mm(), rel=0.1)


def test_an_ideal_partial_arc_reads_no_form_and_stays_within_3_sigma():
    # The form's low terms are estimated with the axis under the prior: on an ideal part they stay at the
    # noise's level, and the axis within its σ.
    fit, band = _fit(Form(), seed=3, points=8_000, arc_deg=150.0)
    assert fit.form_fitted_jointly
    axis_error, radius_error = _errors(fit, band)
    assert abs(radius_error) < 3 * fit.sigma_radius_mm
    assert np.all(np.abs(axis_error) < 3 * np.sqrt(np.diag(fit.axis_covariance)[:2]))
    assert max(fit.form.harmonic_amplitudes_mm) < 0.002  # 2 µm noise: no form read into an ideal part


def test_form_on_a_partial_arc_widens_sigma_to_cover_the_confounding():
    # The joint fit's own widening, without the allowance for unseen form (declared ideal).
    ideal, _ = _fit(Form(), seed=4, points=8_000, arc_deg=200.0, form_prior_mm=IDEAL_PARTS_MM)
    oval, band = _fit(Form(oval_mm=0.03), seed=4, points=8_000, arc_deg=200.0, form_prior_mm=IDEAL_PARTS_MM)
    assert oval.form_fitted_jointly and oval.sigma_position_mm > 2 * ideal.sigma_position_mm


@pytest.mark.parametrize("arc_deg, seed", [(360.0, 31), (200.0, 32)])
def test_a_pair_whose_bore_is_oval_gives_d_a_within_target_or_within_3_sigma(tmp_path, arc_deg, seed):
    import independent_scans as gen

    from metrology.measure import measure_pair

    spec = gen.ScanSpec(
        points_per_part=10_000, arc_deg=arc_deg, noise_mm=0.005, outer_form=Form(oval_mm=0.03, phase_deg=25.0)
    )
    pair = gen.make_pair(spec, seed)
    inner, outer = gen.write_pair(pair, tmp_path)
    pose = measure_pair(str(inner), str(outer), seed=0).pose
    error = abs(pose.d_a_mm - pair.truth.d_a_mm)
    if arc_deg == 360.0:
        assert error < 0.005
    assert error <= 3 * pose.sigma_d_a_mm


@pytest.mark.parametrize("form, seed", [(Form(lobe3_mm=0.06), 41), (Form(oval_mm=0.06), 42)])
def test_a_part_declared_ideal_whose_points_show_more_form_than_the_fallback_prior_stays_within_3_sigma(
    form, seed
):
    # The points contradict the declaration with a form beyond the fallback prior's 20 µm: a prior that
    # narrow would pull the axis toward the form instead of the form's own estimate.
    fit, band = _fit(form, seed=seed, points=8_000, arc_deg=200.0, form_prior_mm=IDEAL_PARTS_MM)
    assert fit.form_fitted_jointly
    axis_error, radius_error = _errors(fit, band)
    assert np.all(np.abs(axis_error) < 3 * np.sqrt(np.diag(fit.axis_covariance)[:2]))
    assert abs(radius_error) < 3 * fit.sigma_radius_mm
