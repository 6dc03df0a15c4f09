"""Defect 3: `cell run` without --execute must open read-only connections and send no command.

Grippers are loopback servers speaking the URCap protocol (tests/cell/robotiq_loopback.py);
arms are fake RTDE interfaces; `cell run` itself runs on them.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import cell.backends.ur_rtde_arm as ur_rtde_arm
from cell.backends.robotiq_socket import RobotiqSocketGripperConfig
from cell.backends.ur_rtde_arm import URRTDEArmConfig
from cell.cli import main
from cell.errors import ReadOnlyDeviceError
from cell.hardware import JointTrajectory, make_arm, make_gripper
from tests.cell.robotiq_loopback import LoopbackRobotiq
from tests.cell.test_run_command import real_cell  # noqa: F401  (the fixture)
from tests.cell.test_ur_rtde_arm import HOME, FakeControl, FakeReceive


def test_cell_run_without_execute_sends_nothing_to_grippers_and_opens_no_control_session(
    real_cell, tmp_path, monkeypatch, capsys
):
    config, controls, servers = real_cell
    control_sessions = []
    monkeypatch.setattr(ur_rtde_arm, "_rtde_control", lambda host, *args: control_sessions.append(host))
    code = main(["run", "--config", str(config), "--preview", str(tmp_path / "p.html"), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["outcome"] == "planned"
    assert control_sessions == []  # no RTDE control interface: no control script started on the controller
    for server in servers:
        assert server.received, "the gripper status was read"
        assert all(line.startswith("GET ") for line in server.received), server.received  # no reset, no activation
    assert all(control.calls == [] for control in controls.values())


def test_a_read_only_gripper_only_reads_and_refuses_commands_until_enabled():
    with LoopbackRobotiq() as server:
        gripper = make_gripper(RobotiqSocketGripperConfig(name="left_gripper", host="127.0.0.1", port=server.port,
                                                          poll_period=0.002))  # fmt: skip
        gripper.connect(read_only=True)
        try:
            assert gripper.read_only and gripper.width == pytest.approx(0.14)
            with pytest.raises(ReadOnlyDeviceError, match="read-only"):
                gripper.command(0.0)
            with pytest.raises(ReadOnlyDeviceError):
                gripper.set(ACT=0)
            assert all(line.startswith("GET ") for line in server.received)
            gripper.enable_commands()  # the go-ahead: now it activates (the fingers travel)
            sets = [line for line in server.received if line.startswith("SET")]
            assert sets == ["SET ACT 0 ATR 0", "SET ACT 1 ATR 0"]
            assert not gripper.close().object_detected
        finally:
            gripper.disconnect()


def test_a_read_only_arm_opens_no_control_interface_and_refuses_motion():
    control = FakeControl(HOME)
    opened = []

    def control_factory(host, frequency):
        opened.append(host)
        return control

    arm = make_arm(URRTDEArmConfig(name="left_arm", host="10.0.0.1", control_factory=control_factory,
                                   receive_factory=lambda h, f: FakeReceive(control)))  # fmt: skip
    arm.connect(read_only=True)
    try:
        np.testing.assert_allclose(arm.joint_positions(), HOME)
        with pytest.raises(ReadOnlyDeviceError):
            arm.start(JointTrajectory(np.array([0.0, 1.0]), np.stack([HOME, HOME])))
        arm.stop()  # nothing to stop, nothing sent
        assert opened == [] and control.calls == []
        arm.enable_commands()
        assert opened == ["10.0.0.1"]
        arm.execute(JointTrajectory(np.array([0.0, 0.1]), np.stack([HOME, HOME + 0.01])))
        assert control.servo
    finally:
        arm.disconnect()
