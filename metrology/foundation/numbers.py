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


def is_number(value) -> bool:
    """An int or float, not a bool (``true`` in a TOML file is a mistake, not 1)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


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


#: Significant digits an uncertainty is printed with (GUM 7.2.6: at most two are meaningful).
PRINTED_SIGMA_DIGITS = 2


def decimals_for(sigma: float, digits: int = PRINTED_SIGMA_DIGITS) -> int:
    """Decimals that show ``digits`` significant digits of ``sigma`` (≥ 0; 0 for a σ of 0 or ≥ 10^digits).

    >>> decimals_for(0.000152), decimals_for(0.0247), decimals_for(3.4), decimals_for(0.0)
    (5, 3, 1, 0)
    """
    sigma = abs(float(sigma))
    if sigma == 0.0 or not np.isfinite(sigma):
        return 0
    exponent = int(f"{sigma:.{digits - 1}e}".split("e")[1])  # of σ as rounded: 0.000999 is 1.0e-03
    return max(0, digits - 1 - exponent)


def plus_minus(value: float, sigma: float, *, digits: int = PRINTED_SIGMA_DIGITS) -> str:
    """``"value ± sigma"`` with ``digits`` significant digits of σ and the value to the same decimal place,
    so no σ prints as zero: ``plus_minus(39.79982, 0.000152)`` is ``'39.79982 ± 0.00015'``.

    >>> plus_minus(39.79982, 0.000152), plus_minus(0.0900, 0.0247), plus_minus(1.5, 0.0)
    ('39.79982 ± 0.00015', '0.090 ± 0.025', '1.5 ± 0')
    """
    if float(sigma) == 0.0:
        return f"{float(value):g} ± 0"
    decimals = decimals_for(sigma, digits)
    return f"{float(value):.{decimals}f} ± {abs(float(sigma)):.{decimals}f}"


def sigma_text(sigma: float, *, digits: int = PRINTED_SIGMA_DIGITS) -> str:
    """``sigma`` at ``digits`` significant digits in fixed notation (``0.029``, ``3.4``, ``120``)."""
    return f"{abs(float(sigma)):.{decimals_for(sigma, digits)}f}"
