"""The first feasible bimanual pair, best first, and its complete pick-lift plan.

For each pair (best first) and each assignment of its grasps to the arms, the tests run
from the cheapest to the dearest and the first failure rejects the candidate with its
reason:

1. geometry: a grasp approaching from below (approach z up), a grasp, TCP or pre-grasp
   below the table top, a tool flange beyond the arm's reach from its shoulder;
2. IK for the grasp and the pre-grasp (closed form, all branches, both grasp versions
   turned 180 deg about the approach), kept where both lie on one branch;
3. collision at the grasp (fingers may touch the object) and at the pre-grasp (nothing
   may), gripper-gripper and arm-arm included, for the nearest few IK options per arm;
4. the straight approach from pre-grasp to grasp on that branch (continuity), densely
   free of collision with both arms moving together;
5. the coordinated lift (both grasps straight up together, the object carried along)
   on its branches and free of collision;
6. collision-free transits start -> pre-grasp and pre-grasp -> start (direct, via
   routes, one arm at a time, then OMPL).

The first candidate through all of them is timed (Ruckig), assembled into a
`PickLiftPlan` and validated. When none passes, `NoFeasiblePairError` lists the reason
of each pair.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from grasping.grasp import BimanualGrasp, Grasp
from planning import ik
from planning.cartesian import AnalyticCartesianSolver, CartesianError, MinkCartesianSolver, line_targets
from planning.cartesian import grasp_poses as cartesian_grasp_poses
from planning.collision_world import FINGERS_ON_OBJECT, NOTHING_ALLOWED, CollisionWorld
from planning.errors import NoFeasiblePairError, PlanningError
from planning.motion_planner import JointSpacePlanner, MotionPlanningError, densify
from planning.pick_lift_plan import GripperCommand, PickLiftPlan, Segment
from planning.planner_options import PlannerOptions
from planning.timing import TimedPath, concatenate, hold, time_curved_path, time_linear_path
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.cell_config import CellConfig
from robots.joint_limits import JointLimits

ARMS = ("left", "right")
ASSIGNMENTS = (("first", "second"), ("second", "first"))  # (left takes, right takes)
MAX_APPROACH_UP = 0.5  # approach z component above which a grasp comes from below
FLIP_Z = np.diag([-1.0, -1.0, 1.0, 1.0])  # a half turn about the grasp's approach axis


def cell_config_of(cell) -> CellConfig:
    """The `CellConfig` of a `CellModel` (or a `CellConfig` itself)."""
    if isinstance(cell, CellConfig):
        return cell
    config = getattr(cell, "config", None)
    if not isinstance(config, CellConfig):
        raise PlanningError(f"expected a robots CellModel or CellConfig, got {type(cell).__name__}")
    return config


def check_start(q_start: np.ndarray) -> np.ndarray:
    """q_start as a (12,) float array within the joint limits, else `PlanningError`."""
    q = np.asarray(q_start, dtype=np.float64)
    if q.shape != (12,) or not np.all(np.isfinite(q)):
        raise PlanningError(f"q_start must be a finite (12,) vector [rad] (left then right), got shape {q.shape}")
    lo, hi = np.tile(ur5e.Q_MIN, 2), np.tile(ur5e.Q_MAX, 2)
    bad = np.flatnonzero((q < lo) | (q > hi))
    if len(bad):
        raise PlanningError(f"q_start joint {int(bad[0])} = {q[bad[0]]:.3f} rad is outside [{lo[bad[0]]:.3f}, {hi[bad[0]]:.3f}]")
    return q


def check_cloud(points: np.ndarray | None) -> np.ndarray | None:
    """The object cloud as a finite (N, 3) float array with N >= 1 (None stays None), else `PlanningError`."""
    if points is None:
        return None
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise PlanningError(f"the object cloud must be a non-empty (N, 3) array [m], got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(points), axis=1)))
        raise PlanningError(f"the object cloud has {bad} non-finite points; pass finite points [m] (or None for no object)")
    return points


def open_width(grasp: Grasp, margin: float) -> float:
    """The opening [m] held while approaching `grasp`: its width plus a margin, within the stroke."""
    return float(min(grasp.width + margin, gripper.MAX_OPENING))


def pregrasp_pose(grasp: Grasp, offset: float) -> np.ndarray:
    """T_world_pregrasp: the grasp pose moved `offset` [m] back along its approach axis."""
    T = grasp.pose.copy()
    T[:3, 3] -= offset * grasp.approach
    return T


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


@dataclass
class _Candidate:
    """Everything a candidate has passed so far."""

    index: int
    pair: BimanualGrasp
    assignment: dict[str, str]
    grasps: tuple[Grasp, Grasp]  # (left's, right's)
    q_pre: np.ndarray  # (12,)
    approach: np.ndarray  # (K, 12) knots pre-grasp -> grasp
    lift: np.ndarray  # (K, 12) knots grasp -> lifted
    open_widths: np.ndarray  # (2,)
    grasp_widths: np.ndarray  # (2,)


class PickLiftSearch:
    """The search over ranked pairs, with the collision world built once per object."""

    def __init__(self, cell, object_points: np.ndarray | None, options: PlannerOptions = PlannerOptions()):
        self.config = cell_config_of(cell)
        self.options = options
        self.world = CollisionWorld(self.config, object_points, options.voxel_size)
        self.T_world_base = np.stack([self.config.arm(a).T_world_base for a in ARMS])
        self.T_base_world = np.linalg.inv(self.T_world_base)
        self.shoulders = (self.T_world_base @ np.array([0.0, 0.0, ur5e.DH_D[0], 1.0]))[:, :3]
        self.cartesian = AnalyticCartesianSolver(self.T_world_base)
        self.lift_solver = self.cartesian
        if options.cartesian_solver == "mink":
            if not hasattr(cell, "mjcf"):
                raise PlanningError("cartesian_solver='mink' needs the CellModel (its MJCF), not only a CellConfig")
            self.lift_solver = MinkCartesianSolver(cell.mjcf())
        self.motion = JointSpacePlanner(self.world, options.planner, options.max_tcp_step)
        self.limits = JointLimits.ur5e_pair(options.velocity_scale)

    # -- stage 1: geometry ---------------------------------------------------------------
    def geometry_reason(self, grasp: Grasp, arm: int) -> str | None:
        """Why `grasp` is impossible for `arm` (0 left, 1 right) at a glance, or None."""
        o = self.options
        name = ARMS[arm]
        if grasp.approach[2] > MAX_APPROACH_UP:
            return f"{name} grasp approaches from below (approach z = {grasp.approach[2]:.2f})"
        tcp_z = grasp.center[2]
        if min(grasp.position[2], tcp_z) < o.table_clearance:
            return f"{name} grasp is below the table top (z = {min(grasp.position[2], tcp_z):.3f} m)"
        if pregrasp_pose(grasp, o.pregrasp_offset)[2, 3] < o.table_clearance:
            return f"{name} pre-grasp is below the table top"
        flange = grasp.position - gripper.FLANGE_TO_BASE * grasp.approach
        reach = float(np.linalg.norm(flange - self.shoulders[arm]))
        if reach > o.shoulder_reach:
            return f"{name} grasp out of reach ({reach:.2f} m from the shoulder > {o.shoulder_reach} m)"
        return None

    # -- stage 2-3: IK options per arm -------------------------------------------------
    def arm_options(self, arm: int, grasp: Grasp, q0: np.ndarray) -> tuple[list[_ArmOption], str]:
        """IK solutions (nearest q0 (6,) first) reaching both the pre-grasp and the grasp on one branch.

        A parallel-jaw grasp turned 180 deg about its approach axis is the same grasp, so
        both versions are solved (this often saves half a turn of the last wrist joint).
        Options whose grasp or pre-grasp puts this arm into the table, the object or
        itself are dropped (one batched check); up to `ik_branches_per_arm` of the rest
        are returned, or, when none is left, the reason.
        """
        o = self.options
        name = ARMS[arm]
        poses = np.stack([grasp.pose, grasp.pose @ FLIP_Z])  # (2, 4, 4)
        pres = poses.copy()
        pres[:, :3, 3] -= o.pregrasp_offset * grasp.approach
        T_base = self.T_base_world[arm] @ np.concatenate([poses, pres]) @ ik.T_GRASP_FLANGE
        sols = ik.solve_batch(T_base, q6_default=np.full(4, q0[5]))
        if not sols.valid[:2].any():
            return [], f"{name} grasp unreachable (no IK solution within the joint limits)"
        if not sols.valid[2:].any():
            return [], f"{name} pre-grasp unreachable (no IK solution within the joint limits)"
        found: list[_ArmOption] = []
        for v in range(2):
            branches = np.flatnonzero(sols.valid[v] & sols.valid[2 + v])
            q_pre = ik.nearest_duplicate(sols.q[2 + v, branches], q0)
            for qp, b in zip(q_pre, branches):
                q_grasp = ik.nearest_duplicate(sols.q[v, b], qp)
                found.append(_ArmOption(float(np.abs(qp - q0).sum()), arm, qp, q_grasp, poses[v], pres[v]))
        if not found:
            return [], f"{name} grasp and pre-grasp share no IK branch"
        found.sort(key=lambda f: f.cost)
        # This arm alone against the table, the object and itself, all options at once.
        q12 = np.zeros((len(found), 12))
        q12[:, 6 * arm : 6 * arm + 6] = [f.q_grasp for f in found]
        w = np.full(2, grasp.width)
        at_grasp = self.world.check_batch(q12, w, FINGERS_ON_OBJECT, arms=(name,))
        q12[:, 6 * arm : 6 * arm + 6] = [f.q_pre for f in found]
        w = np.full(2, open_width(grasp, o.open_margin))
        at_pre = self.world.check_batch(q12, w, NOTHING_ALLOWED, arms=(name,))
        free = [f for f, g, p in zip(found, at_grasp, at_pre) if not g.collides and not p.collides]
        if not free:
            k = 0
            if at_grasp[k].collides:
                return [], f"at the grasp: {at_grasp[k].reason()}"
            return [], f"at the pre-grasp: {at_pre[k].reason()}"
        return free[: o.ik_branches_per_arm], ""

    def approach_knots(self, option: "_ArmOption") -> np.ndarray:
        """Joint knots (K, 6) of one arm's straight approach, pre-grasp to grasp (cached)."""
        if option.knots is None:
            o = self.options
            targets = line_targets(np.stack([option.T_pre] * 2),
                                   np.stack([option.T_grasp[:3, 3] - option.T_pre[:3, 3]] * 2), o.cartesian_step)[:, 0]
            option.knots = self.cartesian.solve_arm(option.arm, targets, option.q_pre)
        return option.knots

    # -- stage 4-5: the candidate ---------------------------------------------------------
    def screen(self, index: int, pair: BimanualGrasp, q_start: np.ndarray) -> Iterator[_Candidate | str]:
        """Both assignments of one pair through stages 1-5: yields a candidate or a reason each."""
        o = self.options
        order = list(ASSIGNMENTS)
        # Try first the assignment that keeps each arm on its own side (left arm at +y).
        if pair.first.position[1] < pair.second.position[1]:
            order.reverse()
        for left_takes, right_takes in order:
            tag = f"pair {index} (left={left_takes})"
            grasps = (getattr(pair, left_takes), getattr(pair, right_takes))
            why = next((r for a in range(2) if (r := self.geometry_reason(grasps[a], a))), None)
            if why:
                yield f"{tag}: {why}"
                continue
            arm_opts = []
            for a in range(2):
                opts, why = self.arm_options(a, grasps[a], q_start[6 * a : 6 * a + 6])
                if not opts:
                    break
                arm_opts.append(opts)
            if len(arm_opts) < 2:
                yield f"{tag}: {why}"
                continue
            open_w = np.array([open_width(g, o.open_margin) for g in grasps])
            grasp_w = np.array([g.width for g in grasps])
            combos = sorted(((x, y) for x in arm_opts[0] for y in arm_opts[1]), key=lambda xy: xy[0].cost + xy[1].cost)
            first_why = ""
            for left, right in combos:
                why = self._candidate_reason(left, right, open_w, grasp_w)
                if not isinstance(why, str):
                    q_pre, approach, lift = why
                    yield _Candidate(index, pair, {"left": left_takes, "right": right_takes}, grasps,
                                     q_pre, approach, lift, open_w, grasp_w)
                    break
                first_why = first_why or why
            else:
                yield f"{tag}: {first_why}"

    def _candidate_reason(self, left: "_ArmOption", right: "_ArmOption", open_w: np.ndarray,
                          grasp_w: np.ndarray) -> str | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stages 4-5 for one IK option per arm, cheapest first.

        Returns the reason it fails, or (q_pre (12,), approach knots (K, 12), lift knots (K', 12)).
        """
        report = self.world.check(np.concatenate([left.q_grasp, right.q_grasp]), grasp_w, FINGERS_ON_OBJECT, first_only=True)
        if report.collides:
            return f"at the grasp: {report.reason()}"
        q_pre = np.concatenate([left.q_pre, right.q_pre])
        report = self.world.check(q_pre, open_w, NOTHING_ALLOWED, first_only=True)
        if report.collides:
            return f"at the pre-grasp: {report.reason()}"
        try:
            approach = np.concatenate([self.approach_knots(left), self.approach_knots(right)], axis=1)
        except CartesianError as error:
            return f"approach line infeasible: {error}"
        hit = self.world.first_collision(densify(approach, self.options.max_tcp_step), open_w, FINGERS_ON_OBJECT,
                                         exact_order=False)
        if hit is not None:
            return f"on the approach: {hit[1].reason()}"
        try:
            lift = self._lift(approach[-1], (left.T_grasp, right.T_grasp))
        except CartesianError as error:
            return f"lift infeasible: {error}"
        why = self._lift_reason(lift, grasp_w)
        return why or (q_pre, approach, lift)

    def _lift(self, q_grasp: np.ndarray, T_world_grasp: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        up = np.array([0.0, 0.0, self.options.lift_height])
        targets = line_targets(np.stack(T_world_grasp), np.stack([up, up]), self.options.cartesian_step)
        return self.lift_solver.solve(targets, q_grasp).q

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

    def _lift_reason(self, lift: np.ndarray, grasp_w: np.ndarray) -> str:
        dense = densify(lift, self.options.max_tcp_step)
        offsets = self.object_offsets(dense, lift[0])
        hit = self.world.first_collision(dense, grasp_w, FINGERS_ON_OBJECT, offsets, exact_order=False)
        if hit is not None:
            return f"during the lift: {hit[1].reason()}"
        return ""

    def object_offsets(self, Q: np.ndarray, q_grasp: np.ndarray) -> np.ndarray:
        """Translation (B, 3) [m] of the held object at Q (B, 12): the TCPs' mean displacement."""
        tcp = self.world.tcp_positions(Q).mean(axis=1)
        return tcp - self.world.tcp_positions(q_grasp[None]).mean(axis=1)

    # -- stage 6 and assembly ------------------------------------------------------------
    def build_plan(self, c: _Candidate, q_start: np.ndarray, timings: dict[str, float],
                   deadline: float | None = None) -> PickLiftPlan:
        """Transits (OMPL), timing (Ruckig) and the assembled plan of a screened candidate."""
        o = self.options
        t0 = time.perf_counter()
        try:
            transit = self.motion.plan(q_start, c.q_pre, c.open_widths, NOTHING_ALLOWED, "both",
                                       o.planning_time, o.seed, via=self.via_routes(q_start, c.q_pre),
                                       deadline=deadline)
        except MotionPlanningError as error:
            raise MotionPlanningError(f"approach transit: {error}", error.report) from None
        home = None
        if o.plan_home:
            try:
                routes = tuple(r[::-1] for r in self.via_routes(q_start, c.q_pre))
                home = self.motion.plan(c.q_pre, q_start, c.open_widths, NOTHING_ALLOWED, "both",
                                        o.planning_time, o.seed + 1, via=routes, deadline=deadline)
            except MotionPlanningError as error:
                raise MotionPlanningError(f"home transit: {error}", error.report) from None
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
            commands.append(GripperCommand(t_close, arm, "close", float(max(c.grasp_widths[a] - 0.02, 0.0)), o.grip_force))
        for a, arm in enumerate(ARMS):
            commands.append(GripperCommand(segments[6].t0, arm, "open", float(c.open_widths[a]), o.grip_force))
        commands.sort(key=lambda cmd: cmd.t)
        timings["timing"] = time.perf_counter() - t0
        self.transit_methods = (transit.method, home.method if home is not None else "")
        return PickLiftPlan(
            t=traj.t, q=traj.q, qd=traj.qd, qdd=traj.qdd, segments=tuple(segments),
            gripper_commands=tuple(commands), pair=c.pair, pair_index=c.index, assignment=dict(c.assignment),
            widths=widths, rejected=[], timings=timings,
        )


def plan_pick_lift(
    cell,
    pairs: list[BimanualGrasp],
    object_points: np.ndarray | None,
    q_start: np.ndarray,
    options: PlannerOptions = PlannerOptions(),
) -> PickLiftPlan:
    """The first feasible pair's validated pick-lift plan.

    Args:
        cell: the `robots.CellModel` (or its `CellConfig`).
        pairs: bimanual grasps in the world frame, best first.
        object_points: (N, 3) object cloud [m], world frame (None: no object geometry).
        q_start: (12,) current joints [rad], left then right; the plan returns here.
        options: planner settings.
    Returns:
        the plan; `plan.rejected` holds the reasons of the better-ranked pairs that failed,
        `plan.timings` the stage times [s] ("first_feasible_pair", "total", ...).
    Raises:
        NoFeasiblePairError: no pair works; `.reasons` says why, per pair and assignment.
        PlanningError: bad input (empty pair list, malformed q_start).
    """
    from planning.validation import validate_plan

    t_begin = time.perf_counter()
    q_start = check_start(q_start)
    object_points = check_cloud(object_points)
    pairs = list(pairs)
    if not pairs:
        raise PlanningError("no bimanual grasp pairs to plan for (the list is empty)")
    if options.max_pairs is not None:
        pairs = pairs[: options.max_pairs]
    timings: dict[str, float] = {}
    search = PickLiftSearch(cell, object_points, options)
    timings["setup"] = time.perf_counter() - t_begin
    reasons: list[str] = []
    start_report = search.world.check(q_start, np.full(2, gripper.MAX_OPENING), NOTHING_ALLOWED, first_only=True)
    if start_report.collides:
        raise PlanningError(f"the start configuration is in collision: {start_report.reason()}")
    deadline = t_begin + options.time_budget
    for index, pair in enumerate(pairs):
        if time.perf_counter() > deadline:
            reasons.append(f"stopped before pair {index}: the time budget of {options.time_budget:.1f} s is used up")
            break
        t_pair = time.perf_counter()
        for item in search.screen(index, pair, q_start):
            if isinstance(item, str):
                reasons.append(item)
                continue
            timings["screen"] = timings.get("screen", 0.0) + time.perf_counter() - t_pair
            timings.setdefault("first_feasible_pair", time.perf_counter() - t_begin)
            tag = f"pair {index} (left={item.assignment['left']})"
            try:
                plan = search.build_plan(item, q_start, timings, deadline)
            except MotionPlanningError as error:
                reasons.append(f"{tag}: {error}")
                t_pair = time.perf_counter()
                continue
            t0 = time.perf_counter()
            validate_plan(cell, plan, object_points, options, world=search.world)
            timings["validation"] = time.perf_counter() - t0
            timings["total"] = time.perf_counter() - t_begin
            return PickLiftPlan(**{**plan.__dict__, "rejected": reasons, "timings": timings})
        timings["screen"] = timings.get("screen", 0.0) + time.perf_counter() - t_pair
    raise NoFeasiblePairError(
        f"none of the {len(pairs)} bimanual pairs can be executed; first reasons: {reasons[:3]}", reasons
    )
