"""Training-time augmentation that matches deployment.

The dataset already holds a two-view partial cloud with Kinect noise per object, in
the world frame. On top: a random rotation about the world z axis (through the cloud's
centroid) and a small table-plane shift, applied to the cloud and to every target grasp
together (the object could rest anywhere on the table, in any yaw), random subsampling
to the network's N points, and per-point jitter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spatial import pose, yaw_rotation


@dataclass(frozen=True)
class AugmentationConfig:
    """max_yaw [rad]; max_shift [m] in x and y; jitter_sigma, jitter_clip [m];
    keep_fraction: lower bound of the random fraction of the cloud kept before
    subsampling (point dropout)."""

    max_yaw: float = np.pi
    max_shift: float = 0.05
    jitter_sigma: float = 0.002
    jitter_clip: float = 0.005
    keep_fraction: float = 0.8


NO_AUGMENTATION = AugmentationConfig(max_yaw=0.0, max_shift=0.0, jitter_sigma=0.0, jitter_clip=0.0, keep_fraction=1.0)


def yaw_transform(yaw: float, pivot: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """T (4, 4): rotate by `yaw` [rad] about the z axis through `pivot` (3,), then shift (3,)."""
    R = yaw_rotation(yaw)
    return pose(R, pivot - R @ pivot + shift)


def random_transform(points: np.ndarray, config: AugmentationConfig, rng: np.random.Generator) -> np.ndarray:
    """A random T_new_world (4, 4) for a cloud (N, 3) in the world frame."""
    yaw = rng.uniform(-config.max_yaw, config.max_yaw)
    shift = np.zeros(3)
    shift[:2] = rng.uniform(-config.max_shift, config.max_shift, size=2)
    pivot = points.mean(axis=0)
    pivot[2] = 0.0
    return yaw_transform(yaw, pivot, shift)


def drop_and_jitter(points: np.ndarray, n: int, config: AugmentationConfig, rng: np.random.Generator) -> np.ndarray:
    """Keep a random fraction of (M, 3) points, subsample to `n`, add clipped Gaussian jitter."""
    keep = int(round(len(points) * rng.uniform(config.keep_fraction, 1.0)))
    points = points[rng.permutation(len(points))[: max(keep, 1)]]
    points = points[rng.choice(len(points), size=n, replace=len(points) < n)]
    if config.jitter_sigma > 0:
        noise = np.clip(rng.normal(0.0, config.jitter_sigma, points.shape), -config.jitter_clip, config.jitter_clip)
        points = points + noise
    return points
