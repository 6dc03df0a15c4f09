"""A torch `Dataset` of augmented, normalised training samples.

Each item is one object under a fresh augmentation drawn from a generator seeded by
(seed, epoch, index), so a run is reproducible and distributed ranks see different
samples. Targets are expressed in the sample's metric frame: the augmented world frame
translated to the input cloud's centroid (no scaling), the frame `to_metric` puts the
network's outputs in.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch.utils.data import Dataset

from grasping.grasp import poses_to_control_points
from grasping.model.normalization import normalize
from grasping.train.augmentation import NO_AUGMENTATION, AugmentationConfig, drop_and_jitter, random_transform
from grasping.train.training_object import TrainingObject


class Sample(NamedTuple):
    """One training input and its targets.

    points: (N, 3) float32 normalised cloud.
    scale: [m per normalised unit].
    single_cp: (G', 5, 3) float32 target control points, metric frame.
    pair_cp: (P', 2, 5, 3) float32 annotated pairs' control points, metric frame.
    pair_quality: (P',) float32.
    T_object_metric: (4, 4) float64 pose of the metric frame in the object frame (to
        hand predictions to the Bimanual Pair Matcher).
    index: the object's index in the dataset.
    """

    points: torch.Tensor
    scale: torch.Tensor
    single_cp: torch.Tensor
    pair_cp: torch.Tensor
    pair_quality: torch.Tensor
    T_object_metric: np.ndarray
    index: int


def spread_subset(positions: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of up to `n` of (G, 3) positions spread evenly in space (FPS, random start).

    Stands in for the paper's grid-based selection of K = 128 well-spread targets.
    """
    G = len(positions)
    if n >= G:
        return np.arange(G)
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = rng.integers(G)
    min_sq = ((positions - positions[chosen[0]]) ** 2).sum(-1)
    for i in range(1, n):
        chosen[i] = int(min_sq.argmax())
        min_sq = np.minimum(min_sq, ((positions - positions[chosen[i]]) ** 2).sum(-1))
    return chosen


class GraspTrainingSet(Dataset):
    """Augmented samples of `objects`.

    Args:
        objects: the objects (kept in memory).
        n_points: network input size N.
        n_target_singles: K, target single grasps per sample (spread subset).
        n_target_pairs: annotated pairs kept per sample (random subset), used before
            the Bimanual Pair Matcher takes over.
        augmentation: `AugmentationConfig`; validation uses `NO_AUGMENTATION`.
        seed: base seed.
    """

    def __init__(
        self,
        objects: list[TrainingObject],
        n_points: int,
        n_target_singles: int = 128,
        n_target_pairs: int = 128,
        augmentation: AugmentationConfig = AugmentationConfig(),
        seed: int = 0,
    ):
        self.objects = objects
        self.n_points = n_points
        self.n_target_singles = n_target_singles
        self.n_target_pairs = n_target_pairs
        self.augmentation = augmentation
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.objects)

    def __getitem__(self, index: int) -> Sample:
        rng = np.random.default_rng([self.seed, self.epoch, index])
        return make_sample(self.objects[index], index, self, rng)


def make_sample(obj: TrainingObject, index: int, ds: GraspTrainingSet, rng: np.random.Generator) -> Sample:
    T_aug_world = random_transform(obj.cloud, ds.augmentation, rng)
    cloud = obj.cloud @ T_aug_world[:3, :3].T + T_aug_world[:3, 3]
    cloud = drop_and_jitter(cloud, ds.n_points, ds.augmentation, rng)
    normalized = normalize(cloud)
    T_metric_aug = np.eye(4)
    T_metric_aug[:3, 3] = -normalized.centre
    T_metric_world = T_metric_aug @ T_aug_world

    singles = spread_subset((T_metric_world @ obj.single_poses)[:, :3, 3], ds.n_target_singles, rng)
    single_poses = T_metric_world @ obj.single_poses[singles]
    single_cp = poses_to_control_points(single_poses, obj.single_widths[singles])

    n_pairs = len(obj.pair_poses)
    pairs = rng.choice(n_pairs, size=min(ds.n_target_pairs, n_pairs), replace=False) if n_pairs else np.zeros(0, int)
    pair_poses = T_metric_world @ obj.pair_poses[pairs]  # (P', 2, 4, 4)
    pair_cp = poses_to_control_points(pair_poses.reshape(-1, 4, 4), obj.pair_widths[pairs].reshape(-1))
    pair_cp = pair_cp.reshape(-1, 2, 5, 3)

    T_object_metric = np.linalg.inv(T_metric_world @ obj.T_world_object)
    return Sample(
        points=torch.as_tensor(normalized.points, dtype=torch.float32),
        scale=torch.tensor(normalized.scale, dtype=torch.float32),
        single_cp=torch.as_tensor(single_cp, dtype=torch.float32),
        pair_cp=torch.as_tensor(pair_cp, dtype=torch.float32),
        pair_quality=torch.as_tensor(obj.pair_quality[pairs], dtype=torch.float32),
        T_object_metric=T_object_metric,
        index=index,
    )


def collate(samples: list[Sample]) -> dict:
    """Stack inputs; keep per-sample targets as lists (their sizes differ)."""
    return {
        "points": torch.stack([s.points for s in samples]),  # (B, N, 3)
        "scale": torch.stack([s.scale for s in samples]),  # (B,)
        "single_cp": [s.single_cp for s in samples],
        "pair_cp": [s.pair_cp for s in samples],
        "pair_quality": [s.pair_quality for s in samples],
        "T_object_metric": [s.T_object_metric for s in samples],
        "index": [s.index for s in samples],
    }


__all__ = ["NO_AUGMENTATION", "GraspTrainingSet", "Sample", "collate", "spread_subset"]
