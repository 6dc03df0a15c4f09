"""BiGraspFormer with anchored proposals: the `small` and `large` presets' heads.

The paper's structure (object encoder -> Single Grasp Proposer -> Bimanual Grasp
Generator with SGB attention over the single-grasp features) with two changes to what
the heads output, each measured to matter (grasping/checkpoints/TRAINING.md):

1. Anchored single grasps (Contact-GraspNet's idea, in place of the paper's DETR
   queries). Every first-level PointNet++ centre, an observed point, anchors one grasp:
   the point is where the grasp's left pad (-x) touches the object. The proposer
   predicts, per anchor, a graspability score, a small offset from the point to the
   true surface (at most `CONTACT_OFFSET` [m]: the Kinect's noise), the closing
   direction x (from this pad to the other), the approach direction z and the opening
   width. A grasp is thus pinned to the cloud by construction instead of regressed from
   a learned query, and its parameters are supervised densely, point by point
   (`grasping.dense_labels`), instead of through a Hungarian matching that changes every
   step. The gripper's half-turn symmetry needs no special handling in the outputs: the
   same physical grasp anchored on its other contact is the other anchor's (x reversed);
   the losses compare grasps with the symmetric control-point distance.
2. Pairs chosen, not blended. The generator does not regress two grasps per bimanual
   query: each proposal's feature, with an embedding of its grasp, attends to the other
   proposals' (SGB attention: single-grasp features as keys and values), and a pair
   head scores any two proposals (i, j), symmetrically: their DA2 quality, as in the
   paper, and (beyond the paper) the probability that the pair lifts the object in the
   trial simulator. Inference picks the best pairs among the proposals (a hard choice);
   training supervises the scores of sampled pairs with their DA2 quality and, per
   anchor, a softmax over its partners against the matcher's ranking of them (a
   differentiable choice), and the lift logit with simulated outcomes where the data has
   them. A predicted pair is exactly two proposals; there is no residual.

Frames: like `grasping.model.bigraspformer`, the network works on the normalised cloud
(centred at the centroid, scaled into the unit ball); translations come out in
normalised units, widths in metres; `to_metric` rescales translations.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from grasping.model.encoder import ObjectEncoder, PositionEmbedding
from grasping.model.heads import MLP
from grasping.model.presets import ModelConfig
from grasping.model.transformer import EncoderBlock
from grasping.sampler import DEFAULT_CLEARANCE
from robots import robotiq_2f140 as gripper

CONTACT_OFFSET = 0.01  # [m] largest correction from an observed point to the surface
ANCHOR_OUTPUTS = 11  # score 1 + offset 3 + closing 3 + approach 3 + width 1
PAIR_GEOMETRY = 14  # symmetric features of two grasps (`pair_geometry`)
PAIR_OUTPUTS = ("quality", "lift")  # the pair head's logits, in this order


def _per_sample(scale: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """scale (B,) shaped to broadcast against (B, ...) tensors like `like`."""
    return scale.view(-1, *[1] * (like.dim() - 1))


class FeaturePropagation(nn.Module):
    """Encoder features (at the N' second-level centres) carried to the 2N' anchors by
    inverse-distance interpolation of the 3 nearest, joined with the anchors' own
    first-level features (PointNet++'s feature propagation)."""

    def __init__(self, local_features: int, width: int):
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(width + local_features, width), nn.ReLU(inplace=True), nn.Linear(width, width)
        )

    def forward(
        self, anchors: torch.Tensor, local: torch.Tensor, centres: torch.Tensor, features: torch.Tensor
    ) -> torch.Tensor:
        """anchors (B, A, 3), local (B, A, C1), centres (B, N', 3), features (B, N', C) -> (B, A, C)."""
        distance, nearest = torch.topk(torch.cdist(anchors, centres), 3, dim=-1, largest=False)  # (B, A, 3)
        weights = 1.0 / (distance + 1e-6)
        weights = weights / weights.sum(-1, keepdim=True)
        B, A, _ = nearest.shape
        picked = torch.gather(features, 1, nearest.reshape(B, -1, 1).expand(-1, -1, features.shape[-1]))
        interpolated = (picked.view(B, A, 3, -1) * weights[..., None]).sum(2)
        return self.mlp(torch.cat([interpolated, local], dim=-1))


def decode_anchored(raw: torch.Tensor, anchors: torch.Tensor, scale: torch.Tensor) -> dict[str, torch.Tensor]:
    """Anchor outputs (B, A, 11) at anchor points (B, A, 3) [normalised] -> the grasps.

    Returns (normalised units for points): score (B, A) logits; contact (B, A, 3);
    closing, approach (B, A, 3) unit; width (B, A) [m]; translation (B, A, 3) the grasp
    origin; rotation (B, A, 3, 3) with columns x = closing, y = z x x, z = approach.
    """
    s = _per_sample(scale, anchors)  # metres per normalised unit
    offset = CONTACT_OFFSET * torch.tanh(raw[..., 1:4]) / s
    contact = anchors + offset
    closing = F.normalize(raw[..., 4:7], dim=-1, eps=1e-6)
    approach = raw[..., 7:10] - (raw[..., 7:10] * closing).sum(-1, keepdim=True) * closing
    approach = F.normalize(approach, dim=-1, eps=1e-6)
    width = torch.sigmoid(raw[..., 10]) * gripper.MAX_OPENING
    # Labels open DEFAULT_CLEARANCE beyond each contact: the far contact is width - 2 c away.
    reach = (width - 2 * DEFAULT_CLEARANCE).clamp(min=0.0)[..., None] / s
    centre = contact + 0.5 * reach * closing
    origin = centre - gripper.GRASP_DEPTH * approach / s
    rotation = torch.stack([closing, torch.cross(approach, closing, dim=-1), approach], dim=-1)
    return {
        "score": raw[..., 0],
        "contact": contact,
        "closing": closing,
        "approach": approach,
        "width": width,
        "translation": origin,
        "rotation": rotation,
        "centre": centre,
    }


class AnchoredGraspProposer(nn.Module):
    """Single Grasp Proposer with one grasp per anchor (module docstring, change 1)."""

    def __init__(self, config: ModelConfig, local_features: int):
        super().__init__()
        self.propagate = FeaturePropagation(local_features, config.width)
        self.position = PositionEmbedding(config.width)
        self.blocks = nn.ModuleList(
            EncoderBlock(config.width, config.heads, config.ffn, config.dropout) for _ in range(config.sgp_blocks)
        )
        self.norm = nn.LayerNorm(config.width)
        self.head = MLP(config.width, config.width, ANCHOR_OUTPUTS, n_layers=3)

    def forward(
        self,
        anchors: torch.Tensor,
        local: torch.Tensor,
        centres: torch.Tensor,
        objects: torch.Tensor,
        scale: torch.Tensor,
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """anchors (B, A, 3), local (B, A, C1), centres (B, N', 3), objects (B, N', C),
        scale (B,) -> the anchored grasps (`decode_anchored`) and their features F_sgp (B, A, C)."""
        x = self.propagate(anchors, local, centres, objects)
        pos = self.position(anchors)
        for block in self.blocks:
            x = block(x, pos)
        features = self.norm(x)
        return decode_anchored(self.head(features), anchors, scale), features


def grasp_embedding_input(singles: dict[str, torch.Tensor]) -> torch.Tensor:
    """What the generator knows of each proposal's grasp: (B, A, 10) = grasp centre,
    closing and approach directions, width as a fraction of the stroke."""
    return torch.cat(
        [
            singles["centre"],
            singles["closing"],
            singles["approach"],
            (singles["width"] / gripper.MAX_OPENING)[..., None],
        ],
        dim=-1,
    )


def pair_geometry(
    singles: dict[str, torch.Tensor], i: torch.Tensor, j: torch.Tensor, scale: torch.Tensor
) -> torch.Tensor:
    """Features of pairs (i, j) that do not change when the two are swapped.

    Args:
        singles: the proposer's grasps (normalised units), each (B, A, ...).
        i, j: (B, P) anchor indices.
        scale: (B,) [m per normalised unit].
    Returns:
        (B, P, PAIR_GEOMETRY): distances between the grasp centres (3D, horizontal,
        vertical), their midpoint (relative to the centroid, a proxy for the centre of
        mass), the midpoint's horizontal offset over half the horizontal span (the torque
        balance's ratio), the alignments of the two closing and the two approach
        directions, how the closing and approach directions sit against the line between
        the grasps, and log scale.
    """

    def pick(name: str, index: torch.Tensor) -> torch.Tensor:
        value = singles[name]
        return torch.gather(value, 1, index[..., None].expand(-1, -1, value.shape[-1]))

    ci, cj = pick("centre", i), pick("centre", j)
    bi, bj = pick("closing", i), pick("closing", j)
    ai, aj = pick("approach", i), pick("approach", j)
    delta = cj - ci
    distance = delta.norm(dim=-1, keepdim=True)
    line = delta / distance.clamp(min=1e-6)
    horizontal = delta[..., :2].norm(dim=-1, keepdim=True)
    middle = 0.5 * (ci + cj)
    balance = middle[..., :2].norm(dim=-1, keepdim=True) / (0.5 * horizontal + 1e-3)
    bi_line, bj_line = (bi * line).sum(-1, keepdim=True).abs(), (bj * line).sum(-1, keepdim=True).abs()
    ai_line, aj_line = (ai * line).sum(-1, keepdim=True), (aj * line).sum(-1, keepdim=True)
    log_scale = torch.log(scale).view(-1, 1, 1).expand(-1, i.shape[1], 1)
    return torch.cat(
        [
            distance, horizontal, delta[..., 2:].abs(), middle, balance.clamp(max=10.0),
            (bi * bj).sum(-1, keepdim=True), (ai * aj).sum(-1, keepdim=True),
            bi_line + bj_line, bi_line * bj_line, ai_line - aj_line, ai_line * aj_line, log_scale,
        ],
        dim=-1,
    )  # fmt: skip


class PairQualityHead(nn.Module):
    """Symmetric logits of proposal pairs, MLP(u_i + u_j, u_i * u_j, geometry) -> one per
    `PAIR_OUTPUTS` (DA2 quality, lift)."""

    def __init__(self, width: int, hidden: int, n_layers: int):
        super().__init__()
        self.project = nn.Linear(width, hidden)
        self.mix = nn.Linear(2 * hidden + PAIR_GEOMETRY, hidden)
        self.mlp = MLP(hidden, hidden, len(PAIR_OUTPUTS), n_layers)

    def forward(self, u: torch.Tensor, i: torch.Tensor, j: torch.Tensor, geometry: torch.Tensor) -> torch.Tensor:
        """u (B, A, H) projected proposal features, i, j (B, P), geometry (B, P, G) -> logits (B, P, 2)."""
        ui = torch.gather(u, 1, i[..., None].expand(-1, -1, u.shape[-1]))
        uj = torch.gather(u, 1, j[..., None].expand(-1, -1, u.shape[-1]))
        x = torch.relu(self.mix(torch.cat([ui + uj, ui * uj, geometry], dim=-1)))
        return self.mlp(x)


class AnchoredPairGenerator(nn.Module):
    """Bimanual Grasp Generator that chooses pairs of proposals (module docstring, change 2).

    Each proposal's feature plus an embedding of its grasp goes through `bgg_blocks`
    self-attention blocks over all proposals (SGB attention: the single-grasp features
    are the keys and values) with the grasp centres as positions.
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.embed = nn.Sequential(
            nn.Linear(10, config.width), nn.ReLU(inplace=True), nn.Linear(config.width, config.width)
        )
        self.position = PositionEmbedding(config.width)
        self.blocks = nn.ModuleList(
            EncoderBlock(config.width, config.heads, config.ffn, config.dropout) for _ in range(config.bgg_blocks)
        )
        self.norm = nn.LayerNorm(config.width)
        self.head = PairQualityHead(config.width, config.pair_hidden, n_layers=3)

    def forward(self, single_features: torch.Tensor, singles: dict[str, torch.Tensor]) -> torch.Tensor:
        """single_features (B, A, C) -> projected pair features u (B, A, H) for `pair_logits`."""
        geometry = grasp_embedding_input(singles).detach()  # the generator reads the grasps, it does not move them
        x = single_features + self.embed(geometry)
        pos = self.position(singles["centre"].detach())
        for block in self.blocks:
            x = block(x, pos)
        return self.head.project(self.norm(x))


class AnchoredBiGraspFormer(nn.Module):
    """The whole network with anchored heads, on normalised clouds.

    forward(points (B, N, 3) normalised, scale (B,) [m per unit], order (B, >= 2N')
    optional precomputed FPS order, pair_i, pair_j (B, P) optional anchor pairs) -> dict:
        anchor_index (B, A) indices of the anchors into the input points (A = 2N');
        single_score (B, A) graspability logits; single_contact, single_centre,
        single_translation (B, A, 3) normalised; single_closing, single_approach (B, A, 3);
        single_rotation (B, A, 3, 3); single_width (B, A) [m];
        pair_features (B, A, H) for `pair_logits`; pair_logits (B, P, 2) the DA2-quality
        and lift logits of the given pairs (training scores its sampled pairs inside
        forward, as DistributedDataParallel expects).
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.encoder = ObjectEncoder(config)
        self.proposer = AnchoredGraspProposer(config, self.encoder.pointnet.sa1.out_features)
        self.generator = AnchoredPairGenerator(config)

    def forward(
        self,
        points: torch.Tensor,
        scale: torch.Tensor | None = None,
        order: torch.Tensor | None = None,
        pair_i: torch.Tensor | None = None,
        pair_j: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        if scale is None:
            scale = points.new_ones(points.shape[0])
        levels = self.encoder.pointnet.levels(points, order)
        objects, _ = self.encoder.contextualise(levels)
        singles, features = self.proposer(levels.centres1, levels.features1, levels.centres2, objects, scale)
        out = {f"single_{k}": v for k, v in singles.items()}
        out["anchor_index"] = levels.order
        out["pair_features"] = self.generator(features, singles)
        if pair_i is not None and pair_j is not None:
            out["pair_logits"] = self.pair_logits(out, pair_i, pair_j, scale)
        return out

    def pair_logits(
        self, outputs: dict[str, torch.Tensor], i: torch.Tensor, j: torch.Tensor, scale: torch.Tensor
    ) -> torch.Tensor:
        """Logits (B, P, 2) (`PAIR_OUTPUTS`) of the pairs of anchors (i, j), each (B, P),
        from a `forward` output (translations still normalised)."""
        singles = {k.removeprefix("single_"): v for k, v in outputs.items() if k.startswith("single_")}
        geometry = pair_geometry({k: v.detach() for k, v in singles.items()}, i, j, scale)
        return self.generator.head(outputs["pair_features"], i, j, geometry)
