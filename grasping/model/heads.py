"""Prediction heads: MLPs from a query feature to grasp parameters.

A grasp is predicted as translation (3, in the network's normalised frame), continuous
6D rotation (6) and width (1, sigmoid x the 2F-140 stroke, in [m]).

With `ModelConfig.pointers` the heads predict corrections instead: a single grasp's
translation output corrects where `ContactPointer` says the pads close; a bimanual
grasp's parameters correct the blend of single proposals that `ProposalPointer` picks.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from grasping.model.grasp_geometry import rotation_6d_to_matrix
from robots import robotiq_2f140 as gripper

GRASP_PARAMETERS = 10  # translation 3 + rotation 6 + width 1


class MLP(nn.Module):
    """`n_layers` linear layers with ReLU between them."""

    def __init__(self, in_features: int, hidden: int, out_features: int, n_layers: int):
        super().__init__()
        widths = [in_features] + [hidden] * (n_layers - 1) + [out_features]
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
            layers.append(nn.Linear(a, b))
            if i < n_layers - 1:
                layers.append(nn.ReLU(inplace=True))
        self.net = nn.Sequential(*layers)

    @property
    def last(self) -> nn.Linear:
        return self.net[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def _init_grasp_bias(bias: torch.Tensor) -> None:
    """Start at zero translation, identity rotation, half-open width."""
    with torch.no_grad():
        bias.view(-1, GRASP_PARAMETERS).copy_(torch.tensor([0, 0, 0, 1, 0, 0, 0, 1, 0, 0.0]))


def decode_grasps(raw: torch.Tensor) -> dict[str, torch.Tensor]:
    """Raw grasp parameters (..., 10) -> translation (..., 3), rotation (..., 3, 3), width (...)."""
    return {
        "translation": raw[..., :3],
        "rotation": rotation_6d_to_matrix(raw[..., 3:9]),
        "width": torch.sigmoid(raw[..., 9]) * gripper.MAX_OPENING,
    }


class SingleGraspHead(nn.Module):
    """3-layer MLP: query feature (..., C) -> one grasp."""

    def __init__(self, width: int, n_layers: int = 3):
        super().__init__()
        self.mlp = MLP(width, width, GRASP_PARAMETERS, n_layers)
        _init_grasp_bias(self.mlp.last.bias)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return decode_grasps(self.mlp(x))


class BimanualGraspHead(nn.Module):
    """7-layer MLP: bimanual query feature (..., C) -> two grasps and a quality in [0, 1].

    corrections: the grasp outputs start at zero and small, to be added to a
    `ProposalPointer` blend (`forward(x, blend)`), instead of decoding a grasp alone.
    """

    def __init__(self, width: int, n_layers: int = 7, corrections: bool = False):
        super().__init__()
        self.mlp = MLP(width, width, 2 * GRASP_PARAMETERS + 1, n_layers)
        with torch.no_grad():
            if corrections:
                self.mlp.last.weight[: 2 * GRASP_PARAMETERS] *= 0.01
                self.mlp.last.bias.zero_()
            else:
                _init_grasp_bias(self.mlp.last.bias[: 2 * GRASP_PARAMETERS])
                self.mlp.last.bias[-1] = 0.0

    def forward(self, x: torch.Tensor, blend: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """x (..., C); blend (..., 2, 10) from `ProposalPointer` or None."""
        raw = self.mlp(x)
        grasps_raw = raw[..., : 2 * GRASP_PARAMETERS].unflatten(-1, (2, GRASP_PARAMETERS))
        grasps = decode_grasps(grasps_raw) if blend is None else decode_blend(blend + grasps_raw)
        grasps["quality"] = torch.sigmoid(raw[..., -1])
        return grasps


class ContactPointer(nn.Module):
    """Where a query's single grasp closes: an attention-weighted mean of the centres.

    Regressing a translation straight from a learned query is what makes DETR-style set
    prediction slow to converge; pointing at the encoder's centres puts every proposal
    on the object from the first step, and the head only learns a small correction.
    The point is embedded and added to the query feature the head reads, so that
    rotation, width and quality are predicted knowing where the grasp is.
    """

    def __init__(self, width: int):
        super().__init__()
        self.query = nn.Linear(width, width)
        self.key = nn.Linear(width, width)
        self.embed = nn.Sequential(nn.Linear(3, width), nn.ReLU(inplace=True), nn.Linear(width, width))

    def forward(
        self, x: torch.Tensor, objects: torch.Tensor, centres: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, Q, C), objects (B, N', C), centres (B, N', 3) -> points (B, Q, 3) and
        the head's input x + embedding of the points (B, Q, C)."""
        weights = torch.softmax(self.query(x) @ self.key(objects).transpose(1, 2) / math.sqrt(x.shape[-1]), dim=-1)
        points = weights @ centres
        return points, x + self.embed(points)


def origin_behind_pads(pads: torch.Tensor, rotation: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """Grasp-frame origins for pad centres `pads` (B, ..., 3) and rotations (B, ..., 3, 3).

    The origin is `GRASP_DEPTH` behind the pad centre along the approach axis (z); the
    network works in normalised units, so that depth is divided by each sample's scale
    (B,) [m per unit].
    """
    depth = gripper.GRASP_DEPTH / scale.view(-1, *[1] * (pads.dim() - 1))
    return pads - rotation[..., :, 2] * depth


def proposal_parameters(singles: dict[str, torch.Tensor], scale: torch.Tensor) -> torch.Tensor:
    """Single proposals as blendable vectors (B, K', 10): pad centre (normalised units),
    6D rotation, width as a fraction of the stroke."""
    depth = gripper.GRASP_DEPTH / scale.view(-1, 1, 1)
    rotation = singles["rotation"]
    pads = singles["translation"] + rotation[..., :, 2] * depth
    six_d = torch.cat([rotation[..., :, 0], rotation[..., :, 1]], dim=-1)
    return torch.cat([pads, six_d, (singles["width"] / gripper.MAX_OPENING)[..., None]], dim=-1)


def decode_blend(params: torch.Tensor) -> dict[str, torch.Tensor]:
    """Blended (and corrected) vectors (..., 10) -> pad centre as "translation" (...,
    3), rotation (..., 3, 3), width (...) [m]; `origin_behind_pads` then sets the origin."""
    return {
        "translation": params[..., :3],
        "rotation": rotation_6d_to_matrix(params[..., 3:9]),
        "width": params[..., 9].clamp(0.0, 1.0) * gripper.MAX_OPENING,
    }


class ProposalPointer(nn.Module):
    """Each grasp of a bimanual query starts as an attention blend of the single proposals.

    The single proposer converges well before a 7-layer head learns two full grasps from
    scratch; pointing at its proposals (their pad centres, rotations and widths) lets the
    generator learn which two belong together, and its head the corrections. This is the
    SGB attention's role made explicit in the output.
    """

    def __init__(self, width: int):
        super().__init__()
        self.query = nn.Linear(width, 2 * width)
        self.key = nn.Linear(width, width)
        self.embed = nn.Sequential(
            nn.Linear(2 * GRASP_PARAMETERS, width), nn.ReLU(inplace=True), nn.Linear(width, width)
        )

    def forward(
        self, x: torch.Tensor, single_features: torch.Tensor, proposals: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, M', C), single_features (B, K', C), proposals (B, K', 10) -> blends
        (B, M', 2, 10) and the head's input x + embedding of the blends (B, M', C)."""
        B, M, C = x.shape
        q = self.query(x).view(B, 2 * M, C)
        weights = torch.softmax(q @ self.key(single_features).transpose(1, 2) / math.sqrt(C), dim=-1)
        blends = (weights @ proposals).view(B, M, 2, GRASP_PARAMETERS)
        return blends, x + self.embed(blends.flatten(-2))
