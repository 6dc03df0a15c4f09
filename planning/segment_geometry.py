"""Distances of line segments, to each other and to a point set: the broad phase's geometry
(every shape is bounded by a capsule, a segment and a radius)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def segment_distances(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Distances (P,) between segments a0-a1 and b0-b1 (each (P, 3)), by clamped closest points.

    Ericson, "Real-Time Collision Detection", 5.1.9, vectorised (degenerate segments too).
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a = (d1 * d1).sum(1)
    e = (d2 * d2).sum(1)
    f = (d2 * r).sum(1)
    c = (d1 * r).sum(1)
    b = (d1 * d2).sum(1)
    eps = 1e-12
    a_safe, e_safe = np.maximum(a, eps), np.maximum(e, eps)
    denom = a * e - b * b
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.maximum(denom, eps), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_safe
    # t outside [0, 1]: clamp it and take the s closest to that end of the second segment.
    s = np.where(t < 0.0, np.clip(-c / a_safe, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a_safe, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments (points).
    point_b = e <= eps
    s = np.where(point_b, np.clip(-c / a_safe, 0.0, 1.0), s)
    t = np.where(point_b, 0.0, t)
    point_a = a <= eps
    s = np.where(point_a, 0.0, s)
    t = np.where(point_a, np.where(point_b, 0.0, np.clip(f / e_safe, 0.0, 1.0)), t)
    diff = r + d1 * s[:, None] - d2 * t[:, None]
    return np.sqrt((diff * diff).sum(1))


def segments_clear_of(
    tree: cKDTree, p0: np.ndarray, p1: np.ndarray, clearance: np.ndarray, spacing: float = 0.02
) -> np.ndarray:
    """Which segments p0-p1 ((P, 3) each) are farther than clearance (P,) [m] from every tree point.

    The segments are sampled every `spacing` [m] and the samples' nearest points looked up
    in the KD-tree at once; a segment is clear when each sample is farther than its
    clearance plus half the spacing (conservative: True is always right).
    """
    length = np.linalg.norm(p1 - p0, axis=1)
    n = np.maximum(2, np.ceil(length / spacing).astype(int) + 1)
    owner = np.repeat(np.arange(len(p0)), n)
    first = np.cumsum(n) - n
    t = (np.arange(len(owner)) - first[owner]) / (n - 1)[owner]
    samples = p0[owner] + t[:, None] * (p1 - p0)[owner]
    # Only whether a point lies within the clearance matters: farther ones need not be found.
    bound = float(np.max(clearance, initial=0.0)) + spacing / 2 + 1e-9
    dist, _ = tree.query(samples, k=1, distance_upper_bound=bound)
    nearest = np.full(len(p0), np.inf)
    np.minimum.at(nearest, owner, dist)
    return nearest > clearance + spacing / 2
