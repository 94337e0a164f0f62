"""Planner: the O-ring damage model, the assembly environment, baselines and the learned policy.

Public API::

    load_profile(path=None)                           -> DeviceProfile
    plan(d_a_mm, theta_deg, direction_deg=0.0, ...)   -> PlanResult
    check_path(path, profile)                         -> PathCheck

The names are resolved on first use (PEP 562), so ``import planner`` pulls in neither torch nor
gymnasium: ``plan`` needs both, the profile and the checker need neither.
"""

from importlib import import_module

_EXPORTS = {
    "DeviceProfile": "metrology.profile", "load_profile": "metrology.profile",
    "DamageModel": "planner.damage",
    "check_path": "planner.check", "NoSafePathError": "planner.check",
    "plan": "planner.planning", "PlanResult": "planner.planning", "load_policy": "planner.policy_file",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'planner' has no attribute {name!r}")
