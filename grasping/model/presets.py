"""BiGraspFormer sizes and heads: the paper's, and the anchored ones the cell deploys.

A preset is data: a frozen `ModelConfig`, picked by name.

- `paper`: the paper as published: N = 2048 input points, N' = 512 centres, C = 512,
  K' = M' = 512 DETR-style queries, 6 encoder / 6 SGP / 6 BGG blocks, plain regression
  heads (`head="detr"`, `pointers=False`).
- `small`: the deployed network: anchored heads (`grasping.model.anchored`) at a size
  that trains in CPU hours and infers in tens of milliseconds on two cores.
- `large`: the anchored heads at the paper's sizes, for GPUs.
- `small_detr`: the earlier shipped design (DETR heads with attention pointers), kept
  so its checkpoints and experiments stay reproducible.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from grasping.errors import GraspingError


@dataclass(frozen=True)
class ModelConfig:
    """Every size of the network.

    Attributes:
        n_points: input points N fed to the encoder (the wrapper subsamples to this).
        n_centres: N', centres after the second set-abstraction layer; the first layer
            keeps 2 N' centres.
        sa_radii: ball-query radii of the two set-abstraction layers, in normalised units
            (the cloud is scaled to fit the unit ball).
        sa_samples: neighbours per ball of the two layers.
        sa_mlp1, sa_mlp2: shared-MLP widths of the two layers (the last of sa_mlp2 is
            projected to `width`).
        width: C, the transformer embedding dimension.
        heads: attention heads.
        ffn: feed-forward hidden width of each transformer block.
        encoder_blocks, sgp_blocks, bgg_blocks: transformer depths.
        single_queries: K', learned single-grasp queries.
        bimanual_queries: M', learned bimanual queries.
        dropout: dropout inside the transformer blocks.
        pointers: DETR heads only. True: each single grasp's pad centre is an attention
            pointer over the encoder's centres and each bimanual grasp starts as an
            attention blend of the single proposals, the heads adding corrections
            (`grasping.model.heads`). False: the heads regress every parameter from the
            query alone, as the paper describes.
        head: "detr", the paper's query decoders (`grasping.model.bigraspformer`), or
            "anchored", one grasp per observed anchor point and pairs chosen among them
            (`grasping.model.anchored`; `single_queries`/`bimanual_queries` unused: the
            2 N' first-level centres are the proposals).
        pair_hidden: hidden width of the anchored pair-quality head.
        ranking: anchored heads: what ranks the pairs at inference, "quality" (the
            predicted DA2 quality, the paper's) or "lift" (the predicted probability of a
            simulated lift; needs training data with simulated outcomes).
    """

    n_points: int = 2048
    n_centres: int = 512
    sa_radii: tuple[float, float] = (0.08, 0.2)
    sa_samples: tuple[int, int] = (32, 32)
    sa_mlp1: tuple[int, ...] = (64, 64, 128)
    sa_mlp2: tuple[int, ...] = (128, 128, 256)
    width: int = 512
    heads: int = 8
    ffn: int = 1024
    encoder_blocks: int = 6
    sgp_blocks: int = 6
    bgg_blocks: int = 6
    single_queries: int = 512
    bimanual_queries: int = 512
    dropout: float = 0.0
    pointers: bool = False
    head: str = "detr"
    pair_hidden: int = 64
    ranking: str = "quality"

    def __post_init__(self) -> None:
        if self.head not in HEADS:
            raise GraspingError(f"model head {self.head!r} does not exist. Available heads: {list(HEADS)}")
        if self.ranking not in RANKINGS:
            raise GraspingError(f"pair ranking {self.ranking!r} does not exist. Available rankings: {list(RANKINGS)}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ModelConfig:
        known = {k: v for k, v in data.items() if k in cls.__dataclass_fields__}
        known.setdefault("pointers", False)  # checkpoints from before the pointers
        known.setdefault("head", "detr")  # checkpoints from before the anchored heads
        for key in ("sa_radii", "sa_samples", "sa_mlp1", "sa_mlp2"):
            if key in known:
                known[key] = tuple(known[key])
        return cls(**known)

    def with_changes(self, **changes) -> ModelConfig:
        return replace(self, **changes)


HEADS = ("detr", "anchored")
RANKINGS = ("quality", "lift")

_SMALL_SIZES = dict(
    n_points=1024,
    n_centres=256,
    sa_radii=(0.1, 0.25),
    sa_samples=(16, 16),
    sa_mlp1=(32, 64),
    sa_mlp2=(64, 128),
    width=128,
    heads=4,
    ffn=256,
    encoder_blocks=2,
    sgp_blocks=2,
    bgg_blocks=2,
)

PRESETS: dict[str, ModelConfig] = {
    "paper": ModelConfig(),
    "small": ModelConfig(head="anchored", **_SMALL_SIZES),
    "large": ModelConfig(head="anchored", pair_hidden=128),
    "small_detr": ModelConfig(single_queries=128, bimanual_queries=128, pointers=True, **_SMALL_SIZES),
}


def get_preset(name: str) -> ModelConfig:
    """The `ModelConfig` named `name`; raises `GraspingError` listing the presets."""
    if name not in PRESETS:
        raise GraspingError(f"unknown model preset {name!r}. Available presets: {sorted(PRESETS)}")
    return PRESETS[name]
