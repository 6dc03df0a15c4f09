"""Training BiGraspFormer (imports torch)."""

from grasping.train.trainer import TrainConfig, TrainResult, train
from grasping.train.training_object import TrainingObject

__all__ = ["TrainConfig", "TrainResult", "TrainingObject", "train"]
