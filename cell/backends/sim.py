"""Backends of the hardware abstraction that run on the simulated cell (`sim_cell.SimCell`).

The arms, grippers and cameras share one `SimCell`; whoever waits advances its clock, so
two arms started one after the other move together, as on the real cell. The devices
report what MuJoCo computes: measured joints, protective stops the fault hooks trip,
finger contacts with the object, depth rendered from the object where it lies now.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cell.errors import HardwareConfigError
from cell.hardware.arm import Arm, ArmDeviceConfig, ArmState, ExecutionResult
from cell.hardware.bimanual_cell import SIDES, BimanualCell, prefixed
from cell.hardware.camera import Camera, CameraDeviceConfig
from cell.hardware.factory import make_arm, make_camera, make_gripper
from cell.hardware.gripper import Gripper, GripperDeviceConfig, GripResult
from cell.hardware.safety import ClampedTrajectory, GripCommand
from perception.frame import CameraIntrinsics, Frame

if TYPE_CHECKING:  # a type only: sim_cell.sim_cell imports MuJoCo
    from sim_cell.sim_cell import SimCell


def _check_world(config: Any) -> Any:
    if config.world is None:
        raise HardwareConfigError(f"sim device {config.name!r} needs `world` (a sim_cell.SimCell)")
    if config.side not in SIDES:
        raise HardwareConfigError(f"sim device {config.name!r}: side {config.side!r} is not one of {list(SIDES)}")
    return config.world


@dataclass(frozen=True)
class SimArmConfig(ArmDeviceConfig):
    kind: str = "sim"
    side: str = "left"
    world: Any = field(default=None, repr=False, compare=False)  # a SimCell; Any: the factory reads hints at run time


class SimArm(Arm):
    """One simulated UR5e: joint servos following the streamed trajectory."""

    config: SimArmConfig

    def __init__(self, config: SimArmConfig) -> None:
        super().__init__(config)
        self.world = _check_world(config)
        self.side = config.side
        self._sent: ClampedTrajectory | None = None

    def _connect(self) -> None:
        pass

    def _disconnect(self) -> None:
        self.world.stop_arm(self.side)

    def _read_state(self) -> ArmState:
        protective = self.world.is_protective_stopped(self.side)
        return ArmState(
            self.world.arm_q(self.side),
            self.world.arm_qd(self.side),
            protective_stop=protective,
            q_target=self.world.arm_q_target(self.side),
            tool_force=self.world.arm_tool_force(self.side),
        )

    def _start(self, command: ClampedTrajectory) -> None:
        self._sent = command
        self.world.start_trajectory(self.side, command.sent.t, command.sent.q)

    def _wait(self, timeout: float | None) -> ExecutionResult | None:
        def ended(world: Any) -> bool:
            return world.motion_status(self.side)[0] != "running"

        if timeout is None:
            duration = self._sent.sent.duration if self._sent is not None else 0.0
            done = self.world.run_until(ended, duration + 1.0)
        else:
            done = self.world.run_until(ended, timeout)
        if not done:
            if timeout is not None:
                return None
            self.world.stop_arm(self.side, "fault")
        status, t_end = self.world.motion_status(self.side)
        reason = {"idle": "completed", "completed": "completed"}.get(status, status)
        detail = "protective stop (simulated)" if reason == "protective_stop" else ""
        return ExecutionResult(reason, t_end, self.world.arm_q(self.side), self._sent, detail)

    def _stop(self) -> None:
        self.world.stop_arm(self.side)


@dataclass(frozen=True)
class SimGripperConfig(GripperDeviceConfig):
    kind: str = "sim"
    side: str = "left"
    world: Any = field(default=None, repr=False, compare=False)  # a SimCell; Any: the factory reads hints at run time
    settle_speed: float = 0.002  # [m/s] the fingers count as stopped below this


class SimGripper(Gripper):
    """One simulated 2F-140: force-limited fingers; 'object detected' = both pads on the object."""

    config: SimGripperConfig

    def __init__(self, config: SimGripperConfig) -> None:
        super().__init__(config)
        self.world = _check_world(config)
        self.side = config.side
        self._last: GripCommand | None = None

    def _connect(self) -> None:
        pass

    def _disconnect(self) -> None:
        pass

    def _command(self, command: GripCommand) -> None:
        self._last = command
        self.world.command_gripper(self.side, command.width, command.force, command.speed)

    def _wait(self, timeout: float) -> GripResult:
        side = self.side
        command = self._last
        if command is None:
            width = self.world.gripper_width(side)
            return GripResult(self.world.holding(side), width, GripCommand(width, 0.0, 0.0, False))
        still = {"steps": 0}

        def stopped(world: Any) -> bool:
            if world.gripper_ramp_done(side) or world.holding(side):
                still["steps"] = still["steps"] + 1 if world.finger_speed(side) < self.config.settle_speed else 0
            return still["steps"] >= 25

        self.world.run_until(stopped, timeout)
        width = self.world.gripper_width(side)
        # Fingers still creeping after `timeout` (one pad pushing the object along the
        # table, or jitter at the target) are no fault of the gripper: the result says
        # whether both pads hold the object, and the routine's grasp check decides.
        return GripResult(self.world.holding(side), width, command, None)

    def _read_width(self) -> float:
        return self.world.gripper_width(self.side)

    def _read_object_detected(self) -> bool:
        return self.world.holding(self.side)


@dataclass(frozen=True)
class SimCameraConfig(CameraDeviceConfig):
    kind: str = "sim"
    side: str = "left"  # unused; keeps `_check_world` uniform
    world: Any = field(default=None, repr=False, compare=False)  # a SimCell; Any: the factory reads hints at run time
    noise: bool = True
    seed: int = 0


class SimCamera(Camera):
    """A simulated Azure Kinect (H2's noise model) looking at the simulated cell."""

    config: SimCameraConfig

    def __init__(self, config: SimCameraConfig) -> None:
        super().__init__(config)
        self.world = _check_world(config)
        if config.calibration is None:
            raise HardwareConfigError(f"sim camera {config.name!r} needs its calibration (the cell's CameraConfig)")
        self.calibration = config.calibration
        self._rng = np.random.default_rng(config.seed)
        self._kinect: Any = None

    def _connect(self) -> None:
        from sim_cell.kinect import SimulatedKinect  # open3d loads with the first simulated camera, not the arms

        self._kinect = SimulatedKinect(self.calibration, noise=self.config.noise)

    def _disconnect(self) -> None:
        self._kinect = None

    def _capture(self) -> Frame:
        c = self.calibration
        if self.world.blank_cameras:
            intrinsics = CameraIntrinsics(c.width, c.height, c.fx, c.fy, c.cx, c.cy)
            depth = np.zeros((c.height, c.width), dtype=np.float32)
            return Frame(depth, intrinsics, c.T_world_camera, c.name, timestamp=self.world.time)
        return self._kinect.capture(self.world.scene_meshes(), self._rng)


def sim_bimanual_cell(world: SimCell, camera_noise: bool = True, seed: int = 0) -> BimanualCell:
    """The simulated cell's devices, made through the same factories as the real ones."""
    arms = {s: make_arm(SimArmConfig(name=prefixed(s, "arm"), side=s, world=world)) for s in SIDES}
    grippers = {s: make_gripper(SimGripperConfig(name=prefixed(s, "gripper"), side=s, world=world)) for s in SIDES}
    cameras = [
        make_camera(SimCameraConfig(name=c.name, world=world, calibration=c, noise=camera_noise, seed=seed + i))
        for i, c in enumerate(world.cell.config.cameras)
    ]
    return BimanualCell(arms, grippers, cameras)
