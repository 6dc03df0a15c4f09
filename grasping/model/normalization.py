"""The input normalisation shared by training and inference.

A cloud is subsampled to the network's N points, centred at its centroid and scaled by
its largest distance from the centroid, so it fits the unit ball. Translation is thus
removed exactly; rotation is not (the network learns it from yaw augmentation).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

NORMALIZATION = {"centre": "centroid", "scale": "max_radius"}
"""How a cloud is normalised; stored in every checkpoint."""


class NormalizedCloud(NamedTuple):
    """points (N, 3) normalised = (p - centre) / scale; centre (3,) [m]; scale [m]."""

    points: np.ndarray
    centre: np.ndarray
    scale: float


def subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """`n` points of (M, 3) drawn without replacement (with replacement only when M < n)."""
    index = rng.choice(len(points), size=n, replace=len(points) < n)
    return points[index]


def normalize(points: np.ndarray) -> NormalizedCloud:
    """Centre (M, 3) points [m] at their centroid and scale them into the unit ball."""
    points = np.asarray(points, dtype=np.float64)
    centre = points.mean(axis=0)
    offsets = points - centre
    scale = float(np.sqrt((offsets**2).sum(-1).max()))
    return NormalizedCloud(offsets / max(scale, 1e-6), centre, max(scale, 1e-6))
