"""Metrology: read laser scans, fit cylinders, and measure the relative pose of the two parts.

Public API (imported lazily, so ``import metrology`` stays light)::

    read_cloud(path, units=None)                      -> Cloud  (None: the file's declared unit, else mm)
    fit_cylinder(cloud, nominal_radius_mm=, role=)    -> CylinderFit
    relative_pose(inner_fit, outer_fit, lever_mm=)    -> RelativePose
    measure_pair(inner_path, outer_path, ...)         -> PairMeasurement
"""

from importlib import import_module

_EXPORTS = {
    "Cloud": "io", "InputError": "files", "read_cloud": "io", "write_ply": "io",
    "Cylinder": "geometry",
    "CylinderFit": "fit", "fit_cylinder": "fit",
    "RelativePose": "pose", "relative_pose": "pose", "pose_document": "pose_file", "read_pose": "pose_file",
    "PairMeasurement": "measure", "measure_pair": "measure",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'metrology' has no attribute {name!r}")
