"""The Robotiq URCap socket backend against a loopback server that speaks the protocol."""

from __future__ import annotations

import pytest

from cell.backends.robotiq_socket import RobotiqSocketGripper, RobotiqSocketGripperConfig
from cell.errors import DeviceConnectionError, DeviceNotConnectedError, GripperFaultError, HardwareConfigError
from cell.hardware import make_gripper
from tests.cell.robotiq_loopback import LoopbackRobotiq


def _gripper(port: int, **kw) -> RobotiqSocketGripper:
    config = RobotiqSocketGripperConfig(name="left_gripper", host="127.0.0.1", port=port, poll_period=0.002, **kw)
    gripper = make_gripper(config)
    assert isinstance(gripper, RobotiqSocketGripper)
    return gripper


def test_activation_sequence_resets_then_activates():
    with LoopbackRobotiq() as server, _gripper(server.port) as gripper:
        assert gripper.is_connected
        sets = [line for line in server.received if line.startswith("SET")]
        assert sets[0] == "SET ACT 0 ATR 0"
        assert sets[1] == "SET ACT 1 ATR 0"
        assert "GET STA" in server.received
    assert not gripper.is_connected


def test_close_on_object_reports_detection_and_width():
    with LoopbackRobotiq(object_count=128) as server, _gripper(server.port, timeout=3.0) as gripper:
        result = gripper.close(force=125.0, speed=0.25)
        assert result.object_detected
        assert result.fault is None
        assert result.width == pytest.approx(gripper.count_to_width(128), abs=1e-6)
        assert 0.05 < result.width < 0.09
        assert gripper.object_detected
        move = [line for line in server.received if line.startswith("SET POS")][-1]
        assert move == "SET POS 255 SPE 255 FOR 255 GTO 1"
        opened = gripper.open()
        assert not opened.object_detected and opened.width == pytest.approx(0.14)


def test_close_on_nothing_reaches_the_end_without_detection():
    with LoopbackRobotiq(object_count=None) as server, _gripper(server.port) as gripper:
        result = gripper.close(force=10.0, speed=0.03)
        assert not result.object_detected
        assert result.width == pytest.approx(0.0)
        move = [line for line in server.received if line.startswith("SET POS")][-1]
        assert move == "SET POS 255 SPE 0 FOR 0 GTO 1"


def test_clamps_are_what_is_sent():
    with LoopbackRobotiq() as server, _gripper(server.port) as gripper:
        sent = gripper.command(width=0.5, force=500.0, speed=9.0)
        assert sent.clamped and sent.width == 0.14 and sent.force == 125.0 and sent.speed == 0.25
        assert server.received[-1] == "SET POS 0 SPE 255 FOR 255 GTO 1"
        gripper.wait()


def test_fault_is_reported():
    with LoopbackRobotiq(object_count=100) as server, _gripper(server.port) as gripper:
        server.fault = 0x0E
        result = gripper.close()
        assert result.fault is not None and "overcurrent" in result.fault


def test_activation_timeout_raises_and_closes():
    with LoopbackRobotiq() as server:
        server.ignore_activation = True
        gripper = _gripper(server.port, activation_timeout=0.2)
        with pytest.raises(GripperFaultError, match="STA did not become 3"):
            gripper.connect()
        assert not gripper.is_connected


def test_unreachable_and_not_connected():
    with LoopbackRobotiq() as server:
        port = server.port
    gripper = _gripper(port, socket_timeout=0.2)
    with pytest.raises(DeviceNotConnectedError):
        gripper.close()
    with pytest.raises(DeviceConnectionError, match="127.0.0.1"):
        gripper.connect()


def test_bad_config():
    with pytest.raises(HardwareConfigError, match="host"):
        RobotiqSocketGripperConfig()
    with pytest.raises(HardwareConfigError, match="open_count"):
        RobotiqSocketGripperConfig(host="x", open_count=200, closed_count=100)
