"""UR5e and Robotiq 2F-140 models and the dual-arm cell layout."""

from robots.cell_config import CellConfig, load_cell_config
from robots.errors import CellConfigError, GripperWidthError, RobotsError

__all__ = ["CellConfig", "CellConfigError", "GripperWidthError", "RobotsError", "load_cell_config"]
