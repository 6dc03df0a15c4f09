"""UR5e and Robotiq 2F-140 models and the dual-arm cell layout."""

from robots.cell_config import CellConfig, load_cell_config
from robots.cell_model import CellModel, load_cell
from robots.errors import CellConfigError, GripperWidthError, JointVectorError, RobotsError

__all__ = [
    "CellConfig",
    "CellConfigError",
    "CellModel",
    "GripperWidthError",
    "JointVectorError",
    "RobotsError",
    "load_cell",
    "load_cell_config",
]
