"""Hardware abstraction: arms, grippers and cameras, their factories and the two-arm cell."""

from cell.hardware.arm import Arm, ArmDeviceConfig, ArmState, ExecutionResult
from cell.hardware.bimanual_cell import SIDES, BimanualCell, BimanualExecution, join_joints, prefixed, split_joints
from cell.hardware.camera import Camera, CameraDeviceConfig
from cell.hardware.device import Device
from cell.hardware.factory import make_arm, make_camera, make_gripper
from cell.hardware.gripper import Gripper, GripperDeviceConfig, GripResult
from cell.hardware.safety import ClampedTrajectory, GripCommand, clamp_grip_command, clamp_trajectory
from cell.hardware.trajectory import JointTrajectory, min_jerk_trajectory

__all__ = [
    "SIDES",
    "Arm",
    "ArmDeviceConfig",
    "ArmState",
    "BimanualCell",
    "BimanualExecution",
    "Camera",
    "CameraDeviceConfig",
    "ClampedTrajectory",
    "Device",
    "ExecutionResult",
    "GripCommand",
    "GripResult",
    "Gripper",
    "GripperDeviceConfig",
    "JointTrajectory",
    "clamp_grip_command",
    "clamp_trajectory",
    "join_joints",
    "make_arm",
    "make_camera",
    "make_gripper",
    "min_jerk_trajectory",
    "prefixed",
    "split_joints",
]
