"""The first feasible bimanual pair, best first, and its complete pick-lift plan.

For each pair (best first) and each assignment of its grasps to the arms, the tests run
from the cheapest to the dearest and the first failure rejects the candidate with a
typed `Rejection` (stage, code, detail; `planning.rejection`):

1. deployability, for all pairs at once (`planning.deployability`, the filter every
   grasp source applies too): approach from below, gripper below the table top, tool
   flange out of the shoulder's reach, no cloud points between the pads, the two
   grippers overlapping;
2. IK for the grasp and the pre-grasp (closed form, all branches, both grasp versions
   turned 180 deg about the approach), kept where both lie on one branch;
3. collision at the grasp (fingers may touch the object) and at the pre-grasp (nothing
   may), gripper-gripper and arm-arm included, for the nearest few IK options per arm;
4. the straight approach from pre-grasp to grasp on that branch (continuity), densely
   free of collision with both arms moving together;
5. the coordinated lift (both grasps straight up together, the object carried along;
   lower, then leaning towards the arms' bases, where the arms cannot follow it)
   on its branches and free of collision;
6. collision-free transits start -> pre-grasp and pre-grasp -> start (direct, via
   routes, one arm at a time, then OMPL).

The first candidate through all of them is timed (Ruckig), assembled into a
`PickLiftPlan` and validated. When none passes, `NoFeasiblePairError` holds the
rejection of each pair and assignment.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import NamedTuple, cast

import numpy as np

from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp, Grasp
from planning import ik
from planning.cartesian import AnalyticCartesianSolver, CartesianError, MinkCartesianSolver, line_targets
from planning.cartesian import grasp_poses as cartesian_grasp_poses
from planning.collision_world import FINGERS_ON_OBJECT, NOTHING_ALLOWED, CollisionReport, CollisionWorld
from planning.deployability import PairChecks, deployable_pairs, opening, rejection, turns_and_pregrasps
from planning.errors import NoFeasiblePairError, PlanningError, PlanValidationError
from planning.inputs import cell_config_of, check_cloud, check_start
from planning.motion_planner import JointSpacePlanner, MotionPlanningError, densify
from planning.pick_lift_plan import ARMS, GripperCommand, PickLiftPlan, Segment
from planning.planner_options import PlannerOptions
from planning.rejection import PlanStage, Rejection, RejectionCode, collision_code
from planning.timing import TimedPath, concatenate, hold, time_curved_path, time_linear_path
from planning.validation import validate_plan
from robots import robotiq_2f140 as gripper
from robots.cell_config import CellConfig
from robots.cell_model import CellModel
from robots.joint_limits import JointLimits

GRASP_NAMES = ("first", "second")  # plan.assignment's names of a pair's grasps 0 and 1


class _Fail(NamedTuple):
    """Why one assignment of a pair failed a stage (made a `Rejection` by the caller)."""

    stage: PlanStage
    code: RejectionCode
    detail: str

    @staticmethod
    def collision(stage: PlanStage, report: CollisionReport, where: str) -> _Fail:
        return _Fail(stage, collision_code(report.pairs), f"{where}: {report.reason()}")


class _StageError(Exception):
    """A transit of a screened candidate failed (raised out of `build_plan`)."""

    def __init__(self, fail: _Fail) -> None:
        super().__init__(fail.detail)
        self.fail = fail


LIFT_HEIGHT_STEP = 0.02  # [m] a lift the arms cannot follow is tried this much lower


def lift_heights(options: PlannerOptions) -> list[float]:
    """The lift heights [m] tried, highest first: `lift_height`, then `LIFT_HEIGHT_STEP`
    lower each time, ending at `min_lift_height`."""
    top, bottom = options.lift_height, options.min_lift_height
    n = int(np.ceil((top - bottom) / LIFT_HEIGHT_STEP - 1e-9))
    return [max(top - k * LIFT_HEIGHT_STEP, bottom) for k in range(n + 1)]


def lift_displacements(
    options: PlannerOptions, T_world_grasp: np.ndarray, T_world_base: np.ndarray
) -> list[np.ndarray]:
    """The lifts tried (3,) [m], the held object's displacement, best first: every height
    of `lift_heights` straight up, then leaning by each of `lift_tilts` towards the
    arms' bases (from the grasps' midpoint, horizontally) at every height. The rise is
    the height whatever the lean."""
    towards = T_world_base[:, :2, 3].mean(axis=0) - T_world_grasp[:, :2, 3].mean(axis=0)
    towards = towards / max(float(np.linalg.norm(towards)), 1e-9)
    return [
        np.array([*(np.tan(tilt) * height * towards), height])
        for tilt in options.lift_tilts
        for height in lift_heights(options)
    ]


def open_width(grasp: Grasp, options: PlannerOptions) -> float:
    """The opening [m] held while approaching `grasp` (`deployability.opening`)."""
    return float(opening(np.array(grasp.width), options))


@dataclass
class _ArmOption:
    """One arm's IK solution for a grasp: pre-grasp and grasp joints on one branch."""

    cost: float  # joint distance from the start [rad]
    arm: int  # 0 left, 1 right
    q_pre: np.ndarray  # (6,)
    q_grasp: np.ndarray  # (6,)
    T_grasp: np.ndarray  # (4, 4) the grasp pose used (maybe turned about its approach)
    T_pre: np.ndarray  # (4, 4)
    knots: np.ndarray | None = None  # (K, 6) approach, solved when first needed
    approach_error: CartesianError | None = None  # why the approach has no solution, once known


@dataclass
class _Candidate:
    """Everything a candidate has passed so far."""

    index: int
    pair: BimanualGrasp
    assignment: int  # which grasp (0 or 1) the left arm takes
    grasps: tuple[Grasp, Grasp]  # (left's, right's)
    q_pre: np.ndarray  # (12,)
    approach: np.ndarray  # (K, 12) knots pre-grasp -> grasp
    lift: np.ndarray  # (K, 12) knots grasp -> lifted
    open_widths: np.ndarray  # (2,)
    grasp_widths: np.ndarray  # (2,)


class PickLiftSearch:
    """The search over ranked pairs, with the collision world built once per object."""

    def __init__(self, cell: CellModel | CellConfig, object_points: np.ndarray | None,
                 options: PlannerOptions = PlannerOptions()) -> None:  # fmt: skip
        self.config = cell_config_of(cell)
        self.options = options
        self.object_points = object_points
        self.world = CollisionWorld(self.config, object_points, options.voxel_size)
        self.T_world_base = np.stack([self.config.arm(a).T_world_base for a in ARMS])
        self.T_base_world = np.linalg.inv(self.T_world_base)
        self.cartesian = AnalyticCartesianSolver(self.T_world_base)
        self.lift_solver: AnalyticCartesianSolver | MinkCartesianSolver = self.cartesian
        if options.cartesian_solver == "mink":
            if not isinstance(cell, CellModel):
                raise PlanningError("cartesian_solver='mink' needs the CellModel (its MJCF), not only a CellConfig")
            self.lift_solver = MinkCartesianSolver(cell.mjcf())
        self.motion = JointSpacePlanner(self.world, options.planner, options.max_tcp_step)
        self.limits = JointLimits.ur5e_pair(options.velocity_scale)
        self._arm_options: dict[tuple[int, bytes, float, bytes], list[_ArmOption] | _Fail] = {}

    # -- stage 1: deployability, all pairs at once -----------------------------------
    def deployability(self, candidates: GraspCandidates) -> PairChecks:
        """The vectorised filter (`planning.deployability`) on every pair of `candidates`."""
        return deployable_pairs(candidates, self.config, self.object_points, self.options)

    # -- stage 2-3: IK options per arm -------------------------------------------------
    def arm_options(self, arm: int, grasp: Grasp, q0: np.ndarray) -> list[_ArmOption] | _Fail:
        """`_solve_arm_options`, once per arm, grasp and start: the ranking repeats a grasp in
        several pairs, and its options keep their approach once solved."""
        key = (arm, grasp.pose.tobytes(), grasp.width, np.asarray(q0, float).tobytes())
        if key not in self._arm_options:
            self._arm_options[key] = self._solve_arm_options(arm, grasp, q0)
        return self._arm_options[key]

    def _solve_arm_options(self, arm: int, grasp: Grasp, q0: np.ndarray) -> list[_ArmOption] | _Fail:
        """IK solutions (nearest q0 (6,) first) reaching both the pre-grasp and the grasp on one branch.

        A parallel-jaw grasp turned 180 deg about its approach axis is the same grasp, so
        both versions are solved (this often saves half a turn of the last wrist joint).
        Options whose grasp or pre-grasp puts this arm into the table, the object or
        itself are dropped (one batched check); up to `ik_branches_per_arm` of the rest
        are returned, or, when none is left, why.
        """
        o = self.options
        name = ARMS[arm]
        turns, pre_grasps = turns_and_pregrasps(grasp.pose[None], o.pregrasp_offset)
        poses, pres = turns[0], pre_grasps[0]  # (2, 4, 4) each: as given, half a turn
        T_base = self.T_base_world[arm] @ np.concatenate([poses, pres]) @ ik.T_GRASP_FLANGE
        sols = ik.solve_batch(T_base, q6_default=np.full(4, q0[5]))
        if not sols.valid[:2].any():
            return _Fail(PlanStage.IK, RejectionCode.NO_IK, f"{name} grasp: no IK solution within the joint limits")
        if not sols.valid[2:].any():
            return _Fail(PlanStage.IK, RejectionCode.NO_IK, f"{name} pre-grasp: no IK solution within the joint limits")
        found: list[_ArmOption] = []
        for v in range(2):
            branches = np.flatnonzero(sols.valid[v] & sols.valid[2 + v])
            q_pre = ik.nearest_duplicate(sols.q[2 + v, branches], q0)
            for qp, b in zip(q_pre, branches):
                q_grasp = ik.nearest_duplicate(sols.q[v, b], qp)
                found.append(_ArmOption(float(np.abs(qp - q0).sum()), arm, qp, q_grasp, poses[v], pres[v]))
        if not found:
            return _Fail(PlanStage.IK, RejectionCode.NO_COMMON_BRANCH, f"{name} grasp and pre-grasp share no IK branch")
        found.sort(key=lambda f: f.cost)
        # This arm alone against the table, the object and itself, all options at once.
        q12 = np.zeros((len(found), 12))
        q12[:, 6 * arm : 6 * arm + 6] = [f.q_grasp for f in found]
        w = np.full(2, grasp.width)
        at_grasp = self.world.check_batch(q12, w, FINGERS_ON_OBJECT, arms=(name,))
        q12[:, 6 * arm : 6 * arm + 6] = [f.q_pre for f in found]
        w = np.full(2, open_width(grasp, o))
        at_pre = self.world.check_batch(q12, w, NOTHING_ALLOWED, arms=(name,))
        free = [f for f, g, p in zip(found, at_grasp, at_pre) if not g.collides and not p.collides]
        if not free:  # the nearest option's reason
            if at_grasp[0].collides:
                return _Fail.collision(PlanStage.GRASP, at_grasp[0], f"{name} arm at the grasp")
            return _Fail.collision(PlanStage.PREGRASP, at_pre[0], f"{name} arm at the pre-grasp")
        return free[: o.ik_branches_per_arm]

    def approach_knots(self, option: _ArmOption) -> np.ndarray:
        """Joint knots (K, 6) of one arm's straight approach, pre-grasp to grasp; raises its
        `CartesianError` if it has none. Both are cached: an option meets every option of
        the other arm."""
        if option.knots is None and option.approach_error is None:
            targets = line_targets(
                np.stack([option.T_pre] * 2),
                np.stack([option.T_grasp[:3, 3] - option.T_pre[:3, 3]] * 2),
                self.options.cartesian_step,
            )[:, 0]
            try:
                option.knots = self.cartesian.solve_arm(option.arm, targets, option.q_pre)
            except CartesianError as error:
                option.approach_error = error
        if option.approach_error is not None:
            raise option.approach_error
        return cast(np.ndarray, option.knots)

    # -- stage 4-5: the candidate ---------------------------------------------------------
    def screen(self, candidates: GraspCandidates, index: int, checks: PairChecks,
               q_start: np.ndarray) -> Iterator[_Candidate | Rejection]:  # fmt: skip
        """Both assignments of pair `index` through stages 1-5: yields a candidate or a rejection each.

        The assignment the filter prefers (`checks.assignment`) is tried first.
        """
        first = int(checks.assignment[index])
        pair = None
        for a in (first, 1 - first):
            if checks.assignment_codes[index, a] != RejectionCode.OK:
                yield rejection(checks, index, a, self.options)
                continue
            pair = candidates.pair(index) if pair is None else pair
            outcome = self.screen_assignment(index, pair, a, q_start)
            yield Rejection(index, a, *outcome) if isinstance(outcome, _Fail) else outcome

    def screen_assignment(self, index: int, pair: BimanualGrasp, assignment: int,
                          q_start: np.ndarray) -> _Candidate | _Fail:  # fmt: skip
        """Stages 2-5 of one pair with the left arm taking grasp `assignment`."""
        grasps = (pair.first, pair.second) if assignment == 0 else (pair.second, pair.first)
        arm_opts = []
        for a in range(2):
            opts = self.arm_options(a, grasps[a], q_start[6 * a : 6 * a + 6])
            if isinstance(opts, _Fail):
                return opts
            arm_opts.append(opts)
        open_w = np.array([open_width(g, self.options) for g in grasps])
        grasp_w = np.array([g.width for g in grasps])
        combos = sorted(((x, y) for x in arm_opts[0] for y in arm_opts[1]), key=lambda xy: xy[0].cost + xy[1].cost)
        first_fail = None
        for left, right in combos:
            if first_fail is not None and (left.approach_error or right.approach_error):
                continue  # it would fail on that approach at the latest; the first failure is kept
            outcome = self._candidate_reason(left, right, open_w, grasp_w)
            if not isinstance(outcome, _Fail):
                q_pre, approach, lift = outcome
                return _Candidate(index, pair, assignment, grasps, q_pre, approach, lift, open_w, grasp_w)
            first_fail = first_fail or outcome
        return cast(_Fail, first_fail)  # arm_options returned at least one option per arm

    def _candidate_reason(
        self, left: _ArmOption, right: _ArmOption, open_w: np.ndarray, grasp_w: np.ndarray
    ) -> _Fail | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stages 4-5 for one IK option per arm, cheapest first.

        Returns why it fails, or (q_pre (12,), approach knots (K, 12), lift knots (K', 12)).
        """
        report = self.world.check(
            np.concatenate([left.q_grasp, right.q_grasp]), grasp_w, FINGERS_ON_OBJECT, first_only=True
        )
        if report.collides:
            return _Fail.collision(PlanStage.GRASP, report, "at the grasp")
        q_pre = np.concatenate([left.q_pre, right.q_pre])
        report = self.world.check(q_pre, open_w, NOTHING_ALLOWED, first_only=True)
        if report.collides:
            return _Fail.collision(PlanStage.PREGRASP, report, "at the pre-grasp")
        try:
            approach = np.concatenate([self.approach_knots(left), self.approach_knots(right)], axis=1)
        except CartesianError as error:
            return _Fail(PlanStage.APPROACH, RejectionCode.LINE_INFEASIBLE, f"approach line infeasible: {error}")
        hit = self.world.first_collision(
            densify(approach, self.options.max_tcp_step), open_w, FINGERS_ON_OBJECT, exact_order=False
        )
        if hit is not None:
            return _Fail.collision(PlanStage.APPROACH, hit[1], "on the approach")
        try:
            lift = self._lift(approach[-1], (left.T_grasp, right.T_grasp))
        except CartesianError as error:
            return _Fail(PlanStage.LIFT, RejectionCode.LINE_INFEASIBLE, f"lift infeasible: {error}")
        fail = self._lift_fail(lift, grasp_w)
        return fail or (q_pre, approach, lift)

    def _lift(self, q_grasp: np.ndarray, T_world_grasp: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Joint knots of the first straight lift the arms follow (`lift_displacements`);
        raises the first one's `CartesianError` if none works."""
        first: CartesianError | None = None
        grasps = np.stack(T_world_grasp)
        for lift in lift_displacements(self.options, grasps, self.T_world_base):
            targets = line_targets(grasps, np.stack([lift, lift]), self.options.cartesian_step)
            try:
                return self.lift_solver.solve(targets, q_grasp).q
            except CartesianError as error:
                first = first or error
        raise cast(CartesianError, first)

    def raised(self, q12: np.ndarray, height: float) -> np.ndarray | None:
        """q12 with both grippers `height` [m] higher, same orientation, nearest IK; None if unreachable."""
        T = cartesian_grasp_poses(self.T_world_base, q12)
        T[:, 2, 3] += height
        T_base = self.T_base_world @ T @ ik.T_GRASP_FLANGE  # (2, 4, 4)
        q_ref = np.asarray(q12, float).reshape(2, 6)
        sols = ik.solve_batch(T_base, q6_default=q_ref[:, 5])
        out = np.empty((2, 6))
        for a in range(2):
            if not sols.valid[a].any():
                return None
            cand = ik.nearest_duplicate(sols.q[a][sols.valid[a]], q_ref[a])
            out[a] = cand[np.argmin(np.abs(cand - q_ref[a]).sum(axis=1))]
        return out.reshape(12)

    def via_routes(self, q_from: np.ndarray, q_pre: np.ndarray) -> tuple[np.ndarray, ...]:
        """Routes (m, 12) from q_from to the pre-grasp to try before OMPL.

        Through the pre-grasp raised clear of the object's top (or 0.15 / 0.30 m); first
        turning each arm's shoulder pan to its goal angle with the rest of the arm as it
        starts (a tucked arm turns in place); first setting the wrists (so a wrist that
        must swing far does so away from the object and the other arm).
        """
        tcp_z = self.world.tcp_positions(q_pre[None])[0, :, 2].max()
        heights = [0.15, 0.30]
        if len(self.world.object_centres):
            clear = float(self.world.object_centres[:, 2].max()) + 0.20 - tcp_z
            if clear > 0.15:
                heights.insert(0, clear)
        above = [q for h in heights if (q := self.raised(q_pre, h)) is not None]
        q_from = np.asarray(q_from, float)
        turned = q_from.copy()
        turned[[0, 6]] = q_pre[[0, 6]]
        wrists_first = q_from.copy()  # set the wrists while the arm is where it starts
        wrists_first[[3, 4, 5, 9, 10, 11]] = q_pre[[3, 4, 5, 9, 10, 11]]
        routes = [np.stack([a]) for a in above[:2]]
        routes += [np.stack([turned, a]) for a in above]
        routes += [np.stack([turned]), np.stack([wrists_first])]
        routes += [np.stack([wrists_first, a]) for a in above[:1]]
        return tuple(routes)

    def _lift_fail(self, lift: np.ndarray, grasp_w: np.ndarray) -> _Fail | None:
        dense = densify(lift, self.options.max_tcp_step)
        offsets = self.object_offsets(dense, lift[0])
        hit = self.world.first_collision(dense, grasp_w, FINGERS_ON_OBJECT, offsets, exact_order=False)
        if hit is not None:
            return _Fail.collision(PlanStage.LIFT, hit[1], "during the lift")
        return None

    def object_offsets(self, Q: np.ndarray, q_grasp: np.ndarray) -> np.ndarray:
        """Translation (B, 3) [m] of the held object at Q (B, 12): the TCPs' mean displacement."""
        tcp = self.world.tcp_positions(Q).mean(axis=1)
        return tcp - self.world.tcp_positions(q_grasp[None]).mean(axis=1)

    # -- stage 6 and assembly ------------------------------------------------------------
    def build_plan(
        self, c: _Candidate, q_start: np.ndarray, timings: dict[str, float], deadline: float | None = None
    ) -> PickLiftPlan:
        """Transits (OMPL), timing (Ruckig) and the assembled plan of a screened candidate.

        Raises `_StageError` when a transit cannot be planned.
        """
        o = self.options
        t0 = time.perf_counter()
        try:
            transit = self.motion.plan(
                q_start,
                c.q_pre,
                c.open_widths,
                NOTHING_ALLOWED,
                "both",
                o.planning_time,
                o.seed,
                via=self.via_routes(q_start, c.q_pre),
                deadline=deadline,
            )
        except MotionPlanningError as error:
            raise _StageError(_transit_fail(PlanStage.TRANSIT, error)) from None
        home = None
        if o.plan_home:
            try:
                routes = tuple(r[::-1] for r in self.via_routes(q_start, c.q_pre))
                home = self.motion.plan(
                    c.q_pre,
                    q_start,
                    c.open_widths,
                    NOTHING_ALLOWED,
                    "both",
                    o.planning_time,
                    o.seed + 1,
                    via=routes,
                    deadline=deadline,
                )
            except MotionPlanningError as error:
                raise _StageError(_transit_fail(PlanStage.HOME_TRANSIT, error)) from None
        timings["motion"] = timings.get("motion", 0.0) + time.perf_counter() - t0

        t0 = time.perf_counter()
        rate = o.sample_rate
        lim = self.limits
        close_time = float(np.max(c.open_widths - c.grasp_widths)) / o.gripper_speed + 0.25
        pieces: list[tuple[str, TimedPath]] = [
            ("approach_transit", time_linear_path(transit.waypoints, lim, rate)),
            ("approach", time_curved_path(c.approach, lim, rate)),
            ("close", hold(c.approach[-1], close_time, rate)),
            ("lift", time_curved_path(c.lift, lim, rate)),
            ("hold", hold(c.lift[-1], o.hold_time, rate)),
            ("set_down", time_curved_path(c.lift[::-1], lim, rate)),
            ("open", hold(c.lift[0], close_time, rate)),
            ("retreat", time_curved_path(c.approach[::-1], lim, rate)),
        ]
        if home is not None:
            pieces.append(("home", time_linear_path(home.waypoints, lim, rate)))
        segments, offset = [], 0.0
        for name, piece in pieces:
            segments.append(Segment(name, offset, offset + piece.duration))
            offset += piece.duration
        traj = concatenate([p for _, p in pieces])
        widths = np.repeat(c.open_widths[None], len(traj.t), axis=0)
        t_close, t_open = segments[2].t0, segments[6].t1
        held = (traj.t >= t_close - 1e-9) & (traj.t <= t_open + 1e-9)
        widths[held] = c.grasp_widths
        commands = []
        for a, arm in enumerate(ARMS):
            commands.append(GripperCommand(0.0, arm, "open", float(c.open_widths[a]), o.grip_force))
        for a, arm in enumerate(ARMS):
            commands.append(
                GripperCommand(t_close, arm, "close", float(max(c.grasp_widths[a] - 0.02, 0.0)), o.grip_force)
            )
        for a, arm in enumerate(ARMS):
            commands.append(GripperCommand(segments[6].t0, arm, "open", float(c.open_widths[a]), o.grip_force))
        commands.sort(key=lambda cmd: cmd.t)
        timings["timing"] = time.perf_counter() - t0
        self.transit_methods = (transit.method, home.method if home is not None else "")
        return PickLiftPlan(
            t=traj.t,
            q=traj.q,
            qd=traj.qd,
            qdd=traj.qdd,
            segments=tuple(segments),
            gripper_commands=tuple(commands),
            pair=c.pair,
            pair_index=c.index,
            assignment={"left": GRASP_NAMES[c.assignment], "right": GRASP_NAMES[1 - c.assignment]},
            widths=widths,
            timings=timings,
        )


def _transit_fail(stage: PlanStage, error: MotionPlanningError) -> _Fail:
    """A failed transit: a collision code when an end of it is in collision, else no path."""
    report = error.report
    code = collision_code(report.pairs) if report is not None and report.collides else RejectionCode.NO_PATH
    return _Fail(stage, code, str(error))


def plan_pick_lift(
    cell: CellModel | CellConfig,
    candidates: GraspCandidates,
    object_points: np.ndarray | None,
    q_start: np.ndarray,
    options: PlannerOptions = PlannerOptions(),
) -> PickLiftPlan:
    """The first feasible pair's validated pick-lift plan.

    Args:
        cell: the `robots.CellModel` (or its `CellConfig`).
        candidates: bimanual grasps in the world frame, best first (`GraspCandidates`).
        object_points: (N, 3) object cloud [m], world frame (None: no object geometry).
        q_start: (12,) current joints [rad], left then right; the plan returns here.
        options: planner settings.
    Returns:
        the plan; `plan.rejected` holds the rejections of the better-ranked pairs,
        `plan.timings` the stage times [s] ("first_feasible_pair", "total", ...).
    Raises:
        NoFeasiblePairError: no pair works; `.rejections` says why, per pair and assignment.
        PlanningError: bad input (no candidates, malformed q_start or cloud).
    """
    t_begin = time.perf_counter()
    if not isinstance(candidates, GraspCandidates):
        raise PlanningError(
            f"plan_pick_lift takes grasping.GraspCandidates, got {type(candidates).__name__} "
            "(a list of BimanualGrasp: GraspCandidates.from_pairs(pairs))"
        )
    q_start = check_start(q_start)
    object_points = check_cloud(object_points)
    if len(candidates) == 0:
        raise PlanningError("no bimanual grasp pairs to plan for (the candidates are empty)")
    candidates = candidates.top(options.max_pairs)
    timings: dict[str, float] = {}
    search = PickLiftSearch(cell, object_points, options)
    timings["setup"] = time.perf_counter() - t_begin
    start_report = search.world.check(q_start, np.full(2, gripper.MAX_OPENING), NOTHING_ALLOWED, first_only=True)
    if start_report.collides:
        raise PlanningError(f"the start configuration is in collision: {start_report.reason()}")
    t0 = time.perf_counter()
    checks = search.deployability(candidates)
    timings["deployability"] = time.perf_counter() - t0
    rejections: list[Rejection] = []
    deadline = t_begin + options.time_budget
    for index in range(len(candidates)):
        if time.perf_counter() > deadline:
            rejections.append(Rejection(index, None, PlanStage.SEARCH, RejectionCode.OUT_OF_TIME,
                                        f"stopped here: the time budget of {options.time_budget:.1f} s is used up"))  # fmt: skip
            break
        t_pair = time.perf_counter()
        for item in search.screen(candidates, index, checks, q_start):
            if isinstance(item, Rejection):
                rejections.append(item)
                continue
            timings["screen"] = timings.get("screen", 0.0) + time.perf_counter() - t_pair
            timings.setdefault("first_feasible_pair", time.perf_counter() - t_begin)
            try:
                plan = search.build_plan(item, q_start, timings, deadline)
            except _StageError as error:
                rejections.append(Rejection(index, item.assignment, *error.fail))
                t_pair = time.perf_counter()
                continue
            t0 = time.perf_counter()
            try:  # a transit OMPL found can still fail once timed: the pair is turned down, the search goes on
                validate_plan(cell, plan, object_points, options, world=search.world)
            except PlanValidationError as error:
                rejections.append(Rejection(index, item.assignment, PlanStage.VALIDATION, error.code, str(error)))
                t_pair = time.perf_counter()
                continue
            finally:
                timings["validation"] = timings.get("validation", 0.0) + time.perf_counter() - t0
            timings["total"] = time.perf_counter() - t_begin
            return replace(
                plan,
                rejected=tuple(rejections),
                timings=timings,
                origin=int(cast(np.ndarray, candidates.origin)[index]),
            )  # set by __post_init__
        timings["screen"] = timings.get("screen", 0.0) + time.perf_counter() - t_pair
    raise NoFeasiblePairError(
        f"none of the {len(candidates)} bimanual pairs can be executed; first reasons: "
        f"{[str(r) for r in rejections[:3]]}",
        rejections,
    )
