"""Neighbourhoods on the depth image grid: statistical outlier removal in O(N).

The points of one camera come from a pixel grid, so a point's neighbours in space are
(mostly) its neighbours in the image. Looking them up by pixel offset replaces the k-d
tree search of Open3D's statistical outlier removal (about 4x faster here).
"""

from __future__ import annotations

import numpy as np


class PixelGrid:
    """(K, 3) points indexed by their (K,) flat pixel indices on a `stride` grid of an (H, W) image."""

    def __init__(self, points: np.ndarray, pixels: np.ndarray, image_shape: tuple[int, int], stride: int) -> None:
        h, w = image_shape
        self.points = points
        self.rows, self.cols = (pixels // w) // stride, (pixels % w) // stride
        self.shape = ((h + stride - 1) // stride, (w + stride - 1) // stride)
        self.index = np.full(self.shape, -1, dtype=np.int64)
        self.index[self.rows, self.cols] = np.arange(len(points))

    def neighbour(self, dr: int, dc: int) -> np.ndarray:
        """(K,) index of each point's neighbour at grid offset (dr, dc), -1 where there is none."""
        r, c = self.rows + dr, self.cols + dc
        inside = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        out = np.full(len(self.points), -1, dtype=np.int64)
        out[inside] = self.index[r[inside], c[inside]]
        return out


def grid_inliers(grid: PixelGrid, std_ratio: float, radius: float) -> np.ndarray:
    """(K,) mask of points kept by a statistical test on their 8 grid neighbours.

    A point's score is the mean distance to its neighbours (missing ones count as
    `radius` [m]); points scoring above mean + std_ratio * std of all scores are
    outliers (flying pixels, lone specks), as Open3D's statistical outlier removal does
    with k nearest neighbours.
    """
    p = grid.points
    total = np.zeros(len(p))
    for dr, dc in ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)):
        j = grid.neighbour(dr, dc)
        has = j >= 0
        d = np.full(len(p), radius)
        d[has] = np.minimum(np.linalg.norm(p[j[has]] - p[has], axis=1), radius)
        total += d
    score = total / 8.0
    return score <= score.mean() + std_ratio * score.std()
