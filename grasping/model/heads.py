"""Prediction heads: MLPs from a query feature to grasp parameters.

A grasp is predicted as translation (3, in the network's normalised frame), continuous
6D rotation (6) and width (1, sigmoid x the 2F-140 stroke, in [m]).
"""

from __future__ import annotations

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
    """7-layer MLP: bimanual query feature (..., C) -> two grasps and a quality in [0, 1]."""

    def __init__(self, width: int, n_layers: int = 7):
        super().__init__()
        self.mlp = MLP(width, width, 2 * GRASP_PARAMETERS + 1, n_layers)
        with torch.no_grad():
            _init_grasp_bias(self.mlp.last.bias[: 2 * GRASP_PARAMETERS])
            self.mlp.last.bias[-1] = 0.0

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        raw = self.mlp(x)
        grasps = decode_grasps(raw[..., : 2 * GRASP_PARAMETERS].unflatten(-1, (2, GRASP_PARAMETERS)))
        grasps["quality"] = torch.sigmoid(raw[..., -1])
        return grasps
