"""The two-arm cell: built from a [hardware] table, arms moved together, Ctrl-C stopping both."""

from __future__ import annotations

import os
import signal
import threading

import numpy as np
import pytest

from cell.backends.recorded_camera import RecordedCamera
from cell.backends.sim import SimArm, SimCamera, SimGripper
from cell.backends.ur_rtde_arm import URRTDEArmConfig
from cell.errors import HardwareConfigError
from cell.hardware import BimanualCell, Gripper, GripperDeviceConfig, GripResult, make_arm, prefixed, split_joints
from cell.interrupt import stop_on_interrupt
from perception.capture import write_capture
from perception.frame import CameraIntrinsics, Frame
from robots import load_cell
from sim_cell.sim_cell import SimCell
from tests.cell.test_ur_rtde_arm import HOME, FakeControl, FakeReceive


@pytest.fixture(scope="module")
def cell():
    return load_cell()


def test_from_hardware_table_builds_every_device(cell, tmp_path):
    world = SimCell(cell)
    left = cell.config.camera("kinect_left")
    recorded = Frame(
        depth=np.full((left.height, left.width), 1.5, dtype=np.float32),
        intrinsics=CameraIntrinsics(left.width, left.height, left.fx, left.fy, left.cx, left.cy),
        T_world_camera=left.T_world_camera,
        camera_name="kinect_left",
    )
    write_capture(tmp_path, [recorded])
    hardware = {
        "arms": {"left": {"kind": "sim", "side": "left"}, "right": {"kind": "sim", "side": "right"}},
        "grippers": {
            "left": {"kind": "sim", "side": "left", "default_force": 40.0},
            "right": {"kind": "sim", "side": "right"},
        },
        "cameras": {"kinect_left": {"kind": "recorded", "folder": str(tmp_path)}, "kinect_right": {"kind": "sim"}},
    }
    with BimanualCell.from_hardware_table(hardware, cell.config, world=world) as cell_devices:
        assert isinstance(cell_devices.arms["left"], SimArm) and cell_devices.arms["right"].name == "right_arm"
        assert isinstance(cell_devices.grippers["left"], SimGripper)
        assert cell_devices.grippers["left"].name == "left_gripper"
        assert cell_devices.grippers["left"].config.default_force == 40.0
        assert isinstance(cell_devices.cameras[0], RecordedCamera) and isinstance(cell_devices.cameras[1], SimCamera)
        captured = cell_devices.capture()
        np.testing.assert_allclose(captured[0].depth, recorded.depth, atol=1e-3)
        assert captured[1].camera_name == "kinect_right" and captured[1].valid.mean() > 0.2
        np.testing.assert_allclose(cell_devices.joint_positions(), cell.q_home, atol=1e-9)
    assert not cell_devices.arms["left"].is_connected


def test_hardware_table_errors(cell):
    with pytest.raises(HardwareConfigError, match=r"\[hardware.arms\] is missing"):
        BimanualCell.from_hardware_table({}, cell.config)
    bad = {"arms": {"left": {"kind": "kuka"}}, "grippers": {}, "cameras": {}}
    with pytest.raises(HardwareConfigError, match="Available kinds"):
        BimanualCell.from_hardware_table(bad, cell.config)
    no_host = {"arms": {"left": {"kind": "ur_rtde"}}, "grippers": {}, "cameras": {}}
    with pytest.raises(HardwareConfigError, match="host"):
        BimanualCell.from_hardware_table(no_host, cell.config)
    typo = {"arms": {"left": {"kind": "ur_rtde", "hots": "1.2.3.4"}}, "grippers": {}, "cameras": {}}
    with pytest.raises(HardwareConfigError, match="unknown key"):
        BimanualCell.from_hardware_table(typo, cell.config)
    with pytest.raises(HardwareConfigError, match="Available sides"):
        prefixed("middle", "arm")
    with pytest.raises(HardwareConfigError, match="12 entries"):
        split_joints(np.zeros(6))


class _IdleGripper(Gripper):
    def _connect(self):
        pass

    def _disconnect(self):
        pass

    def _command(self, command):
        self.last = command

    def _wait(self, timeout):
        return GripResult(False, 0.14, self.last)

    def _read_width(self):
        return 0.14

    def _read_object_detected(self):
        return False


def _rtde_cell(hold_at: int | None = None):
    """Both arms on fake RTDE interfaces; with `hold_at`, each arm keeps moving after that
    many points until it is told to stop (`FakeControl`)."""
    controls = {}
    arms = {}
    for side in ("left", "right"):
        control = FakeControl(HOME, hold_at)
        receive = FakeReceive(control)
        controls[side] = control
        config = URRTDEArmConfig(
            name=prefixed(side, "arm"),
            host=f"10.0.0.{len(arms) + 1}",
            control_factory=lambda h, f, c=control: c,
            receive_factory=lambda h, f, r=receive: r,
        )
        arms[side] = make_arm(config)
    for side, arm in arms.items():
        controls[side].release = arm._stop_requested
    grippers = {s: _IdleGripper(GripperDeviceConfig(name=prefixed(s, "gripper"))) for s in ("left", "right")}
    return BimanualCell(arms, grippers, []), controls


def _trajectory(duration: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, 50)
    q = np.concatenate([HOME, HOME])[None] + np.outer(t / duration, np.full(12, 0.2))
    return t, q


def test_both_arms_stream_and_a_protective_stop_stops_the_other():
    hardware, controls = _rtde_cell(hold_at=100)
    with hardware:
        hardware.arms["right"]._receive.protective_after = 30
        execution = hardware.execute(*_trajectory(1.0))
    assert not execution.completed and execution.first_stopped == "right"
    assert execution.results["right"].reason == "protective_stop"
    assert execution.results["left"].reason == "stopped"  # it would have run on, held at point 100
    assert len(controls["right"].servo) == 30 and len(controls["left"].servo) <= 100


def test_ctrl_c_stops_both_arms():
    hardware, controls = _rtde_cell(hold_at=50)
    held, lock = [], threading.Lock()

    def ctrl_c_once_both_are_moving() -> None:
        with lock:
            held.append(True)
            if len(held) == 2:
                os.kill(os.getpid(), signal.SIGINT)

    for control in controls.values():
        control.on_hold = ctrl_c_once_both_are_moving
    hardware.connect()
    handler_before = signal.getsignal(signal.SIGINT)  # SIG_IGN where the tests run in the background
    with pytest.raises(KeyboardInterrupt), stop_on_interrupt(hardware):
        hardware.execute(*_trajectory(5.0))
    for side in ("left", "right"):
        assert any(call.startswith("servoStop") for call in controls[side].calls), side
        assert not hardware.arms[side]._thread.is_alive()  # stopping joined the streaming thread
        assert len(controls[side].servo) == 50  # of 2501: nothing after Ctrl-C
    assert signal.getsignal(signal.SIGINT) is handler_before
    hardware.disconnect()


def test_the_calibration_rig_streams_a_timed_move_to_the_board_pose():
    """`cell calibrate --execute` moves one arm through both arms' streams (a fault of one stops both)."""
    from cell.calibration_hardware import HardwareRig

    hardware, controls = _rtde_cell()
    hardware.connect()
    rig = HardwareRig.__new__(HardwareRig)  # its devices, without a cell file's [hardware] table
    rig.hardware, rig.cell = hardware, load_cell()
    q_goal = HOME + np.array([0.1, -0.05, 0.05, 0.0, 0.0, 0.1])
    reached = rig.move_arm("left", q_goal)
    left, right = (np.array([servo[0] for servo in controls[s].servo]) for s in ("left", "right"))
    assert len(left) > 10 and np.allclose(left[-1], q_goal) and np.allclose(right, HOME)
    assert np.all(np.abs(np.diff(left, axis=0)).max(axis=0) < 0.01)  # timed: small steps, not a jump
    np.testing.assert_allclose(reached, q_goal, atol=1e-6)
    hardware.disconnect()
