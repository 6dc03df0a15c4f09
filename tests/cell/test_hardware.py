"""Trajectory values, the safety clamps and the device lifecycle."""

from __future__ import annotations

import numpy as np
import pytest

from cell.backends.sim import SimArmConfig
from cell.errors import DeviceNotConnectedError, HardwareConfigError, TrajectoryError
from cell.hardware import (
    Device,
    JointTrajectory,
    clamp_grip_command,
    clamp_trajectory,
    make_arm,
    min_jerk_trajectory,
)
from cell.hardware.arm import ArmDeviceConfig
from robots import ur5e
from robots.joint_limits import JointLimits


def test_trajectory_checks_its_input():
    with pytest.raises(TrajectoryError, match="increase strictly"):
        JointTrajectory(np.array([0.0, 0.2, 0.2]), np.zeros((3, 6)))
    with pytest.raises(TrajectoryError, match="T = 2"):
        JointTrajectory(np.array([0.0, 1.0]), np.zeros((3, 6)))
    with pytest.raises(TrajectoryError, match="non-finite"):
        JointTrajectory(np.array([0.0, 1.0]), np.array([[0.0] * 6, [np.nan] * 6]))
    with pytest.raises(TrajectoryError, match="t >= 0"):
        JointTrajectory(np.array([-1.0, 1.0]), np.zeros((2, 6)))


def test_sampling_slicing_reversing():
    t = np.array([0.0, 1.0, 3.0])
    q = np.array([[0.0] * 6, [1.0] * 6, [3.0] * 6])
    trajectory = JointTrajectory(t, q)
    np.testing.assert_allclose(trajectory.sample(2.0), 2.0)
    np.testing.assert_allclose(trajectory.sample(np.array([-1.0, 5.0]))[:, 0], [0.0, 3.0])  # held at the ends
    part = trajectory.slice(0.5, 2.0)
    np.testing.assert_allclose(part.t, [0.0, 0.5, 1.5])
    np.testing.assert_allclose(part.q[:, 0], [0.5, 1.0, 2.0])
    back = trajectory.reversed()
    np.testing.assert_allclose(back.t, [0.0, 2.0, 3.0])
    np.testing.assert_allclose(back.q[:, 0], [3.0, 1.0, 0.0])
    dense = trajectory.resampled(500.0)
    assert dense.t.size == 1501 and dense.duration == pytest.approx(3.0)


def test_min_jerk_respects_the_limits():
    q0, q1 = np.zeros(6), np.array([1.0, -0.5, 0.2, 0.0, 0.0, 2.0])
    qd_max, qdd_max = np.full(6, 1.0), np.full(6, 2.0)
    trajectory = min_jerk_trajectory(q0, q1, qd_max, qdd_max, rate=500.0)
    np.testing.assert_allclose(trajectory.q[0], q0)
    np.testing.assert_allclose(trajectory.q[-1], q1)
    qd = np.diff(trajectory.q, axis=0) / np.diff(trajectory.t)[:, None]
    qdd = np.diff(qd, axis=0) / np.diff(trajectory.t)[1:, None]
    assert np.max(np.abs(qd)) <= 1.0 + 1e-3 and np.max(np.abs(qdd)) <= 2.0 + 2e-2
    assert np.max(np.abs(qd)) > 0.9  # and uses them: not needlessly slow


def test_clamp_returns_what_is_sent():
    limits = JointLimits.ur5e()
    t = np.linspace(0.0, 1.0, 11)
    q = np.zeros((11, 6))
    q[:, 2] = np.linspace(0.0, 3.5, 11)  # elbow past pi, at 3.5 rad/s
    clamped = clamp_trajectory(JointTrajectory(t, q), np.zeros(6), limits)
    assert clamped.clamped
    assert clamped.position_excess == pytest.approx(3.5 - np.pi)
    assert clamped.velocity_excess == pytest.approx(3.5 - np.pi)
    assert np.all(clamped.sent.q[:, 2] <= ur5e.Q_MAX[2] + 1e-12)
    assert np.all(np.abs(np.diff(clamped.sent.q[:, 2])) <= np.pi * 0.1 + 1e-12)
    assert clamped.requested.q[-1, 2] == 3.5
    inside = clamp_trajectory(JointTrajectory(t, q * 0.1), np.zeros(6), limits)
    assert not inside.clamped
    np.testing.assert_allclose(inside.sent.q, q * 0.1)
    grip = clamp_grip_command(-0.01, 5.0, 1.0)
    assert grip.clamped and (grip.width, grip.force, grip.speed) == (0.0, 10.0, 0.25)
    assert not clamp_grip_command(0.05, 50.0, 0.1).clamped


class _Probe(Device):
    def __init__(self):
        super().__init__("probe")
        self.calls = []

    def _connect(self):
        self.calls.append("connect")

    def _disconnect(self):
        self.calls.append("disconnect")


def test_lifecycle_and_factory_errors():
    probe = _Probe()
    with probe:
        probe.connect()  # idempotent
        assert probe.is_connected
    probe.disconnect()
    assert probe.calls == ["connect", "disconnect"]
    with pytest.raises(DeviceNotConnectedError, match="connect"):
        probe.require_connected()
    with pytest.raises(HardwareConfigError, match="Available kinds"):
        make_arm(ArmDeviceConfig(kind="abb"))

    with pytest.raises(HardwareConfigError, match="world"):
        make_arm(SimArmConfig())
