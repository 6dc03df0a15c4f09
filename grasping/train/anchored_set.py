"""A torch `Dataset` of augmented samples with dense targets, for the anchored heads.

Each item is one object under a fresh augmentation drawn from a generator seeded by
(seed, epoch, index). The input is drawn from the object's densely labelled cloud
points only, so every anchor the network picks has a label:

1. depth-camera errors along each camera's rays (`grasping.train.camera_errors`);
2. point dropout and subsampling to N points; a random yaw about the vertical and a
   small shift on the table (cloud and labels together); clipped jitter;
3. normalisation (centroid, unit ball) and the greedy FPS order of the normalised
   points, as the network computes it, so the anchors (its first 2N' points) are known
   here and their targets can be gathered.

Targets, in the sample's metric frame (the augmented world frame translated to the
input's centroid, `to_metric`'s frame):

- graspable (A,): the anchor's point anchors at least one valid grasp (and was not made
  a flying pixel); on_surface (A,): its label contact is the truth to regress to;
- contact (A, 3) [m]; grasp_cp (A, R, 5, 3) the control points of its R labelled
  rotations, grasp_valid (A, R);
- partner (A, Kp) anchor indices of up to Kp scored partners, partner_quality (A, Kp)
  their DA2 quality, partner_mask (A, Kp);
- outcome_i, outcome_j (Q,) anchor pairs whose lift was simulated, outcome_success (Q,),
  outcome_mask (Q,) (padded to `max_outcomes`; all masked when the object has none).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch.utils.data import Dataset

from grasping.dense_labels import label_poses
from grasping.grasp import poses_to_control_points
from grasping.model.normalization import normalize
from grasping.model.pointnet2 import farthest_point_sample_numpy
from grasping.train.augmentation import AugmentationConfig, random_transform
from grasping.train.camera_errors import CameraErrorConfig, apply_camera_errors
from grasping.train.training_object import TrainingObject


@dataclass(frozen=True)
class AnchoredSetConfig:
    """n_points: network input N; n_anchors: 2N'; max_partners: Kp; max_outcomes: Q."""

    n_points: int
    n_anchors: int
    max_partners: int = 16
    max_outcomes: int = 16


class AnchoredSample(NamedTuple):
    points: torch.Tensor  # (N, 3) float32, normalised
    scale: torch.Tensor  # () [m per unit]
    order: torch.Tensor  # (A,) long FPS order: the anchors
    graspable: torch.Tensor  # (A,) bool
    on_surface: torch.Tensor  # (A,) bool
    contact: torch.Tensor  # (A, 3) float32 [m], metric frame
    grasp_cp: torch.Tensor  # (A, R, 5, 3) float32 [m]
    grasp_valid: torch.Tensor  # (A, R) bool
    partner: torch.Tensor  # (A, Kp) long
    partner_quality: torch.Tensor  # (A, Kp) float32
    partner_mask: torch.Tensor  # (A, Kp) bool
    outcome_i: torch.Tensor  # (Q,) long
    outcome_j: torch.Tensor  # (Q,) long
    outcome_success: torch.Tensor  # (Q,) float32
    outcome_mask: torch.Tensor  # (Q,) bool
    index: int


class AnchoredTrainingSet(Dataset):
    """Augmented dense-target samples of `objects` (each must have dense labels).

    camera_positions: (C, 3) [m] world positions of the cameras the clouds were taken
    with (the camera-error augmentation moves points along their rays).
    """

    def __init__(
        self,
        objects: list[TrainingObject],
        config: AnchoredSetConfig,
        augmentation: AugmentationConfig,
        camera_errors: CameraErrorConfig,
        camera_positions: np.ndarray | None,
        seed: int = 0,
    ):
        self.objects = objects
        self.config = config
        self.augmentation = augmentation
        self.camera_errors = camera_errors
        self.camera_positions = camera_positions
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.objects)

    def __getitem__(self, index: int) -> AnchoredSample:
        rng = np.random.default_rng([self.seed, self.epoch, index])
        return make_anchored_sample(self.objects[index], index, self, rng)


def _input_points(
    obj: TrainingObject, ds: AnchoredTrainingSet, forced: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-frame input points (N, 3) with camera errors, which label each is (N,), and
    whether it was moved off the surface (N,). The labels `forced` are always among them
    (at the front)."""
    points = obj.cloud[obj.dense_index]
    camera = None if obj.cloud_camera is None else obj.cloud_camera[obj.dense_index]
    errors = apply_camera_errors(points, camera, ds.camera_positions, ds.camera_errors, rng)
    keep = int(round(len(points) * rng.uniform(ds.augmentation.keep_fraction, 1.0)))
    kept = np.setdiff1d(rng.permutation(len(points))[: max(keep, 1)], forced)
    n = ds.config.n_points - len(forced)
    chosen = np.concatenate([forced, kept[rng.choice(len(kept), size=n, replace=len(kept) < n)]])
    return errors.points[chosen], chosen, errors.surface_moved[chosen]


def _forced_outcomes(obj: TrainingObject, max_pairs: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Up to `max_pairs` of the object's simulated pairs (indices into its outcomes) and
    the labels of their grasps, which the sample keeps among its anchors: a random
    subsample of the cloud would hold both grasps of a pair among the anchors only a few
    per cent of the time."""
    outcomes = obj.dense_outcomes
    if outcomes is None or len(outcomes.pair) == 0 or max_pairs <= 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    picked = np.sort(rng.choice(len(outcomes.pair), size=min(max_pairs, len(outcomes.pair)), replace=False))
    pairs = outcomes.pair[picked]
    labels = np.unique(np.concatenate([obj.dense_pairs.i[pairs], obj.dense_pairs.j[pairs]]).astype(np.int64))
    return picked, labels


def _jitter(points: np.ndarray, config: AugmentationConfig, rng: np.random.Generator) -> np.ndarray:
    if config.jitter_sigma <= 0:
        return points
    noise = np.clip(rng.normal(0.0, config.jitter_sigma, points.shape), -config.jitter_clip, config.jitter_clip)
    return points + noise


def partner_table(
    pair_i: np.ndarray, pair_j: np.ndarray, quality: np.ndarray, anchor_of_label: np.ndarray, n_anchors: int, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per anchor, up to `k` scored partners among the anchors.

    Args:
        pair_i, pair_j: (P,) label indices of scored pairs; quality (P,).
        anchor_of_label: (L,) the anchor index of each label, -1 if it is no anchor.
    Returns:
        partner (A, k) anchor indices, partner_quality (A, k), mask (A, k).
    """
    a, b = anchor_of_label[pair_i], anchor_of_label[pair_j]
    both = (a >= 0) & (b >= 0)
    src = np.concatenate([a[both], b[both]])
    dst = np.concatenate([b[both], a[both]])
    q = np.concatenate([quality[both], quality[both]])
    order = np.argsort(src, kind="stable")
    src, dst, q = src[order], dst[order], q[order]
    first = np.searchsorted(src, src, side="left")
    slot = np.arange(len(src)) - first  # position within each anchor's run
    keep = slot < k
    partner = np.zeros((n_anchors, k), np.int64)
    partner_quality = np.zeros((n_anchors, k), np.float32)
    mask = np.zeros((n_anchors, k), bool)
    partner[src[keep], slot[keep]] = dst[keep]
    partner_quality[src[keep], slot[keep]] = q[keep]
    mask[src[keep], slot[keep]] = True
    return partner, partner_quality, mask


def outcome_table(
    obj: TrainingObject, picked: np.ndarray, anchor_of_label: np.ndarray, q: int
) -> tuple[np.ndarray, ...]:
    """The picked simulated pairs whose two grasps are anchors: (i, j, success, mask), (q,) each."""
    i, j = np.zeros(q, np.int64), np.zeros(q, np.int64)
    success, mask = np.zeros(q, np.float32), np.zeros(q, bool)
    outcomes = obj.dense_outcomes
    if outcomes is None or len(picked) == 0:
        return i, j, success, mask
    pair = outcomes.pair[picked]
    a = anchor_of_label[obj.dense_pairs.i[pair]]
    b = anchor_of_label[obj.dense_pairs.j[pair]]
    keep = np.flatnonzero((a >= 0) & (b >= 0))[:q]
    n = len(keep)
    i[:n], j[:n], success[:n], mask[:n] = a[keep], b[keep], outcomes.success[picked[keep]], True
    return i, j, success, mask


def make_anchored_sample(
    obj: TrainingObject, index: int, ds: AnchoredTrainingSet, rng: np.random.Generator
) -> AnchoredSample:
    picked, forced = _forced_outcomes(obj, ds.config.max_outcomes, rng)
    points, label_index, moved = _input_points(obj, ds, forced, rng)
    T_aug_world = random_transform(points, ds.augmentation, rng)
    points = _jitter(points @ T_aug_world[:3, :3].T + T_aug_world[:3, 3], ds.augmentation, rng)
    cloud = normalize(points)
    T_metric_aug = np.eye(4)
    T_metric_aug[:3, 3] = -cloud.centre
    T_metric_object = T_metric_aug @ T_aug_world @ obj.T_world_object

    order = farthest_point_sample_numpy(
        cloud.points, min(ds.config.n_anchors, len(points)), first=np.arange(len(forced))
    )
    labels, anchor_labels = obj.dense_labels, label_index[order]
    anchor_moved = moved[order]
    graspable = labels.graspable[anchor_labels] & ~anchor_moved
    on_surface = (labels.surface_distance[anchor_labels] <= 0.01) & ~anchor_moved
    valid = labels.valid[anchor_labels] & graspable[:, None]

    R = labels.rotations
    poses = T_metric_object @ label_poses(labels.contact[anchor_labels], labels.partner[anchor_labels], R)
    widths = np.repeat(labels.width[anchor_labels], R)
    grasp_cp = poses_to_control_points(poses.reshape(-1, 4, 4), widths).reshape(len(order), R, 5, 3)
    contact = labels.contact[anchor_labels] @ T_metric_object[:3, :3].T + T_metric_object[:3, 3]

    anchor_of_label = np.full(len(labels.contact), -1, np.int64)
    usable = np.flatnonzero(graspable)
    anchor_of_label[anchor_labels[usable[::-1]]] = usable[::-1]  # a label picked twice: its first anchor
    pairs = obj.dense_pairs
    partner, partner_quality, mask = partner_table(
        pairs.i, pairs.j, pairs.quality, anchor_of_label, len(order), ds.config.max_partners
    )
    outcome_i, outcome_j, outcome_success, outcome_mask = outcome_table(
        obj, picked, anchor_of_label, ds.config.max_outcomes
    )
    return AnchoredSample(
        points=torch.as_tensor(cloud.points, dtype=torch.float32),
        scale=torch.tensor(cloud.scale, dtype=torch.float32),
        order=torch.as_tensor(order, dtype=torch.long),
        graspable=torch.as_tensor(graspable),
        on_surface=torch.as_tensor(on_surface),
        contact=torch.as_tensor(contact, dtype=torch.float32),
        grasp_cp=torch.as_tensor(grasp_cp, dtype=torch.float32),
        grasp_valid=torch.as_tensor(valid),
        partner=torch.as_tensor(partner),
        partner_quality=torch.as_tensor(partner_quality),
        partner_mask=torch.as_tensor(mask),
        outcome_i=torch.as_tensor(outcome_i),
        outcome_j=torch.as_tensor(outcome_j),
        outcome_success=torch.as_tensor(outcome_success),
        outcome_mask=torch.as_tensor(outcome_mask),
        index=index,
    )


def collate_anchored(samples: list[AnchoredSample]) -> dict:
    """Stack every field (all samples share N, A, R and Kp)."""
    batch = {
        name: torch.stack([getattr(s, name) for s in samples]) for name in AnchoredSample._fields if name != "index"
    }
    batch["index"] = [s.index for s in samples]
    return batch
