"""What a measurement holds: the fit lets its working copy of the cloud go before the form's joint step (its
peak), and a measured pair keeps each scan without the normals only its fit reads (SPEC §8's memory)."""

import inspect
import tracemalloc

import numpy as np
import pytest
from conftest import REPO

import metrology.fitting.fit as fit_module
from metrology.fitting.crb import sample_cylinder_surface
from metrology.fitting.geometry import Cylinder
from metrology.measure import measure_pair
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
    held = []
    solve_with_form = fit_module.solve_with_form

    def spy(*args, **kwargs):
        held.append(_bytes_made_in(tracemalloc.take_snapshot(), fit_module._working_cloud))
        return solve_with_form(*args, **kwargs)

    monkeypatch.setattr(fit_module, "solve_with_form", spy)
    tracing = tracemalloc.is_tracing()
    if not tracing:
        tracemalloc.start(8)
    try:
        fit = fit_module.fit_cylinder(spigot, nominal_radius_mm=40.0, role="inner")
    finally:
        if not tracing:
            tracemalloc.stop()
    assert abs(fit.cylinder.radius - 40.0) < 0.01
    assert len(held) == 1
    # What is left of it: the centre and the viewpoint's few bytes, no (n, 3) copy and no (n,) row index.
    assert held[0] < 0.01 * spigot.points.nbytes, held


def test_a_measured_pair_keeps_its_scans_without_normals():
    pair = REPO / "samples" / "nominal"
    inner_file = read_cloud(pair / "inner.ply")
    assert inner_file.normals is not None  # the file has them: the fit reads them, nothing after it
    m = measure_pair(str(pair / "inner.ply"), str(pair / "outer.ply"))
    for cloud, scan in ((m.inner_cloud, m.inner_scan), (m.outer_cloud, m.outer_scan)):
        assert cloud.normals is None and scan.cloud is cloud
        assert scan.oriented is True
    np.testing.assert_array_equal(m.inner_cloud.points, inner_file.points)
    assert m.inner_cloud.sha256 == inner_file.sha256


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
