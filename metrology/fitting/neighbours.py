"""Exact k nearest neighbours of a few query points, in plain numpy (no scipy import).

The noise estimate asks for the 16 nearest points of at most 2,000 queries in a detection sample. A
KD-tree is the general answer, but importing ``scipy.spatial`` costs ~0.2 s of a fresh process (more
than the whole fit of a 20k-point pair), so a uniform grid does it here: each query's candidates are
the points in the 3 × 3 × 3 cells around its own, and its answer is certain when its k-th nearest
candidate is closer than one cell (every point outside those cells is at least a cell away). Queries
without a certain answer are asked again on a grid of twice the cell, until all are answered.

The distances are computed as a KD-tree computes them (``sqrt(dx² + dy² + dz²)``, summed in that
order), and the neighbours are sorted nearest first, so the answers are the same numbers as
``scipy.spatial.cKDTree(points).query(queries, k)`` gives (ties in distance aside).
"""

from __future__ import annotations

import numpy as np

#: Points per occupied cell the first grid aims at, as a share of k: on a surface the k-th neighbour is
#: then about 0.8 of a cell away, so most queries are answered by the first grid (on the detection
#: samples of a scan pair, 97–99 %), among half the candidates (and half the memory) a grid of k points a
#: cell would give them. Where several points lie at the k-th distance (a lattice, rounded coordinates)
#: which of them are kept depends on the candidates' order, so on this share and on the queries answered
#: together: any of them is a k-th nearest neighbour.
_OCCUPANCY_TO_K = 0.5

#: Queries answered together (their candidate table is queries × candidates × 3 floats).
_QUERIES_AT_ONCE = 512


def nearest_neighbours(points, queries, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest of ``points`` to each of ``queries``, nearest first.

    Parameters
    ----------
    points : (s, 3) float, mm
        The points searched, s >= k.
    queries : (q, 3) float, mm
    k : int
        Neighbours per query (a query that is one of ``points`` finds itself first, at distance 0).

    Returns
    -------
    distances : (q, k) float, mm
        Euclidean distances, ascending along each row.
    indices : (q, k) int
        Rows of ``points``, in the same order.
    """
    points = np.asarray(points, dtype=np.float64)
    queries = np.asarray(queries, dtype=np.float64)
    if not 1 <= k <= points.shape[0]:
        raise ValueError(f"k: expected 1 to {points.shape[0]} neighbours, got {k}")
    distances = np.empty((queries.shape[0], k))
    indices = np.empty((queries.shape[0], k), dtype=np.int64)
    low = points.min(axis=0)
    extent = float(np.max(points.max(axis=0) - low))
    cell_mm = _first_cell_mm(points, low, extent, k)
    # Keys hold 21 bits a coordinate: no grid finer than 2²⁰ cells across.
    cell_mm = max(cell_mm, extent / 2.0**20)
    columns = np.ascontiguousarray(points.T)  # x, y, z rows: gathered one coordinate at a time
    pending = np.arange(queries.shape[0])
    while pending.size:
        if cell_mm > extent:  # one cell holds every point: every candidate is certain
            cell_mm = np.inf
        grid = _Grid(points, low, cell_mm)
        certain = np.zeros(pending.size, dtype=bool)
        # A few hundred queries at a time bound the candidate table's memory.
        for chunk in range(0, pending.size, _QUERIES_AT_ONCE):
            rows = pending[chunk : chunk + _QUERIES_AT_ONCE]
            (found_distances, found_indices), sure = grid.query(columns, queries[rows], k)
            distances[rows[sure]], indices[rows[sure]] = found_distances[sure], found_indices[sure]
            certain[chunk : chunk + _QUERIES_AT_ONCE] = sure
        pending = pending[~certain]
        cell_mm *= 2.0
    return distances, indices


def _first_cell_mm(points: np.ndarray, low: np.ndarray, extent: float, k: int) -> float:
    """A cell size (mm) whose occupied cells hold about ``_OCCUPANCY_TO_K · k`` points on average.

    Scan points lie on surfaces, so the occupancy grows as the cell's square: one trial grid of
    1/64 of the extent measures it, and the cell is scaled from there.
    """
    trial_mm = max(extent / 64.0, 1e-12)
    keys = np.sort(_cell_keys(points, low, trial_mm))
    # np.unique(keys).size: sorting and counting costs a tenth of its hash table.
    cells = 1 + int(np.count_nonzero(keys[1:] != keys[:-1]))
    occupancy = points.shape[0] / cells
    return trial_mm * float(np.sqrt(max(_OCCUPANCY_TO_K * k, 1.0) / occupancy))


def _cell_keys(points: np.ndarray, low: np.ndarray, cell_mm: float) -> np.ndarray:
    """One int64 key per point: its cell (i, j, l) of size ``cell_mm`` counted from ``low``."""
    index = np.floor((points - low) / cell_mm).astype(np.int64) + 1  # +1: a query's −1 neighbour ≥ 0
    return (index[:, 0] << 42) | (index[:, 1] << 21) | index[:, 2]


class _Grid:
    """The points sorted by their cell of size ``cell_mm`` (inf: one cell for all)."""

    def __init__(self, points: np.ndarray, low: np.ndarray, cell_mm: float):
        self.low, self.cell_mm = low, cell_mm
        if np.isinf(cell_mm):
            keys, self.offsets = np.zeros(points.shape[0], np.int64), np.zeros(1, np.int64)
        else:
            keys = _cell_keys(points, low, cell_mm)
            # The 3 × 3 columns of cells around a query's: the three cells of one column (l − 1, l, l + 1)
            # have consecutive keys, so their points are one run of the sorted keys, in the 27 cells' order.
            steps = np.array([-1, 0, 1])
            self.offsets = ((steps[:, None] << 42) + (steps[None, :] << 21)).ravel()
        self.order = np.argsort(keys, kind="stable")
        self.sorted_keys = keys[self.order]

    def query(self, columns: np.ndarray, queries: np.ndarray, k: int):
        """((distances (q, k), indices (q, k)), certain (q,) bool) of ``queries``; ``columns`` (3, s).

        A row is certain when its k-th distance is below the cell (or the grid is a single cell).
        """
        if np.isinf(self.cell_mm):
            query_keys = np.zeros(queries.shape[0], np.int64)
            starts = np.zeros((queries.shape[0], 1), np.int64)
            ends = np.full((queries.shape[0], 1), self.sorted_keys.size, np.int64)
        else:
            query_keys = _cell_keys(queries, self.low, self.cell_mm)
            wanted = query_keys[:, None] + self.offsets[None, :]  # (q, 9) columns of neighbour cells
            starts = np.searchsorted(self.sorted_keys, wanted - 1, side="left")
            ends = np.searchsorted(self.sorted_keys, wanted + 1, side="right")
        table, per_query = self._candidates(starts, ends - starts, k)
        squared = _squared_distances(columns, queries, table)
        nearest = np.argpartition(squared, k - 1, axis=1)[:, :k]
        nearest = np.take_along_axis(
            nearest, np.argsort(np.take_along_axis(squared, nearest, axis=1), axis=1, kind="stable"), axis=1
        )
        indices = np.take_along_axis(table, nearest, axis=1)
        distances = np.sqrt(np.take_along_axis(squared, nearest, axis=1))
        certain = (distances[:, -1] < self.cell_mm) & (per_query >= k)
        return (distances, indices), certain

    def _candidates(self, starts: np.ndarray, counts: np.ndarray, k: int):
        """(table (q, w) of candidate rows, −1 padded; count (q,)) from each query's runs of sorted points."""
        per_query = counts.sum(axis=1)
        widest = max(int(per_query.max()), k)
        flat_counts = counts.ravel()
        # Each candidate's place in the sorted points (its run's start, then on along the run) and in the
        # table (its query's row, its place among the query's candidates), as ragged aranges.
        position = np.arange(int(flat_counts.sum()))
        source = position + np.repeat(starts.ravel() - (np.cumsum(flat_counts) - flat_counts), flat_counts)
        row_start = np.arange(per_query.size) * widest - (np.cumsum(per_query) - per_query)
        table = np.full((starts.shape[0], widest), -1, dtype=np.int64)
        table.ravel()[position + np.repeat(row_start, per_query)] = self.order[source]
        return table, per_query


def _squared_distances(columns: np.ndarray, queries: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``dx² + dy² + dz²`` (summed in that order) from each query to its candidates; inf at padding."""
    rows = np.maximum(table, 0)
    squared = np.zeros(table.shape)
    for axis in range(3):
        difference = columns[axis][rows]
        difference -= queries[:, axis, None]
        difference *= difference
        squared += difference
    squared[table < 0] = np.inf
    return squared
