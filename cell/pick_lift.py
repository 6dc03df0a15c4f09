"""The pick-lift routine: the same steps on the real cell and in simulation.

home -> capture both cameras -> perceive (register the two clouds) -> predict pairs
(dropping those whose pads would close on air, `cell.pair_filter`) -> plan the first
feasible pair -> validate -> approach -> close both grippers -> check both hold the
object -> lift -> hold -> check it is still held -> set down -> open -> retreat -> home.

Whatever goes wrong stops the routine in a safe state and says so in the `Report`:

- a camera returns nothing: nothing has moved; stop.
- an arm stops mid-trajectory (protective stop, fault, Ctrl-C): the other arm is
  stopped at once (`BimanualCell.execute`), grippers stay as they are (opening them
  under a lifted object would drop it); stop.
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

from cell.errors import ArmFaultError, CameraError, RoutineError, TrajectoryError
from cell.hardware.bimanual_cell import SIDES, BimanualCell
from cell.pair_filter import pairs_on_object
from cell.report import Artifacts, Report, StageRecord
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

    def __post_init__(self) -> None:
        if not isinstance(self.attempts, int) or self.attempts < 1:
            raise RoutineError(f"attempts must be a whole number >= 1, got {self.attempts!r}")
        lo, hi = robotiq_2f140.GRIP_FORCE_RANGE
        if self.grip_force is not None and not lo <= self.grip_force <= hi:
            raise RoutineError(f"grip_force {self.grip_force} N is outside the 2F-140's range [{lo}, {hi}] N")
        if not 0.0 < self.min_lift_fraction <= 1.0:
            raise RoutineError(f"min_lift_fraction must be in (0, 1], got {self.min_lift_fraction}")


def default_planner() -> Planner:
    """`planning.plan_pick_lift`."""
    try:
        from planning import plan_pick_lift
    except ImportError:
        from planning.search import plan_pick_lift
    return plan_pick_lift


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
        self._stages: list[StageRecord] = []
        self._events: list[str] = []
        self._state: dict[str, Any] = {}

    # ------------------------------------------------------------------ bookkeeping
    def _stage(self, name: str, fn: Callable[[], Any]) -> Any:
        if self.on_stage is not None:
            self.on_stage(name)
        t0, r0 = time.perf_counter(), self.clock()
        try:
            out = fn()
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
        q_now = self.hardware.joint_positions()
        for a in np.linspace(0.0, 1.0, 25):  # the straight joint-space homing line must be free
            q = (1 - a) * q_now + a * self.cell.q_home
            hits = self.cell.collisions(q)
            if hits:
                raise _Abort(
                    "home",
                    "home_blocked",
                    f"the straight move home would collide ({hits[0][0]} / {hits[0][1]} at {100 * a:.0f}% of the way); "
                    "jog the arms clear first",
                )
        result = self.hardware.move_to(self.cell.q_home, self.options.home_speed_scale)
        if not result.completed:
            raise _Abort("home", "arm_stopped", result.describe())
        self.hardware.open_grippers()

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

        validate = self.validate
        if validate is None:
            from planning.validation import validate_plan as validate
        try:
            validate(self.cell, plan, points)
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
        instead of first pushing back to the planned start.
        """
        segments = [plan.segment(n) for n in names]
        t0, t1 = segments[0].t0 if t_from is None else t_from, segments[-1].t1
        inside = (plan.t > t0 + 1e-9) & (plan.t <= t1 + 1e-9)
        t = np.concatenate([[t0], plan.t[inside]]) - t0
        q = np.concatenate([plan.sample(t0)[None], plan.q[inside]])
        if t.size < 2:
            return
        if settle:
            offset = self.hardware.joint_positions() - q[0]
            if float(np.max(np.abs(offset))) > self.options.max_settle:
                raise _Abort(
                    stage, "trajectory_rejected", f"the arms are {np.max(np.abs(offset)):.3f} rad away from where {stage} starts"
                )
            s_blend = np.clip(t / min(self.options.settle_time, t[-1]), 0.0, 1.0)
            fade = 1.0 - (10 * s_blend**3 - 15 * s_blend**4 + 6 * s_blend**5)  # 1 -> 0, smooth
            q = q + fade[:, None] * offset
        try:
            result = self.hardware.execute(t, q, monitor=monitor)
        except ArmFaultError as error:
            raise _Abort(stage, "arm_stopped", str(error)) from None
        except TrajectoryError as error:  # e.g. the arm is not where the plan starts
            raise _Abort(stage, "trajectory_rejected", str(error)) from None
        if result.aborted is not None:
            t_abort = t0 + max(r.t_end for r in result.results.values())
            raise _Abort(stage, "object_slipped", result.aborted, t_abort)
        if not result.completed:
            raise _Abort(stage, "arm_stopped", result.describe())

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
        if abort.fault == "home_blocked":
            return "nothing moved"
        if abort.fault == "arm_stopped":
            faults = hw.faults()
            self._event(f"arms stopped; faults: {faults or 'none'}")
            return "arms stopped (" + (", ".join(f"{s}: {f}" for s, f in faults.items()) or "no fault") + ")"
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
        if abort.stage in ("home", "capture", "perceive", "predict", "plan", "validate"):
            return "arms at home; nothing else moved"
        return "arms stopped"

    # ------------------------------------------------------------------ the routine
    def run(self) -> Report:
        """Pick and lift; never raises for a fault the report can describe.

        With `options.attempts` > 1, a grasp that closed on nothing (the cell is then
        released and home) is followed by a fresh attempt from the capture on, with the
        failed pair and its near duplicates left out.
        """
        self._stages, self._events, self._failed_pairs = [], [], []
        attempt = 1
        while True:
            report = self._attempt()
            retry = report.fault == "gripper_empty" and report.safe_state == "released and home"
            if report.success or not retry or attempt >= self.options.attempts:
                return replace(report, attempts=attempt, stages=tuple(self._stages), events=tuple(self._events))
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
        moved = False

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
                moved = True
                self._stage("home", self._home)
            frames = self._stage("capture", self._capture)
            cloud = self._stage("perceive", lambda: self._perceive(frames))
            points = np.asarray(cloud.points)
            pairs = self._stage("predict", lambda: self._exclude_failed(self._predict(points)))
            plan = self._stage("plan", lambda: self._plan(pairs, points))
            self._stage("validate", lambda: self._validate(plan, points))
            planned_lift = self._planned_lift(plan)
            if not opts.execute:
                return partial(success=False, outcome="planned", safe_state="nothing moved")
            moved = True
            def approach() -> None:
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
            safe = self._recover(abort, plan) if moved else "nothing moved"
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

