"""measure_pair fits the two parts one after the other (the second read after the first fit), and fails as
reading both, then fitting both would."""

import numpy as np
import pytest

from metrology.measure import measure_pair
from metrology.reading.io import InputError, write_ply


@pytest.fixture(scope="module")
def no_cylinder(tmp_path_factory):
    """A readable scan without a cylinder: points spread through a box."""
    path = tmp_path_factory.mktemp("pair") / "box.ply"
    write_ply(path, np.random.default_rng(3).uniform(-50.0, 50.0, size=(2_000, 3)))
    return str(path)


def test_both_unreadable_names_the_inner_scan(tmp_path):
    with pytest.raises(InputError, match=r"^\S*inner\.ply: no such file"):
        measure_pair(str(tmp_path / "inner.ply"), str(tmp_path / "outer.ply"))


def test_a_read_failure_comes_before_a_fit_failure(tmp_path, no_cylinder):
    # One after the other, the outer scan is read before the inner one is fitted.
    with pytest.raises(InputError, match=r"^\S*outer\.ply: no such file"):
        measure_pair(no_cylinder, str(tmp_path / "outer.ply"))


def test_the_inner_fit_failure_comes_first(no_cylinder, tmp_path):
    other = tmp_path / "other.ply"
    other.write_bytes(open(no_cylinder, "rb").read())
    with pytest.raises(InputError) as failure:
        measure_pair(no_cylinder, str(other))
    assert str(failure.value).startswith(no_cylinder)


@pytest.mark.parametrize("views", [{"inner_views": ["view.ply"]}, {"outer_views": ["view.ply"]}])
def test_views_beside_one_scene_are_refused_before_any_read(tmp_path, views):
    # One scene holds both parts: a view of either part has no part's file to join; nothing is read.
    with pytest.raises(InputError, match=r"scene\.ply: --inner-view / --outer-view add views"):
        measure_pair(str(tmp_path / "scene.ply"), None, **views)
