"""What a measurement holds (SPEC §8's memory): the fit centres only the rows each use takes (no centred copy
of the cloud) and lets the normals go once its last candidate set is chosen, before the trimming of it; the
Gauss–Newton kernel holds one Jacobian at a time; the datum keeps only the points outside the bore; and a
measured pair keeps each scan without the normals only its fit reads."""

import dataclasses
import inspect
import json
import tracemalloc
import weakref

import numpy as np
import pytest

import metrology.fitting.fit as fit_module
from metrology.fitting.crb import sample_cylinder_surface
from metrology.fitting.geometry import Cylinder
from metrology.measure import measure_pair
from metrology.reading.formats.ply import read_binary_ply_file
from metrology.reading.handed import SHARE_POINTS, HandedCloud
from metrology.reading.io import Cloud, read_cloud
from metrology.views import PartScan, View, one_view


@pytest.fixture(scope="module")
def spigot() -> Cloud:
    """A 40 mm spigot, 40k points with outward normals, far from the origin: more than the detection's
    sample (a smaller cloud is its own sample, the working copy with it)."""
    truth = Cylinder(point=[120.0, -35.0, 60.0], direction=[0.1, 0.2, 1.0], radius=40.0)
    points, normals = sample_cylinder_surface(
        truth, 40_000, length_mm=40.0, noise_sigma_mm=0.02, rng=np.random.default_rng(5)
    )
    return Cloud(points=points, normals=normals, viewpoint=None, source="spigot", sha256="-")


def _bytes_made_in(snapshot: tracemalloc.Snapshot, function) -> int:
    """Bytes of the snapshot's live blocks allocated inside ``function`` (any frame of their traceback)."""
    lines, first = inspect.getsourcelines(function)
    where = (inspect.getsourcefile(function), range(first, first + len(lines)))
    return sum(
        trace.size
        for trace in snapshot.traces
        if any(frame.filename == where[0] and frame.lineno in where[1] for frame in trace.traceback)
    )


def test_the_working_copy_is_let_go_before_the_joint_step(spigot, monkeypatch):
    # The form's joint step is the fit's peak: by then only the inliers are read, and the working copy
    # (the centred points, as large as the cloud's points) would sit beside the step's design.
    fits = []
    held = _live_at_joint_steps(
        monkeypatch,
        fit_module._working_cloud,
        lambda: fits.append(fit_module.fit_cylinder(spigot, nominal_radius_mm=40.0, role="inner")),
    )
    assert abs(fits[0].cylinder.radius - 40.0) < 0.01
    assert len(held) == 1
    # What is left of it: the centre and the viewpoint's few bytes, no (n, 3) copy and no (n,) row index.
    assert held[0] < 0.01 * spigot.points.nbytes, held


def _live_at_joint_steps(monkeypatch, function, run) -> list[int]:
    """Bytes allocated inside ``function`` still alive at each form's joint step of ``run()``."""
    held = []
    _spied_calls(
        monkeypatch,
        fit_module,
        "solve_with_form",
        lambda: held.append(_bytes_made_in(tracemalloc.take_snapshot(), function)),
        run,
    )
    return held


@pytest.fixture(scope="module")
def pair_40k(tmp_path_factory) -> tuple[str, str]:
    """A synthetic pair's files, 40k points a part with normals: more than a detection sample."""
    from metrology.synthetic.simulate import make_scans, write_pair

    pair = make_scans(d_a_mm=0.09, theta_deg=0.05, noise_mm=0.02, points_per_part=40_000, seed=3)
    paths = write_pair(pair, tmp_path_factory.mktemp("pair40k"))
    return str(paths.inner), str(paths.outer)


def test_a_pair_holds_only_points_at_its_joint_steps(pair_40k, monkeypatch):
    # The first part's joint step is the command's peak: of what the reader made, only that part's points
    # are alive there (the pose reads them later); its normals are gone and the second part is not read.
    measured = []
    held = _live_at_joint_steps(
        monkeypatch, read_binary_ply_file, lambda: measured.append(measure_pair(*pair_40k))
    )
    m = measured[0]
    assert m.inner_cloud.n_points > 35_000 and m.outer_cloud.n_points > 35_000
    assert len(held) == 2
    assert m.inner_cloud.points.nbytes <= held[0] <= 1.01 * m.inner_cloud.points.nbytes, held
    both = m.inner_cloud.points.nbytes + m.outer_cloud.points.nbytes
    assert both <= held[1] <= 1.01 * both, held
    # What the measurement keeps: each scan as read, without the normals only its fit reads.
    inner_file = read_cloud(pair_40k[0])
    assert inner_file.normals is not None
    np.testing.assert_array_equal(m.inner_cloud.points, inner_file.points)
    for cloud, scan in ((m.inner_cloud, m.inner_scan), (m.outer_cloud, m.outer_scan)):
        assert cloud.normals is None and scan.cloud is cloud and scan.oriented is True


def test_a_handed_cloud_lets_its_normals_go_once_fitted(spigot):
    handed = HandedCloud.of(spigot)
    assert handed.normals is spigot.normals and handed.points is spigot.points
    fit = fit_module.fit_cylinder(handed, nominal_radius_mm=40.0, role="inner")
    assert handed.normals is None and spigot.normals is not None  # the cloud it was made of is as it was
    same = fit_module.fit_cylinder(spigot, nominal_radius_mm=40.0, role="inner")
    assert fit.cylinder.radius == same.cylinder.radius and fit.sigma_radius_mm == same.sigma_radius_mm
    np.testing.assert_array_equal(fit.inlier_mask, same.inlier_mask)


@pytest.mark.parametrize("with_normals", [True, False])
def test_a_fitted_scan_says_what_it_said(spigot, with_normals):
    # Two views of a part: the notes say whether convexity is known, from the normals it was read with.
    cloud = spigot if with_normals else spigot.without_normals()
    views = tuple(View(f"view{k}.ply", "-", 20_000, None, 0.02) for k in range(2))
    scan = PartScan(cloud, views, np.repeat([0, 1], 20_000))
    fitted = scan.fitted()
    assert fitted.cloud.normals is None and fitted.oriented is with_normals
    assert fitted.notes() == scan.notes()
    assert any("convexity is unknown" in line for line in scan.notes()) is not with_normals
    assert fitted.fitted().notes() == scan.notes()


def test_one_view_is_zeros_without_an_array_behind_them():
    view_of_point = one_view(1_000_000)
    assert view_of_point.shape == (1_000_000,) and view_of_point.dtype == np.int64
    assert not view_of_point.flags.writeable and view_of_point.strides == (0,)
    assert not np.any(view_of_point[[0, 999_999]])


def _spied_calls(monkeypatch, module, name: str, record, run) -> None:
    """``run()`` with ``module.name`` wrapped: ``record()`` is called before each call, under tracemalloc."""
    original = getattr(module, name)

    def spy(*args, **kwargs):
        record()
        return original(*args, **kwargs)

    monkeypatch.setattr(module, name, spy)
    tracing = tracemalloc.is_tracing()
    if not tracing:
        tracemalloc.start(8)
    try:
        run()
    finally:
        if not tracing:
            tracemalloc.stop()


def test_no_centred_copy_of_the_cloud_is_held_through_the_trimming(pair_40k, monkeypatch):
    # Every Gauss–Newton solve of the fit (the trimming's rounds are its peak before the joint step), those
    # of a stepped part's joint trimming included: nothing the working cloud's constructor made is alive
    # there, no (n, 3) copy of the points centred.
    import metrology.fitting.trimming as trimming_module

    cloud = read_cloud(pair_40k[0])
    held = []
    _spied_calls(
        monkeypatch,
        trimming_module,
        "fit_coaxial",
        lambda: held.append(_bytes_made_in(tracemalloc.take_snapshot(), fit_module._working_cloud)),
        lambda: fit_module.fit_cylinder(cloud, nominal_radius_mm=39.8, role="inner"),
    )
    assert len(held) > 4
    assert max(held) < 0.01 * cloud.points.nbytes, held


def test_the_normals_are_let_go_before_the_last_trimming(pair_40k, monkeypatch):
    # A handed cloud's normals are read for the candidate sets only: gone (no array left) by the time the
    # joint trimming of a stepped part's final candidate set solves.
    cloud = read_cloud(pair_40k[0])
    normals_ref = weakref.ref(cloud.normals)
    handed = HandedCloud.of(cloud)
    del cloud  # the handed cloud is the normals' one holder
    import metrology.fitting.trimming as trimming_module

    alive, fits = [], []
    _spied_calls(
        monkeypatch,
        trimming_module,
        "fit_coaxial",
        lambda: alive.append(normals_ref() is not None),
        lambda: fits.append(fit_module.fit_cylinder(handed, nominal_radius_mm=39.8, role="inner")),
    )
    assert abs(fits[0].cylinder.radius - 39.8) < 0.01 and len(fits[0].steps) == 2
    assert alive[0] and not alive[-1], alive  # read for the band, gone for the last trimming


@pytest.mark.parametrize("n_steps", [1, 2])
def test_the_kernel_holds_one_jacobian_at_a_time(n_steps):
    # Gauss–Newton with its Levenberg–Marquardt trials: a trial's residuals are worked out alone and only
    # an accepted one is linearised, into the last Jacobian (let go then); a solution keeps its Jacobian,
    # residuals and axial coordinates, not the radial coordinates beside them.
    from metrology.fitting.coaxial import N_AXIS_PARAMETERS, fit_coaxial

    truth = Cylinder(point=[0.5, -0.3, 2.0], direction=[0.1, 0.2, 1.0], radius=40.0)
    points, _ = sample_cylinder_surface(
        truth, 100_000, length_mm=40.0, noise_sigma_mm=0.02, rng=np.random.default_rng(5)
    )
    step_of = (np.arange(points.shape[0]) % n_steps).astype(np.int64)
    start = Cylinder([0.6, -0.2, 2.0], [0.11, 0.19, 1.0], 40.05)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        solution = fit_coaxial(
            points, start, step_of=step_of, initial_radii=[40.05] * n_steps, covariance=False
        )
        held, peak = (value - before for value in tracemalloc.get_traced_memory())
    finally:
        tracemalloc.stop()
    assert solution.iterations >= 2 and abs(solution.radii[0] - 40.0) < 1e-3
    per_point = 8 * points.shape[0]  # one float a point
    assert held < (N_AXIS_PARAMETERS + n_steps + 2 + 0.1) * per_point, held / per_point
    # Two whole linearisations at once (as before) took 20 floats a point at one step, 23 at two.
    assert peak < 15 * per_point, peak / per_point


def test_the_datum_keeps_the_points_outside_the_bore_with_the_bits_of_one_pass():
    # The mating plane's search reads the bore's band, the faces and wider bores outside it and the bore's
    # inliers: only those rows' coordinates are kept, block by block, as the whole cloud's would be.
    from metrology.fitting.geometry import BLOCK_POINTS, frame_coordinates, perpendicular_basis
    from metrology.pose import datum

    rng = np.random.default_rng(4)
    n = 2 * BLOCK_POINTS + 321
    points = rng.uniform(-60.0, 60.0, (n, 3)) + [300.0, -20.0, 5.0]
    axis = np.array([0.1, -0.2, 1.0]) / np.linalg.norm([0.1, -0.2, 1.0])
    rows = np.stack([axis, *perpendicular_basis(axis)])
    origin = np.array([301.0, -19.0, 4.0])
    inliers = rng.random(n) < 0.1
    coordinates, radial, kept_inliers = datum._bore_and_beyond(points, origin, rows, 40.0, inliers)
    whole = frame_coordinates(points, origin, rows)
    whole_radial = np.sqrt(whole[:, 1] * whole[:, 1] + whole[:, 2] * whole[:, 2])
    chosen = (whole_radial > 40.0) | inliers
    assert 0.2 * n < np.count_nonzero(chosen) < 0.9 * n
    assert np.array_equal(coordinates, whole[chosen]) and coordinates.flags.f_contiguous
    assert np.array_equal(radial, whole_radial[chosen]) and np.array_equal(kept_inliers, inliers[chosen])


def test_without_its_points_a_pair_holds_neither_inner_cloud_at_the_joint_steps(pair_40k, monkeypatch):
    # scan fit without --plot: the inner part's points go once its fit has chosen its inliers, before its
    # joint step (its peak), so neither joint step has them beside it; the outer part's stay for the datum.
    measured = []
    held = _live_at_joint_steps(
        monkeypatch,
        read_binary_ply_file,
        lambda: measured.append(measure_pair(*pair_40k, keep_points=False)),
    )
    lean = measured[0]
    inner_bytes = lean.inner_cloud.n_points * 3 * 8
    assert len(held) == 2
    assert held[0] < 0.01 * inner_bytes, held
    assert lean.outer_cloud.points.nbytes <= held[1] <= 1.01 * lean.outer_cloud.points.nbytes, held
    # What it keeps of the inner part: the share of its inliers the scanner terms read, nothing for the gate.
    inner = lean.inner_cloud
    assert isinstance(inner, HandedCloud) and inner.points is None and inner.near_points is None
    assert inner.normals is None and lean.inner_scan.cloud is inner and lean.inner_scan.oriented is True
    rows = np.flatnonzero(lean.inner_fit.inlier_mask)
    assert 0 < inner.inlier_share.rows.size <= SHARE_POINTS and np.all(np.isin(inner.inlier_share.rows, rows))
    np.testing.assert_array_equal(
        inner.inlier_share.points, read_cloud(pair_40k[0]).points[inner.inlier_share.rows]
    )
    # ... and the same pose.json, to the byte, as a measurement that keeps every point.
    monkeypatch.undo()
    whole = measure_pair(*pair_40k)
    assert whole.inner_cloud.points is not None
    assert json.dumps(lean.document) == json.dumps(whole.document)
    assert lean.summary() == whole.summary()


def test_a_share_of_other_rows_is_refused_not_read(spigot):
    # The scanner terms read the share a cloud kept only where its rows are the fit's inliers' share.
    from metrology.pose.scanner_terms import inlier_points
    from metrology.reading.handed import PointShare, share_rows

    fit = fit_module.fit_cylinder(spigot, nominal_radius_mm=40.0, role="inner")
    rows = share_rows(np.flatnonzero(fit.inlier_mask))
    kept = PointShare(rows, spigot.points[rows], spigot.n_points)
    np.testing.assert_array_equal(inlier_points(fit, kept), inlier_points(fit, spigot.points))
    with pytest.raises(ValueError, match="not this fit's inliers"):
        inlier_points(fit, PointShare(rows[1:], spigot.points[rows[1:]], spigot.n_points))


def test_the_points_kept_near_the_cylinder_hold_the_gate_only_while_it_stays_there(spigot):
    # The gate reads the points within its band of the final cylinder: the points kept near the refined
    # one hold them where the surface moved less than the margin, and are refused where it moved more.
    from metrology.fitting.quality import read_band_mm

    fit = fit_module.fit_cylinder(spigot, nominal_radius_mm=40.0, role="inner")
    band_mm = read_band_mm(fit.cylinder.radius, fit.noise_sigma_mm)
    assert band_mm == pytest.approx(0.02 * 40.0, rel=0.01)
    near = fit_module.NearPoints(spigot.points, fit.cylinder, 2.0 * band_mm, 100.0)
    assert near.hold(fit)
    wider = dataclasses.replace(fit.cylinder, radius=fit.cylinder.radius + 1.5 * band_mm)
    assert not fit_module.NearPoints(spigot.points, wider, 2.0 * band_mm, 100.0).hold(fit)
    tilted = dataclasses.replace(fit.cylinder, direction=fit.cylinder.direction + [0.02, 0.0, 0.0])
    assert not fit_module.NearPoints(spigot.points, tilted, 2.0 * band_mm, 100.0).hold(fit)
    assert read_band_mm(40.0, float("nan")) is None and read_band_mm(40.0, 0.0) is None


def test_scan_fit_keeps_the_points_only_for_its_figure(pair_40k, tmp_path, monkeypatch):
    # --plot draws each part's residuals from its points: measured keeping them; without it, not.
    from cli_runner import run_oring

    import metrology.measure as measure_module

    asked = []
    measure = measure_module.measure_pair

    def spy(*args, **kwargs):
        asked.append(kwargs["keep_points"])
        return measure(*args, **kwargs)

    monkeypatch.setattr(measure_module, "measure_pair", spy)
    plain, plotted = tmp_path / "plain.json", tmp_path / "plotted.json"
    run_oring("scan", "fit", *pair_40k, "-o", plain, check_exit=0)
    run_oring("scan", "fit", *pair_40k, "-o", plotted, "--plot", tmp_path / "fit.png", check_exit=0)
    assert asked == [False, True]
    assert plain.read_bytes() == plotted.read_bytes()
    assert (tmp_path / "fit.png").stat().st_size > 1000
