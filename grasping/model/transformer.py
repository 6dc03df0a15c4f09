"""Transformer blocks of BiGraspFormer (pre-norm, batch first).

- `EncoderBlock`: self-attention over the object's centre features.
- `DecoderBlock`: the Single Grasp Proposer's block — self-attention among the grasp
  queries, cross-attention to the object features, feed-forward.
- `SGBAttention`: the paper's Single-Guided Bimanual attention, bimanual queries attending
  to the proposer's per-query features, softmax(Q F^T / sqrt(d)) F.
- `BimanualDecoderBlock`: the Bimanual Grasp Generator's block — self-attention, then
  cross-attention to the SGB output and, separately, to the object features.

Positions enter as additive embeddings on queries and keys (DETR); values stay free of
them.
"""

from __future__ import annotations

import torch
from torch import nn


def _with_pos(x: torch.Tensor, pos: torch.Tensor | None) -> torch.Tensor:
    return x if pos is None else x + pos


class FeedForward(nn.Module):
    def __init__(self, width: int, hidden: int, dropout: float):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(width, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, width), nn.Dropout(dropout)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class CrossAttention(nn.Module):
    """Pre-norm residual cross-attention: x attends to memory."""

    def __init__(self, width: int, heads: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.attn = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)
        self.dropout = nn.Dropout(dropout)

    def forward(
        self,
        x: torch.Tensor,
        memory: torch.Tensor,
        x_pos: torch.Tensor | None = None,
        memory_pos: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """x (B, Q, C), memory (B, M, C) -> (B, Q, C)."""
        q = _with_pos(self.norm(x), x_pos)
        out, _ = self.attn(q, _with_pos(memory, memory_pos), memory, need_weights=False)
        return x + self.dropout(out)


class SelfAttention(nn.Module):
    """Pre-norm residual self-attention."""

    def __init__(self, width: int, heads: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.attn = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, pos: torch.Tensor | None = None) -> torch.Tensor:
        """x (B, L, C) -> (B, L, C)."""
        h = self.norm(x)
        qk = _with_pos(h, pos)
        out, _ = self.attn(qk, qk, h, need_weights=False)
        return x + self.dropout(out)


class ResidualFeedForward(nn.Module):
    def __init__(self, width: int, hidden: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.ffn = FeedForward(width, hidden, dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.ffn(self.norm(x))


class EncoderBlock(nn.Module):
    """Self-attention over the object's centres, then feed-forward."""

    def __init__(self, width: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.self_attn = SelfAttention(width, heads, dropout)
        self.ffn = ResidualFeedForward(width, ffn, dropout)

    def forward(self, x: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """x (B, N', C), pos (B, N', C) -> (B, N', C)."""
        return self.ffn(self.self_attn(x, pos))


class DecoderBlock(nn.Module):
    """Single Grasp Proposer block: query self-attention, object cross-attention, FFN."""

    def __init__(self, width: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.self_attn = SelfAttention(width, heads, dropout)
        self.cross_object = CrossAttention(width, heads, dropout)
        self.ffn = ResidualFeedForward(width, ffn, dropout)

    def forward(
        self, x: torch.Tensor, query_pos: torch.Tensor, objects: torch.Tensor, object_pos: torch.Tensor
    ) -> torch.Tensor:
        """x (B, K', C), query_pos (B, K', C), objects (B, N', C), object_pos (B, N', C)."""
        x = self.self_attn(x, query_pos)
        x = self.cross_object(x, objects, query_pos, object_pos)
        return self.ffn(x)


class SGBAttention(nn.Module):
    """Single-Guided Bimanual attention: bimanual queries read the single-grasp features.

    softmax(Q^b F_sgp^T / sqrt(d)) F_sgp with learned projections, as multi-head
    attention; the single-grasp features are normalised first since they come from
    another decoder's residual stream.
    """

    def __init__(self, width: int, heads: int, dropout: float):
        super().__init__()
        self.norm_query = nn.LayerNorm(width)
        self.norm_single = nn.LayerNorm(width)
        self.attn = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)

    def forward(self, queries: torch.Tensor, single_features: torch.Tensor) -> torch.Tensor:
        """queries (B, M', C), single_features (B, K', C) -> F_sgb (B, M', C)."""
        f = self.norm_single(single_features)
        out, _ = self.attn(self.norm_query(queries), f, f, need_weights=False)
        return out


class BimanualDecoderBlock(nn.Module):
    """Bimanual Grasp Generator block: self-attention, cross-attention to the SGB output
    and, separately, to the object features, then FFN."""

    def __init__(self, width: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.self_attn = SelfAttention(width, heads, dropout)
        self.cross_single = CrossAttention(width, heads, dropout)
        self.cross_object = CrossAttention(width, heads, dropout)
        self.ffn = ResidualFeedForward(width, ffn, dropout)

    def forward(
        self,
        x: torch.Tensor,
        query_pos: torch.Tensor,
        sgb: torch.Tensor,
        objects: torch.Tensor,
        object_pos: torch.Tensor,
    ) -> torch.Tensor:
        """x, query_pos, sgb (B, M', C); objects, object_pos (B, N', C)."""
        x = self.self_attn(x, query_pos)
        x = self.cross_single(x, sgb, query_pos, None)
        x = self.cross_object(x, objects, query_pos, object_pos)
        return self.ffn(x)
