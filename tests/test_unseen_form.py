"""Form a partial arc cannot see, allowed for in σ (SPEC §3 "Form error"; metrology.fitting.unseen_form).

At the device scanner's 20 µm noise, on 3,000 points, a 20 µm oval, three-lobe or taper on a 60°–240° arc
is too small for the points to show it, yet it moves the least-squares axis by tens of µm. The fit cannot
tell such a part from an ideal one with an offset, so σ carries the profile's ``form_prior_mm`` (the form a
machined part may have) wherever the arc confounds form with the axis, and nothing on a full band. The
bands come from ``independent_form`` (no code shared with ``metrology``).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import IDEAL_PARTS_MM, ideal_parts_profile, profile_form_prior_mm
from independent_form import Form, make_band

from metrology.fitting.fit import fit_cylinder
from metrology.foundation.files import InputError
from metrology.foundation.profile import DeviceProfile, default_profile

SCANNER_NOISE_MM = 0.02


def _band(form, seed, *, arc_deg, points=3_000, radius_mm=40.0):
    return make_band(
        form,
        seed,
        points=points,
        radius_mm=radius_mm,
        length_mm=30.0,
        arc_deg=arc_deg,
        noise_mm=SCANNER_NOISE_MM,
    )


def _z(fit, band) -> tuple[float, float, float]:
    """|error| / σ of the axis angle, the axis position at the truth's point, and the radius."""
    c = fit.cylinder
    angle_deg = math.degrees(math.acos(min(1.0, abs(float(c.direction @ band.axis_direction)))))
    offset = band.axis_point_mm - c.point
    position_mm = float(np.linalg.norm(offset - (offset @ c.direction) * c.direction))
    return (
        angle_deg / fit.sigma_angle_deg,
        position_mm / fit.sigma_position_mm,
        abs(c.radius - band.radius_mm) / fit.sigma_radius_mm,
    )


def test_formed_partial_arcs_at_scanner_noise_are_within_3_sigma():
    # A seeded family: 20 µm of ovality, three lobes or taper, arcs of 60°–240°, random phase.
    rng = np.random.default_rng(17)
    shapes = (Form(oval_mm=0.02), Form(lobe3_mm=0.02), Form(taper_mm=0.02))
    worst, outside, cases = 0.0, 0, 12
    for seed in range(cases):
        form = dataclasses.replace(shapes[seed % 3], phase_deg=float(rng.uniform(0.0, 180.0)))
        band = _band(form, 200 + seed, arc_deg=float(rng.uniform(60.0, 240.0)))
        z = _z(
            fit_cylinder(band.points_mm, nominal_radius_mm=40.0, form_prior_mm=profile_form_prior_mm()), band
        )
        worst = max(worst, *z)
        outside += int(max(z) > 3.0)
    assert outside <= 0.05 * cases, worst


def test_a_full_band_gains_nothing_and_a_partial_arc_says_how_much():
    full = _band(Form(), 5, arc_deg=360.0, points=10_000)
    allowed, ideal = (
        fit_cylinder(full.points_mm, nominal_radius_mm=40.0, form_prior_mm=prior)
        for prior in (profile_form_prior_mm(), IDEAL_PARTS_MM)
    )
    assert allowed.form_prior_mm == default_profile().form_prior_mm > 0
    assert allowed.sigma_position_mm == pytest.approx(ideal.sigma_position_mm, rel=0.05)
    assert allowed.sigma_angle_deg == pytest.approx(ideal.sigma_angle_deg, rel=0.05)

    arc = _band(Form(), 6, arc_deg=120.0)
    allowed, ideal, doubled = (
        fit_cylinder(arc.points_mm, nominal_radius_mm=40.0, form_prior_mm=prior)
        for prior in (profile_form_prior_mm(), IDEAL_PARTS_MM, 2 * default_profile().form_prior_mm)
    )
    # One posterior: the prior moves the estimate too (the form's low terms are estimated with the axis
    # under it), well within σ of the cylinder alone.
    shift = allowed.cylinder.point - ideal.cylinder.point
    shift -= (shift @ allowed.cylinder.direction) * allowed.cylinder.direction
    assert np.linalg.norm(shift) < 3 * allowed.sigma_position_mm
    # Its covariance is the points' share plus the unseen form's, and σ is theirs in quadrature.
    parts = allowed.covariance_parts
    np.testing.assert_allclose(
        parts["points"][:4, :4] + parts["unseen_form"][:4, :4], allowed.axis_covariance
    )
    unseen = allowed.unseen_form_sigma
    points_position_mm = math.sqrt(0.5 * (parts["points"][0, 0] + parts["points"][1, 1]))
    assert allowed.sigma_position_mm == pytest.approx(
        math.hypot(points_position_mm, unseen.position_mm), rel=1e-6
    )
    assert allowed.sigma_radius_mm == pytest.approx(
        math.hypot(math.sqrt(parts["points"][4, 4]), unseen.radius_mm), rel=1e-6
    )
    # On 120° of a 40 mm part the form dominates: σ is several times the points' own (the prior on the whole
    # form, spread over its terms: 10.6 µm against 2.0 µm here), and twice the allowance about doubles it.
    assert unseen.position_mm > 3 * ideal.sigma_position_mm
    assert doubled.unseen_form_sigma.position_mm == pytest.approx(2 * unseen.position_mm, rel=0.2)
    assert ideal.unseen_form_sigma.position_mm == 0.0


def test_the_allowance_is_reported_in_the_part_document(tmp_path):
    from metrology.pose.pose_file import fit_document

    band = _band(Form(), 7, arc_deg=180.0)
    document = fit_document(
        fit_cylinder(band.points_mm, nominal_radius_mm=40.0, form_prior_mm=profile_form_prior_mm())
    )
    unseen = document["sigma_unseen_form"]
    assert unseen["form_prior_mm"] == default_profile().form_prior_mm
    assert 0 < unseen["position_mm"] <= document["sigma"]["position_mm"]
    json.dumps(document, allow_nan=False)


def test_a_pair_seen_over_120_degrees_carries_the_allowance_into_the_pose(tmp_path):
    from metrology.measure import measure_pair
    from metrology.synthetic.simulate import make_scans, write_pair

    pair = make_scans(
        d_a_mm=0.12,
        theta_deg=0.07,
        offset_direction_deg=-65.0,
        noise_mm=0.02,
        arc_deg=120.0,
        points_per_part=10_000,
        seed=4,
    )
    paths = write_pair(pair, tmp_path)
    allowed = measure_pair(str(paths.inner), str(paths.outer), seed=0)
    ideal = measure_pair(str(paths.inner), str(paths.outer), seed=0, profile=ideal_parts_profile())
    assert allowed.document["settings"]["form_prior_mm"] == default_profile().form_prior_mm
    assert ideal.document["settings"]["form_prior_mm"] == 0.0
    assert allowed.pose.sigma_d_a_mm > 3 * ideal.pose.sigma_d_a_mm
    assert abs(allowed.pose.d_a_mm - pair.truth["d_a_mm"]) <= 3 * allowed.pose.sigma_d_a_mm


@pytest.mark.parametrize("value, accepted", [(0.0, True), (0.05, True), (-0.01, False)])
def test_the_profile_key_is_validated(value, accepted):
    data = {**default_profile().to_dict(), "form_prior_mm": value}
    if accepted:
        assert DeviceProfile.from_mapping(data, source="p.toml").form_prior_mm == value
    else:
        with pytest.raises(InputError, match=r"p.toml: key 'form_prior_mm': must not be negative"):
            DeviceProfile.from_mapping(data, source="p.toml")


def test_the_prior_is_the_drawing_s_cylindricity_spread_over_the_terms():
    from metrology.fitting.form import FORM_HARMONICS, form_prior_variances
    from metrology.foundation.tolerances import PartTolerances
    from metrology.measure import form_prior_of

    drawing = dataclasses.replace(default_profile(), tolerances=PartTolerances(cylindricity_mm=0.05))
    assert form_prior_of(drawing) == 0.025  # a zone of 50 µm holds a harmonic of 25 µm
    assert form_prior_of(default_profile()) == default_profile().form_prior_mm
    # The whole form's expected variance over a band is that of one harmonic of the prior's amplitude, A²/2,
    # not the full amount on each term; ovality carries the largest share, the sixth harmonic the least.
    q = form_prior_variances(0.025)
    harmonics, taper, barrel = q[:-2], q[-2], q[-1]
    assert harmonics.sum() / 2 + taper / 3 + barrel * 4 / 45 == pytest.approx(0.025**2 / 2)
    shares = harmonics[::2]
    assert len(shares) == len(FORM_HARMONICS) and np.all(np.diff(shares) < 0)
