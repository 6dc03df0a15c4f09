"""The BiGraspFormer network (imports torch)."""

from grasping.model.anchored import AnchoredBiGraspFormer
from grasping.model.bigraspformer import BiGraspFormer, Network, build_model, count_parameters, to_metric
from grasping.model.presets import PRESETS, ModelConfig, get_preset

__all__ = [
    "PRESETS",
    "AnchoredBiGraspFormer",
    "BiGraspFormer",
    "ModelConfig",
    "Network",
    "build_model",
    "count_parameters",
    "get_preset",
    "to_metric",
]
