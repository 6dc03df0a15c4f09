"""Bimanual targets for the generator, built online by the Bimanual Pair Matcher.

As in the paper, the proposer's own single grasps (detached) are paired on the object
mesh: for each anchor its best collision-free partner and the pair's DA2 quality become
a target pair. While the proposer is still untrained its grasps are nowhere near the
object and almost no pair is valid, so for the first `warmup_steps`, and for any sample
where fewer than `min_pairs` pairs are valid, the dataset's annotated pairs stand in.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch
import trimesh

from grasping.grasp_set import GraspSet
from grasping.model.grasp_geometry import control_points, orthonormalize
from grasping.pair_matcher import BimanualPairMatcher
from grasping.train.training_object import TrainingObject
from robots import robotiq_2f140 as gripper

MatcherFactory = Callable[[TrainingObject], Any]
"""Builds an object with `.match(GraspSet) -> PairMatch` for one object (its mesh, com)."""


def default_matcher_factory(obj: TrainingObject) -> Any:
    mesh = trimesh.Trimesh(obj.mesh_vertices, obj.mesh_faces, process=False)
    gravity_object = obj.T_world_object[:3, :3].T @ np.array([0.0, 0.0, -1.0])  # torque balance needs it
    return BimanualPairMatcher(mesh, obj.com, gravity=gravity_object)


class PairTargets(NamedTuple):
    pair_cp: list[torch.Tensor]  # per sample (P_b, 2, 5, 3), metric frame
    pair_quality: list[torch.Tensor]  # per sample (P_b,)
    from_matcher: int  # samples whose targets came from the matcher
    valid_fraction: float  # mean fraction of proposals with a valid partner


class PairTargetSource:
    """Chooses, per sample, matcher pairs or annotated pairs (see module docstring).

    Matchers are built once per object and cached (FCL trees are costly to build).
    """

    def __init__(
        self,
        objects: list[TrainingObject],
        use_matcher: bool = True,
        warmup_steps: int = 300,
        min_pairs: int = 8,
        matcher_factory: MatcherFactory | None = None,
    ):
        self.objects = objects
        self.use_matcher = use_matcher
        self.warmup_steps = warmup_steps
        self.min_pairs = min_pairs
        self.matcher_factory = matcher_factory or default_matcher_factory
        self._matchers: dict[int, Any] = {}

    def _matcher(self, index: int) -> Any:
        if index not in self._matchers:
            self._matchers[index] = self.matcher_factory(self.objects[index])
        return self._matchers[index]

    def __call__(self, step: int, batch: dict, outputs: dict[str, torch.Tensor]) -> PairTargets:
        """Targets for a batch; `outputs` are metric-frame network outputs."""
        B = len(batch["index"])
        pair_cp, pair_quality = list(batch["pair_cp"]), list(batch["pair_quality"])
        if not self.use_matcher or step < self.warmup_steps:
            return PairTargets(pair_cp, pair_quality, 0, float("nan"))

        rotation = outputs["single_rotation"].detach()
        translation = outputs["single_translation"].detach()
        width = outputs["single_width"].detach()
        cp = control_points(rotation, translation, width)  # (B, K', 5, 3)
        used, fractions = 0, []
        for b in range(B):
            poses = np.zeros((rotation.shape[1], 4, 4))
            poses[:, :3, :3] = orthonormalize(rotation[b].cpu().numpy())
            poses[:, :3, 3] = translation[b].cpu().numpy()
            poses[:, 3, 3] = 1.0
            widths = np.clip(width[b].cpu().numpy().astype(np.float64), 0.0, gripper.MAX_OPENING)
            grasps = GraspSet(batch["T_object_metric"][b] @ poses, widths)
            match = self._matcher(batch["index"][b]).match(grasps)
            valid = np.flatnonzero(np.asarray(match.valid, bool))
            fractions.append(len(valid) / max(len(grasps), 1))
            if len(valid) < self.min_pairs:
                continue
            partner = torch.as_tensor(np.asarray(match.partner)[valid], dtype=torch.long, device=cp.device)
            anchor = torch.as_tensor(valid, dtype=torch.long, device=cp.device)
            pair_cp[b] = torch.stack([cp[b, anchor], cp[b, partner]], dim=1)
            quality = np.clip(np.asarray(match.quality, dtype=np.float64)[valid], 0.0, 1.0)
            pair_quality[b] = torch.as_tensor(quality, dtype=torch.float32, device=cp.device)
            used += 1
        return PairTargets(pair_cp, pair_quality, used, float(np.mean(fractions)) if fractions else float("nan"))
