"""The record page's figures, as inline SVG: each part's residual map, the pose, and the planned path.

Every figure is drawn with matplotlib (Agg) and saved as SVG with text kept as text (small, and the
page's own font) and the scatter layers rasterized (a map of thousands of points stays a few hundred
kB). :func:`inline_svg` strips the XML prologue so the markup can sit inside the HTML page.
"""

from __future__ import annotations

import io
import re

import numpy as np

from metrology.fitting.geometry import angles_around_axis, frame_coordinates
from metrology.foundation.files import pyplot

#: Most inlier and trimmed points drawn per residual map (seeded thinning; the fit used them all).
MAX_INLIERS_DRAWN = 6000
MAX_TRIMMED_DRAWN = 2000
#: Trimmed points further than this many RMS from their step's surface are not on the map (fixtures,
#: strays far off the part): the map shows the surface, and what the fit set aside near it.
TRIMMED_BAND_RMS = 12.0
#: Width of a figure on an A4 page's printable width (inches).
PAGE_WIDTH_IN = 7.0
_SVG_RC = {"svg.fonttype": "none", "svg.hashsalt": "oring-record", "font.size": 8}


def _pyplot():
    return pyplot()


def svg_of(figure) -> str:
    """The figure as SVG markup for an HTML page (no XML prologue), same figure → same text; closes it."""
    import matplotlib

    buffer = io.BytesIO()
    with matplotlib.rc_context(_SVG_RC):
        figure.savefig(buffer, format="svg", dpi=150, metadata={"Creator": None, "Date": None})
    _pyplot().close(figure)
    return inline_svg(buffer.getvalue())


def inline_svg(data: bytes | str) -> str:
    """SVG markup without its ``<?xml …?>`` and ``<!DOCTYPE …>`` lines, for embedding in HTML."""
    text = data.decode("utf-8") if isinstance(data, bytes) else data
    text = re.sub(r"^\s*<\?xml[^>]*\?>\s*", "", text)
    text = re.sub(r"^\s*<!DOCTYPE[^>]*>\s*", "", text)
    return text.strip()


def scoped_ids(markup: str, prefix: str) -> str:
    """The SVG with every ``id`` and its references prefixed: several figures on one page share no id
    (matplotlib names each figure's elements ``figure_1``, ``axes_1``, … alike)."""
    markup = re.sub(r'\bid="([^"]+)"', lambda m: f'id="{prefix}{m.group(1)}"', markup)
    markup = re.sub(r"url\(#([^)]+)\)", lambda m: f"url(#{prefix}{m.group(1)})", markup)
    return re.sub(r'href="#([^"]+)"', lambda m: f'href="#{prefix}{m.group(1)}"', markup)


def _step_residuals(points: np.ndarray, fit) -> np.ndarray:
    """Signed residual (mm) of each point to the nearest fitted step's surface, (n,)."""
    radial = fit.cylinder.radial_distances(points)
    radii = np.array([step.radius_mm for step in fit.steps], dtype=float)
    nearest = np.argmin(np.abs(radial[:, None] - radii[None, :]), axis=1)
    return radial - radii[nearest]


def residual_map_svg(
    title: str, fit, points, *, datum_mm: float | None, datum_label: str, seed: int = 0
) -> str:
    """One part's residuals over unwrapped angle (deg) × axial position (mm), coloured ±3 RMS.

    Parameters
    ----------
    title : str
    fit : CylinderFit
        ``fit.inlier_mask`` indexes ``points``; ``fit.residuals`` are the inliers' residuals (mm).
    points : (n, 3) float, mm
        The cloud the fit saw.
    datum_mm : float or None, mm
        Axial position (this fit's axial coordinate) of the mating plane, drawn as a dashed line.
    datum_label : str
    seed : int
        Seed of the thinning.
    """
    plt = _pyplot()
    points = np.asarray(points, dtype=float)
    rng = np.random.default_rng(seed)
    inliers = points[fit.inlier_mask]
    residuals_mm = np.asarray(fit.residuals, dtype=float)
    rms_mm = max(float(fit.rms_residual_mm), 1e-6)
    shown = _thinned(inliers.shape[0], MAX_INLIERS_DRAWN, rng)
    trimmed = _trimmed_near_surface(points, fit)
    trimmed_shown = trimmed[_thinned(trimmed.shape[0], MAX_TRIMMED_DRAWN, rng)]
    figure, axis = plt.subplots(figsize=(PAGE_WIDTH_IN / 2.0, 2.9))
    if trimmed_shown.size:
        axis.scatter(
            angles_around_axis(trimmed_shown, fit.cylinder, fit.basis),
            fit.cylinder.axial_coordinates(trimmed_shown),
            s=4,
            marker="x",
            linewidths=0.4,
            color="0.35",
            rasterized=True,
            label=f"trimmed near the surface ({trimmed.shape[0]})",
        )
    image = axis.scatter(
        angles_around_axis(inliers[shown], fit.cylinder, fit.basis),
        fit.cylinder.axial_coordinates(inliers[shown]),
        c=residuals_mm[shown],
        s=1.2,
        cmap="RdBu_r",
        vmin=-3 * rms_mm,
        vmax=3 * rms_mm,
        rasterized=True,
    )
    bar = figure.colorbar(image, ax=axis, extend="both", pad=0.02)
    bar.set_label("residual (mm)")
    if datum_mm is not None:
        _draw_datum(axis, datum_mm, datum_label)
    axis.set_xlim(0, 360)
    axis.set_xticks([0, 90, 180, 270, 360])
    axis.set_xlabel("angle around the axis (deg)")
    axis.set_ylabel("axial position (mm)")
    axis.set_title(f"{title}\ncolour: ±3 RMS = ±{3 * rms_mm:.4f} mm", fontsize=7.5)
    if trimmed_shown.size:
        # Below the map, not over it: the trimmed points it names sit anywhere on the map.
        axis.legend(
            loc="upper center", bbox_to_anchor=(0.5, -0.3), fontsize=6, markerscale=1.5, frameon=False
        )
    figure.tight_layout()
    return svg_of(figure)


def _trimmed_near_surface(points: np.ndarray, fit) -> np.ndarray:
    """The points the fit trimmed (a Cloud's points: finite as read) within ``TRIMMED_BAND_RMS`` RMS of
    the nearest step's surface, (m, 3) mm."""
    trimmed = points[~fit.inlier_mask]
    near = (
        np.abs(_step_residuals(trimmed, fit)) <= TRIMMED_BAND_RMS * fit.rms_residual_mm
        if trimmed.size
        else np.zeros(0, bool)
    )
    return trimmed[near]


def _draw_datum(axis, datum_mm: float, label: str) -> None:
    """The mating plane at axial position ``datum_mm`` on a residual map: a dashed line, labelled."""
    axis.axhline(datum_mm, color="k", linestyle="--", linewidth=0.9)
    axis.annotate(
        label,
        (4.0, datum_mm),
        xytext=(0, -2),
        textcoords="offset points",
        fontsize=7,
        va="top",
        bbox={"boxstyle": "square,pad=0.1", "facecolor": "white", "edgecolor": "none", "alpha": 0.8},
    )


def pose_svg(pose: dict, capture_range_mm: float, d_bmax_mm: float, contact_planes_mm) -> str:
    """(a) the inner axis in the mating plane inside the capture circle, with the rear contact plane's
    position (the tilt); (b) a zoom on the offset with its U ellipse (2σ; mm, assembly frame)."""
    plt = _pyplot()
    offset_mm = np.asarray(pose["offset_mm"], dtype=float)
    tilt = np.asarray(pose["tilt"], dtype=float)
    rear_z_mm = float(min(contact_planes_mm))
    rear_mm = offset_mm + rear_z_mm * tilt
    ellipse_mm = _sigma_ellipse(np.asarray(pose["covariance"], dtype=float)[:2, :2], 2.0)
    figure, (wide, zoom) = plt.subplots(1, 2, figsize=(PAGE_WIDTH_IN, 3.6))
    _draw_capture_view(wide, pose, capture_range_mm, d_bmax_mm, (offset_mm, rear_mm, rear_z_mm))
    _draw_offset_zoom(zoom, offset_mm, ellipse_mm)
    for axis in (wide, zoom):
        axis.set_aspect("equal")
        axis.set_xlabel("x in the mating plane (mm)")
        axis.set_ylabel("y (mm)")
        axis.grid(color="0.9", linewidth=0.5)
    figure.tight_layout()
    return svg_of(figure)


def _draw_capture_view(wide, pose: dict, capture_range_mm: float, d_bmax_mm: float, axis_points) -> None:
    """Panel (a) of :func:`pose_svg`: the capture and d_bmax circles, the bore axis, and the inner axis
    at the mating plane and at the rear contact plane (``axis_points``: those two (2,) mm and the plane's
    z, mm)."""
    offset_mm, rear_mm, rear_z_mm = axis_points
    circle = np.linspace(0.0, 2.0 * np.pi, 181)
    for radius_mm, style, label in (
        (capture_range_mm, "-", "capture range"),
        (d_bmax_mm, ":", "d_bmax"),
    ):
        wide.plot(
            radius_mm * np.cos(circle),
            radius_mm * np.sin(circle),
            style,
            color="0.4",
            linewidth=0.9,
            label=f"{label} {radius_mm:.3f} mm",
        )
    wide.plot([0], [0], "+", color="k", markersize=9, label="bore axis (datum A)")
    wide.plot([offset_mm[0], rear_mm[0]], [offset_mm[1], rear_mm[1]], "-", color="tab:orange", linewidth=1.0)
    wide.plot(
        [rear_mm[0]],
        [rear_mm[1]],
        "o",
        color="tab:orange",
        markersize=4,
        label=f"inner axis at z = {rear_z_mm:g} mm (tilt)",
    )
    wide.plot(
        [offset_mm[0]],
        [offset_mm[1]],
        "o",
        color="tab:red",
        markersize=4,
        label="inner axis at the mating plane",
    )
    reach = capture_range_mm * 1.08
    wide.set_xlim(-reach, reach)
    wide.set_ylim(-reach, reach)
    wide.set_title(f"(a) d_a = {pose['d_a_mm']:.4f} mm, θ = {pose['theta_deg']:.4f}°", fontsize=8)
    wide.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=6, ncol=2, frameon=False)


def _draw_offset_zoom(zoom, offset_mm: np.ndarray, ellipse_mm: np.ndarray) -> None:
    """Panel (b) of :func:`pose_svg`: the inner axis at the mating plane with its U ellipse
    (``ellipse_mm`` (k, 2), about the axis), zoomed in."""
    zoom.plot(
        offset_mm[0] + ellipse_mm[:, 0],
        offset_mm[1] + ellipse_mm[:, 1],
        "-",
        color="tab:red",
        linewidth=1.0,
        label="U ellipse (2σ, k = 2)",
    )
    zoom.plot([offset_mm[0]], [offset_mm[1]], "o", color="tab:red", markersize=4, label="inner axis")
    half = max(float(np.abs(ellipse_mm).max()) * 2.5, 1e-3)
    zoom.set_xlim(offset_mm[0] - half, offset_mm[0] + half)
    zoom.set_ylim(offset_mm[1] - half, offset_mm[1] + half)
    # Five-digit tick labels at a ~3 in wide panel would run into one another along x.
    from matplotlib.ticker import MaxNLocator

    zoom.xaxis.set_major_locator(MaxNLocator(4))
    # No U(d_a) number here: near zero d_a is folded and its U (the table's) is not 2σ along the offset.
    zoom.set_title("(b) offset zoom: its U ellipse (2σ, k = 2)", fontsize=8)
    zoom.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=6, ncol=2, frameon=False)


def refused_cloud_svg(title: str, points, fit=None, others=(), *, seed: int = 0) -> str:
    """The refused cloud, and what the fit found in it, for a REFUSED record.

    With the refused fit: (a) each point's distance from the fitted axis against its axial position —
    the part's surface a horizontal band, a second coaxial surface another band, a second cylinder off
    the axis a curve — and (b) the view along the axis, the fitted circle drawn and each second surface
    found outlined (dashed). Points are coloured by part: the fit's inliers, the second surface's points
    (within the fit's inlier distance of it), the rest. Without a fit (refused before one): the cloud in
    its two widest principal views.

    Parameters
    ----------
    title : str
    points : (n, 3) float, mm
        The refused cloud, as read.
    fit : CylinderFit or None
        The fit the gate refused (its ``inlier_mask`` indexes ``points``).
    others : sequence of Cylinder
        Second surfaces the fit found (another part, a second bore), in the cloud's frame.
    seed : int
        Seed of the thinning.
    """
    plt = _pyplot()
    points = np.asarray(points, dtype=float)
    points = points[np.all(np.isfinite(points), axis=1)]
    shown = _thinned(points.shape[0], MAX_INLIERS_DRAWN, np.random.default_rng(seed))
    figure, (side, end) = plt.subplots(1, 2, figsize=(PAGE_WIDTH_IN, 3.1))
    if fit is None or fit.inlier_mask.shape[0] != points.shape[0]:
        _principal_views(side, end, points[shown])
    else:
        _views_along_the_fit(side, end, points, shown, fit, others)
    figure.suptitle(title, fontsize=8)
    figure.tight_layout()
    return svg_of(figure)


def _principal_views(side, end, points: np.ndarray) -> None:
    """The cloud in the planes of its first and second, and first and third, principal axes (mm)."""
    centred = points - points.mean(axis=0)
    _, _, rows = np.linalg.svd(centred, full_matrices=False)
    coordinates = centred @ rows.T
    for axis, (i, j) in ((side, (0, 1)), (end, (0, 2))):
        axis.scatter(coordinates[:, i], coordinates[:, j], s=0.6, color="0.35", rasterized=True)
        axis.set_aspect("equal", adjustable="datalim")
        axis.set_xlabel(f"principal axis {i + 1} (mm)")
        axis.set_ylabel(f"principal axis {j + 1} (mm)")
    side.set_title("(a) the cloud as read (no fit reached)", fontsize=7.5)
    end.set_title("(b) seen edge-on", fontsize=7.5)


def _views_along_the_fit(side, end, points, shown, fit, others) -> None:
    """Distance from the axis × axial position, and the end view, points coloured by part (mm)."""
    cylinder, basis = fit.cylinder, fit.basis
    threshold_mm = max(4.0 * float(fit.rms_residual_mm), 1e-6)
    second = np.zeros(points.shape[0], dtype=bool)
    for other in others:
        second |= np.abs(other.radial_residuals(points)) <= threshold_mm
    second &= ~fit.inlier_mask
    groups = (
        (~fit.inlier_mask & ~second, "0.65", "the rest"),
        (second, "tab:orange", f"second surface ({int(second.sum())})"),
        (fit.inlier_mask, "tab:blue", f"the fit's inliers ({fit.n_inliers})"),
    )
    radial = cylinder.radial_distances(points[shown])
    axial = cylinder.axial_coordinates(points[shown])
    across = frame_coordinates(points[shown], cylinder.point, basis)
    for mask, colour, label in groups:
        picked = mask[shown]
        if not picked.any():
            continue
        side.scatter(axial[picked], radial[picked], s=0.8, color=colour, rasterized=True, label=label)
        end.scatter(across[picked, 0], across[picked, 1], s=0.8, color=colour, rasterized=True)
    circle = np.linspace(0.0, 2.0 * np.pi, 181)
    end.plot(
        cylinder.radius * np.cos(circle), cylinder.radius * np.sin(circle), "-", color="tab:blue", lw=0.8
    )
    for other in others:
        centre = frame_coordinates(other.point[None, :], cylinder.point, basis)[0]
        end.plot(
            centre[0] + other.radius * np.cos(circle),
            centre[1] + other.radius * np.sin(circle),
            "--",
            color="tab:orange",
            lw=1.0,
        )
    side.axhline(cylinder.radius, color="tab:blue", lw=0.6, ls=":")
    side.set_xlabel("axial position (mm)")
    side.set_ylabel("distance from the fitted axis (mm)")
    side.set_title(f"(a) the refused fit, r {cylinder.radius:.3f} mm", fontsize=7.5)
    side.legend(
        loc="upper center", bbox_to_anchor=(0.5, -0.22), fontsize=7, ncol=3, frameon=False, markerscale=6
    )
    end.set_aspect("equal", adjustable="datalim")
    end.set_xlabel("across the axis, u (mm)")
    end.set_ylabel("v (mm)")
    end.set_title("(b) along the axis" + (" (dashed: second surface)" if others else ""), fontsize=7.5)


def path_svg(figure_bytes: bytes) -> str:
    """The planner's own path figure (``oring plan --plot``'s, rendered as SVG) for the page."""
    return inline_svg(figure_bytes)


def svg_text_rc():
    """The rc settings under which a figure drawn elsewhere is rendered for the page (text as text)."""
    import matplotlib

    return matplotlib.rc_context(_SVG_RC)


def _thinned(n: int, most: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of at most ``most`` of ``n`` items, sorted (seeded): all of them when ``n ≤ most``."""
    if n <= most:
        return np.arange(n)
    return np.sort(rng.choice(n, most, replace=False))


def _sigma_ellipse(covariance_2x2: np.ndarray, k_sigma: float, n: int = 120) -> np.ndarray:
    """(n, 2) points of the k-σ ellipse of a 2-D covariance, centred at 0."""
    values, vectors = np.linalg.eigh(0.5 * (covariance_2x2 + covariance_2x2.T))
    angle = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return k_sigma * (circle * np.sqrt(np.maximum(values, 0.0))) @ vectors.T
