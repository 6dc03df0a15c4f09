"""Losses of the anchored BiGraspFormer (`grasping.model.anchored`), one named function each.

- `score`: binary cross-entropy of every anchor's graspability logit against its label.
- `grasp` [m]: for each graspable anchor, the symmetric control-point distance
  (`paired_control_point_distance`: the smaller of the direct and the finger-swapped
  correspondence, so the loss does not change under the gripper's half-turn about its
  approach axis) between the predicted grasp and the nearest of the anchor's valid
  labelled rotations (Contact-GraspNet's minimum over the labels of a contact).
- `closing`: 1 - cos between the predicted closing direction and the direction from the
  anchor's contact to its partner contact. This is a fact about the contact (where the
  other pad must go), not about the gripper's pose, so it is not symmetric: without it
  the pose loss alone has a local minimum with the closing direction reversed (the
  half-turn-invariant distance of a grasp whose centre is put outside the object by the
  reversed direction is only about the object's thickness, and every path to the right
  direction is worse on the way).
- `approach`: 1 - cos to the nearest valid labelled approach direction.
- `width` [m]: L1 between the predicted and the labelled opening.
- `contact` [m]: L1 between the predicted contact and the true surface point, for
  anchors on the surface.
- `quality`: L1 between each scored pair's predicted and DA2 quality (the Bimanual Pair
  Matcher's scores of the anchors' labelled grasps).
- `partner`: per anchor, the cross-entropy between the softmax of its partners'
  predicted logits and the softmax of their DA2 qualities at temperature
  `PARTNER_TEMPERATURE`: the differentiable form of choosing each anchor's best partner.
- `lift`: binary cross-entropy of the lift logit against simulated outcomes, for the
  pairs that have one (beyond the paper; 0 when the batch has none).

`criterion(outputs, batch) -> dict` returns each loss and their weighted sum "total";
`outputs` are the network's raw (normalised) outputs for the batch's anchor-partner
pairs (`forward_batch`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn.functional as F

from grasping.model.anchored import PAIR_OUTPUTS
from grasping.model.bigraspformer import to_metric
from grasping.model.grasp_geometry import control_points, paired_control_point_distance

PARTNER_TEMPERATURE = 0.05  # DA2 quality differences of ~0.05 matter (qualities lie in 0-0.6)


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    mask = mask.to(values.dtype)
    return (values * mask).sum() / mask.sum().clamp(min=1.0)


def grasp_distances(outputs: dict[str, torch.Tensor], batch: dict) -> torch.Tensor:
    """(B, A) symmetric control-point distance [m] of each anchor's grasp to its nearest
    valid labelled rotation (inf where it has none). `outputs` in the metric frame."""
    predicted = control_points(outputs["single_rotation"], outputs["single_translation"], outputs["single_width"])
    labels = batch["grasp_cp"]  # (B, A, R, 5, 3)
    distance = paired_control_point_distance(predicted.unsqueeze(2).expand_as(labels), labels)  # (B, A, R)
    distance = distance.masked_fill(~batch["grasp_valid"], float("inf"))
    return distance.min(dim=-1).values


def loss_score(ctx: _Context) -> torch.Tensor:
    return F.binary_cross_entropy_with_logits(ctx.outputs["single_score"], ctx.batch["graspable"].float())


def loss_grasp(ctx: _Context) -> torch.Tensor:
    distance = grasp_distances(ctx.metric, ctx.batch)
    graspable = ctx.batch["graspable"]
    return _masked_mean(torch.where(graspable, distance, torch.zeros_like(distance)), graspable)


def _label_frames(batch: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Closing x (B, A, R, 3), approach z (B, A, R, 3) and width (B, A, R) [m] of the
    labelled rotations, read off their control points (base, two finger bases, two tips)."""
    cp = batch["grasp_cp"]
    across = cp[..., 2, :] - cp[..., 1, :]
    along = cp[..., 3, :] - cp[..., 1, :]
    return F.normalize(across, dim=-1, eps=1e-9), F.normalize(along, dim=-1, eps=1e-9), across.norm(dim=-1)


def loss_closing(ctx: _Context) -> torch.Tensor:
    x, _, _ = _label_frames(ctx.batch)
    cosine = (ctx.outputs["single_closing"] * x[:, :, 0]).sum(-1)  # every rotation shares x
    return _masked_mean(1.0 - cosine, ctx.batch["graspable"])


def loss_approach(ctx: _Context) -> torch.Tensor:
    _, z, _ = _label_frames(ctx.batch)
    error = 1.0 - (ctx.outputs["single_approach"].unsqueeze(2) * z).sum(-1)  # (B, A, R)
    error = error.masked_fill(~ctx.batch["grasp_valid"], 3.0).min(dim=-1).values
    return _masked_mean(error, ctx.batch["graspable"])


def loss_width(ctx: _Context) -> torch.Tensor:
    _, _, width = _label_frames(ctx.batch)
    return _masked_mean((ctx.outputs["single_width"] - width[:, :, 0]).abs(), ctx.batch["graspable"])


def loss_contact(ctx: _Context) -> torch.Tensor:
    error = (ctx.metric["single_contact"] - ctx.batch["contact"]).abs().sum(-1)
    return _masked_mean(error, ctx.batch["on_surface"])


def loss_quality(ctx: _Context) -> torch.Tensor:
    return _masked_mean(
        (torch.sigmoid(ctx.pair_logits) - ctx.batch["partner_quality"]).abs(), ctx.batch["partner_mask"]
    )


def loss_lift(ctx: _Context) -> torch.Tensor:
    target = ctx.batch["outcome_success"]
    error = F.binary_cross_entropy_with_logits(ctx.lift_logits, target, reduction="none")
    return _masked_mean(error, ctx.batch["outcome_mask"])


def loss_partner(ctx: _Context) -> torch.Tensor:
    mask = ctx.batch["partner_mask"]
    ranked = mask.sum(-1) >= 2  # (B, A) anchors with a choice to make
    logits = ctx.pair_logits.masked_fill(~mask, -1e4)
    target = torch.softmax((ctx.batch["partner_quality"] / PARTNER_TEMPERATURE).masked_fill(~mask, -1e4), dim=-1)
    cross_entropy = -(target * torch.log_softmax(logits, dim=-1)).sum(-1)
    return _masked_mean(cross_entropy, ranked)


LOSSES = {
    "score": loss_score,
    "grasp": loss_grasp,
    "closing": loss_closing,
    "approach": loss_approach,
    "width": loss_width,
    "contact": loss_contact,
    "quality": loss_quality,
    "partner": loss_partner,
    "lift": loss_lift,
}
DEFAULT_WEIGHTS = {
    "score": 1.0, "grasp": 10.0, "closing": 1.0, "approach": 0.5, "width": 10.0, "contact": 10.0, "quality": 2.0,
    "partner": 0.2, "lift": 0.5,
}  # fmt: skip


@dataclass
class _Context:
    outputs: dict[str, torch.Tensor]
    metric: dict[str, torch.Tensor]
    batch: dict
    pair_logits: torch.Tensor  # (B, A, Kp) DA2 quality logits of each anchor's partners
    lift_logits: torch.Tensor  # (B, Q) lift logits of the simulated pairs


@dataclass
class AnchoredCriterion:
    """The weighted losses of one batch (module docstring)."""

    weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))

    def __call__(self, outputs: dict[str, torch.Tensor], batch: dict) -> dict[str, torch.Tensor]:
        B, A, K = batch["partner"].shape
        logits = outputs["pair_logits"]  # (B, A K + Q, 2), `forward_batch`'s pairs
        quality = logits[:, : A * K, PAIR_OUTPUTS.index("quality")].reshape(B, A, K)
        lift = logits[:, A * K :, PAIR_OUTPUTS.index("lift")]
        context = _Context(outputs, to_metric(outputs, batch["scale"]), batch, quality, lift)
        losses = {name: LOSSES[name](context) for name in self.weights}
        losses["total"] = sum(self.weights[name] * losses[name] for name in self.weights)
        return losses


def forward_batch(model: torch.nn.Module, batch: dict) -> dict[str, torch.Tensor]:
    """The network on a collated batch, scoring every anchor with each of its partners,
    then the simulated pairs."""
    partner = batch["partner"]  # (B, A, Kp)
    B, A, K = partner.shape
    anchor = torch.arange(A, device=partner.device).view(1, A, 1).expand(B, A, K)
    i = torch.cat([anchor.reshape(B, -1), batch["outcome_i"]], dim=1)
    j = torch.cat([partner.reshape(B, -1), batch["outcome_j"]], dim=1)
    return model(batch["points"], batch["scale"], batch["order"], i, j)
