"""BiGraspFormer: object encoder, Single Grasp Proposer, Bimanual Grasp Generator.

The network works in a normalised frame (the wrapper centres the cloud at its centroid
and scales it into the unit ball): translations come out in normalised units, widths in
metres, rotations are frame-independent. `to_metric` turns translations back into
metres about the centroid, the frame the losses use.

One difference from the paper, on by default (`ModelConfig.pointers`): the heads
correct what attention pointers pick instead of regressing grasps from the query alone.
A single grasp's pad centre is a pointer over the encoder's centres; each grasp of a
bimanual pair starts as a pointer blend of the single proposals (`grasping.model.heads`).
The queries, SGB attention and decoders are the paper's; the pointers are what let the
`small` preset learn grasps that touch the object in CPU hours
(grasping/checkpoints/TRAINING.md).
"""

from __future__ import annotations

import torch
from torch import nn

from grasping.model.anchored import AnchoredBiGraspFormer
from grasping.model.encoder import ObjectEncoder
from grasping.model.heads import (
    BimanualGraspHead,
    ContactPointer,
    ProposalPointer,
    SingleGraspHead,
    origin_behind_pads,
    proposal_parameters,
)
from grasping.model.presets import ModelConfig, get_preset
from grasping.model.transformer import BimanualDecoderBlock, DecoderBlock, SGBAttention


class SingleGraspProposer(nn.Module):
    """K' learned queries decoded against the object features into single grasps."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.queries = nn.Embedding(config.single_queries, config.width)
        self.query_pos = nn.Embedding(config.single_queries, config.width)
        self.blocks = nn.ModuleList(
            DecoderBlock(config.width, config.heads, config.ffn, config.dropout) for _ in range(config.sgp_blocks)
        )
        self.norm = nn.LayerNorm(config.width)
        self.head = SingleGraspHead(config.width, n_layers=3)
        self.pointer = ContactPointer(config.width) if config.pointers else None

    def forward(
        self, objects: torch.Tensor, object_pos: torch.Tensor, centres: torch.Tensor, scale: torch.Tensor
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """objects, object_pos (B, N', C), centres (B, N', 3), scale (B,) -> grasps
        {translation (B, K', 3), rotation (B, K', 3, 3), width (B, K')} and the per-query
        features F_sgp (B, K', C)."""
        B = objects.shape[0]
        x = self.queries.weight.unsqueeze(0).expand(B, -1, -1)
        pos = self.query_pos.weight.unsqueeze(0).expand(B, -1, -1)
        for block in self.blocks:
            x = block(x, pos, objects, object_pos)
        features = self.norm(x)
        if self.pointer is None:
            return self.head(features), features
        contact, head_input = self.pointer(features, objects, centres)
        grasps = self.head(head_input)
        grasps["translation"] = origin_behind_pads(contact + grasps["translation"], grasps["rotation"], scale)
        return grasps, features


class BimanualGraspGenerator(nn.Module):
    """M' learned bimanual queries: SGB attention over F_sgp, then decoder blocks that
    cross-attend to the SGB output and to the object features, then a 7-layer head."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.queries = nn.Embedding(config.bimanual_queries, config.width)
        self.query_pos = nn.Embedding(config.bimanual_queries, config.width)
        self.sgb = SGBAttention(config.width, config.heads, config.dropout)
        self.blocks = nn.ModuleList(
            BimanualDecoderBlock(config.width, config.heads, config.ffn, config.dropout)
            for _ in range(config.bgg_blocks)
        )
        self.norm = nn.LayerNorm(config.width)
        self.head = BimanualGraspHead(config.width, n_layers=7, corrections=config.pointers)
        self.pointer = ProposalPointer(config.width) if config.pointers else None

    def forward(
        self,
        single_features: torch.Tensor,
        objects: torch.Tensor,
        object_pos: torch.Tensor,
        singles: dict[str, torch.Tensor],
        scale: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        """single_features (B, K', C), objects, object_pos (B, N', C), singles: the
        proposer's grasps, scale (B,) -> {translation (B, M', 2, 3), rotation (B, M', 2,
        3, 3), width (B, M', 2), quality (B, M')}."""
        B = objects.shape[0]
        x = self.queries.weight.unsqueeze(0).expand(B, -1, -1)
        pos = self.query_pos.weight.unsqueeze(0).expand(B, -1, -1)
        sgb = self.sgb(x + pos, single_features)  # F_sgb (B, M', C)
        for block in self.blocks:
            x = block(x, pos, sgb, objects, object_pos)
        features = self.norm(x)
        if self.pointer is None:
            return self.head(features)
        blends, head_input = self.pointer(features, single_features, proposal_parameters(singles, scale))
        pairs = self.head(head_input, blends)
        pairs["translation"] = origin_behind_pads(pairs["translation"], pairs["rotation"], scale)
        return pairs


class BiGraspFormer(nn.Module):
    """The whole network on normalised clouds.

    forward(points (B, N, 3) normalised, scale (B,) metres per unit, default 1) -> dict:
        single_translation (B, K', 3) normalised units, single_rotation (B, K', 3, 3),
        single_width (B, K') [m], pair_translation (B, M', 2, 3), pair_rotation
        (B, M', 2, 3, 3), pair_width (B, M', 2) [m], pair_quality (B, M') in [0, 1].
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.encoder = ObjectEncoder(config)
        self.proposer = SingleGraspProposer(config)
        self.generator = BimanualGraspGenerator(config)

    def forward(self, points: torch.Tensor, scale: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        if scale is None:
            scale = points.new_ones(points.shape[0])
        centres, objects, object_pos = self.encoder(points)
        singles, single_features = self.proposer(objects, object_pos, centres, scale)
        pairs = self.generator(single_features, objects, object_pos, singles, scale)
        out = {f"single_{k}": v for k, v in singles.items()}
        out.update({f"pair_{k}": v for k, v in pairs.items()})
        return out


METRIC_KEYS = ("single_translation", "pair_translation", "single_contact", "single_centre")
"""Outputs that are points in normalised units (the rest are directions, widths, scores)."""


def to_metric(outputs: dict[str, torch.Tensor], scale: torch.Tensor) -> dict[str, torch.Tensor]:
    """Points from normalised units to metres about the centroid (`METRIC_KEYS`).

    Args:
        outputs: the `forward` output of either network.
        scale: (B,) the normalisation scale [m per normalised unit].
    """
    out = dict(outputs)
    for key in METRIC_KEYS:
        if key in outputs:
            value = outputs[key]
            out[key] = value * scale.view(-1, *[1] * (value.dim() - 1))
    return out


Network = BiGraspFormer | AnchoredBiGraspFormer


def build_model(preset: str | ModelConfig = "small") -> Network:
    """The network of a preset name (`grasping.model.presets.PRESETS`) or a `ModelConfig`:
    `BiGraspFormer` for the paper's DETR heads, `AnchoredBiGraspFormer` for anchored ones."""
    config = get_preset(preset) if isinstance(preset, str) else preset
    return AnchoredBiGraspFormer(config) if config.head == "anchored" else BiGraspFormer(config)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
