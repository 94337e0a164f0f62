"""The dominant plane of a tabletop scene, by a RANSAC of our own (the real scans' independent check)."""

from __future__ import annotations

import numpy as np


def dominant_plane_normal(points: np.ndarray, band_mm: float, trials: int = 300, seed: int = 0) -> np.ndarray:
    """Unit normal (3,) of the plane through three of ``points`` (n, 3) that has most points within
    ``band_mm`` of it, over ``trials`` seeded draws."""
    rng = np.random.default_rng(seed)
    best, best_count = None, -1
    for _ in range(trials):
        a, b, c = points[rng.choice(len(points), 3, replace=False)]
        normal = np.cross(b - a, c - a)
        if np.linalg.norm(normal) < 1e-9:
            continue
        normal /= np.linalg.norm(normal)
        count = int(np.count_nonzero(np.abs((points - a) @ normal) < band_mm))
        if count > best_count:
            best, best_count = normal, count
    return best
