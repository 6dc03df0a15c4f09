"""What one training step does, per head: the data, the targets and the losses.

A task owns its two datasets (train, validation), its collate function and `step`,
which runs the network on one batch and returns its losses and statistics; the
training loop (`grasping.train.trainer`) is the same for both.

- `DetrTask`: the paper's DETR-style heads. Hungarian matching against target single
  grasps; pair targets from the Bimanual Pair Matcher on the proposer's own grasps
  (`grasping.train.pair_targets`).
- `AnchoredTask`: the anchored heads. Dense per-anchor targets and DA2-scored anchor
  pairs (`grasping.train.anchored_set`, `grasping.train.anchored_criterion`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
import torch
from torch.utils.data import Dataset

from grasping.errors import DatasetError
from grasping.losses import GraspCriterion, GraspTargets
from grasping.model import ModelConfig, to_metric
from grasping.train.anchored_criterion import AnchoredCriterion, forward_batch, grasp_distances
from grasping.train.anchored_set import AnchoredSetConfig, AnchoredTrainingSet, collate_anchored
from grasping.train.augmentation import NO_AUGMENTATION, AugmentationConfig
from grasping.train.camera_errors import NO_CAMERA_ERRORS, CameraErrorConfig
from grasping.train.pair_targets import MatcherFactory, PairTargetSource
from grasping.train.training_object import TrainingObject
from grasping.train.training_set import GraspTrainingSet, collate

Losses = dict[str, torch.Tensor]
Stats = dict[str, float]
HIT_DISTANCE = 0.01  # [m] a predicted grasp this close to a valid label counts as a hit
TOP_ANCHORS = 32  # the best-scored anchors whose precision validation reports


class TrainingTask(Protocol):
    train_set: Dataset
    val_set: Dataset
    collate: Callable

    def step(self, model: torch.nn.Module, batch: dict, step: int, device: torch.device) -> tuple[Losses, Stats]: ...


class DetrTask:
    """The paper's heads (see module docstring)."""

    def __init__(
        self,
        train_objects: list[TrainingObject],
        val_objects: list[TrainingObject],
        model_config: ModelConfig,
        n_target_singles: int,
        n_target_pairs: int,
        augmentation: AugmentationConfig,
        seed: int,
        bpm: bool,
        bpm_warmup_steps: int,
        min_bpm_pairs: int,
        matcher_factory: MatcherFactory | None = None,
    ):
        n = model_config.n_points
        self.train_set = GraspTrainingSet(train_objects, n, n_target_singles, n_target_pairs, augmentation, seed)
        self.val_set = GraspTrainingSet(val_objects, n, n_target_singles, n_target_pairs, NO_AUGMENTATION, seed + 1)
        self.collate = collate
        self.criterion = GraspCriterion()
        self._pairs = {
            id(self.train_set): PairTargetSource(train_objects, bpm, bpm_warmup_steps, min_bpm_pairs, matcher_factory),
            id(self.val_set): PairTargetSource(val_objects, bpm, bpm_warmup_steps, min_bpm_pairs, matcher_factory),
        }
        self._current = id(self.train_set)

    def use(self, dataset: Dataset) -> None:
        """Pair targets of `dataset`'s objects from now on (the loop switches for validation)."""
        self._current = id(dataset)

    def step(self, model: torch.nn.Module, batch: dict, step: int, device: torch.device) -> tuple[Losses, Stats]:
        points = batch["points"].to(device)
        scale = batch["scale"].to(device)
        outputs = to_metric(model(points, scale), scale)
        pairs = self._pairs[self._current](step, batch, outputs)
        targets = [
            GraspTargets(s.to(device), p.to(device), q.to(device))
            for s, p, q in zip(batch["single_cp"], pairs.pair_cp, pairs.pair_quality)
        ]
        losses = self.criterion(outputs, targets)
        stats = {"bpm_samples": pairs.from_matcher / len(batch["index"])}
        if not math.isnan(pairs.valid_fraction):
            stats["bpm_valid"] = pairs.valid_fraction
        return losses, stats


class AnchoredTask:
    """The anchored heads (see module docstring)."""

    def __init__(
        self,
        train_objects: list[TrainingObject],
        val_objects: list[TrainingObject],
        model_config: ModelConfig,
        augmentation: AugmentationConfig,
        camera_errors: CameraErrorConfig,
        camera_positions: np.ndarray | None,
        seed: int,
        max_partners: int = 16,
    ):
        missing = [o.name for o in train_objects + val_objects if not o.has_dense_labels]
        if missing:
            raise DatasetError(
                f"{len(missing)} objects have no dense labels (e.g. {missing[0]!r}); the anchored heads train on "
                "data made by this version of `cell dataset` (dense labels on by default)"
            )
        set_config = AnchoredSetConfig(model_config.n_points, 2 * model_config.n_centres, max_partners)
        self.train_set = AnchoredTrainingSet(
            train_objects, set_config, augmentation, camera_errors, camera_positions, seed
        )
        self.val_set = AnchoredTrainingSet(
            val_objects, set_config, NO_AUGMENTATION, NO_CAMERA_ERRORS, camera_positions, seed + 1
        )
        self.collate = collate_anchored
        self.criterion = AnchoredCriterion()

    def use(self, dataset: Dataset) -> None:
        """Nothing to switch: the targets travel with the batch."""

    def step(self, model: torch.nn.Module, batch: dict, step: int, device: torch.device) -> tuple[Losses, Stats]:
        batch = {k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}
        outputs = forward_batch(model, batch)
        losses = self.criterion(outputs, batch)
        return losses, precision_stats(outputs, batch)


@torch.no_grad()
def precision_stats(outputs: dict[str, torch.Tensor], batch: dict) -> Stats:
    """How good the best-scored anchors' grasps are: `hit` the fraction of the top
    `TOP_ANCHORS` within `HIT_DISTANCE` of a valid label, `top_grasp` their median
    distance [m] (labels missing count as 0.1 m), `graspable` the labels' fraction."""
    metric = to_metric(outputs, batch["scale"])
    distance = grasp_distances(metric, batch).clamp(max=0.1)  # (B, A)
    k = min(TOP_ANCHORS, distance.shape[1])
    top = torch.topk(outputs["single_score"], k, dim=1).indices
    best = torch.gather(distance, 1, top)
    return {
        "hit": float((best <= HIT_DISTANCE).float().mean()),
        "top_grasp": float(best.median()),
        "graspable": float(batch["graspable"].float().mean()),
    }
