"""BiGraspFormer's training losses (the paper's Implementation Details).

L_grasp = L_single(G, G_hat[rho_s]) + L_bimanual(B, B_hat[rho_bi]), with

- `single`: the symmetry-aware control-point distance [m] between each target single
  grasp and its matched proposal;
- `pair`: the same distance summed over the two grasps of each matched bimanual pair,
  in the better of the two orders;
- `quality`: L1 between predicted and target bimanual quality. Bimanual queries left
  unmatched get a target quality of 0, so that ranking by predicted quality at
  inference ranks the supervised pairs above the queries that learnt nothing (the
  paper is silent on them; DETR's "no object" class plays the same role).

Targets are in the same metric frame as the predictions passed in (see
`grasping.model.to_metric`). Each loss is a named method picked from `LOSSES`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import torch

from grasping.hungarian_matcher import HungarianMatcher, Match
from grasping.model.grasp_geometry import control_points, paired_control_point_distance


class GraspTargets(NamedTuple):
    """Ground truth of one sample, in the prediction's metric frame.

    single_cp: (G, 5, 3) control points of the target single grasps [m].
    pair_cp: (P, 2, 5, 3) control points of the target bimanual pairs [m].
    pair_quality: (P,) their quality in [0, 1].
    """

    single_cp: torch.Tensor
    pair_cp: torch.Tensor
    pair_quality: torch.Tensor


def predicted_control_points(outputs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """(single (B, K', 5, 3), pair (B, M', 2, 5, 3)) control points of metric outputs."""
    single = control_points(outputs["single_rotation"], outputs["single_translation"], outputs["single_width"])
    pair = control_points(outputs["pair_rotation"], outputs["pair_translation"], outputs["pair_width"])
    return single, pair


@dataclass
class GraspCriterion:
    """Matches predictions to targets and computes the weighted losses.

    Call: `criterion(outputs, targets) -> dict[str, Tensor]` with one scalar per loss
    name in `weights` and `"total"`, their weighted sum.
    """

    matcher: HungarianMatcher = field(default_factory=HungarianMatcher)
    weights: dict[str, float] = field(default_factory=lambda: {"single": 1.0, "pair": 1.0, "quality": 1.0})

    def __call__(self, outputs: dict[str, torch.Tensor], targets: list[GraspTargets]) -> dict[str, torch.Tensor]:
        single_cp, pair_cp = predicted_control_points(outputs)
        single_matches = self.matcher.match_singles(single_cp, [t.single_cp for t in targets])
        pair_matches = self.matcher.match_pairs(pair_cp, [t.pair_cp for t in targets])
        context = _Context(outputs, targets, single_cp, pair_cp, single_matches, pair_matches)
        losses = {name: LOSSES[name](context) for name in self.weights}
        losses["total"] = sum(self.weights[name] * losses[name] for name in self.weights)
        return losses


class _Context(NamedTuple):
    outputs: dict[str, torch.Tensor]
    targets: list[GraspTargets]
    single_cp: torch.Tensor  # (B, K', 5, 3)
    pair_cp: torch.Tensor  # (B, M', 2, 5, 3)
    single_matches: list[Match]
    pair_matches: list[Match]


def _mean_or_zero(values: list[torch.Tensor], like: torch.Tensor) -> torch.Tensor:
    values = [v for v in values if v.numel()]
    return torch.cat(values).mean() if values else like.sum() * 0.0


def loss_single(ctx: _Context) -> torch.Tensor:
    """Mean control-point distance [m] of matched single grasps."""
    terms = []
    for b, (pred_idx, tgt_idx) in enumerate(ctx.single_matches):
        pred = ctx.single_cp[b, pred_idx]
        target = ctx.targets[b].single_cp[tgt_idx]
        terms.append(paired_control_point_distance(pred, target))
    return _mean_or_zero(terms, ctx.single_cp)


def loss_pair(ctx: _Context) -> torch.Tensor:
    """Mean over matched pairs of the summed control-point distances of both grasps [m]."""
    terms = []
    for b, (pred_idx, tgt_idx) in enumerate(ctx.pair_matches):
        if not len(pred_idx):
            continue
        pred = ctx.pair_cp[b, pred_idx]  # (L, 2, 5, 3)
        target = ctx.targets[b].pair_cp[tgt_idx]
        straight = paired_control_point_distance(pred, target).sum(-1)  # (L,)
        crossed = paired_control_point_distance(pred, target.flip(1)).sum(-1)
        terms.append(torch.minimum(straight, crossed))
    return _mean_or_zero(terms, ctx.pair_cp)


def loss_quality(ctx: _Context) -> torch.Tensor:
    """Mean L1 between predicted and target quality over all bimanual queries (0 if unmatched)."""
    quality = ctx.outputs["pair_quality"]  # (B, M')
    target = torch.zeros_like(quality)
    for b, (pred_idx, tgt_idx) in enumerate(ctx.pair_matches):
        target[b, pred_idx] = ctx.targets[b].pair_quality[tgt_idx].to(quality)
    return (quality - target).abs().mean()


LOSSES = {"single": loss_single, "pair": loss_pair, "quality": loss_quality}
