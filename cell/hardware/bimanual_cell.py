"""The two-arm cell: two single-arm objects, two grippers, the cameras.

This is the one place that knows about "left" and "right": joint vectors of the whole
cell are (12,) with the left arm's six joints first (the planner's and the Pinocchio
model's order), and device names get their `left_`/`right_` prefix here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cell.errors import CellError, HardwareConfigError
from cell.hardware.arm import Arm, ExecutionResult
from cell.hardware.camera import Camera
from cell.hardware.factory import (
    arm_config_from_table,
    camera_config_from_table,
    gripper_config_from_table,
    make_arm,
    make_camera,
    make_gripper,
)
from cell.hardware.gripper import Gripper, GripResult
from cell.hardware.trajectory import JointTrajectory
from perception.frame import Frame
from robots.cell_config import CellConfig

SIDES: tuple[str, str] = ("left", "right")
N_ARM_JOINTS = 6


def prefixed(side: str, name: str) -> str:
    """`left_gripper` from ("left", "gripper"); raises for an unknown side."""
    if side not in SIDES:
        raise HardwareConfigError(f"arm side {side!r} does not exist. Available sides: {list(SIDES)}")
    return f"{side}_{name}"


def _side_table(hardware: dict[str, Any], key: str, side: str) -> tuple[str, dict[str, Any]]:
    """Where `[hardware.<key>.<side>]` is (for messages) and its table, named after the side's device."""
    raw = hardware[key].get(side)
    if raw is None:
        raise HardwareConfigError(f"[hardware.{key}.{side}] is missing")
    return f"[hardware.{key}.{side}]", {"name": prefixed(side, key[:-1]), **raw}


def split_joints(q: np.ndarray) -> dict[str, np.ndarray]:
    """(..., 12) cell joints -> {"left": (..., 6), "right": (..., 6)}."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1] != 2 * N_ARM_JOINTS:
        raise HardwareConfigError(f"a cell joint vector has 12 entries (left 6, right 6), got {q.shape[-1]}")
    return {"left": q[..., :N_ARM_JOINTS], "right": q[..., N_ARM_JOINTS:]}


def join_joints(per_side: dict[str, np.ndarray]) -> np.ndarray:
    """{"left": (..., 6), "right": (..., 6)} -> (..., 12)."""
    return np.concatenate([np.asarray(per_side[s], dtype=np.float64) for s in SIDES], axis=-1)


@dataclass(frozen=True)
class BimanualExecution:
    """How a two-arm trajectory ended: each arm's result, and which arm stopped first."""

    results: dict[str, ExecutionResult]
    first_stopped: str | None  # the side whose arm ended early, or None if both completed
    aborted: str | None = None  # why the monitor stopped both arms, or None

    @property
    def completed(self) -> bool:
        return self.aborted is None and all(r.completed for r in self.results.values())

    def describe(self) -> str:
        if self.aborted is not None:
            return f"stopped both arms: {self.aborted}"
        if self.completed:
            return "both arms completed"
        side = self.first_stopped or next(s for s, r in self.results.items() if not r.completed)
        r = self.results[side]
        text = f"{side} arm ended with {r.reason} at t = {r.t_end:.2f} s{': ' + r.detail if r.detail else ''}"
        others = [f"{s} arm {o.reason}" for s, o in self.results.items() if s != side]
        return text + (f"; then {', '.join(others)}" if others else "")


class BimanualCell:
    """Both arms, both grippers and the cameras, used together."""

    def __init__(self, arms: dict[str, Arm], grippers: dict[str, Gripper], cameras: list[Camera]) -> None:
        for what, devices in (("arms", arms), ("grippers", grippers)):
            if sorted(devices) != sorted(SIDES):
                raise HardwareConfigError(f"the cell needs {what} for {list(SIDES)}, got {sorted(devices)}")
        self.arms = arms
        self.grippers = grippers
        self.cameras = list(cameras)

    @classmethod
    def from_hardware_table(cls, hardware: dict[str, Any], cell_config: CellConfig, **extra: Any) -> BimanualCell:
        """Build the devices from a cell file's `[hardware]` table.

        Layout: `[hardware.arms.left]`, `[hardware.arms.right]`, `[hardware.grippers.left]`,
        `[hardware.grippers.right]` and one `[hardware.cameras.<camera name>]` per camera
        of the cell file, each with a `kind` and that backend's fields. `extra` is passed
        to every config (e.g. a simulated world).
        """
        for key in ("arms", "grippers", "cameras"):
            if not isinstance(hardware.get(key), dict):
                raise HardwareConfigError(
                    f"[hardware.{key}] is missing; the cell file needs [hardware.arms.left], [hardware.arms.right], "
                    f"[hardware.grippers.left], [hardware.grippers.right] and [hardware.cameras.<name>] tables"
                )
        unknown = set(hardware) - {"arms", "grippers", "cameras"}
        if unknown:
            raise HardwareConfigError(
                f"unknown key(s) {sorted(unknown)} in [hardware]. Allowed: arms, grippers, cameras"
            )
        arms: dict[str, Arm] = {}
        grippers: dict[str, Gripper] = {}
        for side in SIDES:
            arms[side] = make_arm(arm_config_from_table(*_side_table(hardware, "arms", side), **extra))
            grippers[side] = make_gripper(gripper_config_from_table(*_side_table(hardware, "grippers", side), **extra))
        names = [c.name for c in cell_config.cameras]
        missing = set(names) - set(hardware["cameras"])
        if missing:
            raise HardwareConfigError(
                f"[hardware.cameras] has no entry for camera(s) {sorted(missing)}; cameras: {names}"
            )
        cameras = []
        for camera in cell_config.cameras:
            raw = {"name": camera.name, **hardware["cameras"][camera.name]}
            config = camera_config_from_table(f"[hardware.cameras.{camera.name}]", raw, calibration=camera, **extra)
            cameras.append(make_camera(config))
        return cls(arms, grippers, cameras)

    # -- lifecycle ----------------------------------------------------------------------
    def devices(self) -> list[Any]:
        """Every device in connection order (cameras by `connect_order`, then as listed)."""
        cameras = sorted(self.cameras, key=lambda camera: camera.connect_order)
        return [*(self.arms[s] for s in SIDES), *(self.grippers[s] for s in SIDES), *cameras]

    def connect(self, read_only: bool = False) -> None:
        """Connect every device; `read_only`: arms and grippers report state but take no command
        (no RTDE control session, no gripper activation) until `enable_commands()`."""
        connected = []
        try:
            for device in self.devices():
                device.connect(read_only=read_only)
                connected.append(device)
        except BaseException:
            for device in reversed(connected):
                device.disconnect()
            raise

    @property
    def read_only(self) -> bool:
        """Whether any arm or gripper is connected read-only."""
        return any(d.read_only for d in (*self.arms.values(), *self.grippers.values()))

    def enable_commands(self) -> None:
        """Open what commanding the arms and grippers needs (RTDE control, gripper activation:
        the fingers travel). The routine calls this only after the operator's go-ahead."""
        for device in (*(self.arms[s] for s in SIDES), *(self.grippers[s] for s in SIDES)):
            device.enable_commands()

    def disconnect(self) -> None:
        """Stop both arms, then disconnect every device (all of them, even if one fails)."""
        self.stop()
        first_error: BaseException | None = None
        for device in reversed(self.devices()):
            try:
                device.disconnect()
            except Exception as error:
                first_error = first_error or error
        if first_error is not None:
            raise first_error

    def __enter__(self) -> BimanualCell:
        self.connect()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.disconnect()

    # -- arms ---------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        """(12,) [rad], left then right."""
        return join_joints({s: self.arms[s].joint_positions() for s in SIDES})

    def following_error(self) -> float | None:
        """[rad] the largest joint's distance from where its controller drives it, both arms
        (None: an arm cannot tell where it is driven)."""
        errors = []
        for side in SIDES:
            state = self.arms[side].state()
            if state.q_target is None:
                return None
            errors.append(float(np.max(np.abs(state.q_target - state.q))))
        return max(errors)

    def vertical_tool_force(self) -> float | None:
        """[N] the two tools' external forces along their bases' z (up for arms mounted upright),
        summed: minus the weight the arms carry (None: an arm cannot tell)."""
        total = 0.0
        for side in SIDES:
            force = self.arms[side].state().tool_force
            if force is None:
                return None
            total += float(force[2])
        return total

    def faults(self) -> dict[str, str]:
        """Arms that cannot move now, with why."""
        out = {}
        for side in SIDES:
            state = self.arms[side].state()
            if state.protective_stop:
                out[side] = "protective stop"
            elif state.fault is not None:
                out[side] = state.fault
        return out

    def execute(
        self,
        t: np.ndarray,
        q: np.ndarray,
        poll: float = 0.01,
        monitor: Callable[[], str | None] | None = None,
    ) -> BimanualExecution:
        """Run a (T,) [s], (T, 12) [rad] trajectory on both arms at once.

        If one arm ends early (protective stop, fault, a backend that failed), the other
        is stopped within one `poll` [s]: two arms holding one object must never move
        apart. An arm whose `wait` raises a `CellError` counts as faulted. `monitor` is
        called every `poll` [s]; when it returns a reason, both arms are stopped (e.g. the
        object slipped out of a gripper during a lift). Anything else that goes wrong
        here (Ctrl-C, a bug) stops both arms before it propagates.
        """
        per_side = split_joints(q)
        started = []
        try:
            for side in SIDES:
                self.arms[side].start(JointTrajectory(t, per_side[side]))
                started.append(side)
        except BaseException:
            for side in started:
                self.arms[side].stop()
            raise
        results: dict[str, ExecutionResult] = {}
        first_stopped = None
        aborted = None
        try:
            while len(results) < len(SIDES):
                if monitor is not None and aborted is None:
                    aborted = monitor()
                    if aborted is not None:
                        self.stop()
                for side in SIDES:
                    if side in results:
                        continue
                    result = self._wait_arm(side, poll)
                    if result is None:
                        continue
                    results[side] = result
                    if not result.completed and first_stopped is None:
                        first_stopped = side
                        for other in SIDES:
                            if other not in results:
                                self.arms[other].stop()
        except BaseException:
            self.stop()
            raise
        return BimanualExecution(results, first_stopped, aborted)

    def _wait_arm(self, side: str, poll: float) -> ExecutionResult | None:
        """`arms[side].wait(poll)`, an error of the arm's backend turned into a fault result
        (q_final NaN: where the arm is cannot be read)."""
        try:
            return self.arms[side].wait(poll)
        except CellError as error:
            return ExecutionResult(
                "fault", 0.0, np.full(N_ARM_JOINTS, np.nan), None, f"{type(error).__name__}: {error}"
            )

    def stop(self) -> None:
        """Stop both arms now (safe to call from a signal handler's aftermath, or when idle)."""
        for side in SIDES:
            try:
                self.arms[side].stop()
            except Exception:  # a dead connection must not keep the other arm moving
                pass

    # -- grippers -----------------------------------------------------------------------
    def grip(
        self, widths: dict[str, float], force: float | None = None, speed: float | None = None
    ) -> dict[str, GripResult]:
        """Move both grippers at once to `widths` [m] per side; returns when both stopped."""
        for side in SIDES:
            self.grippers[side].command(widths[side], force, speed)
        return {side: self.grippers[side].wait() for side in SIDES}

    def close_grippers(self, force: float | None = None, speed: float | None = None) -> dict[str, GripResult]:
        return self.grip(dict.fromkeys(SIDES, 0.0), force, speed)

    def open_grippers(self, width: float = 0.14, speed: float | None = None) -> dict[str, GripResult]:
        return self.grip(dict.fromkeys(SIDES, width), None, speed)

    def holding(self) -> dict[str, bool]:
        """Whether each gripper reports an object between its fingers now."""
        return {side: self.grippers[side].object_detected for side in SIDES}

    # -- cameras ------------------------------------------------------------------------
    def capture(self) -> list[Frame]:
        """One frame from every camera (raises `CameraError` for an empty one)."""
        return [camera.capture() for camera in self.cameras]
