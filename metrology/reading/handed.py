"""A cloud handed to one fit (:class:`HandedCloud`), which lets go what it has read: its normals, and
where the measurement keeps no points of it, its points, keeping only the share of them later steps read.

Held by nothing else (:meth:`metrology.views.PartScan.handed`), what it lets go is not held through the
fit's peak (the form's joint step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrology.reading.io import Cloud

#: Most of a fit's inlier rows that its scanner terms read (:mod:`metrology.pose.scanner_terms`): what a
#: handed cloud that lets its points go keeps of them (:meth:`HandedCloud.let_points_go`).
SHARE_POINTS = 20_000


def share_rows(rows: np.ndarray, most: int = SHARE_POINTS) -> np.ndarray:
    """An even stride of the ascending indices ``rows``: from ``most`` to under twice as many of them (all
    where fewer)."""
    return rows[:: max(1, rows.size // most)]


@dataclass(frozen=True, eq=False)
class PointShare:
    """A cloud's points at some of its rows: what is kept of its points once they are let go.

    Attributes
    ----------
    rows : (k,) int
        Ascending indices among the cloud's ``n_points`` points (:func:`share_rows` of its fit's inliers).
    points : (k, 3) float64, mm
        The cloud's points at ``rows``, the same bits.
    n_points : int
        Number of points of the cloud, n.
    """

    rows: np.ndarray
    points: np.ndarray
    n_points: int


@dataclass(frozen=True, eq=False)
class HandedCloud(Cloud):
    """A :class:`Cloud` handed to one fit, which lets its normals go once read (:meth:`let_normals_go`):
    held by nothing else (:meth:`metrology.views.PartScan.handed`), they are not held through its peak.
    Where it does not keep its points (``keeps_points`` False), the robust fit lets them go too once it
    has chosen its inliers (:meth:`let_points_go`), keeping the share of them that the scanner terms
    read (``inlier_share``) and, until its quality gate has judged it, the points near the cylinder that
    the gate reads (``near_points``). The fields that change are ``normals``, ``points``,
    ``inlier_share`` and ``near_points``.

    Attributes
    ----------
    keeps_points : bool
        Whether ``points`` stay (True) or go once the fit has chosen its inliers.
    inlier_share : PointShare or None
        Once the points have gone: the inliers' :func:`share_rows` and their points; else None.
    near_points : object or None
        Once the points have gone, until the gate has judged the fit: what the fit kept for it
        (:class:`metrology.fitting.fit.NearPoints`); else None.
    """

    keeps_points: bool = True
    inlier_share: PointShare | None = None
    near_points: object | None = None

    @classmethod
    def of(cls, cloud: Cloud, *, keeps_points: bool = True) -> HandedCloud:
        """``cloud`` to hand over: the same arrays (and centroid's cache), not copied, not checked again;
        ``keeps_points`` False: its fit lets the points go (:meth:`let_points_go`)."""
        handed = cls.__new__(cls)
        handed.__dict__.update(cloud.__dict__, keeps_points=keeps_points, inlier_share=None, near_points=None)
        return handed

    @property
    def n_points(self) -> int:
        """Number of points, n (also once they have gone)."""
        return self.inlier_share.n_points if self.points is None else int(self.points.shape[0])

    def let_normals_go(self) -> None:
        """Drop this object's hold on the normals (the fit has read them)."""
        object.__setattr__(self, "normals", None)

    def let_points_go(self, inlier_rows: np.ndarray, near_points: object) -> None:
        """Keep the share of the points at the fit's ``inlier_rows`` (ascending indices among the
        ``n_points``) and ``near_points`` (for the gate), and drop this object's hold on all the points."""
        rows = share_rows(np.asarray(inlier_rows))
        share = PointShare(rows, self.points.take(rows, axis=0), self.n_points)
        object.__setattr__(self, "inlier_share", share)
        object.__setattr__(self, "near_points", near_points)
        object.__setattr__(self, "points", None)

    def let_near_points_go(self) -> None:
        """Drop ``near_points`` (the gate, their one reader, is done)."""
        object.__setattr__(self, "near_points", None)
