"""The object encoder shared by both heads: PointNet++ then transformer blocks (the paper's)."""

from __future__ import annotations

import torch
from torch import nn

from grasping.model.pointnet2 import EncodedLevels, PointNet2Encoder
from grasping.model.presets import ModelConfig
from grasping.model.transformer import EncoderBlock


class PositionEmbedding(nn.Module):
    """Learned embedding of 3D positions (normalised units) -> (..., C)."""

    def __init__(self, width: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(3, width), nn.ReLU(inplace=True), nn.Linear(width, width))

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        return self.net(xyz)


class ObjectEncoder(nn.Module):
    """PointNet++ (two SA layers) followed by transformer encoder blocks."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.pointnet = PointNet2Encoder(
            config.n_centres, config.sa_radii, config.sa_samples, config.sa_mlp1, config.sa_mlp2
        )
        self.project = nn.Linear(self.pointnet.out_features, config.width)
        self.position = PositionEmbedding(config.width)
        self.blocks = nn.ModuleList(
            EncoderBlock(config.width, config.heads, config.ffn, config.dropout) for _ in range(config.encoder_blocks)
        )
        self.norm = nn.LayerNorm(config.width)

    def forward(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """points (B, N, 3) -> centres (B, N', 3), features F'_g (B, N', C), their positions (B, N', C)."""
        levels = self.pointnet.levels(points)
        features, pos = self.contextualise(levels)
        return levels.centres2, features, pos

    def contextualise(self, levels: EncodedLevels) -> tuple[torch.Tensor, torch.Tensor]:
        """The transformer blocks over the second level: features F'_g (B, N', C), positions (B, N', C)."""
        x = self.project(levels.features2)
        pos = self.position(levels.centres2)
        for block in self.blocks:
            x = block(x, pos)
        return self.norm(x), pos
