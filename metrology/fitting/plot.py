"""Fit residual maps: each part's residuals unrolled over (angle around the axis, axial position).

matplotlib (Agg backend) is imported inside :func:`plot_fit_residuals`, so importing this module is free.
"""

from __future__ import annotations

import numpy as np

from metrology.fitting.geometry import angles_around_axis
from metrology.foundation.files import pyplot, save_figure


def plot_fit_residuals(
    fits, pose=None, path="fit.png", *, max_points_drawn: int = 50000, seed: int = 0, fmt: str | None = None
) -> bytes:
    """Draw every part's inlier residuals (µm) over angle (deg) × axial position (mm); return the figure.

    Parameters
    ----------
    fits : sequence of (str, CylinderFit, (n, 3) float array)
        Title, fit, and the points the fit saw (``fit.inlier_mask`` indexes them), mm.
    pose : mapping or None
        Relative pose; when it has ``offset_mm`` (2,) a last panel shows the two axes where they cross
        the mating plane (the outer axis at the origin), with ``d_a_mm`` / ``theta_deg`` in the title
        when given.
    path : str, os.PathLike or None
        Output figure (``-``: stdout), written by :func:`metrology.foundation.files.write_output`;
        None: render only.
    max_points_drawn : int
        Larger inlier sets are thinned (seeded) for drawing; the colour scale uses every inlier.
    seed : int
        Seed of that thinning.
    fmt : {"png", "pdf", "svg"} or None
        Figure format; default: the one ``path``'s extension names (PNG when ``path`` is None).

    Returns
    -------
    bytes
        The rendered figure.
    """
    plt = pyplot()
    fits = list(fits)
    if not fits:
        raise ValueError("fits: nothing to plot")
    has_pose = pose is not None and "offset_mm" in pose
    n_panels = len(fits) + (1 if has_pose else 0)
    figure, axes = plt.subplots(1, n_panels, figsize=(5.2 * n_panels, 4.2), squeeze=False)
    rng = np.random.default_rng(seed)
    drawable = _drawable_text()
    for panel, (title, fit, points) in zip(axes[0], fits):
        _residual_panel(figure, panel, drawable(title), fit, points, pose, rng, max_points_drawn)
    if has_pose:
        _axes_panel(axes[0][-1], pose)
    figure.tight_layout()
    return save_figure(figure, path, fmt)


def _residual_panel(figure, panel, title: str, fit, points, pose, rng, max_points_drawn: int) -> None:
    """One part's inlier residuals (µm) over angle (deg) × axial position (mm), the mating plane marked."""
    points = np.asarray(points, dtype=np.float64)
    if points.shape[0] != fit.inlier_mask.shape[0]:
        raise ValueError(f"{title}: {points.shape[0]} points given for a fit of {fit.inlier_mask.shape[0]}")
    inliers = points[fit.inlier_mask]
    residuals_um = 1000.0 * fit.residuals
    shown = np.arange(inliers.shape[0])
    if shown.size > max_points_drawn:
        shown = np.sort(rng.choice(shown.size, max_points_drawn, replace=False))
    angle = angles_around_axis(inliers[shown], fit.cylinder, fit.basis)
    axial = fit.cylinder.axial_coordinates(inliers[shown])
    # Symmetric colour scale at the 99th percentile: one stray residual must not wash out the map.
    limit = float(np.percentile(np.abs(residuals_um), 99)) or 1.0
    image = panel.scatter(
        angle,
        axial,
        c=residuals_um[shown],
        s=1.0,
        cmap="coolwarm",
        vmin=-limit,
        vmax=limit,
        rasterized=True,
    )
    figure.colorbar(image, ax=panel, label="residual (µm)")
    _mark_mating_plane(panel, pose, fit, axial)
    panel.set_xlim(0, 360)
    panel.set_xlabel("angle around axis (deg)")
    panel.set_ylabel("axial position (mm)")
    panel.set_title(
        f"{title}: r = {fit.cylinder.radius:.4f} mm, rms {1000 * fit.rms_residual_mm:.1f} µm,\n"
        f"form {1000 * fit.form_error_mm:.1f} µm, arc {fit.arc_deg:.0f}°, "
        f"{fit.n_inliers} inliers",
        fontsize=9,
    )


def _axes_panel(panel, pose) -> None:
    """The two axes where they cross the mating plane (µm, the outer axis at the origin), the inner's 3σ
    ellipse; the legend below the panel, clear of what it names."""
    offset_um = 1000.0 * np.asarray(pose["offset_mm"], dtype=np.float64).reshape(2)
    reach = max(float(np.abs(offset_um).max()) * 1.5, 10.0)
    panel.plot([0], [0], "o", color="tab:blue", label="outer axis")
    panel.plot([offset_um[0]], [offset_um[1]], "x", color="tab:red", markersize=10, label="inner axis")
    panel.plot([0, offset_um[0]], [0, offset_um[1]], "-", color="0.5", linewidth=0.8)
    if "covariance" in pose:
        ellipse_um = _sigma_ellipse(np.asarray(pose["covariance"], dtype=np.float64)[:2, :2], k_sigma=3.0)
        panel.plot(
            offset_um[0] + 1000.0 * ellipse_um[:, 0],
            offset_um[1] + 1000.0 * ellipse_um[:, 1],
            "-",
            color="tab:red",
            linewidth=0.8,
            label="inner axis, 3σ",
        )
        reach = max(reach, 1.2 * float(np.abs(offset_um + 1000.0 * ellipse_um).max()))
    panel.set_xlim(-reach, reach)
    panel.set_ylim(-reach, reach)
    panel.set_aspect("equal")
    panel.axhline(0, color="0.85", linewidth=0.6)
    panel.axvline(0, color="0.85", linewidth=0.6)
    panel.set_xlabel("x in mating plane (µm)")
    panel.set_ylabel("y in mating plane (µm)")
    title = "axes in the mating plane"
    if "d_a_mm" in pose:
        title += f"\nd_a = {1000 * float(pose['d_a_mm']):.1f} µm"
    if "theta_deg" in pose:
        title += f", θ = {float(pose['theta_deg']):.4f}°"
    panel.set_title(title, fontsize=9)
    panel.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=8, frameon=False)


def _drawable_text():
    """A function that replaces each character the figure's font cannot draw with ``?``.

    A file name in a title may hold characters the font lacks (a CJK name): matplotlib would draw an
    empty box for each. ``?`` says plainly that a character is not shown; pose.json keeps the name whole.
    """
    from matplotlib import font_manager

    font = font_manager.get_font(font_manager.findfont(font_manager.FontProperties()))
    known = set(font.get_charmap())

    def drawable(text: str) -> str:
        return "".join(c if ord(c) in known or c in "\n\t" else "?" for c in str(text))

    return drawable


def _mark_mating_plane(panel, pose, fit, axial_drawn) -> None:
    """A dashed line where the pose's mating plane crosses this part's axis, named by its datum."""
    plane = None if pose is None else pose.get("mating_plane")
    if not plane or "point_mm" not in plane:
        return
    at_mm = float(
        (np.asarray(plane["point_mm"], dtype=np.float64) - fit.cylinder.point) @ fit.cylinder.direction
    )
    low, high = (float(axial_drawn.min()), float(axial_drawn.max())) if axial_drawn.size else (at_mm, at_mm)
    margin = 0.25 * max(high - low, 1.0)
    if low - margin <= at_mm <= high + margin:
        panel.axhline(at_mm, color="k", linestyle="--", linewidth=0.8)
        panel.annotate(
            f"mating plane ({str(plane.get('datum', '')).replace('_', ' ')})",
            (2.0, at_mm),
            fontsize=7,
            va="bottom",
        )


def _sigma_ellipse(covariance_2x2: np.ndarray, *, k_sigma: float, n: int = 90) -> np.ndarray:
    """(n, 2) points of the k-σ ellipse of a 2-D covariance, centred at 0."""
    values, vectors = np.linalg.eigh(0.5 * (covariance_2x2 + covariance_2x2.T))
    angle = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return k_sigma * (circle * np.sqrt(np.maximum(values, 0.0))) @ vectors.T
