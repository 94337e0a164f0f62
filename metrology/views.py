"""Several views of one part: files (or an E57 file's scans) joined into one cloud, each view kept apart.

A station scans a part from several positions and exports the scans registered in one frame (the frame of
the part's first file); an E57 file's scans carry their poses, applied by the reader. A one-sided view
cannot tell a part's form from an offset, two opposite ones can (SPEC §3 "Several views, one scene"):
the fit is over their union.

Each view keeps what is its own:

* its viewpoint — the file's (PLY ``comment viewpoint``, PCD ``VIEWPOINT``, the E57 scan's sensor
  origin) or ``--viewpoint`` for files that declare none — so its estimated normals are turned toward
  its own sensor, from neighbourhoods within the view (a neighbourhood that straddles two views mixes two
  registrations);
* its noise, measured on the view alone; the part's noise is the views' point-weighted RMS, the noise of
  the union's residuals.

One file holding one view is read exactly as before (:func:`read_part` returns its cloud unchanged).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from metrology.fitting.noise import estimate_noise
from metrology.reading.handed import HandedCloud
from metrology.reading.io import MIN_POINTS, Cloud, InputError, cloud_note, read_cloud
from metrology.reading.normals import estimate_normals

#: Fewest points a view needs for its own noise estimate (a 16-point neighbourhood, many of them).
MIN_VIEW_POINTS = 50


@dataclass(frozen=True)
class View:
    """One view of a part.

    Attributes
    ----------
    source : str
        The file it came from (an E57 file's scans: the file, with ``scan`` their index in it).
    sha256 : str
        SHA-256 of that file's bytes.
    n_points : int
    viewpoint_mm : (3,) float or None, mm
        Its sensor position, where known.
    noise_sigma_mm : float, mm
        Its noise, measured on its own points (nan for a part read as one view).
    scan : int or None
        Index of the scan within an E57 file holding several; None otherwise.
    """

    source: str
    sha256: str
    n_points: int
    viewpoint_mm: np.ndarray | None
    noise_sigma_mm: float
    scan: int | None = None

    def document(self) -> dict:
        """pose.json's entry for the view (lengths in mm)."""
        return {
            "source": self.source,
            "sha256": self.sha256,
            "scan": self.scan,
            "points": self.n_points,
            "viewpoint_mm": None if self.viewpoint_mm is None else [float(v) for v in self.viewpoint_mm],
            "noise_sigma_mm": None if math.isnan(self.noise_sigma_mm) else float(self.noise_sigma_mm),
        }


@dataclass(frozen=True)
class PartScan:
    """A part's views joined: the cloud a fit takes, and each view's facts.

    Attributes
    ----------
    cloud : Cloud
        The union, named by the first file (its source, sha256 and units); oriented normals where every
        view has orientation evidence, else none (convexity unknown).
    views : tuple of View
    view_of_point : (n,) int
        Index in ``views`` of each of ``cloud``'s points (one view: a read-only view of one zero).
    file_notes : tuple of str
        What the reader dropped from each file (:func:`metrology.reading.io.cloud_note`).
    oriented : bool or None
        Whether ``cloud`` had normals (read or estimated); None: as ``cloud.normals`` says (:meth:`fitted`
        lets them go and states it here).
    """

    cloud: Cloud
    views: tuple[View, ...]
    view_of_point: np.ndarray
    file_notes: tuple[str, ...] = ()
    oriented: bool | None = None

    def handed(self, *, keep_points: bool = True) -> tuple[PartScan, HandedCloud]:
        """(this scan as kept once fitted, the cloud to give its fit): the scan without its cloud's normals
        (:meth:`fitted`), and the cloud as read, in a :class:`metrology.reading.handed.HandedCloud` whose fit
        lets the normals go once it has read them: held by nothing else, they are not held through the
        fit's peak. ``keep_points`` False: the scan kept holds that handed cloud itself, whose robust fit
        lets its points go too once it has chosen its inliers, keeping their share
        (:meth:`metrology.reading.handed.HandedCloud.let_points_go`)."""
        if keep_points:
            return self.fitted(), HandedCloud.of(self.cloud)
        handed = HandedCloud.of(self.cloud, keeps_points=False)
        return dataclasses.replace(self.fitted(), cloud=handed), handed

    def fitted(self) -> PartScan:
        """This scan without its cloud's normals, which only its fit reads: what a measurement keeps of a
        part (:meth:`metrology.reading.io.Cloud.without_normals`); its notes are the same."""
        oriented = self.cloud.normals is not None if self.oriented is None else self.oriented
        return dataclasses.replace(self, cloud=self.cloud.without_normals(), oriented=oriented)

    @property
    def noise_sigma_mm(self) -> float | None:
        """The union's noise: the views' point-weighted RMS; None for one view (the fit measures it)."""
        if len(self.views) < 2:
            return None
        counts = np.array([view.n_points for view in self.views], dtype=float)
        sigmas = np.array([view.noise_sigma_mm for view in self.views], dtype=float)
        return float(np.sqrt(np.sum(counts * sigmas**2) / np.sum(counts)))

    def notes(self) -> tuple[str, ...]:
        """What the reader dropped from each file, and one line per view of a part seen in several."""
        if len(self.views) < 2:
            return self.file_notes
        lines = list(self.file_notes)
        if not (self.cloud.normals is not None if self.oriented is None else self.oriented):
            lines.append(
                f"note: {self.cloud.source}: a view without normals or a viewpoint: convexity is unknown "
                "(give each file's viewpoint, or --viewpoint)"
            )
        for view in self.views:
            scan = f" scan {view.scan}" if view.scan is not None else ""
            where = (
                "no viewpoint"
                if view.viewpoint_mm is None
                else "viewpoint (" + ", ".join(f"{v:.1f}" for v in view.viewpoint_mm) + ") mm"
            )
            lines.append(
                f"  view {view.source}{scan}: {view.n_points} points, {where}, "
                f"noise {1000 * view.noise_sigma_mm:.1f} µm"
            )
        return tuple(lines)


def read_part(
    paths,
    *,
    units: str | None = None,
    viewpoint_mm=None,
    seed: int = 0,
    min_points: int = MIN_POINTS,
) -> PartScan:
    """Read a part's files (its first file, then its other views) into one :class:`PartScan`.

    Parameters
    ----------
    paths : sequence of str
        The part's first file, then each further view (``--inner-view`` / ``--outer-view``), all in the
        first file's frame.
    units : {"mm", "m", "in"} or None
        As :func:`metrology.reading.io.read_cloud`, for every file.
    viewpoint_mm : (3,) float or None, mm
        Sensor position for the files that declare none (``--viewpoint``).
    seed : int
        Seed of mesh sampling and of each view's noise estimate.
    min_points : int
        Fewest points of each file.

    Raises
    ------
    InputError
        A file is unreadable, or a view too small to measure its own noise.
    """
    paths = [str(path) for path in paths]
    if not paths:
        raise InputError("a part needs at least one scan file")
    clouds = [read_cloud(path, units=units, seed=seed, min_points=min_points) for path in paths]
    if viewpoint_mm is not None:
        given = np.asarray(viewpoint_mm, dtype=np.float64)
        clouds = [
            cloud if _has_sensor(cloud) else dataclasses.replace(cloud, viewpoint=given) for cloud in clouds
        ]
    pieces = [piece for cloud in clouds for piece in _split_scans(cloud)]
    notes = tuple(note for note in map(cloud_note, clouds) if note)
    if len(pieces) == 1:
        cloud = clouds[0]
        view = View(cloud.source, cloud.sha256, cloud.n_points, cloud.viewpoint, float("nan"))
        return PartScan(cloud, (view,), one_view(cloud.n_points), notes)
    return dataclasses.replace(_joined(clouds[0], pieces, seed), file_notes=notes)


def one_view(n_points: int) -> np.ndarray:
    """``view_of_point`` of a part seen in one view: (n,) int64 zeros, read-only, with no (n,) array behind
    them (a stride of 0)."""
    return np.broadcast_to(np.zeros(1, dtype=np.int64), (n_points,))


def _has_sensor(cloud: Cloud) -> bool:
    """Whether a cloud states where its sensor was (one viewpoint, or each point's)."""
    return cloud.viewpoint is not None or cloud.viewpoints is not None


@dataclass(frozen=True)
class _Piece:
    """One view's arrays before joining: points, normals from the file (or None), its sensor, its name."""

    points: np.ndarray
    normals: np.ndarray | None
    viewpoint: np.ndarray | None
    source: str
    sha256: str
    scan: int | None


def _split_scans(cloud: Cloud) -> list[_Piece]:
    """The views in one file: an E57 file's scans (one sensor origin each), else the file itself."""
    if cloud.viewpoints is None or np.all(cloud.viewpoints == cloud.viewpoints[0]):
        viewpoint = cloud.viewpoint if cloud.viewpoints is None else cloud.viewpoints[0]
        return [_Piece(cloud.points, cloud.normals, viewpoint, cloud.source, cloud.sha256, None)]
    origins, first, scan_of_point = np.unique(
        cloud.viewpoints, axis=0, return_index=True, return_inverse=True
    )
    # Numbered in the file's order (np.unique sorts the origins): scan k is the k-th to appear.
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    origins, scan_of_point = origins[order], rank[scan_of_point.reshape(-1)]
    # The reader's normals of merged scans were estimated over the union: each view re-estimates its own.
    return [
        _Piece(cloud.points[scan_of_point == index], None, origin, cloud.source, cloud.sha256, index)
        for index, origin in enumerate(origins)
    ]


def _joined(first: Cloud, pieces: list[_Piece], seed: int) -> PartScan:
    """The union of several views, each with its own oriented normals and noise."""
    views, normals = [], []
    for index, piece in enumerate(pieces):
        if piece.points.shape[0] < MIN_VIEW_POINTS:
            scan = f" (scan {piece.scan})" if piece.scan is not None else ""
            raise InputError(
                f"{piece.source}{scan}: a view of {piece.points.shape[0]} points is too few to measure its "
                f"noise (at least {MIN_VIEW_POINTS})"
            )
        rng = np.random.default_rng([seed, index])
        noise = estimate_noise(piece.points, rng=rng, viewpoint_mm=piece.viewpoint).sigma_mm
        views.append(
            View(piece.source, piece.sha256, piece.points.shape[0], piece.viewpoint, noise, piece.scan)
        )
        if piece.normals is not None:
            normals.append(piece.normals)
        elif piece.viewpoint is not None:
            # Centred (a part far from the origin keeps its digits), and a copy (the cloud's are read-only).
            centre = piece.points.mean(axis=0)
            normals.append(estimate_normals(piece.points - centre, piece.viewpoint - centre))
        else:
            normals.append(None)
    oriented = all(n is not None for n in normals)
    view_of_point = np.concatenate(
        [np.full(piece.points.shape[0], index, dtype=np.int64) for index, piece in enumerate(pieces)]
    )
    cloud = Cloud(
        points=np.concatenate([piece.points for piece in pieces]),
        normals=np.concatenate(normals) if oriented else None,
        viewpoint=None,
        source=first.source,
        sha256=first.sha256,
        file_units=first.file_units,
        declared_units=first.declared_units,
    )
    return PartScan(cloud, tuple(views), view_of_point)
