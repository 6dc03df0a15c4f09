"""UR5e and Robotiq 2F-140 models and the dual-arm cell layout."""

from robots.arm_kinematics import ArmKinematics, CLIKResult, ur5e_kinematics
from robots.cell_config import CellConfig, load_cell_config
from robots.cell_model import CellModel, load_cell
from robots.errors import CellConfigError, GripperWidthError, JointVectorError, RobotsError
from robots.joint_limits import JointLimits

__all__ = [
    "ArmKinematics",
    "CLIKResult",
    "CellConfig",
    "CellConfigError",
    "CellModel",
    "GripperWidthError",
    "JointLimits",
    "JointVectorError",
    "RobotsError",
    "load_cell",
    "load_cell_config",
    "ur5e_kinematics",
]
