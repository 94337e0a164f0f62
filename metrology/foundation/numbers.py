"""Numbers for stable documents: the one rounding of every float that pose.json and path.json carry.

A written value is rounded to a fixed number of decimals (lengths, angles, unit vectors) or of
significant digits (probabilities; standard errors and covariances at 4, their own precision), and −0.0 is
written as 0.0, so the same result always serialises to the same bytes on every platform.
"""

from __future__ import annotations

import numpy as np

MM_DECIMALS = 6  # lengths: 1 nm, far below any scanner's noise and the 0.01 mm actuator step
DEG_DECIMALS = 7  # angles: 1e-7°
UNIT_DECIMALS = 9  # direction cosines: 1e-9 rad
SIGMA_DIGITS = 4  # standard errors and covariances: significant digits (an uncertainty's own precision)


def rounded(value: float, decimals: int) -> float:
    """``value`` rounded to ``decimals`` as a plain float, with −0.0 written as 0.0."""
    result = round(float(value), decimals)
    return 0.0 if result == 0 else result


def rounded_list(values, decimals: int) -> list[float]:
    """Every entry of ``values`` (any shape, flattened) rounded by :func:`rounded`."""
    return [rounded(value, decimals) for value in np.asarray(values, dtype=np.float64).reshape(-1)]


def significant(value: float, digits: int) -> float:
    """``value`` at ``digits`` significant digits as a plain float, with −0.0 written as 0.0."""
    return float(f"{float(value):.{digits}g}") + 0.0


def uncertainty(value: float) -> float:
    """A standard error or a covariance entry at :data:`SIGMA_DIGITS` significant digits."""
    return significant(value, SIGMA_DIGITS)


def rounded_optional(value: float | None, decimals: int) -> float | None:
    """:func:`rounded`, with None (a quantity that does not exist, e.g. no contact step) kept as None."""
    return None if value is None else rounded(value, decimals)
