"""The pick-lift routine: the same steps on the real cell and in simulation.

home -> capture both cameras -> perceive (register the two clouds) -> predict pairs
(dropping those whose pads would close on air, `cell.pair_filter`) -> plan the first
feasible pair -> validate -> approach -> close both grippers -> check both hold the
object -> lift -> hold -> check it is still held -> set down -> open -> retreat -> home.

Nothing is sent before the operator's go-ahead: with a `confirm` callback, the routine
asks (`MotionRequest`) before its first command (the homing move, or opening the grippers
when the arms are home already) and before each pick-lift plan; a refusal stops it with
nothing sent. Hardware connected read-only is readied for commands
(`BimanualCell.enable_commands`) only after the first go-ahead. Every motion sent is a
validated one: the pick-lift plan (validated as a whole), the homing move (planned and
validated like any other, `cell.homing`), and each segment blended from where the arms
are (validated again, `cell.plan_piece`).

Whatever goes wrong stops the routine in a safe state and says so in the `Report`:

- a camera returns nothing: the arms are home; stop.
- an arm stops mid-trajectory (protective stop, fault, a lost or silent controller,
  Ctrl-C/SIGTERM/SIGHUP): the other arm is stopped at once (`BimanualCell.execute`),
  grippers stay as they are (opening them under a lifted object would drop it); stop.
- a device fails or stops answering: both arms are stopped, grippers stay; stop.
- a gripper closes on nothing: open both, retreat along the approach path, home.
- the object slips during lift or hold (a gripper stops detecting it, or - where it
  can be measured - it does not rise with the grippers): both arms are stopped at once
  by the lift monitor, both grippers open, stop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, Callable, Protocol

import numpy as np

from cell.errors import (
    ArmFaultError,
    CameraError,
    CellError,
    DeviceConnectionError,
    DeviceNotConnectedError,
    GripperFaultError,
    ReadOnlyDeviceError,
    RoutineError,
    TrajectoryError,
)
from cell.hardware.bimanual_cell import SIDES, BimanualCell
from cell.homing import at_home, plan_homing
from cell.motion_request import Confirm, MotionRequest
from cell.pair_filter import pairs_on_object
from cell.plan_piece import blend_into, plan_piece
from cell.report import Artifacts, AttemptRecord, Report, StageRecord
from grasping.grasp import BimanualGrasp, control_point_distance
from robots import robotiq_2f140

ARM_SEGMENTS = {
    "approach_transit": "approach",
    "approach": "approach",
    "lift": "lift",
    "hold": "hold",
    "set_down": "set_down",
    "retreat": "retreat",
    "home": "home_return",
}


class GraspSource(Protocol):
    """Anything that turns an object cloud (N, 3) [m, world] into ranked pairs, best first."""

    def __call__(self, points: np.ndarray) -> list[BimanualGrasp]: ...


Planner = Callable[..., Any]  # planning.plan_pick_lift's signature


@dataclass(frozen=True)
class PickLiftOptions:
    """Routine settings.

    top_k: how many of the best pairs the planner may try.
    grip_force [N]: closing force (2F-140: 10-125 N); None: the plan's (its gripper
        commands), or 60 N without one. grip_speed [m/s]: 0.03-0.25.
    n_points: points of the registered cloud given to the network.
    min_lift_fraction: where the object's rise can be measured (simulation), it must
        rise at least this fraction of the planned lift to count as lifted.
    execute: False plans and validates only; nothing is told to move.
    home_speed_scale: fraction of the joint limits for the initial homing move.
    attempts: how many grasps to try when one closes on nothing (1: no retry).
    """

    top_k: int = 512
    grip_force: float | None = None
    grip_speed: float = 0.1
    n_points: int = 2048
    min_lift_fraction: float = 0.5
    execute: bool = True
    home_speed_scale: float = 0.5
    seed: int = 0
    attempts: int = 1
    retry_exclusion: float = 0.03  # [m] control-point distance under which a pair counts as the failed one
    max_settle: float = 0.3  # [rad] arms up to this far off a lift's or retreat's start blend into it
    settle_time: float = 1.0  # [s] over which that blend happens
    set_down_release_height: float = 0.05  # [m] a grip lost this close above the set-down pose is the table taking the object
    min_points_between_fingers: int = 3  # pairs with fewer cloud points in a closing region are dropped (0: keep all)
    accept_drift: bool = False  # go on from a capture that reports calibration_drift (default: stop there)

    def __post_init__(self) -> None:
        if not isinstance(self.attempts, int) or self.attempts < 1:
            raise RoutineError(f"attempts must be a whole number >= 1, got {self.attempts!r}")
        lo, hi = robotiq_2f140.GRIP_FORCE_RANGE
        if self.grip_force is not None and not lo <= self.grip_force <= hi:
            raise RoutineError(f"grip_force {self.grip_force} N is outside the 2F-140's range [{lo}, {hi}] N")
        if not 0.0 < self.min_lift_fraction <= 1.0:
            raise RoutineError(f"min_lift_fraction must be in (0, 1], got {self.min_lift_fraction}")


def drift_reason(check: Any) -> str:
    """The text of a `perception.calibration_check.CalibrationCheck` that found drift."""
    from perception.calibration_check import ADVICE

    return f"calibration_drift: {'; '.join(check.reasons)}; {ADVICE} (or pass --accept-drift to go on)"


def default_planner() -> Planner:
    """`planning.plan_pick_lift`."""
    try:
        from planning import plan_pick_lift
    except ImportError:
        from planning.search import plan_pick_lift
    return plan_pick_lift


_DEVICE_ERRORS = (DeviceConnectionError, DeviceNotConnectedError, GripperFaultError, ReadOnlyDeviceError)


class _Abort(Exception):
    """Internal: a stage failed; carries the fault class and reason."""

    def __init__(self, stage: str, fault: str, reason: str, t_plan: float | None = None) -> None:
        super().__init__(reason)
        self.stage, self.fault, self.reason, self.t_plan = stage, fault, reason, t_plan


class PickLiftRoutine:
    """Runs one pick-lift attempt on a `BimanualCell` (connected by the caller).

    Args:
        hardware: the devices (simulated or real).
        cell: the `robots.CellModel` the planner plans in.
        grasp_source: cloud -> ranked pairs (the network, or an analytic source).
        planner: `planning.plan_pick_lift` by default.
        perceive: `perception.registration.register_object` by default.
        lift_probe: () -> how far the object has risen [m], where it can be measured.
        on_stage: called with each stage's name as it starts (fault injection, logging).
        clock: () -> the robot's time [s] (the simulation clock in a dry run); wall
            time by default.
        confirm: the operator's go-ahead, asked before the first command and before
            each plan is executed (`cell.motion_request`); None: no one is asked (the
            simulated cell).
    """

    def __init__(
        self,
        hardware: BimanualCell,
        cell: Any,
        grasp_source: GraspSource,
        options: PickLiftOptions = PickLiftOptions(),
        planner: Planner | None = None,
        perceive: Callable[..., Any] | None = None,
        validate: Callable[..., None] | None = None,
        lift_probe: Callable[[], float] | None = None,
        on_stage: Callable[[str], None] | None = None,
        clock: Callable[[], float] | None = None,
        confirm: Confirm | None = None,
    ) -> None:
        self.hardware = hardware
        self.clock = time.monotonic if clock is None else clock
        self.cell = cell
        self.grasp_source = grasp_source
        self.options = options
        self.planner = planner
        self.perceive = perceive
        self.validate = validate
        self.lift_probe = lift_probe
        self.on_stage = on_stage
        self.confirm = confirm
        self._go_ahead = False  # the operator has confirmed a first command in this run
        self._commanded = False  # something was sent to an arm or gripper in this run
        self._points: np.ndarray | None = None
        self._stages: list[StageRecord] = []
        self._events: list[str] = []
        self._state: dict[str, Any] = {}

    # ------------------------------------------------------------------ bookkeeping
    def _stage(self, name: str, fn: Callable[[], Any]) -> Any:
        if self.on_stage is not None:
            self.on_stage(name)
        t0, r0 = time.perf_counter(), self.clock()
        try:
            try:
                out = fn()
            except _DEVICE_ERRORS as error:  # a device that failed or stopped answering: a fault, reported
                raise _Abort(name, "device_error", f"{type(error).__name__}: {error}") from None
        except _Abort as abort:
            self._stages.append(StageRecord(name, False, time.perf_counter() - t0, abort.reason, self.clock() - r0))
            raise
        detail = self._state.pop("detail", "")
        self._stages.append(StageRecord(name, True, time.perf_counter() - t0, detail, self.clock() - r0))
        return out

    def _event(self, text: str) -> None:
        self._events.append(text)

    # ------------------------------------------------------------------ stages
    def _home(self) -> None:
        """Home the arms along a planned, validated path, then open both grippers."""
        from planning.errors import PlanningError

        q_now = self.hardware.joint_positions()
        move = None
        if not at_home(self.cell, q_now):
            try:
                move = plan_homing(self.cell, q_now, self.options.home_speed_scale)
            except PlanningError as error:
                raise _Abort("home", "home_blocked", f"no collision-free move home: {error}; jog the arms clear first") from None
            self._check_sent("home", move.plan, None, "home_blocked")
        if move is not None or not self._go_ahead:
            self._ask(self._homing_request(q_now, move))
            self._enable("home")
        if move is not None:
            self._execute("home", move.plan.t, move.plan.q)
            self._state["detail"] = f"{move.plan.duration:.1f} s ({move.method} path)"
        self._commanded = True
        self.hardware.open_grippers()

    def _homing_request(self, q_now: np.ndarray, move: Any) -> MotionRequest:
        grippers = "both grippers are activated if they are not (their fingers travel) and open fully"
        if move is None:
            return MotionRequest("home", f"the arms are home and stay there; {grippers}")
        travel = np.abs(self.cell.q_home - q_now).reshape(2, 6)
        details = tuple(
            f"{side} arm: largest joint move {np.degrees(travel[k].max()):.0f} deg (joint {int(travel[k].argmax())})"
            for k, side in enumerate(SIDES)
        )
        return MotionRequest(
            "home",
            f"both arms move home along a planned, collision-checked path ({move.method}, {move.plan.duration:.1f} s); "
            f"then {grippers}",
            details,
            move.plan.duration,
        )

    def _plan_request(self, plan: Any, artifacts: Artifacts) -> MotionRequest:
        lift = self._planned_lift(plan)
        forces = {c.arm: c.force for c in plan.gripper_commands if c.action == "close"}
        force = {s: self.options.grip_force if self.options.grip_force is not None else forces.get(s, 60.0) for s in SIDES}
        details = []
        for side in SIDES:
            grasp = plan.grasp_for(side)
            x, y, z = grasp.position
            details.append(
                f"{side} arm takes the {plan.assignment[side]} grasp at ({x:.3f}, {y:.3f}, {z:.3f}) m, "
                f"closes with {force[side]:.0f} N"
            )
        return MotionRequest(
            "approach",
            f"pick-lift with pair #{plan.pair_index} (quality {plan.pair.quality:.2f}): both arms approach, both grippers "
            f"close, lift {100 * lift:.0f} cm, hold, set down, open, retreat and go home ({plan.duration:.1f} s)",
            tuple(details),
            plan.duration,
            artifacts,
        )

    def _ask(self, request: MotionRequest) -> None:
        """The operator's go-ahead for `request`, or an abort with nothing sent."""
        if self.confirm is not None and not self.confirm(request):
            raise _Abort(request.stage, "not_confirmed", f"the operator did not confirm: {request.summary}")
        self._go_ahead = True

    def _enable(self, stage: str) -> None:
        """Open what commanding needs on read-only hardware (RTDE control, gripper activation)."""
        if not self.hardware.read_only:
            return
        try:
            self.hardware.enable_commands()
        except CellError as error:
            raise _Abort(stage, "device_error", f"readying the arms and grippers for motion failed: {error}") from None

    def _validator(self) -> Callable[..., None]:
        if self.validate is not None:
            return self.validate
        from planning.validation import validate_plan

        return validate_plan

    def _check_sent(self, stage: str, piece: Any, points: np.ndarray | None, fault: str = "trajectory_rejected") -> None:
        """Validate a motion that is not a verbatim part of the validated plan before it is sent."""
        from planning.errors import PlanningError

        try:
            self._validator()(self.cell, piece, points)
        except PlanningError as error:
            raise _Abort(stage, fault, f"the motion about to be sent failed validation: {error}") from None

    def _capture(self) -> list[Any]:
        try:
            return self.hardware.capture()
        except CameraError as error:
            raise _Abort("capture", "camera_empty", str(error)) from None

    def _perceive(self, frames: list[Any]) -> Any:
        from perception.errors import PerceptionError

        perceive = self.perceive
        if perceive is None:
            from perception.registration import register_object as perceive
        from perception.table_edges import TableRectangle

        ws = self.cell.config.workspace
        try:
            cloud = perceive(
                frames,
                ws.min,
                ws.max,
                n_points=self.options.n_points,
                rng=np.random.default_rng(self.options.seed),
                table=TableRectangle(*self.cell.config.table.size),
            )
        except PerceptionError as error:
            raise _Abort("perceive", "perception_failed", str(error)) from None
        check = getattr(cloud, "calibration_check", None)
        if check is not None and check.drift:
            if not self.options.accept_drift:
                raise _Abort("perceive", "calibration_drift", drift_reason(check))
            self._event(f"calibration drift accepted: {'; '.join(check.reasons)}")
        self._state["detail"] = f"{len(cloud.points)} points"
        return cloud

    def _predict(self, points: np.ndarray) -> list[BimanualGrasp]:
        from grasping.errors import GraspingError

        try:
            pairs = list(self.grasp_source(points))
        except GraspingError as error:
            raise _Abort("predict", "no_grasps", str(error)) from None
        if not pairs:
            raise _Abort("predict", "no_grasps", "the grasp source proposed no pair for this cloud")
        proposed = len(pairs)
        pairs = pairs_on_object(pairs, points, self.options.min_points_between_fingers)
        if not pairs:
            raise _Abort(
                "predict",
                "no_grasps",
                f"all {proposed} proposed pairs would close on air (fewer than "
                f"{self.options.min_points_between_fingers} cloud points between the pads of a gripper)",
            )
        self._state["detail"] = f"{len(pairs)} of {proposed} pairs on the object, best quality {pairs[0].quality:.3f}"
        return pairs

    def _plan(self, pairs: list[BimanualGrasp], points: np.ndarray) -> Any:
        from planning.errors import NoFeasiblePairError, PlanningError

        planner = self.planner
        if planner is None:
            planner = default_planner()
        try:
            plan = planner(self.cell, pairs[: self.options.top_k], points, self.hardware.joint_positions())
        except NoFeasiblePairError as error:
            raise _Abort("plan", "no_feasible_plan", f"{error} ({len(error.reasons)} reasons in all)") from None
        except PlanningError as error:
            raise _Abort("plan", "no_feasible_plan", str(error)) from None
        self._state["detail"] = f"pair #{plan.pair_index}, {plan.duration:.1f} s, {len(plan.rejected)} rejected"
        return plan

    def _validate(self, plan: Any, points: np.ndarray) -> None:
        from planning.errors import PlanningError

        try:
            self._validator()(self.cell, plan, points)
        except PlanningError as error:
            raise _Abort("validate", "plan_invalid", str(error)) from None

    def _move(
        self,
        stage: str,
        plan: Any,
        names: tuple[str, ...],
        monitor: Callable[[], str | None] | None = None,
        t_from: float | None = None,
        settle: bool = False,
    ) -> None:
        """Execute the plan's segments `names` (consecutive) as one arm motion (from plan time `t_from`).

        With `settle`, arms that ended up to `max_settle` [rad] away from where the motion
        starts (pushed by the grip, or while setting the object down) start from where
        they are and blend into the planned motion over its first `settle_time` [s],
        instead of first pushing back to the planned start. The blended motion is new, so
        it is validated before it is sent.
        """
        piece = plan_piece(plan, names, t_from)
        if piece.t.size < 2:
            return
        if settle:
            offset = self.hardware.joint_positions() - piece.q[0]
            if float(np.max(np.abs(offset))) > self.options.max_settle:
                raise _Abort(
                    stage, "trajectory_rejected", f"the arms are {np.max(np.abs(offset)):.3f} rad away from where {stage} starts"
                )
            if np.any(offset != 0.0):
                piece = blend_into(piece, offset, self.options.settle_time)
                self._check_sent(stage, piece, self._points)
        result = self._execute(stage, piece.t, piece.q, monitor)
        if result.aborted is not None:
            t0 = plan.segment(names[0]).t0 if t_from is None else t_from
            t_abort = t0 + max(r.t_end for r in result.results.values())
            raise _Abort(stage, "object_slipped", result.aborted, t_abort)

    def _execute(self, stage: str, t: np.ndarray, q: np.ndarray, monitor: Callable[[], str | None] | None = None) -> Any:
        """Both arms along (t, q); an arm that refuses, faults or stops early is an abort."""
        self._commanded = True
        try:
            result = self.hardware.execute(t, q, monitor=monitor)
        except ArmFaultError as error:
            raise _Abort(stage, "arm_stopped", str(error)) from None
        except TrajectoryError as error:  # e.g. the arm is not where the plan starts
            raise _Abort(stage, "trajectory_rejected", str(error)) from None
        except CellError as error:  # a lost connection, a read-only arm: both arms are stopped already
            raise _Abort(stage, "arm_stopped", f"{type(error).__name__}: {error}") from None
        if result.aborted is None and not result.completed:
            raise _Abort(stage, "arm_stopped", result.describe())
        return result

    def _set_down(self, plan: Any) -> None:
        """Lower the object; a gripper letting go in the last `set_down_release_height` is the table taking it."""
        try:
            self._move("set_down", plan, ("set_down",), self._hold_monitor("set_down"))
        except _Abort as abort:
            if abort.fault != "object_slipped" or abort.t_plan is None:
                raise
            seg = plan.segment("set_down")
            above = float(np.mean([T[2, 3] for T in self.cell.tool_poses(plan.sample(abort.t_plan))]))
            final = float(np.mean([T[2, 3] for T in self.cell.tool_poses(plan.sample(seg.t1))]))
            if above - final > self.options.set_down_release_height:
                raise  # it fell from a height: a drop
            self._event(f"{abort.reason} {100 * (above - final):.1f} cm above the set-down pose: the table holds it")
            self._move("set_down", plan, ("set_down",), t_from=abort.t_plan)

    def _pre_open(self, plan: Any) -> None:
        """Open each gripper to the width the planner checked the approach with (fully without one)."""
        t_close = plan.segment("close").t0
        widths = {c.arm: c.width for c in plan.gripper_commands if c.action == "open" and c.t < t_close}
        opening = {s: widths.get(s, robotiq_2f140.MAX_OPENING) for s in SIDES}
        self.hardware.grip(opening, None, self.options.grip_speed)

    def _close(self, plan: Any) -> dict[str, Any]:
        forces = {c.arm: c.force for c in plan.gripper_commands if c.action == "close"}
        results = {}
        for side in SIDES:
            force = self.options.grip_force if self.options.grip_force is not None else forces.get(side, 60.0)
            self.hardware.grippers[side].command(robotiq_2f140.MIN_OPENING, force, self.options.grip_speed)
        for side in SIDES:
            results[side] = self.hardware.grippers[side].wait()
        faults = {s: r.fault for s, r in results.items() if r.fault}
        if faults:
            raise _Abort("close", "gripper_fault", "; ".join(f"{s} gripper: {f}" for s, f in faults.items()))
        self._state["grip_widths"] = {s: float(r.width) for s, r in results.items()}
        self._state["detail"] = ", ".join(f"{s} {1000 * r.width:.0f} mm" for s, r in results.items())
        return results

    def _check_held(self, stage: str, fault: str, results: dict[str, Any] | None = None) -> None:
        held = {s: r.object_detected for s, r in results.items()} if results else self.hardware.holding()
        empty = [s for s in SIDES if not held[s]]
        if empty:
            what = "closed on nothing" if fault == "gripper_empty" else "no longer holds the object"
            raise _Abort(stage, fault, " and ".join(f"{s} gripper" for s in empty) + f" {what}")

    def _hold_monitor(self, stage: str) -> Callable[[], str | None]:
        """Polled while the arms move with the object: a gripper that lets go stops both."""

        def monitor() -> str | None:
            held = self.hardware.holding()
            lost = [s for s in SIDES if not held[s]]
            if lost:
                return " and ".join(f"{s} gripper" for s in lost) + f" lost the object during {stage.replace('_', ' ')}"
            return None

        return monitor

    def _open(self, plan: Any) -> None:
        widths = {c.arm: c.width for c in plan.gripper_commands if c.action == "open"}
        opening = {s: max(widths.get(s, robotiq_2f140.MAX_OPENING), 0.0) for s in SIDES}
        results = self.hardware.grip(opening, None, self.options.grip_speed)
        faults = {s: r.fault for s, r in results.items() if r.fault}
        if faults:
            raise _Abort("open", "gripper_fault", "; ".join(f"{s} gripper: {f}" for s, f in faults.items()))

    def _planned_lift(self, plan: Any) -> float:
        seg = plan.segment("lift")
        before = np.mean([T[2, 3] for T in self.cell.tool_poses(plan.sample(seg.t0))])
        after = np.mean([T[2, 3] for T in self.cell.tool_poses(plan.sample(seg.t1))])
        return float(after - before)

    def _check_rise(self, planned: float, lift: float | None) -> None:
        if lift is None:
            return
        needed = self.options.min_lift_fraction * planned
        if lift < needed:
            raise _Abort(
                "hold_check",
                "object_slipped",
                f"the object rose {100 * lift:.1f} cm, less than {100 * needed:.1f} cm "
                f"({self.options.min_lift_fraction:.0%} of the planned {100 * planned:.1f} cm lift)",
            )

    # ------------------------------------------------------------------ recovery
    def _recover(self, abort: _Abort, plan: Any) -> str:
        """Bring the cell to a safe state after `abort`; returns a description of it."""
        hw = self.hardware
        hw.stop()
        if not self._commanded:
            return "nothing moved"
        if abort.fault in ("arm_stopped", "device_error"):
            try:
                faults = hw.faults()
            except Exception as error:  # the arm that failed may not answer any more
                faults = {"state": f"unreadable ({error})"}
            self._event(f"arms stopped; faults: {faults or 'none'}")
            state = "arms stopped (" + (", ".join(f"{s}: {f}" for s, f in faults.items()) or "no fault") + ")"
            return state + ("; grippers as they are" if abort.fault == "device_error" else "")
        if abort.fault == "gripper_empty" and plan is not None:
            try:
                self._pre_open(plan)  # back to the opening the approach was checked with
            except Exception as error:
                return f"arms stopped; opening the grippers failed: {error}"
            try:
                for names in (("approach",), ("approach_transit",)):
                    seg = plan.segment(names[0])
                    inside = (plan.t >= seg.t0 - 1e-9) & (plan.t <= seg.t1 + 1e-9)
                    t, q = plan.t[inside], plan.q[inside][::-1]
                    result = hw.execute(t - t[0], q)
                    if not result.completed:
                        return f"released; retreat stopped: {result.describe()}"
            except Exception as error:  # a failing retreat must still report
                return f"released; retreat failed: {error}"
            return "released and home"
        if abort.fault in ("object_slipped", "gripper_fault"):
            try:
                hw.open_grippers()
            except Exception as error:
                return f"arms stopped; opening the grippers failed: {error}"
            return "arms stopped, grippers open"
        if abort.stage in ("capture", "perceive", "predict", "plan", "validate") or (
            abort.stage == "approach" and abort.fault == "not_confirmed"
        ):
            return "arms at home, grippers open"
        return "arms stopped"

    # ------------------------------------------------------------------ the routine
    def run(self) -> Report:
        """Pick and lift; never raises for a fault the report can describe.

        With `options.attempts` > 1, a grasp that closed on nothing (the cell is then
        released and home) is followed by a fresh attempt from the capture on, with the
        failed pair and its near duplicates left out. The report is the last attempt's,
        with the earlier ones in `earlier_attempts`.
        """
        self._stages, self._events, self._failed_pairs = [], [], []
        self._go_ahead = self._commanded = False
        earlier: list[AttemptRecord] = []
        attempt = 1
        while True:
            report = self._attempt()
            retry = report.fault == "gripper_empty" and report.safe_state == "released and home"
            if report.success or not retry or attempt >= self.options.attempts:
                return replace(
                    report,
                    attempts=attempt,
                    stages=tuple(self._stages),
                    events=tuple(self._events),
                    earlier_attempts=tuple(earlier),
                )
            earlier.append(AttemptRecord(attempt, report.failure_stage, report.fault, report.failure_reason, report.safe_state))
            self._event(f"attempt {attempt}: {report.failure_stage} / {report.fault}: {report.failure_reason}")
            self._failed_pairs.append(report.pair)
            attempt += 1

    def _exclude_failed(self, pairs: list[BimanualGrasp]) -> list[BimanualGrasp]:
        """`pairs` without those within `retry_exclusion` [m] (control points) of a failed pair."""
        if not self._failed_pairs:
            return pairs
        cp = np.array([[p.first.control_points(), p.second.control_points()] for p in pairs])  # (P, 2, 5, 3)
        keep = np.ones(len(pairs), dtype=bool)
        for failed in self._failed_pairs:
            f = np.array([failed.first.control_points(), failed.second.control_points()])  # (2, 5, 3)
            same = np.maximum(control_point_distance(cp[:, 0], f[0]), control_point_distance(cp[:, 1], f[1]))
            swapped = np.maximum(control_point_distance(cp[:, 0], f[1]), control_point_distance(cp[:, 1], f[0]))
            keep &= np.minimum(same, swapped) > self.options.retry_exclusion
        return [p for p, k in zip(pairs, keep) if k]

    def _attempt(self) -> Report:
        """One attempt from homing to home."""
        self._state = {}
        opts = self.options
        frames, cloud, pairs, plan = [], None, [], None
        planned_lift, object_lift = None, None
        self._points = None

        def partial(**kw: Any) -> Report:
            return Report(
                pair=None if plan is None else plan.pair,
                pair_index=None if plan is None else plan.pair_index,
                assignment=None if plan is None else dict(plan.assignment),
                planned_lift=planned_lift,
                object_lift=object_lift,
                grip_widths=self._state.get("grip_widths", {}),
                n_points=0 if cloud is None else len(cloud.points),
                n_pairs=len(pairs),
                stages=tuple(self._stages),
                events=tuple(self._events),
                artifacts=Artifacts(frames, cloud, pairs, plan),
                **kw,
            )

        try:
            if opts.execute:
                self._stage("home", self._home)
            frames = self._stage("capture", self._capture)
            cloud = self._stage("perceive", lambda: self._perceive(frames))
            points = self._points = np.asarray(cloud.points)
            pairs = self._stage("predict", lambda: self._exclude_failed(self._predict(points)))
            plan = self._stage("plan", lambda: self._plan(pairs, points))
            self._stage("validate", lambda: self._validate(plan, points))
            planned_lift = self._planned_lift(plan)
            if not opts.execute:
                return partial(success=False, outcome="planned", safe_state="nothing moved")

            def approach() -> None:
                self._ask(self._plan_request(plan, Artifacts(frames, cloud, pairs, plan)))
                self._enable("approach")
                self._commanded = True
                self._pre_open(plan)
                self._move("approach", plan, ("approach_transit", "approach"))

            self._stage("approach", approach)
            grip = self._stage("close", lambda: self._close(plan))
            self._stage("grasp_check", lambda: self._check_held("grasp_check", "gripper_empty", grip))
            # The grip can push the arms a little off the plan: the lift starts where they are.
            self._stage("lift", lambda: self._move("lift", plan, ("lift",), self._hold_monitor("lift"), settle=True))
            self._stage("hold", lambda: self._move("hold", plan, ("hold",), self._hold_monitor("hold")))

            def hold_check() -> None:
                nonlocal object_lift
                if self.lift_probe is not None:
                    object_lift = float(self.lift_probe())
                self._check_held("hold_check", "object_slipped")
                self._check_rise(planned_lift, object_lift)

            self._stage("hold_check", hold_check)
            self._stage("set_down", lambda: self._set_down(plan))
            self._stage("open", lambda: self._open(plan))
            self._stage("retreat", lambda: self._move("retreat", plan, ("retreat",), settle=True))
            self._stage("home_return", lambda: self._move("home_return", plan, ("home",), settle=True))
        except _Abort as abort:
            safe = self._recover(abort, plan) if opts.execute else "nothing moved"
            return partial(
                success=False,
                outcome="failed",
                failure_stage=abort.stage,
                fault=abort.fault,
                failure_reason=abort.reason,
                safe_state=safe,
            )
        except BaseException:  # Ctrl-C, a lost connection, a bug: stop both arms before anything else
            self.hardware.stop()
            raise
        return partial(success=True, outcome="lifted", safe_state="home")

