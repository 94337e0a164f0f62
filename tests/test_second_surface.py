"""A second surface a little wider and a little off the axis beside the part (SPEC §3 "one part per fit").

Another part's bore or a misaligned counterbore, 0.3–0.7 mm wider and 0.1–0.3 mm off the part's axis,
10 mm long beside the part's 30 mm band, lies within the inlier band on a partial arc: the form-aware fit
took it for form (a taper, a barrel, an oval) and bridged both, up to 14σ wrong with exit 0. The slices'
circles (metrology.fitting.slices) jump there: the fit is refused as more than one part, or right within
3σ. Points from ``independent_scenes.plain_cylinder_points`` (no code shared with the metrology).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from independent_scenes import plain_cylinder_points
from metrology.fitting.fit import fit_cylinder
from metrology.foundation.files import InputError

AXIS = np.array([0.0, 0.0, 1.0])
FAR = np.array([1500.0, 0.0, 0.0])


def _scene(wider_mm, off_axis_mm, arc_deg, seed):
    rng = np.random.default_rng(seed)
    part = plain_cylinder_points(np.array([0.0, 0.0, 15.0]), AXIS, 40.0, 30.0, arc_deg, 8000, 0.02, rng)
    beside = plain_cylinder_points(np.array([off_axis_mm, 0.0, 35.0]), AXIS, 40.0 + wider_mm, 10.0, arc_deg, 3000,
                                   0.02, rng)
    return np.vstack([part, beside]) + FAR


def _worst_z(fit) -> float:
    c = fit.cylinder
    offset = FAR + np.array([0.0, 0.0, 15.0]) - c.point
    offset -= (offset @ c.direction) * c.direction
    angle_deg = math.degrees(math.acos(min(1.0, abs(float(c.direction @ AXIS)))))
    return max(np.linalg.norm(offset) / fit.sigma_position_mm, abs(c.radius - 40.0) / fit.sigma_radius_mm,
               angle_deg / fit.sigma_angle_deg)


@pytest.mark.parametrize("wider_mm, off_axis_mm, arc_deg", [(0.3, 0.3, 180.0), (0.5, 0.2, 180.0), (0.6, 0.3, 120.0)])
@pytest.mark.parametrize("seed", [0, 2])
def test_a_second_surface_off_the_axis_is_refused_or_the_fit_is_right(wider_mm, off_axis_mm, arc_deg, seed):
    points = _scene(wider_mm, off_axis_mm, arc_deg, seed)
    try:
        fit = fit_cylinder(points, nominal_radius_mm=40.0)
    except InputError as error:
        assert "more than one part" in str(error), str(error)
        return
    assert _worst_z(fit) <= 3.0


def test_the_refusal_says_where_the_surface_jumps():
    with pytest.raises(InputError, match=r"^points: .*the cloud holds more than one part: the surface jumps at axial "
                                         r"-?\d+\.\d mm \(radius [+-]\d+ µm, centre .* off\)"):
        fit_cylinder(_scene(0.4, 0.1, 180.0, 0), nominal_radius_mm=40.0)
