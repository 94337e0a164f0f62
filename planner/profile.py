"""Kept for the planner's imports during the re-cut: the profile lives in :mod:`metrology.profile`."""

from metrology.profile import (  # noqa: F401
    CONTACT_MODELS,
    DEFAULT_PROFILE_NAME,
    IMPLEMENTED_CONTACT_MODELS,
    LENGTH_TOLERANCE_MM,
    OPTIONAL_DEFAULTS,
    SHIPPED_PROFILES,
    TEXT_KEYS,
    DeviceProfile,
    default_profile,
    load_profile,
    tilt_term_mm,
)
