"""The checks that two cylinder fits are one spigot and the bore it faces, and the pose's warnings.

Each refusal is an :class:`InputError` naming the file and what would change it (SPEC §3's quality gate
for a pair): residuals far apart, radii the wrong way round (called swapped only on evidence), axes
farther apart than a fixture can present, a part turned end for end (its steps widening along the insertion).
"""

from __future__ import annotations

from metrology.fitting.fit import CylinderFit
from metrology.foundation.numbers import sigma_text
from metrology.pose.relative import RelativePose
from metrology.reading.io import InputError

#: Largest ratio of the two parts' residual RMS (same scanner, same session) that is still two cylinder fits.
#: Measured: 1.41 on the simulator's nominal and partial-arc samples, 1.00–1.13 on 100 pairs of the
#: independent generator's cells, 123 on a 2,000-point ray-cast pair whose inner fit was 12° off.
PAIR_RMS_RATIO = 5.0


def require_a_credible_pair(
    inner_fit: CylinderFit, outer_fit: CylinderFit, nominal_mm=None, tolerance_mm: float = 1.0
) -> None:
    """Refuse two fits that cannot be one spigot and its bore: residuals far apart, or radii the wrong way
    round — called swapped only on evidence (SPEC §3): the normals' convexity, or each fitted radius being
    the other part's nominal (``nominal_mm``: the (inner, outer) nominal radii)."""
    require_alike_residuals(inner_fit, outer_fit, nominal_mm, tolerance_mm)
    inner_r, outer_r = inner_fit.cylinder.radius, outer_fit.cylinder.radius
    if inner_r < outer_r:
        return
    evidence = []
    if inner_fit.convex is False and outer_fit.convex is True:
        evidence.append("the normals make the inner scan concave and the outer convex")
    if nominal_mm is not None:
        inner_nominal, outer_nominal = nominal_mm
        if abs(inner_r - outer_nominal) <= tolerance_mm and abs(outer_r - inner_nominal) <= tolerance_mm:
            evidence.append("each fitted radius is the other part's nominal")
    head = (
        f"{inner_fit.source}: fitted spigot radius {inner_r:.3f} mm is not smaller than the bore radius "
        f"{outer_r:.3f} mm of {outer_fit.source}"
    )
    if evidence:
        raise InputError(f"{head}: inner and outer swapped? ({'; '.join(evidence)})")
    ls = "ls" in (inner_fit.method, outer_fit.method)
    raise InputError(
        f"{head}: a spigot wider than its bore cannot go in; "
        + (
            f"--method ls associates every point, faces and strays included (residual RMS "
            f"{1000 * inner_fit.rms_residual_mm:.0f} µm and {1000 * outer_fit.rms_residual_mm:.0f} µm): "
            "--method robust fits each part's own surface"
            if ls
            else "check the nominal radii (--inner-radius-mm, --outer-radius-mm, the profile's)"
        )
    )


def require_facing_parts(
    pose: RelativePose, inner_fit: CylinderFit, outer_fit: CylinderFit, max_tilt_deg: float
) -> None:
    """Refuse a tilt no fixture presents, or a part turned end for end: two such scans are not of a spigot
    facing its bore."""
    if pose.theta_deg > max_tilt_deg:
        raise InputError(
            f"{inner_fit.source}: the axes of the two parts are {pose.theta_deg:.1f}° apart, beyond the "
            f"{max_tilt_deg:g}° a fixture can present (profile fixture_max_tilt_deg): these scans are not "
            f"of a spigot facing the bore of {outer_fit.source}"
        )
    # The axes are lines: a part loaded end for end (0° apart) is told only by its steps' order.
    for role, fit, source in (
        ("spigot", pose.inner_fit, inner_fit.source),
        ("bore", pose.outer_fit, outer_fit.source),
    ):
        reversed_steps = steps_widening_along_insertion(fit)
        if reversed_steps:
            narrow, wide = reversed_steps
            raise InputError(
                f"{source}: the {role}'s step of r {wide.radius_mm:.1f} mm lies ahead of its step of "
                f"r {narrow.radius_mm:.1f} mm along the insertion (spigot into bore): a spigot and a bore "
                "both narrow along it, so this part is turned end for end"
            )


def steps_widening_along_insertion(fit: CylinderFit | None):
    """(narrower, wider) steps of ``fit`` (oriented along the insertion direction) where the wider one lies
    wholly ahead of the narrower, i.e. the part widens along the insertion; None where no pair does.

    Both the spigot (its narrower step leads) and the bore (its narrower step is the deeper one) narrow
    along the insertion direction; only disjoint axial runs count, so two steps side by side never do.
    """
    steps = sorted(getattr(fit, "steps", None) or (), key=lambda step: step.radius_mm)
    for k, narrow in enumerate(steps):
        for wide in steps[k + 1 :]:
            if wide.radius_mm > narrow.radius_mm and narrow.axial_range_mm[1] < wide.axial_range_mm[0]:
                return narrow, wide
    return None


def require_alike_residuals(
    inner_fit: CylinderFit, outer_fit: CylinderFit, nominal_mm=None, tolerance_mm: float = 1.0
) -> None:
    """Refuse the pair when one part's residuals are far above the other's.

    Both parts are scanned by the same scanner in one session, so a true cylinder fit of each leaves
    residuals of the same size. A fit whose RMS is ``PAIR_RMS_RATIO`` times the other's has fitted
    something else (a mix of steps, grooves and O-rings in a sparse scan, tilted by degrees), even where
    its own cloud's noise estimate, inflated by the sparse neighbourhoods, cannot tell. With the nominal
    radii (``nominal_mm``: inner, outer) the refusal names the window the part was sought in and the
    options that move it: a radius told wrong is the commonest cause.
    """
    # One scene gives both fits one source: each is then named by its part.
    one_file = inner_fit.source == outer_fit.source
    rms = [
        (f"{fit.source} ({role} part)" if one_file else fit.source, fit.steps[0].rms_residual_mm, index)
        for index, (role, fit) in enumerate((("inner", inner_fit), ("outer", outer_fit)))
    ]
    (worse, worse_rms, index), (better, better_rms, _) = sorted(rms, key=lambda item: -item[1])
    if worse_rms > PAIR_RMS_RATIO * max(better_rms, 1e-12):
        window = ""
        if nominal_mm is not None and nominal_mm[index] is not None:
            role = ("inner", "outer")[index]
            window = (
                f"; it was sought at r {nominal_mm[index]:g} ± {tolerance_mm:g} mm: where the part's radius "
                f"is not there, --{role}-radius-mm (or the profile's {role}_radius_mm) names the right one"
            )
        raise InputError(
            f"{worse}: not a credible cylinder: residual RMS {1000 * worse_rms:.1f} µm is "
            f"{worse_rms / max(better_rms, 1e-12):.0f}× that of {better} ({1000 * better_rms:.1f} µm), "
            f"scanned by the same scanner{window}"
        )


def pose_warnings(inner_fit: CylinderFit, outer_fit: CylinderFit, pose: RelativePose) -> tuple[str, ...]:
    """pose.json ``quality.warnings``: each fit's, and a datum weaker than the front face."""
    warnings = [f"inner: {text}" for text in inner_fit.warnings] + [
        f"outer: {text}" for text in outer_fit.warnings
    ]
    passed = pose.mating_plane.shoulders_passed
    if passed:
        wider = ", ".join(f"{radius:.1f} mm" for radius, _ in passed[1:])
        warnings.append(
            f"outer: the nominal radius names a deeper step of the bore (r {passed[0][0]:.1f} mm, its "
            f"shoulder {abs(pose.mating_plane.axial_mm - pose.mating_plane.offset_mm - passed[0][1]):.1f} mm "
            f"behind the part's front); {len(passed)} wider step(s) lie ahead of it"
            + (f" ({wider} and the front one)" if wider else "")
            + ": the datum is the part's front, the axes are the named steps'"
        )
    if pose.mating_plane.reference == "bore_edge":
        warnings.append(
            f"outer: no front face found; the mating plane is at the bore's front edge "
            f"(axial σ {sigma_text(pose.mating_plane.sigma_axial_mm)} mm)"
        )
    return tuple(warnings)
