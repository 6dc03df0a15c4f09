"""Defect 1: an arm whose streaming fails must stop both arms at once and be reported as a fault.

The RTDE interfaces are fakes at the lowest layer (tests/cell/test_ur_rtde_arm.py): a
control interface whose servoJ raises after some points, or a receive interface that
dies mid-motion. Everything above (the 500 Hz loop, `BimanualCell`, the routine) is real.
"""

from __future__ import annotations

import numpy as np
import pytest

from cell.backends.ur_rtde_arm import URRTDEArmConfig
from cell.hardware import BimanualCell, Gripper, GripperDeviceConfig, GripResult, JointTrajectory, make_arm, prefixed
from cell.pick_lift import PickLiftOptions, PickLiftRoutine
from robots import load_cell
from tests.cell.scripted_plan import bar_candidates, scripted_plan
from tests.cell.test_ur_rtde_arm import HOME, FakeControl, FakeReceive

N_POINTS = 1001  # 2 s at 500 Hz


class FailingControl(FakeControl):
    """servoJ raises (as ur_rtde does on a dropped connection) once `fail_after` points were taken."""

    def __init__(self, q0: np.ndarray, fail_after: int | None = None) -> None:
        super().__init__(q0)
        self.fail_after = fail_after

    def servoJ(self, q, speed, acceleration, t, lookahead, gain) -> bool:
        if self.fail_after is not None and len(self.servo) >= self.fail_after:
            self.calls.append("servoJ raised")
            raise RuntimeError("RTDE control script is not running")
        return super().servoJ(q, speed, acceleration, t, lookahead, gain)


class DyingReceive(FakeReceive):
    """The receive interface raises on every read once `die_after` servoJ were sent."""

    def __init__(self, control: FakeControl, die_after: int | None = None) -> None:
        super().__init__(control)
        self.die_after = die_after

    def _check(self) -> None:
        if self.die_after is not None and len(self.control.servo) >= self.die_after:
            raise RuntimeError("RTDE receive interface lost the connection")

    def isProtectiveStopped(self) -> bool:
        self._check()
        return super().isProtectiveStopped()

    def getActualQ(self):
        self._check()
        return super().getActualQ()


class _Gripper(Gripper):
    """A gripper that records what it was told (the routine must not close after a fault)."""

    def __init__(self, name: str) -> None:
        super().__init__(GripperDeviceConfig(name=name))
        self.commands: list[float] = []

    def _connect(self):
        pass

    def _disconnect(self):
        pass

    def _command(self, command):
        self.commands.append(command.width)
        self.last = command

    def _wait(self, timeout):
        return GripResult(True, 0.06, self.last)

    def _read_width(self):
        return 0.14

    def _read_object_detected(self):
        return True


def _cell(left_control: FakeControl, left_receive=None, period_sleep: float = 0.0005):
    controls = {"left": left_control, "right": FakeControl(HOME, period_sleep=period_sleep)}
    left_control.period_sleep = period_sleep
    receives = {"left": left_receive or FakeReceive(left_control), "right": FakeReceive(controls["right"])}
    arms = {
        side: make_arm(URRTDEArmConfig(name=prefixed(side, "arm"), host=f"10.0.0.{k + 1}",
                                       control_factory=lambda h, f, c=controls[side]: c,
                                       receive_factory=lambda h, f, r=receives[side]: r))
        for k, side in enumerate(("left", "right"))
    }  # fmt: skip
    grippers = {s: _Gripper(prefixed(s, "gripper")) for s in ("left", "right")}
    return BimanualCell(arms, grippers, []), controls


def _trajectory(duration: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, 50)
    q = np.concatenate([HOME, HOME])[None] + np.outer(t / duration, np.full(12, 0.2))
    return t, q


def test_a_servoj_that_raises_is_a_fault_with_servostop_not_completed():
    hardware, controls = _cell(FailingControl(HOME, fail_after=100))
    arm = hardware.arms["left"]
    with arm:
        t, q = _trajectory()

        result = arm.execute(JointTrajectory(t, q[:, :6]))
    assert result.reason == "fault" and not result.completed
    assert "after 100 of" in result.detail and "not running" in result.detail
    assert controls["left"].calls.index("servoJ raised") < controls["left"].calls.index("servoStop 10.0")


def test_one_arm_failing_stops_the_other_at_once_and_neither_reports_completed():
    hardware, controls = _cell(FailingControl(HOME, fail_after=100))
    with hardware:
        execution = hardware.execute(*_trajectory())
    assert not execution.completed and execution.first_stopped == "left"
    assert execution.results["left"].reason == "fault"
    assert execution.results["right"].reason == "stopped"  # not left to run to its end
    assert len(controls["right"].servo) < N_POINTS // 2
    assert "servoStop 10.0" in controls["right"].calls
    assert "fault" in execution.describe() and "right arm stopped" in execution.describe()


def test_a_receive_interface_that_dies_mid_motion_is_a_fault_of_that_arm():
    control = FakeControl(HOME)
    hardware, controls = _cell(control, DyingReceive(control, die_after=50))
    with hardware:
        execution = hardware.execute(*_trajectory())
        assert execution.results["left"].reason == "fault" and "lost the connection" in execution.results["left"].detail
        assert execution.results["right"].reason == "stopped"
        assert "servoStop 10.0" in controls["left"].calls  # sent on the way out of the loop all the same
        hardware.arms["left"]._receive.die_after = None  # let the disconnect read the arms again


def test_the_routine_reports_the_fault_and_does_not_close_the_grippers():
    cell = load_cell()
    left = FailingControl(cell.q_home[:6], fail_after=100)
    hardware, controls = _cell(left, period_sleep=0.0)
    controls["right"].q = cell.q_home[6:].copy()
    plan = scripted_plan(cell, bar_candidates(), None, cell.q_home)

    routine = PickLiftRoutine(
        hardware, cell, bar_candidates, PickLiftOptions(),
        planner=lambda *args: plan, validate=lambda *args, **kwargs: None,
        perceive=lambda *args, **kw: type("Cloud", (), {"points": np.zeros((50, 3)) + [0.0, 0.0, 0.03]})(),
    )  # fmt: skip
    with hardware:
        report = routine.run()
    assert (report.failure_stage, report.fault) == ("approach", "arm_stopped"), report.summary()
    assert "left arm ended with fault" in report.failure_reason
    assert report.safe_state.startswith("arms stopped")
    closing = [w for g in hardware.grippers.values() for w in g.commands if w < 0.01]
    assert closing == []  # the routine did not go on to close and lift
    assert "servoStop 10.0" in controls["right"].calls


@pytest.mark.parametrize("reason", ["protective_stop", "fault"])
def test_servostop_is_sent_on_every_way_out_of_the_loop(reason):
    control = FakeControl(HOME)
    receive = FakeReceive(control)
    if reason == "protective_stop":
        receive.protective_after = 20
    hardware, controls = _cell(FailingControl(HOME, fail_after=20) if reason == "fault" else control,
                               None if reason == "fault" else receive)  # fmt: skip
    with hardware:
        execution = hardware.execute(*_trajectory())
    assert execution.results["left"].reason == reason
    assert any(c.startswith("servoStop") for c in controls["left"].calls)
