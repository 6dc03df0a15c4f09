"""The arm interface: joint state, timed trajectory execution, stop, fault status."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from cell.errors import ArmFaultError
from cell.hardware.device import Device
from cell.hardware.safety import ClampedTrajectory, clamp_trajectory
from cell.hardware.trajectory import JointTrajectory
from robots.joint_limits import JointLimits

STOP_REASONS = ("completed", "protective_stop", "stopped", "fault")


@dataclass(frozen=True)
class ArmDeviceConfig:
    """Fields every arm backend has. `kind` picks the backend in `make_arm`."""

    name: str = "arm"
    kind: str = ""
    max_start_offset: float = 0.05  # [rad] a trajectory may start this far from the arm


@dataclass(frozen=True)
class ArmState:
    """What the arm reports now.

    q: (6,) [rad]; qd: (6,) [rad/s]; protective_stop: the controller has stopped the arm
    (collision, limit) and needs to be unlocked; fault: any other stop (emergency stop,
    violation, fault) as text, or None. q_target: (6,) [rad] where the controller is
    driving the joints now (the UR's RTDE `target_q`), or None where the backend cannot
    tell; q_target - q is what a load pushing against the arm shows first. tool_force:
    (3,) [N] the external force on the tool, base frame, the tool's own weight compensated
    (the force part of the UR's RTDE `actual_TCP_force`; an object the gripper carries
    pulls it down), or None where the backend cannot tell.
    """

    q: np.ndarray
    qd: np.ndarray
    protective_stop: bool = False
    fault: str | None = None
    q_target: np.ndarray | None = None
    tool_force: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return not self.protective_stop and self.fault is None


@dataclass(frozen=True)
class ExecutionResult:
    """How a trajectory ended.

    reason: one of STOP_REASONS ("fault" also when the backend itself failed: a lost
    connection, a controller that stopped answering; `detail` says which).
    t_end: time [s] into the trajectory when it ended.
    q_final: (6,) [rad] joint state at the end (the last point sent, or NaN, where the
    arm could not be read). command: what was sent after clamping.
    """

    reason: str
    t_end: float
    q_final: np.ndarray
    command: ClampedTrajectory | None = field(default=None, repr=False)
    detail: str = ""

    @property
    def completed(self) -> bool:
        return self.reason == "completed"


class Arm(Device):
    """One 6-joint arm. Backends implement the underscored methods.

    `start` clamps the trajectory (joint limits, velocity) and hands it to the backend
    without blocking; `wait` blocks until it ends; `execute` does both. This split lets
    `BimanualCell` start both arms before waiting on either, so they move together.
    """

    def __init__(self, config: ArmDeviceConfig, limits: JointLimits | None = None) -> None:
        super().__init__(config.name)
        self.config = config
        self.limits = JointLimits.ur5e() if limits is None else limits

    # -- state ------------------------------------------------------------------------
    @abc.abstractmethod
    def _read_state(self) -> ArmState: ...

    def state(self) -> ArmState:
        self.require_connected()
        return self._read_state()

    def joint_positions(self) -> np.ndarray:
        """Measured joint positions [rad], (6,)."""
        return self.state().q

    @property
    def protective_stopped(self) -> bool:
        return self.state().protective_stop

    # -- motion -----------------------------------------------------------------------
    @abc.abstractmethod
    def _start(self, command: ClampedTrajectory) -> None: ...

    @abc.abstractmethod
    def _wait(self, timeout: float | None) -> ExecutionResult | None: ...

    @abc.abstractmethod
    def _stop(self) -> None: ...

    def start(self, trajectory: JointTrajectory) -> ClampedTrajectory:
        """Begin executing `trajectory` (times from now [s], (T, 6) [rad]); returns what was sent.

        Raises:
            ArmFaultError: the arm is protectively stopped or faulted.
            TrajectoryError: wrong joint count, or it starts away from the arm.
            ReadOnlyDeviceError: the arm is connected read-only.
        """
        self.require_commandable()
        state = self.state()
        if not state.ok:
            raise ArmFaultError(
                f"arm {self.name!r} cannot move: "
                + (
                    "protective stop active (unlock it on the teach pendant)"
                    if state.protective_stop
                    else str(state.fault)
                )
            )
        command = clamp_trajectory(trajectory, state.q, self.limits, self.config.max_start_offset)
        self._start(command)
        return command

    def wait(self, timeout: float | None = None) -> ExecutionResult | None:
        """Block until the running trajectory ends; None if it still runs after `timeout` [s].

        An idle arm returns its last result at once. (The simulated arm advances the
        simulation by `timeout` of simulated time instead of waiting.)
        """
        self.require_connected()
        return self._wait(timeout)

    def execute(self, trajectory: JointTrajectory) -> ExecutionResult:
        """Run a timed trajectory to its end or until the arm stops; never raises for a stop."""
        self.start(trajectory)
        result = None
        while result is None:  # wait() without a timeout returns a result; loop for safety
            result = self.wait()
        return result

    def stop(self) -> None:
        """Decelerate to a standstill now. Safe to call at any time, also when idle.

        A read-only connection commanded nothing and can command nothing: no-op.
        """
        if self.is_connected and not self.read_only:
            self._stop()
