"""The record's characteristics: what was measured, with its expanded uncertainty, against which tolerance.

Each characteristic is a dict in a fixed key order — ``name, symbol, feature, datum, nominal_mm,
tolerance_mm, measured_mm, U_mm, k, decision, method`` (``_deg`` in place of ``_mm`` for the tilt θ) —
built from pose.json's document (and path.json's, for the planned path's peak). ``tolerance_mm`` is
``[lower, upper]``, the deviations from ``nominal_mm`` the tolerance allows (None on a side without a
limit), or None where the profile gives no tolerance. ``U`` is the expanded uncertainty at ``k = 2``;
:func:`decide` is ISO 14253-1's rule. How each U is propagated is said in ``method`` and docs/record.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from metrology.foundation.numbers import DEG_DECIMALS, MM_DECIMALS, rounded, sigma_text
from metrology.foundation.profile import DeviceProfile

#: Coverage factor of every stated U (≈ 95 % for a normal distribution).
COVERAGE_K = 2
CONFORMS, DOES_NOT_CONFORM, UNDECIDED, NO_TOLERANCE = (
    "conforms",
    "does not conform",
    "undecided",
    "no tolerance",
)
DECISIONS = (CONFORMS, DOES_NOT_CONFORM, UNDECIDED, NO_TOLERANCE)
#: Draws of the seeded Monte Carlo that propagates the 4×4 pose covariance into coaxiality (and the face's
#: normal into perpendicularity): the same pose gives the same U, and 20,000 draws put the U's own
#: sampling error near 0.5 %.
MONTE_CARLO_DRAWS = 20_000
MONTE_CARLO_SEED = 18
#: Coverage probability of a U found by Monte Carlo: that of k = 2 for a normal distribution. A folded
#: quantity (|d_a|, θ = asin|τ|, a peak of |·|) is biased and skewed where σ is not small against it, so its
#: U is this quantile of |value(draw) − measured|, not 2 SD: bias and spread both inside.
MONTE_CARLO_COVERAGE = 0.9545
#: Below this many σ from zero a folded quantity's U is found by Monte Carlo (above it, 2σ to within 1 %).
FOLDED_BELOW_SIGMAS = 5.0
#: A cylindricity on an arc short of this is a lower bound: form the arc cannot see enters its U.
FULL_BAND_ARC_DEG = 359.0
#: Terms of the form field a minimum-zone cylindricity is taken on, where pose.json does not list them
#: (harmonics 2–6 around the axis, two each, and a quadratic along it).
MINIMUM_ZONE_FORM_TERMS = 12


@dataclass(frozen=True)
class FaceMeasurement:
    """The bore's front face as the record measures it (a plane fitted to the face points).

    Attributes
    ----------
    tilt : (2,) float
        Components of the face normal's deviation from datum A (the bore axis), rad (small angles).
    tilt_covariance : (2, 2) float
        Covariance of ``tilt`` (the plane fit's and the axis direction's), rad².
    diameter_mm : float, mm
        Outer diameter of the face points around datum A.
    n_points : int
    """

    tilt: np.ndarray
    tilt_covariance: np.ndarray
    diameter_mm: float
    n_points: int


def decide(measured: float, expanded_u: float, lower: float | None, upper: float | None) -> str:
    """ISO 14253-1: conforms only when ``measured ± U`` lies inside [lower, upper] (absolute limits),
    does not conform when it lies outside by more than U, undecided otherwise; no limits: no tolerance."""
    if lower is None and upper is None:
        return NO_TOLERANCE
    if (lower is not None and measured + expanded_u < lower) or (
        upper is not None and measured - expanded_u > upper
    ):
        return DOES_NOT_CONFORM
    if (lower is None or measured - expanded_u >= lower) and (
        upper is None or measured + expanded_u <= upper
    ):
        return CONFORMS
    return UNDECIDED


def characteristic(
    name: str,
    symbol: str,
    feature: str,
    datum: str | None,
    nominal: float | None,
    tolerance: tuple[float | None, float | None] | None,
    measured: float,
    expanded_u: float,
    method: str,
    *,
    unit: str = "mm",
    undecidable: bool = False,
    lower_bound: bool = False,
) -> dict:
    """One characteristic dict (keys in the record's order); ``tolerance`` is (lower, upper) deviations.

    ``undecidable``: the measurement cannot bound the value on one side (U unknown), so a tolerance
    gives "undecided" rather than a decision. ``lower_bound``: the value is a lower bound of the true one
    (a zone seen over part of the circumference): it can prove a part beyond its tolerance, never within
    it, so "conforms" becomes "undecided".
    """
    decimals = DEG_DECIMALS if unit == "deg" else MM_DECIMALS
    base = 0.0 if nominal is None else nominal
    lower = None if tolerance is None or tolerance[0] is None else base + tolerance[0]
    upper = None if tolerance is None or tolerance[1] is None else base + tolerance[1]
    value = lambda x: None if x is None else rounded(x, decimals)
    measured_r, u_r = rounded(measured, decimals), rounded(expanded_u, decimals)
    return {
        "name": name,
        "symbol": symbol,
        "feature": feature,
        "datum": datum,
        f"nominal_{unit}": value(nominal),
        f"tolerance_{unit}": None if tolerance is None else [value(tolerance[0]), value(tolerance[1])],
        f"measured_{unit}": measured_r,
        f"U_{unit}": u_r,
        "k": COVERAGE_K,
        "decision": _decision(measured_r, u_r, lower, upper, undecidable, lower_bound),
        "method": method,
    }


def _decision(measured, u, lower, upper, undecidable: bool, lower_bound: bool) -> str:
    """ISO 14253-1's decision (:func:`decide`), made "undecided" where the value cannot carry it."""
    if undecidable and (lower is not None or upper is not None):
        return UNDECIDED
    decision = decide(measured, u, lower, upper)
    return UNDECIDED if lower_bound and decision == CONFORMS else decision


def diameters(part: dict, role: str, nominal_radius_mm: float, tolerance) -> list[dict]:
    """Each step's LS diameter; the first step is the nominal one the profile (and its tolerance) names."""
    rows = []
    for index, step in enumerate(part["steps"]):
        first = index == 0
        rows.append(
            characteristic(
                f"{role} part step {index + 1} diameter",
                "⌀",
                f"{role} part, step {index + 1}",
                None,
                2.0 * nominal_radius_mm if first else None,
                tolerance if first else None,
                2.0 * step["radius_mm"],
                COVERAGE_K * 2.0 * step["sigma_radius_mm"],
                "least-squares (Gaussian) diameter of the step's inliers; U = 2 · 2σ(r), "
                "σ(r) from the fit's covariance",
            )
        )
    return rows


def cylindricity(part: dict, role: str, tolerance_mm: float | None, noise_mm: float) -> dict:
    """Each part's cylindricity: the minimum-zone value where pose.json carries it, else the LS
    peak-to-valley.

    Minimum zone of the filtered surface (pose.json ``cylindricity_mm``; the noise is filtered out by a
    fitted form field of K terms). The field fitted to n points of noise σ carries noise σ_f = σ√(K/n) at
    each point: a perfect cylinder's filtered surface still spans about 2σ_f√(2 ln K) (the range of K
    independent values), and the zone's own spread is about √2·σ_f; U = 2σ_f(√(2 ln K) + √2) covers both
    (form beyond the field's terms is not in it).
    On a partial arc the zone is a lower bound: the form the arc cannot tell from an offset went into the
    axis (:func:`unseen_form_u`), and U carries it; where pose.json does not say how much that is, a
    tolerance gives "undecided".
    The LS peak-to-valley of noisy inliers exceeds the surface's own by about the noise's peak-to-valley,
    ``2σ·√(2 ln n)``: that is its U (a Type B bound, conservative).
    """
    n = max(int(part.get("inliers", 2)), 2)
    peak_to_valley = float(part["form_error_mm"])
    form = part.get("form") or {}
    if part.get("cylindricity_mm") is not None:
        terms = 2 * len(form.get("harmonic_amplitudes_mm", {})) + 2 if form else MINIMUM_ZONE_FORM_TERMS
        field_sigma = noise_mm * math.sqrt(terms / n)
        u = COVERAGE_K * field_sigma * (math.sqrt(2.0 * math.log(max(terms, 2))) + math.sqrt(2.0))
        method = (
            f"{form.get('cylindricity_method', 'minimum zone (ISO 12180-1)')} of the filtered surface "
            f"({form.get('filter', 'the fitted form field')}); U = 2σ_f(√(2 ln K) + √2), σ_f = σ√(K/n), "
            f"K = {terms} form terms, "
            f"n = {n} inliers (form beyond those terms not included); the LS peak-to-valley beside it: "
            f"{peak_to_valley:.4f} mm"
        )
        measured = float(part["cylindricity_mm"])
        feature = f"{role} part, first step's filtered surface"
    else:
        u = 2.0 * noise_mm * math.sqrt(2.0 * math.log(n))
        method = (
            "LS peak-to-valley of the inliers (form_error_mm), each to its own step: not yet the minimum "
            "zone; U: the noise's peak-to-valley 2σ√(2 ln n) it may carry"
        )
        measured = peak_to_valley
        feature = f"{role} part, every fitted step's inliers"
    unseen_u, unseen_text = unseen_form_u(part)
    if unseen_u is not None and unseen_u > 0.0:
        u = math.hypot(u, unseen_u)
    return characteristic(
        f"{role} part cylindricity",
        "⌭",
        feature,
        None,
        None,
        None if tolerance_mm is None else (None, tolerance_mm),
        measured,
        u,
        f"{method}; {unseen_text}",
        undecidable=unseen_u is None,
        # What the arc did not see may be anywhere within the prior: a zone read on part of the
        # circumference bounds the part's from below only.
        lower_bound=unseen_u != 0.0,
    )


def unseen_form_u(part: dict) -> tuple[float | None, str]:
    """(expanded U mm, or None where unknown; its words) of the zone the part's arc cannot see.

    On a partial arc the fit takes the form it cannot tell from an offset into the axis; the pose says
    how much axis position that is (``sigma_unseen_form.position_mm``, the prior's share of σ). A radial
    field ``δ·cos(φ − φ0)`` taken out of the surface spans ``2δ`` around it, so the zone's unseen part has
    the standard uncertainty ``2σ_unseen`` and ``U = 2 · 2σ_unseen``. A full band sees it all: 0.
    """
    arc_deg = part.get("arc_deg")
    if arc_deg is not None and float(arc_deg) >= FULL_BAND_ARC_DEG:
        return 0.0, "full band: no unseen form"
    unseen = (part.get("sigma_unseen_form") or {}).get("position_mm")
    arc_text = "an unknown arc" if arc_deg is None else f"a {float(arc_deg):.0f}° arc"
    if unseen is None:
        return (
            None,
            f"on {arc_text} the zone is a lower bound and the pose does not say by how much: undecided",
        )
    u = COVERAGE_K * 2.0 * float(unseen)
    return u, (
        f"on {arc_text} the zone is a lower bound: the form the axis absorbed, U_unseen = 2 · 2σ_unseen = "
        f"{sigma_text(u)} mm (σ_unseen {float(unseen):.2g} mm of axis position), combined in quadrature; "
        "a lower bound proves a part beyond its tolerance, never within it"
    )


def coaxiality(pose: dict, profile: DeviceProfile, tolerance_mm: float | None) -> dict:
    """Coaxiality of the inner axis to datum A over the contact planes' span (ISO 1101).

    The diameter of the zone around the bore axis that holds the inner axis between the outermost
    contact planes: ``2 · max_z |o + z·τ|`` (a convex function of z: its maximum is at an end). U is
    the k = 2 coverage of that value over seeded draws of (o, τ) from the 4×4 covariance
    (:func:`expanded_from_draws`: a norm near zero is folded, and 2 SD would not cover it).
    """
    planes = np.array([min(profile.contact_planes_mm), max(profile.contact_planes_mm)])
    offset, tilt = np.asarray(pose["offset_mm"], float), np.asarray(pose["tilt"], float)

    def zone(o: np.ndarray, t: np.ndarray) -> np.ndarray:
        ends = o[..., None, :] + planes[:, None] * t[..., None, :]
        return 2.0 * np.linalg.norm(ends, axis=-1).max(axis=-1)

    draws = _draws(np.concatenate([offset, tilt]), np.asarray(pose["covariance"], float))
    measured = float(zone(offset, tilt))
    u = expanded_from_draws(zone(draws[:, :2], draws[:, 2:]), measured)
    return characteristic(
        "coaxiality of the inner axis to A",
        "◎",
        f"inner axis over z = {planes[0]:g} … {planes[1]:g} mm (the contact planes)",
        "A (bore axis)",
        None,
        None if tolerance_mm is None else (None, tolerance_mm),
        measured,
        u,
        f"2·max|o + z·τ| over the span (ISO 1101 zone diameter); U: the {100 * MONTE_CARLO_COVERAGE:.2f} % "
        f"quantile of its deviation over {MONTE_CARLO_DRAWS:,} seeded draws from the pose's 4×4 covariance",
    )


def perpendicularity(face: FaceMeasurement, tolerance_mm: float | None) -> dict:
    """Perpendicularity of the front face to datum A: the face plane's extent along A, ``⌀_face · tan φ``.

    U is the k = 2 coverage of that value over seeded draws of the face tilt (plane fit and axis
    direction; :func:`expanded_from_draws`). The face's flatness is not in it (the plane fit's
    residuals are the scanner's noise).
    """

    def width(tilt: np.ndarray) -> np.ndarray:
        return face.diameter_mm * np.tan(np.linalg.norm(tilt, axis=-1))

    draws = _draws(face.tilt, face.tilt_covariance)
    measured = float(width(face.tilt[None, :])[0])
    u = expanded_from_draws(width(draws), measured)
    return characteristic(
        "perpendicularity of the front face to A",
        "⊥",
        f"outer part, front face (⌀ {face.diameter_mm:.1f} mm, {face.n_points} points)",
        "A (bore axis)",
        None,
        None if tolerance_mm is None else (None, tolerance_mm),
        measured,
        u,
        "⌀_face · tan φ, φ the fitted face plane's tilt to A (flatness not included); "
        f"U: the {100 * MONTE_CARLO_COVERAGE:.2f} % quantile of its deviation over {MONTE_CARLO_DRAWS:,} "
        "seeded draws of the plane and axis tilt",
    )


def pose_characteristics(pose: dict, profile: DeviceProfile, max_tilt_deg: float, model: str) -> list[dict]:
    """d_a and θ against the planner's limits, each U from the pose's 4×4 covariance.

    Each is a norm (``|o|``, ``asin|τ|``): 2σ to first order where it lies many σ from zero, else the
    Monte Carlo coverage of its folded distribution (:func:`folded_u`). Eq. 5's ``d_b`` before correction
    is not among them: it is a process figure (what a straight push would meet), which the planned path
    exists to remove; the record states it with the pose, and the planned path's peak
    (:func:`planned_peak`) is the characteristic held against ``d_bmax``.
    """
    functions = {
        "d_a": lambda o, t: np.linalg.norm(o, axis=-1),
        "theta": lambda o, t: np.degrees(np.arcsin(np.clip(np.linalg.norm(t, axis=-1), 0.0, 1.0))),
    }
    sigma = pose["sigma"]
    u = {
        name: folded_u(pose, function, first_order)
        for (name, function), first_order in zip(functions.items(), (sigma["d_a_mm"], sigma["theta_deg"]))
    }
    limit = "capture_range_mm"
    return [
        characteristic(
            "offset at the mating plane",
            "d_a",
            "inner axis at the mating plane",
            "A, mating plane",
            None,
            (None, profile.capture_range_mm),
            pose["d_a_mm"],
            u["d_a"][0],
            f"Eq. 4; limit: the profile's {limit}; {u['d_a'][1]}",
        ),
        characteristic(
            "tilt between the axes",
            "θ",
            "inner axis",
            "A",
            None,
            (None, max_tilt_deg),
            pose["theta_deg"],
            u["theta"][0],
            f"limit: the largest tilt with a safe path under the {model} contact model; {u['theta'][1]}",
            unit="deg",
        ),
    ]


def folded_u(pose: dict, function, first_order_sigma: float) -> tuple[float, str]:
    """(U, its words) of a norm-like ``function(offset, tilt)`` of the pose.

    Many σ from zero the first-order 2σ holds; nearer, the norm is folded (biased up, skewed) and U is the
    Monte Carlo coverage over seeded draws of (o, τ) from the 4×4 covariance.
    """
    offset, tilt = np.asarray(pose["offset_mm"], float), np.asarray(pose["tilt"], float)
    measured = float(function(offset, tilt))
    if measured >= FOLDED_BELOW_SIGMAS * first_order_sigma:
        return COVERAGE_K * first_order_sigma, "U = 2σ (first-order propagation of the pose's covariance)"
    draws = _draws(np.concatenate([offset, tilt]), np.asarray(pose["covariance"], float))
    u = expanded_from_draws(function(draws[:, :2], draws[:, 2:]), measured)
    return u, (
        f"within {FOLDED_BELOW_SIGMAS:g}σ of zero a folded quantity: "
        f"U is the {100 * MONTE_CARLO_COVERAGE:.2f} % "
        f"quantile of its deviation over {MONTE_CARLO_DRAWS:,} seeded draws from the pose's 4×4 covariance"
    )


def planned_peak(path: dict, pose: dict, profile: DeviceProfile) -> dict | None:
    """The planned path's peak contact deviation against d_bmax (None where no path has a contact step).

    U is that of the quantity decided: the peak over the engaged steps (and, for the vector model, the
    contact planes) of the deviation, recomputed for seeded draws of the pose from its covariance with the
    path's exact actuator moves — ``e_k = |o + z_k·τ + Δ|`` at the contact planes, or Eq. 5's
    ``|y| + d·|τ|`` in the deviation plane — not Eq. 5's σ(d_b) of the uncorrected pose.
    """
    peak = path["summary"].get("max_contact_d_b_mm")
    if peak is None:
        return None
    engaged = [step for step in path["steps"] if step.get("stage") != "approach"]
    if path.get("model") == "vector":
        draws = _draws(
            np.concatenate([np.asarray(pose["offset_mm"], float), np.asarray(pose["tilt"], float)]),
            np.asarray(pose["covariance"], float),
        )
        corrections = np.array([step["correction_mm"] for step in engaged], float)
        planes = np.asarray(profile.contact_planes_mm, float)
        lateral = draws[:, None, None, :2] + planes[None, None, :, None] * draws[:, None, None, 2:]
        values = np.linalg.norm(lateral + corrections[None, :, None, :], axis=-1).max(axis=(1, 2))
        where = f"e_k = |o + z_k·τ + Δ| at the contact planes z_k = {list(profile.contact_planes_mm)} mm"
    else:
        local = np.asarray(path["pose"]["measurement_uncertainty"]["covariance"], float)
        sin_theta = math.sin(math.radians(float(pose["theta_deg"])))
        draws = _draws(np.array([0.0, 0.0, sin_theta, 0.0]), local)
        lateral = np.array([step["lateral_mm"] for step in engaged], float)
        along = np.hypot(lateral[None, :] + draws[:, :1], draws[:, 1:2])
        values = (along + float(pose["lever_mm"]) * np.linalg.norm(draws[:, 2:], axis=-1)[:, None]).max(
            axis=1
        )
        where = "Eq. 5's |y + δ| + d·|τ| in the deviation plane"
    u = expanded_from_draws(values, float(peak))
    return characteristic(
        "peak contact deviation, planned path",
        "d_b",
        "O-ring contact, planned path",
        "A",
        None,
        (None, profile.d_bmax_mm),
        peak,
        u,
        f"the largest deviation over the path's {len(engaged)} engaged steps, {where}; the moves are exact "
        f"actuator steps, so U is the {100 * MONTE_CARLO_COVERAGE:.2f} % quantile of the peak's deviation "
        f"over {MONTE_CARLO_DRAWS:,} seeded draws of the pose from its covariance",
    )


def expanded_from_draws(values: np.ndarray, measured: float) -> float:
    """U (k = 2 coverage) of a quantity from its values at draws of the input: the
    :data:`MONTE_CARLO_COVERAGE` quantile of ``|value − measured|`` (bias and spread both inside)."""
    return float(np.quantile(np.abs(np.asarray(values, float) - measured), MONTE_CARLO_COVERAGE))


def _draws(mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Seeded normal draws (MONTE_CARLO_DRAWS, len(mean)) around ``mean`` (a PSD covariance, clipped)."""
    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    factor = vectors * np.sqrt(np.clip(values, 0.0, None))
    normal = np.random.default_rng(MONTE_CARLO_SEED).standard_normal((MONTE_CARLO_DRAWS, mean.size))
    return mean + normal @ factor.T
