"""The tiny anchored network the grasping tests build: fast enough for many forward and backward passes."""

from grasping.model import ModelConfig

TINY_ANCHORED = ModelConfig(
    head="anchored",
    n_points=256,
    n_centres=32,
    sa_samples=(8, 8),
    sa_mlp1=(16, 16),
    sa_mlp2=(32, 32),
    width=32,
    heads=2,
    ffn=64,
    encoder_blocks=1,
    sgp_blocks=1,
    bgg_blocks=1,
    pair_hidden=16,
)
