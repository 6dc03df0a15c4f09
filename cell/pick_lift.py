"""The pick-lift routine: the same steps on the real cell and in simulation.

home -> capture both cameras -> perceive (register the two clouds) -> predict pairs (the
grasp source's `GraspCandidates`, already through the deployability filter,
`planning.deployability`) -> plan the first feasible pair (the planner applies the same
filter first) -> validate -> approach -> close both grippers -> check both hold the
object -> lift -> hold -> check it is still held -> set down -> open -> retreat -> home.
The stages and faults are typed (`cell.stages`); the planner's rejections too.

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
- the set-down: a gripper letting go in its last `set_down_release_height` is the table
  taking the object (the arms lower on), higher up a drop (both arms stop, grippers
  open); the object meeting the table early (it slid or turned in the grasp) stops the
  arms there, and the grippers open and retreat from where they are. That meeting is
  seen as the arms' tool force sensors carrying under `set_down_release_fraction` of the
  weight they held (zeroed before closing; a weight of at least
  `set_down_min_held_weight`), else as arms pushed off their path
  (`set_down_max_following_error`).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol, TypeVar, cast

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
from cell.gripper_steps import SetDownMonitor, check_held, close_both, hold_monitor, open_both, pre_open
from cell.hardware.bimanual_cell import BimanualCell, BimanualExecution
from cell.hardware.gripper import GripResult
from cell.homing import at_home, plan_homing
from cell.motion_request import Confirm, MotionRequest
from cell.operator_requests import homing_request, plan_request
from cell.pick_lift_options import PickLiftOptions
from cell.plan_heights import planned_lift, tool_height
from cell.plan_piece import blend_into, configuration_at, grasp_configuration, plan_piece, plan_time_of
from cell.recovery import recover
from cell.report import Artifacts, AttemptRecord, Report, StageRecord
from cell.retry_exclusion import exclude_near
from cell.stage_abort import StageAbort
from cell.stages import Fault, Stage
from grasping.candidates import GraspCandidates
from grasping.errors import GraspingError
from grasping.grasp import BimanualGrasp
from perception.calibration_check import ADVICE, CalibrationCheck
from perception.errors import PerceptionError
from perception.frame import Frame
from perception.object_cloud import ObjectCloud
from perception.registration import register_object
from perception.table_edges import TableRectangle
from planning.errors import NoFeasiblePairError, PlanningError
from planning.pick_lift_plan import PickLiftPlan
from planning.planner_options import PlannerOptions
from planning.rejection import Rejection
from planning.search import plan_pick_lift
from planning.validation import validate_plan
from robots.cell_model import CellModel

T = TypeVar("T")

ARM_SEGMENTS = {
    "approach_transit": Stage.APPROACH,
    "approach": Stage.APPROACH,
    "lift": Stage.LIFT,
    "hold": Stage.HOLD,
    "set_down": Stage.SET_DOWN,
    "retreat": Stage.RETREAT,
    "home": Stage.HOME_RETURN,
}


class GraspSource(Protocol):
    """Anything that turns an object cloud (N, 3) [m, world] into ranked candidates, best
    first. A source whose `uses_normals` is True is also given the registered cloud's
    outward normals (N, 3) as `normals=`."""

    def __call__(self, points: np.ndarray) -> GraspCandidates: ...


class NormalsGraspSource(Protocol):
    """A `GraspSource` whose `uses_normals` is True: it takes the cloud's normals (N, 3) too."""

    uses_normals: bool

    def __call__(self, points: np.ndarray, normals: np.ndarray | None = None) -> GraspCandidates: ...


class Planner(Protocol):
    """`planning.plan_pick_lift` with its options bound: (cell, candidates, cloud, q_start) -> plan."""

    def __call__(self, cell: CellModel, candidates: GraspCandidates, points: np.ndarray,
                 q_start: np.ndarray) -> PickLiftPlan: ...  # fmt: skip


class Perceive(Protocol):
    """`perception.registration.register_object`'s signature."""

    def __call__(self, frames: list[Frame], workspace_min: np.ndarray, workspace_max: np.ndarray, *, n_points: int,
                 rng: np.random.Generator, table: TableRectangle) -> ObjectCloud: ...  # fmt: skip


class Validate(Protocol):
    """`planning.validate_plan`'s signature, as the routine calls it."""

    def __call__(
        self,
        cell: CellModel,
        plan: PickLiftPlan,
        object_points: np.ndarray | None,
        *,
        carry_from: np.ndarray | None = None,
    ) -> None: ...


def drift_reason(check: CalibrationCheck) -> str:
    """The text of a `perception.calibration_check.CalibrationCheck` that found drift."""
    return f"calibration_drift: {'; '.join(check.reasons)}; {ADVICE} (or pass --accept-drift to go on)"


def default_planner(options: PlannerOptions | None = None) -> Planner:
    """`planning.plan_pick_lift` with `options` (its defaults for None)."""
    return functools.partial(plan_pick_lift, options=PlannerOptions() if options is None else options)


_DEVICE_ERRORS = (DeviceConnectionError, DeviceNotConnectedError, GripperFaultError, ReadOnlyDeviceError)


class PickLiftRoutine:
    """Runs one pick-lift attempt on a `BimanualCell` (connected by the caller).

    Args:
        hardware: the devices (simulated or real).
        cell: the `robots.CellModel` the planner plans in.
        grasp_source: cloud -> ranked `GraspCandidates` (the network, or an analytic source).
        planner: `planning.plan_pick_lift` with its default options by default.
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
        cell: CellModel,
        grasp_source: GraspSource,
        options: PickLiftOptions = PickLiftOptions(),
        planner: Planner | None = None,
        perceive: Perceive | None = None,
        validate: Validate | None = None,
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
        self.planner = default_planner() if planner is None else planner
        self.perceive: Perceive = register_object if perceive is None else perceive
        self.validate: Validate = validate_plan if validate is None else validate
        self.lift_probe = lift_probe
        self.on_stage = on_stage
        self.confirm = confirm
        self._go_ahead = False  # the operator has confirmed a first command in this run
        self._commanded = False  # something was sent to an arm or gripper in this run
        self._points: np.ndarray | None = None
        self._stages: list[StageRecord] = []
        self._events: list[str] = []
        self._failed_pairs: list[BimanualGrasp] = []
        self._detail = ""  # what the running stage reports when it ends well
        self._grip_widths: dict[str, float] = {}
        self._empty_tool_force: float | None = None  # [N] the tools' vertical force before closing
        self._rejections: tuple[Rejection, ...] = ()

    # ------------------------------------------------------------------ bookkeeping
    def _stage(self, name: Stage, fn: Callable[[], T]) -> T:
        if self.on_stage is not None:
            self.on_stage(name)
        t0, r0 = time.perf_counter(), self.clock()
        self._detail = ""
        try:
            try:
                out = fn()
            except _DEVICE_ERRORS as error:  # a device that failed or stopped answering: a fault, reported
                raise StageAbort(name, Fault.DEVICE_ERROR, f"{type(error).__name__}: {error}") from None
        except StageAbort as abort:
            self._stages.append(StageRecord(name, False, time.perf_counter() - t0, abort.reason, self.clock() - r0))
            raise
        self._stages.append(StageRecord(name, True, time.perf_counter() - t0, self._detail, self.clock() - r0))
        return out

    def _event(self, text: str) -> None:
        self._events.append(text)

    # ------------------------------------------------------------------ stages
    def _home(self) -> None:
        """Home the arms along a planned, validated path, then open both grippers."""
        q_now = self.hardware.joint_positions()
        move = None
        if not at_home(self.cell, q_now):
            try:
                move = plan_homing(self.cell, q_now, self.options.home_speed_scale)
            except PlanningError as error:
                raise StageAbort(
                    Stage.HOME, Fault.HOME_BLOCKED, f"no collision-free move home: {error}; jog the arms clear first"
                ) from None
            self._check_sent(Stage.HOME, move.plan, None, Fault.HOME_BLOCKED)
        if move is not None or not self._go_ahead:
            self._ask(homing_request(self.cell, q_now, move))
            self._enable(Stage.HOME)
        if move is not None:
            self._execute(Stage.HOME, move.plan.t, move.plan.q)
            self._detail = f"{move.plan.duration:.1f} s ({move.method} path)"
        self._commanded = True
        self.hardware.open_grippers()

    def _ask(self, request: MotionRequest) -> None:
        """The operator's go-ahead for `request`, or an abort with nothing sent."""
        if self.confirm is not None and not self.confirm(request):
            raise StageAbort(request.stage, Fault.NOT_CONFIRMED, f"the operator did not confirm: {request.summary}")
        self._go_ahead = True

    def _enable(self, stage: Stage) -> None:
        """Open what commanding needs on read-only hardware (RTDE control, gripper activation)."""
        if not self.hardware.read_only:
            return
        try:
            self.hardware.enable_commands()
        except CellError as error:
            raise StageAbort(
                stage, Fault.DEVICE_ERROR, f"readying the arms and grippers for motion failed: {error}"
            ) from None

    def _check_sent(
        self,
        stage: Stage,
        piece: PickLiftPlan,
        points: np.ndarray | None,
        fault: Fault = Fault.TRAJECTORY_REJECTED,
        carry_from: np.ndarray | None = None,
    ) -> None:
        """Validate a motion that is not a verbatim part of the validated plan before it is
        sent; `carry_from`: (12,) the configuration at the grasp, where a piece that carries
        the object takes it from (see `planning.validate_plan`)."""
        try:
            self.validate(self.cell, piece, points, carry_from=carry_from)
        except PlanningError as error:
            raise StageAbort(stage, fault, f"the motion about to be sent failed validation: {error}") from None

    def _capture(self) -> list[Frame]:
        try:
            return self.hardware.capture()
        except CameraError as error:
            raise StageAbort(Stage.CAPTURE, Fault.CAMERA_EMPTY, str(error)) from None

    def _perceive(self, frames: list[Frame]) -> ObjectCloud:
        ws = self.cell.config.workspace
        try:
            cloud = self.perceive(
                frames,
                ws.min,
                ws.max,
                n_points=self.options.n_points,
                rng=np.random.default_rng(self.options.seed),
                table=TableRectangle(*self.cell.config.table.size),
            )
        except PerceptionError as error:
            raise StageAbort(Stage.PERCEIVE, Fault.PERCEPTION_FAILED, str(error)) from None
        check = getattr(cloud, "calibration_check", None)
        if check is not None and check.drift:
            if not self.options.accept_drift:
                raise StageAbort(Stage.PERCEIVE, Fault.CALIBRATION_DRIFT, drift_reason(check))
            self._event(f"calibration drift accepted: {'; '.join(check.reasons)}")
        self._detail = f"{len(cloud.points)} points"
        return cloud

    def _predict(self, points: np.ndarray, normals: np.ndarray | None = None) -> GraspCandidates:
        """The grasp source's candidates, without pairs near one that already closed on nothing;
        a source that `uses_normals` is handed the registered cloud's outward normals."""
        try:
            if normals is not None and getattr(self.grasp_source, "uses_normals", False):
                candidates = cast(NormalsGraspSource, self.grasp_source)(points, normals=normals)
            else:
                candidates = self.grasp_source(points)
        except GraspingError as error:
            raise StageAbort(Stage.PREDICT, Fault.NO_GRASPS, str(error)) from None
        if not isinstance(candidates, GraspCandidates):
            raise RoutineError(f"a grasp source returns grasping.GraspCandidates, got {type(candidates).__name__}")
        proposed = len(candidates)
        candidates = exclude_near(candidates, self._failed_pairs, self.options.retry_exclusion)
        if len(candidates) == 0:
            what = (
                "proposed no pair for this cloud"
                if proposed == 0
                else f"proposed only the {proposed} pairs that failed"
            )
            raise StageAbort(
                Stage.PREDICT, Fault.NO_GRASPS, f"the grasp source ({candidates.source or 'unnamed'}) {what}"
            )
        self._detail = f"{len(candidates)} pairs from {candidates.source or 'the source'}, best quality {candidates.quality.max():.3f}"
        return candidates

    def _plan(self, candidates: GraspCandidates, points: np.ndarray) -> PickLiftPlan:
        try:
            plan = self.planner(self.cell, candidates.top(self.options.top_k), points, self.hardware.joint_positions())
        except NoFeasiblePairError as error:
            self._rejections = tuple(error.rejections)
            raise StageAbort(
                Stage.PLAN, Fault.NO_FEASIBLE_PLAN, f"{error} ({len(error.rejections)} rejections in all)"
            ) from None
        except PlanningError as error:
            raise StageAbort(Stage.PLAN, Fault.NO_FEASIBLE_PLAN, str(error)) from None
        self._rejections = tuple(plan.rejected)
        self._detail = f"pair #{plan.pair_index}, {plan.duration:.1f} s, {len(plan.rejected)} rejected"
        return plan

    def _validate(self, plan: PickLiftPlan, points: np.ndarray) -> None:
        try:
            self.validate(self.cell, plan, points)
        except PlanningError as error:
            raise StageAbort(Stage.VALIDATE, Fault.PLAN_INVALID, str(error)) from None

    def _move(
        self,
        stage: Stage,
        plan: PickLiftPlan,
        names: tuple[str, ...],
        monitor: Callable[[], str | None] | None = None,
        t_from: float | None = None,
        settle: bool = False,
        left_at: float | None = None,
    ) -> None:
        """Execute the plan's segments `names` (consecutive) as one arm motion (from plan time `t_from`).

        With `settle`, arms that ended up to `max_settle` [rad] away from where the motion
        starts (pushed by the grip, or while setting the object down) start from where
        they are and blend into the planned motion over its first `settle_time` [s],
        instead of first pushing back to the planned start. `left_at`: the plan time the
        previous motion was stopped at on purpose (a set-down the table ended early); the
        arms are held to `max_settle` from there, and blend from where they are. The
        blended motion is new, so it is validated before it is sent.
        """
        piece = plan_piece(plan, names, t_from)
        if piece.t.size < 2:
            return
        planned_span = float(piece.t[-1])
        if settle:
            q = self.hardware.joint_positions()
            expected = piece.q[0] if left_at is None else configuration_at(plan, left_at)
            off_plan = float(np.max(np.abs(q - expected)))
            if off_plan > self.options.max_settle:
                where = f"where {stage} starts" if left_at is None else "where the last motion stopped"
                raise StageAbort(stage, Fault.TRAJECTORY_REJECTED, f"the arms are {off_plan:.3f} rad away from {where}")
            offset = q - piece.q[0]
            if np.any(offset != 0.0):
                piece = blend_into(piece, offset, self.options.settle_time)
                self._check_sent(stage, piece, self._points, carry_from=grasp_configuration(plan))
        result = self._execute(stage, piece.t, piece.q, monitor)
        if result.aborted is not None:
            t0 = plan.segment(names[0]).t0 if t_from is None else t_from
            t_abort = plan_time_of(piece, max(r.t_end for r in result.results.values()), t0, planned_span)
            raise StageAbort(stage, Fault.OBJECT_SLIPPED, result.aborted, t_abort)

    def _execute(
        self, stage: Stage, t: np.ndarray, q: np.ndarray, monitor: Callable[[], str | None] | None = None
    ) -> BimanualExecution:
        """Both arms along (t, q); an arm that refuses, faults or stops early is an abort."""
        self._commanded = True
        try:
            result = self.hardware.execute(t, q, monitor=monitor)
        except ArmFaultError as error:
            raise StageAbort(stage, Fault.ARM_STOPPED, str(error)) from None
        except TrajectoryError as error:  # e.g. the arm is not where the plan starts
            raise StageAbort(stage, Fault.TRAJECTORY_REJECTED, str(error)) from None
        except CellError as error:  # a lost connection, a read-only arm: both arms are stopped already
            raise StageAbort(stage, Fault.ARM_STOPPED, f"{type(error).__name__}: {error}") from None
        if result.aborted is None and not result.completed:
            raise StageAbort(stage, Fault.ARM_STOPPED, result.describe())
        return result

    def _set_down(self, plan: PickLiftPlan) -> float | None:
        """Lower the object until the table takes it.

        The table taking it shows as the arms pushed off their path (the object met the
        table early: it slid or turned in the grasp), where the arms stop and the rest is
        left out, or as a gripper letting go in the last `set_down_release_height`, after
        which the arms lower on. A gripper letting go higher up is a drop. Returns the plan
        time the arms were stopped at (None: the set-down's end).
        """
        options = self.options
        monitor = SetDownMonitor(
            self.hardware, options.set_down_max_following_error, self._empty_tool_force,
            options.set_down_release_fraction, options.set_down_min_held_weight,
        )  # fmt: skip
        try:
            # Holding the object's weight the arms sag a little: the set-down starts where they are.
            self._move(Stage.SET_DOWN, plan, ("set_down",), monitor, settle=True)
        except StageAbort as abort:
            if abort.fault is not Fault.OBJECT_SLIPPED or abort.t_plan is None:
                raise
            height = tool_height(self.cell, plan, abort.t_plan) - tool_height(
                self.cell, plan, plan.segment("set_down").t1
            )
            if not monitor.met_resistance and height > self.options.set_down_release_height:
                raise  # it fell from a height: a drop
            self._event(f"{abort.reason} {100 * height:.1f} cm above the set-down pose: the table holds it")
            if monitor.met_resistance:
                return abort.t_plan
            self._move(Stage.SET_DOWN, plan, ("set_down",), t_from=abort.t_plan, settle=True)
        return None

    def _close(self, plan: PickLiftPlan) -> dict[str, GripResult]:
        self._empty_tool_force = self.hardware.vertical_tool_force()  # the sensors' zero: nothing held yet
        results = close_both(self.hardware, plan, self.options)
        self._grip_widths = {s: float(r.width) for s, r in results.items()}
        self._detail = ", ".join(f"{s} {1000 * r.width:.0f} mm" for s, r in results.items())
        return results

    def _check_rise(self, planned: float, lift: float | None) -> None:
        if lift is None:
            return
        needed = self.options.min_lift_fraction * planned
        if lift < needed:
            raise StageAbort(
                Stage.HOLD_CHECK,
                Fault.OBJECT_SLIPPED,
                f"the object rose {100 * lift:.1f} cm, less than {100 * needed:.1f} cm "
                f"({self.options.min_lift_fraction:.0%} of the planned {100 * planned:.1f} cm lift)",
            )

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
            retry = report.fault is Fault.GRIPPER_EMPTY and report.safe_state == "released and home"
            if report.success or not retry or attempt >= self.options.attempts:
                return replace(
                    report,
                    attempts=attempt,
                    stages=tuple(self._stages),
                    events=tuple(self._events),
                    earlier_attempts=tuple(earlier),
                )
            earlier.append(
                AttemptRecord(attempt, report.failure_stage, report.fault, report.failure_reason, report.safe_state)
            )
            self._event(f"attempt {attempt}: {report.failure_stage} / {report.fault}: {report.failure_reason}")
            if report.pair is not None:
                self._failed_pairs.append(report.pair)
            attempt += 1

    def _attempt(self) -> Report:
        """One attempt from homing to home."""
        self._detail, self._grip_widths, self._rejections = "", {}, ()
        self._empty_tool_force = None
        self._points = None
        a = _Attempt()
        try:
            plan = self._plan_stages(a)
            if not self.options.execute:
                return self._report(a, success=False, outcome="planned", safe_state="nothing moved")
            self._motion_stages(a, plan)
        except StageAbort as abort:
            safe = (
                recover(self.hardware, abort, a.plan, self.options, self._commanded, self._event)
                if self.options.execute
                else "nothing moved"
            )
            return self._report(a, success=False, outcome="failed", safe_state=safe, abort=abort)
        except BaseException:  # Ctrl-C, a lost connection, a bug: stop both arms before anything else
            self.hardware.stop()
            raise
        return self._report(a, success=True, outcome="lifted", safe_state="home")

    def _plan_stages(self, a: _Attempt) -> PickLiftPlan:
        """Home (when executing), capture, perceive, predict, plan, validate: what `a` holds then."""
        if self.options.execute:
            self._stage(Stage.HOME, self._home)
        frames = a.frames = self._stage(Stage.CAPTURE, self._capture)
        cloud = a.cloud = self._stage(Stage.PERCEIVE, lambda: self._perceive(frames))
        points = self._points = np.asarray(cloud.points)
        normals = getattr(cloud, "normals", None)
        candidates = a.candidates = self._stage(Stage.PREDICT, lambda: self._predict(points, normals))
        plan = a.plan = self._stage(Stage.PLAN, lambda: self._plan(candidates, points))
        self._stage(Stage.VALIDATE, lambda: self._validate(plan, points))
        a.planned_lift = planned_lift(self.cell, plan)
        return plan

    def _motion_stages(self, a: _Attempt, plan: PickLiftPlan) -> None:
        """Approach, close, check, lift, hold, check, set down, open, retreat, home."""

        def approach() -> None:
            self._ask(plan_request(self.cell, plan, Artifacts(a.frames, a.cloud, a.candidates, plan), self.options))
            self._enable(Stage.APPROACH)
            self._commanded = True
            pre_open(self.hardware, plan, self.options)
            self._move(Stage.APPROACH, plan, ("approach_transit", "approach"))

        self._stage(Stage.APPROACH, approach)
        grip = self._stage(Stage.CLOSE, lambda: self._close(plan))
        self._stage(Stage.GRASP_CHECK, lambda: check_held(self.hardware, Stage.GRASP_CHECK, Fault.GRIPPER_EMPTY, grip))
        # The grip can push the arms a little off the plan: the lift starts where they are.
        self._stage(Stage.LIFT, lambda: self._move(Stage.LIFT, plan, ("lift",), hold_monitor(self.hardware, Stage.LIFT),
                                                   settle=True))  # fmt: skip
        self._stage(
            Stage.HOLD,
            lambda: self._move(Stage.HOLD, plan, ("hold",), hold_monitor(self.hardware, Stage.HOLD), settle=True),
        )

        def hold_check() -> None:
            if self.lift_probe is not None:
                a.object_lift = float(self.lift_probe())
            check_held(self.hardware, Stage.HOLD_CHECK, Fault.OBJECT_SLIPPED)
            self._check_rise(cast(float, a.planned_lift), a.object_lift)

        self._stage(Stage.HOLD_CHECK, hold_check)
        set_down_stop = self._stage(Stage.SET_DOWN, lambda: self._set_down(plan))
        self._stage(Stage.OPEN, lambda: open_both(self.hardware, plan, self.options))
        self._stage(
            Stage.RETREAT, lambda: self._move(Stage.RETREAT, plan, ("retreat",), settle=True, left_at=set_down_stop)
        )
        self._stage(Stage.HOME_RETURN, lambda: self._move(Stage.HOME_RETURN, plan, ("home",), settle=True))

    def _report(
        self, a: _Attempt, success: bool, outcome: str, safe_state: str, abort: StageAbort | None = None
    ) -> Report:
        """The report of attempt `a` as far as it went."""
        plan = a.plan
        return Report(
            success=success,
            outcome=outcome,
            failure_stage=None if abort is None else abort.stage,
            fault=None if abort is None else abort.fault,
            failure_reason=None if abort is None else abort.reason,
            safe_state=safe_state,
            pair=None if plan is None else plan.pair,
            pair_index=None if plan is None else plan.pair_index,
            assignment=None if plan is None else dict(plan.assignment),
            planned_lift=a.planned_lift,
            object_lift=a.object_lift,
            grip_widths=self._grip_widths,
            n_points=0 if a.cloud is None else len(a.cloud.points),
            n_pairs=len(a.candidates),
            stages=tuple(self._stages),
            events=tuple(self._events),
            rejections=self._rejections,
            artifacts=Artifacts(a.frames, a.cloud, a.candidates, plan),
        )


@dataclass
class _Attempt:
    """What one attempt has found so far (for its report, whatever stage it ends in)."""

    frames: list[Frame] = field(default_factory=list)
    cloud: ObjectCloud | None = None
    candidates: GraspCandidates = field(default_factory=GraspCandidates.empty)
    plan: PickLiftPlan | None = None
    planned_lift: float | None = None  # [m]
    object_lift: float | None = None  # [m], where the lift probe measures it
