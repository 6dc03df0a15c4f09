"""The ur_rtde arm backend with fake RTDE interfaces injected at the lowest layer."""

from __future__ import annotations

import datetime
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

from cell.backends.ur_rtde_arm import URRTDEArm, URRTDEArmConfig
from cell.errors import ArmFaultError, DeviceConnectionError, HardwareConfigError, TrajectoryError
from cell.hardware import JointTrajectory, make_arm
from robots import ur5e

HOME = np.array([0.0, -2.0, 1.9, -1.47, -1.5708, 0.0])


class FakeReceive:
    """Reports the last servoJ target as the target position and, `pushed` off it, as the
    actual position; can trip a protective stop."""

    def __init__(self, control: FakeControl) -> None:
        self.control = control
        self.protective_after: int | None = None  # protective stop once this many servoJ were sent
        self.safety_mode = 1
        self.disconnected = False
        self.pushed = np.zeros(6)  # [rad] how far a load holds the joints off their target
        self.tcp_force = np.zeros(6)  # [N, N m] the flange sensor's wrench (actual_TCP_force)

    def getActualQ(self):
        return list(self.control.q + self.pushed)

    def getActualQd(self):
        return [0.0] * 6

    def getTargetQ(self):
        return list(self.control.q)

    def getActualTCPForce(self):
        return list(self.tcp_force)

    def isProtectiveStopped(self) -> bool:
        return self.protective_after is not None and len(self.control.servo) >= self.protective_after

    def getSafetyMode(self) -> int:
        return 3 if self.isProtectiveStopped() else self.safety_mode

    def disconnect(self) -> None:
        self.disconnected = True


class FakeControl:
    """The RTDE control interface; records every call.

    With `hold_at`, the period after that many servoJ does not end until `release` is set
    (a test points it at what should end the motion, e.g. the arm's stop request), calling
    `on_hold` first: a motion caught in the middle, with no clock and no sleep.
    `period_sleep` [s]: a controller's pace, for the tests of two arms streaming side by
    side (tests/safety); 0 streams as fast as the loop runs.
    """

    def __init__(self, q0: np.ndarray, hold_at: int | None = None, period_sleep: float = 0.0) -> None:
        self.q = np.array(q0, float)
        self.servo: list[tuple[list[float], float, float, float, float, float]] = []
        self.calls: list[str] = []
        self.hold_at = hold_at
        self.release = threading.Event()
        self.on_hold: Callable[[], None] | None = None
        self.period_sleep = period_sleep
        self.connected = True

    def isConnected(self) -> bool:
        return self.connected

    def initPeriod(self):
        self.calls.append("initPeriod")
        return datetime.timedelta(seconds=time.monotonic())

    def waitPeriod(self, t_start) -> None:
        assert isinstance(t_start, datetime.timedelta)
        self.calls.append("waitPeriod")
        if self.hold_at is not None and len(self.servo) == self.hold_at:
            if self.on_hold is not None:
                self.on_hold()
            if not self.release.wait(10.0):
                raise RuntimeError(f"FakeControl held at servoJ {self.hold_at} and never released")
        if self.period_sleep:
            time.sleep(self.period_sleep)

    def servoJ(self, q, speed, acceleration, t, lookahead, gain) -> bool:
        self.calls.append("servoJ")
        self.servo.append((list(q), speed, acceleration, t, lookahead, gain))
        self.q = np.array(q)
        return True

    def servoStop(self, a: float = 10.0) -> bool:
        self.calls.append(f"servoStop {a}")
        return True

    def stopJ(self, a: float = 2.0, asynchronous: bool = False) -> None:
        self.calls.append(f"stopJ {a}")

    def disconnect(self) -> None:
        self.calls.append("disconnect")


def _arm(hold_at: int | None = None, **kw) -> tuple[URRTDEArm, FakeControl, FakeReceive]:
    control = FakeControl(HOME, hold_at)
    receive = FakeReceive(control)
    config = URRTDEArmConfig(
        name="left_arm",
        host="192.168.1.10",
        control_factory=lambda host, freq: control,
        receive_factory=lambda host, freq: receive,
        **kw,
    )
    arm = make_arm(config)
    assert isinstance(arm, URRTDEArm)
    return arm, control, receive


def _ramp(duration: float = 0.5) -> JointTrajectory:
    t = np.linspace(0.0, duration, 11)
    q = HOME + np.outer(t / duration, [0.2, 0.1, -0.1, 0.0, 0.05, 0.3])
    return JointTrajectory(t, q)


def test_streams_the_trajectory_at_500_hz_with_initperiod_waitperiod():
    arm, control, _ = _arm(lookahead_time=0.05, gain=500)
    trajectory = _ramp(0.5)
    with arm:
        result = arm.execute(trajectory)
    assert result.completed and result.t_end == pytest.approx(0.5)
    settle = int(np.ceil(0.05 * 500))
    assert len(control.servo) == 251 + settle  # 0.5 s at 500 Hz, both ends, then settling on the last point
    q_sent = np.array([s[0] for s in control.servo])
    np.testing.assert_allclose(q_sent[:251], trajectory.sample(np.arange(251) / 500.0), atol=1e-12)
    np.testing.assert_allclose(q_sent[251:], np.repeat(trajectory.q[-1:], settle, 0))
    np.testing.assert_allclose([s[3] for s in control.servo], 0.002)
    assert {(s[4], s[5]) for s in control.servo} == {(0.05, 500)}
    # every servoJ sits between initPeriod and waitPeriod
    cycle = control.calls[: 3 * len(control.servo)]
    assert cycle == ["initPeriod", "servoJ", "waitPeriod"] * len(control.servo)
    assert control.calls[3 * len(control.servo)] == "servoStop 10.0"
    assert control.calls[-1] == "disconnect"


def test_the_state_reports_where_the_controller_drives_the_joints():
    arm, _control, receive = _arm()
    receive.pushed[3] = 0.1
    with arm:
        state = arm.state()
    np.testing.assert_allclose(state.q_target, HOME)
    np.testing.assert_allclose(state.q_target - state.q, [0, 0, 0, -0.1, 0, 0], atol=1e-12)


def test_the_state_reports_the_flange_sensors_force():
    arm, _control, receive = _arm()
    receive.tcp_force[:] = [1.5, -2.0, -31.0, 0.4, 0.1, -0.2]  # a carried load pulls the tool down
    with arm:
        force = arm.state().tool_force
    np.testing.assert_allclose(force, [1.5, -2.0, -31.0])


def test_protective_stop_ends_streaming_at_once():
    arm, control, receive = _arm()
    receive.protective_after = 40
    with arm:
        result = arm.execute(_ramp(1.0))
        assert result.reason == "protective_stop"
        assert len(control.servo) == 40  # nothing sent after the stop was seen
        assert result.t_end == pytest.approx(39 / 500)
        assert arm.state().protective_stop
        with pytest.raises(ArmFaultError, match="protective stop"):
            arm.start(_ramp(0.2).shifted())


def test_other_safety_fault_ends_streaming():
    arm, control, receive = _arm()
    with arm:
        receive.safety_mode = 7
        with pytest.raises(ArmFaultError, match="emergency"):
            arm.execute(_ramp())
        assert control.servo == []


def test_stop_on_request_uses_servostop():
    arm, control, _ = _arm(hold_at=50)
    held = threading.Event()
    control.on_hold = held.set
    with arm:
        control.release = arm._stop_requested  # the arm keeps moving until it is told to stop
        arm.start(_ramp(2.0))
        assert held.wait(5.0)  # mid-motion: 50 of 1001 points sent
        arm.stop()
        result = arm.wait(3.0)
        assert result is not None and result.reason == "stopped"
        assert len(control.servo) == 50  # nothing was sent after the stop request
        assert "servoStop 10.0" in control.calls
        arm.stop()  # idle: stopJ
        assert control.calls[-1] == "stopJ 2.0"


def test_clamps_velocity_and_limits_and_start_offset():
    arm, control, _ = _arm()
    with arm:
        t = np.array([0.0, 0.1])
        q = np.stack([HOME, HOME + np.array([1.0, 0, 0, 0, 0, 0])])  # 10 rad/s asked, pi allowed
        command = arm.start(JointTrajectory(t, q))
        arm.wait()
        assert command.clamped and command.velocity_excess == pytest.approx(10.0 - np.pi)
        assert command.sent.q[-1, 0] == pytest.approx(HOME[0] + np.pi * 0.1)
        sent = np.array([s[0] for s in control.servo])
        assert np.max(np.abs(np.diff(sent[:, 0]))) <= np.pi / 500 + 1e-9
        far = JointTrajectory(np.array([0.0, 1.0]), np.stack([HOME + 0.5, HOME + 0.5]))
        with pytest.raises(TrajectoryError, match="away from the arm"):
            arm.start(far)
        elbow_past = JointTrajectory(np.array([0.0, 10.0]), np.stack([arm.joint_positions(), arm.joint_positions()]))
        elbow_past.q[1, 2] = 4.0
        command = arm.start(elbow_past)
        arm.wait()
        assert command.position_excess == pytest.approx(4.0 - ur5e.Q_MAX[2])
        assert command.sent.q[-1, 2] == pytest.approx(ur5e.Q_MAX[2])


def test_connection_failures_and_config():
    def refuse(host, freq):
        raise RuntimeError("connection refused")

    arm = make_arm(URRTDEArmConfig(host="10.0.0.1", control_factory=refuse, receive_factory=refuse))
    with pytest.raises(DeviceConnectionError, match="10.0.0.1"):
        arm.connect()
    assert not arm.is_connected
    with pytest.raises(HardwareConfigError, match="host"):
        URRTDEArmConfig()
    with pytest.raises(HardwareConfigError, match="lookahead"):
        URRTDEArmConfig(host="x", lookahead_time=0.5)
