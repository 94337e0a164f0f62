"""Separate objects: the points left beside a scene's planes, split where they stop touching.

A table scene holds several objects; once the table plane is removed, each is a cluster of points that
touch one another, apart from the others. Detection among all of them can miss a part that is a few per
cent of the cloud (its pairs of points are drowned by clutter); within its own cluster the part is most
of the points. Euclidean clustering (PCL's ``EuclideanClusterExtraction``): points closer than a few
typical point spacings are joined, and the connected components are the clusters.
"""

from __future__ import annotations

import numpy as np

#: Points closer than this many typical (median nearest-neighbour) spacings belong to one cluster.
JOIN_SPACINGS = 3.0


def euclidean_clusters(points, *, min_points: int, join_mm: float | None = None) -> list[np.ndarray]:
    """Indices of each cluster of ``points`` with at least ``min_points`` points, largest first.

    Parameters
    ----------
    points : (n, 3) float, mm
    min_points : int
        Smaller clusters are left out.
    join_mm : float or None, mm
        Points closer than this are joined; None: :data:`JOIN_SPACINGS` median nearest-neighbour spacings.

    Examples
    --------
    >>> import numpy as np
    >>> rows = np.column_stack([np.arange(300.0), np.zeros(300), np.zeros(300)])  # points 1 mm apart
    >>> two = np.vstack([rows[:200], rows[200:] + [50.0, 0.0, 0.0]])  # and a 50 mm gap after the 200th
    >>> [c.size for c in euclidean_clusters(two, min_points=50)]
    [200, 100]
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    if points.shape[0] < max(min_points, 2):
        return []
    tree = cKDTree(points)
    if join_mm is None:
        spacing, _ = tree.query(points, k=2, workers=1)
        join_mm = JOIN_SPACINGS * float(np.median(spacing[:, 1]))
    pairs = tree.query_pairs(join_mm, output_type="ndarray")
    n = points.shape[0]
    graph = coo_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    sizes = np.bincount(label)
    # Largest first; equal sizes by their lowest point index (the labels' order), so the result is seeded.
    order = sorted(np.flatnonzero(sizes >= min_points), key=lambda c: -sizes[c])
    return [np.flatnonzero(label == c) for c in order]
