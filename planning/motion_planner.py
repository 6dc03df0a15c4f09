"""Collision-free joint-space motion for one arm (6-D) or both (12-D) with OMPL.

The straight line is tried first (one batched dense check, typically ~5 ms); OMPL
(RRTConnect by default) runs only when it is blocked. The planner's own motion checks are
coarse (`OMPL_RESOLUTION` rad); every path it returns is simplified, then densified so no
point of either gripper moves more than `max_tcp_step` between two checked
configurations, and re-checked with the full collision world. A path that fails the dense
check is repaired once by planning around it, else reported as a failure.

ompl 2.0.1 ships nanobind bindings: states come from `space.allocState()`, the validity
checker is a plain Python callable, and `ompl.util.RNG.setSeed` seeds the generators made
after it (so a plan with the same seed and inputs is the same plan).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from planning.collision_world import NOTHING_ALLOWED, AllowedCollisions, CollisionReport, CollisionWorld
from planning.errors import MotionPlanningError, PlanningError
from robots import ur5e

# Upper bounds [m/rad] on how far any point of the arm + gripper moves per radian of each
# joint: the largest distance of the gripper's fingertips from that joint's axis. Used to
# densify joint paths so no checked step moves anything by more than the asked distance.
JOINT_LEVER = np.array([1.3, 1.3, 0.85, 0.45, 0.33, 0.12])
OMPL_RESOLUTION = 0.08  # [rad] OMPL's own motion-check step (dense validation follows)
PLANNER_RANGE = 1.0  # [rad] longest tree extension


class JointPath(NamedTuple):
    """A piecewise-linear joint path (K, 12) [rad] and how it was found."""

    waypoints: np.ndarray
    method: str  # "direct" | planner name
    planning_time: float  # [s]


def densify(waypoints: np.ndarray, max_step: float) -> np.ndarray:
    """Subdivide a joint path (K, 12) so no gripper point moves more than max_step [m] per step.

    Uses the per-joint lever arms (`JOINT_LEVER`), a bound on the Cartesian motion of any
    point of either arm's gripper for a joint-space step.
    """
    waypoints = np.asarray(waypoints, float)
    out = [waypoints[:1]]
    for qa, qb in zip(waypoints[:-1], waypoints[1:]):
        dq = np.abs(qb - qa).reshape(2, 6)
        bound = float((dq * JOINT_LEVER).sum(axis=1).max())
        n = max(1, int(np.ceil(bound / max_step)))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(qa + s * (qb - qa))
    return np.concatenate(out)


def resample(waypoints: np.ndarray, max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """Configurations along a joint path (K, 12), `max_step` [m] apart in the lever metric.

    The path is the piecewise-linear interpolation of the waypoints; the result holds its
    two ends and points spaced so no gripper point moves more than `max_step` between
    consecutive ones (the bound of `densify`), however the waypoints are spaced: dense
    where the arms move fast, sparse where they stand still.

    Returns:
        Q: (M, 12) configurations; where: (M,) fractional waypoint index of each.
    """
    waypoints = np.asarray(waypoints, float)
    if len(waypoints) == 1:
        return waypoints.copy(), np.zeros(1)
    dq = np.abs(np.diff(waypoints, axis=0)).reshape(-1, 2, 6)
    step_len = (dq * JOINT_LEVER).sum(axis=2).max(axis=1)  # (K-1,) [m] bound per piece
    arc = np.concatenate([[0.0], np.cumsum(step_len)])
    n = max(1, int(np.ceil(arc[-1] / max_step - 1e-9)))
    targets = np.linspace(0.0, arc[-1], n + 1)
    # Fractional index of each target along the pieces (pieces of zero length are skipped).
    where = np.interp(targets, arc, np.arange(len(waypoints)))
    k = np.minimum(np.floor(where).astype(int), len(waypoints) - 2)
    frac = (where - k)[:, None]
    Q = waypoints[k] * (1 - frac) + waypoints[k + 1] * frac
    return Q, where


class JointSpacePlanner:
    """Plans transits of the two arms in a `CollisionWorld`.

    Args:
        world: the collision model.
        planner: OMPL geometric planner name ("RRTConnect", "RRT", "BKPIECE1", "KPIECE1", "PRM").
        max_tcp_step: dense-validation resolution [m].
    """

    def __init__(self, world: CollisionWorld, planner: str = "RRTConnect", max_tcp_step: float = 0.01):
        if not hasattr(og, planner):
            raise PlanningError(
                f"OMPL has no planner {planner!r}. Try one of ['RRTConnect', 'RRT', 'BKPIECE1', 'KPIECE1', 'PRM']"
            )
        self.world = world
        self.planner = planner
        self.max_tcp_step = float(max_tcp_step)

    def path_collision(
        self, waypoints: np.ndarray, widths: np.ndarray, allow: AllowedCollisions = NOTHING_ALLOWED
    ) -> tuple[np.ndarray, CollisionReport] | None:
        """The first colliding configuration on the densified path, or None when it is free."""
        dense = densify(waypoints, self.max_tcp_step)
        hit = self.world.first_collision(dense, widths, allow, exact_order=False)
        if hit is None:
            return None
        return dense[hit[0]], hit[1]

    def plan(
        self,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        widths: np.ndarray,
        allow: AllowedCollisions = NOTHING_ALLOWED,
        arms: str = "both",
        time_limit: float = 1.0,
        seed: int = 0,
        via: tuple[np.ndarray, ...] = (),
        deadline: float | None = None,
    ) -> JointPath:
        """A collision-free path from q_start to q_goal (both (12,)), densely validated.

        Tried in order: the straight line; start -> route -> goal for each via route
        (m, 12) (e.g. through the goal raised above the object); for both arms, one arm
        at a time (6-D, each the same way), then both moving together along their two
        paths if that is free too; OMPL in the full space.

        Args:
            widths: (2,) gripper openings [m] held during the transit.
            arms: "left", "right" (the other arm stays at its start) or "both".
            time_limit: OMPL budget [s] per call.
            deadline: `time.perf_counter()` time after which no more OMPL runs start.
        Raises:
            MotionPlanningError: start or goal in collision, or no path in the budget.
        """
        t0 = time.perf_counter()
        q_start, q_goal = np.asarray(q_start, float), np.asarray(q_goal, float)
        if arms not in ("left", "right", "both"):
            raise PlanningError(f"arms must be 'left', 'right' or 'both', got {arms!r}")
        active = {"left": np.arange(6), "right": np.arange(6, 12), "both": np.arange(12)}[arms]
        fixed = np.setdiff1d(np.arange(12), active)
        if np.max(np.abs(q_start[fixed] - q_goal[fixed]), initial=0.0) > 1e-9:
            raise PlanningError(f"planning for {arms!r} only, but the other arm's start and goal differ")
        for label, q in (("start", q_start), ("goal", q_goal)):
            report = self.world.check(q, widths, allow, first_only=True)
            if report.collides:
                raise MotionPlanningError(f"transit {label} configuration is in collision: {report.reason()}", report)
        if self.path_collision(np.stack([q_start, q_goal]), widths, allow) is None:
            return JointPath(np.stack([q_start, q_goal]), "direct", time.perf_counter() - t0)
        for route in via:
            route = np.asarray(route, float).reshape(-1, 12)
            if np.max(np.abs(route[:, fixed] - q_start[fixed]), initial=0.0) > 1e-9:
                continue
            candidate = np.concatenate([q_start[None], route, q_goal[None]])
            if self.path_collision(candidate, widths, allow) is None:
                return JointPath(candidate, "via", time.perf_counter() - t0)
        if arms == "both":
            decoupled = self._one_arm_at_a_time(q_start, q_goal, widths, allow, time_limit, seed, via, deadline)
            if decoupled is not None:
                return JointPath(decoupled[0], decoupled[1], time.perf_counter() - t0)
        path = self._ompl(q_start, q_goal, widths, allow, active, time_limit, seed, deadline)
        hit = self.path_collision(path, widths, allow)
        if hit is not None:
            # The coarse OMPL checks missed a thin contact: plan once more with the
            # densely-validated pieces kept and the bad piece re-planned.
            path = self._repair(path, widths, allow, active, time_limit, seed, deadline)
        return JointPath(path, self.planner, time.perf_counter() - t0)

    def _one_arm_at_a_time(
        self, q_start, q_goal, widths, allow, time_limit, seed, via, deadline
    ) -> tuple[np.ndarray, str] | None:
        """Plan the arms in turn (each 6-D, the other standing still); None when neither order works."""
        for first, second in (("left", "right"), ("right", "left")):
            idx = np.arange(6) if first == "left" else np.arange(6, 12)
            mid = q_start.copy()
            mid[idx] = q_goal[idx]
            if not self.world.is_free(mid, widths, allow):
                continue
            try:
                via_1 = tuple(np.where(np.isin(np.arange(12), idx), r, q_start) for r in via)
                via_2 = tuple(np.where(np.isin(np.arange(12), idx), mid, r) for r in via)
                leg_1 = self.plan(q_start, mid, widths, allow, first, time_limit / 2, seed, via_1, deadline).waypoints
                leg_2 = self.plan(
                    mid, q_goal, widths, allow, second, time_limit / 2, seed + 1, via_2, deadline
                ).waypoints
            except MotionPlanningError:
                continue
            # Both legs at once, each arm along its own leg, if that is free as well.
            legs = ((leg_1, idx), (leg_2, np.setdiff1d(np.arange(12), idx)))
            arcs = []
            for leg, cols in legs:
                arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(leg[:, cols], axis=0), axis=1))])
                arcs.append(arc / arc[-1] if arc[-1] > 0 else np.linspace(0.0, 1.0, len(leg)))
            s = np.unique(np.concatenate(arcs))  # every corner of both legs
            together = np.empty((len(s), 12))
            for (leg, cols), arc in zip(legs, arcs):
                for c in cols:
                    together[:, c] = np.interp(s, arc, leg[:, c])
            if self.path_collision(together, widths, allow) is None:
                return together, "decoupled"
            return np.concatenate([leg_1, leg_2[1:]]), "sequential"
        return None

    def _repair(self, path, widths, allow, active, time_limit, seed, deadline, depth: int = 0) -> np.ndarray:
        """Re-plan, at a finer OMPL resolution, each piece of `path` that fails the dense check.

        A re-planned piece that still fails is repaired the same way, down to a tenth
        and a fiftieth of the resolution; then the failure is reported.
        """
        resolution = (0.3, 0.1, 0.02)[depth]
        out = [path[0]]
        for k, (qa, qb) in enumerate(zip(path[:-1], path[1:])):
            hit = self.path_collision(np.stack([qa, qb]), widths, allow)
            if hit is None:
                out.append(qb)
                continue
            piece = self._ompl(qa, qb, widths, allow, active, time_limit, seed + 7 * k + 1, deadline, resolution)
            hit = self.path_collision(piece, widths, allow)
            if hit is not None:
                if depth == 2:
                    raise MotionPlanningError(f"planned path collides on dense validation: {hit[1].reason()}", hit[1])
                piece = self._repair(piece, widths, allow, active, time_limit, seed + 1, deadline, depth + 1)
            out.extend(piece[1:])
        return np.stack(out)

    def _ompl(
        self, q_start, q_goal, widths, allow, active, time_limit, seed, deadline=None, resolution: float = 1.0
    ) -> np.ndarray:
        if deadline is not None:
            left = deadline - time.perf_counter()
            if left <= 0.0:
                raise MotionPlanningError("the planning time budget is used up")
            time_limit = min(time_limit, left)
        n = len(active)
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        lo = np.tile(ur5e.Q_MIN, 2)[active]
        hi = np.tile(ur5e.Q_MAX, 2)[active]
        for i in range(n):
            bounds.setLow(i, float(lo[i]))
            bounds.setHigh(i, float(hi[i]))
        space.setBounds(bounds)
        level = ou.getLogLevel()
        ou.setLogLevel(ou.LOG_NONE)
        try:
            ou.RNG.setSeed(int(seed) + 1)  # OMPL ignores a zero seed
            setup = og.SimpleSetup(space)
            template = q_start.copy()
            world = self.world

            def is_valid(state) -> bool:
                q = template.copy()
                q[active] = [state[i] for i in range(n)]
                return world.is_free(q, widths, allow)

            setup.setStateValidityChecker(is_valid)
            info = setup.getSpaceInformation()
            info.setStateValidityCheckingResolution(resolution * OMPL_RESOLUTION / space.getMaximumExtent())
            start, goal = space.allocState(), space.allocState()
            for i in range(n):
                start[i] = float(q_start[active[i]])
                goal[i] = float(q_goal[active[i]])
            setup.setStartAndGoalStates(start, goal)
            planner = getattr(og, self.planner)(info)
            if hasattr(planner, "setRange"):
                # OMPL's default range (a fifth of the space's extent, ~8 rad here) makes
                # every extension a long, mostly-invalid motion to check.
                planner.setRange(PLANNER_RANGE)
            setup.setPlanner(planner)
            solved = setup.solve(float(time_limit))
            if not solved or not setup.haveExactSolutionPath():
                raise MotionPlanningError(f"{self.planner} found no collision-free path in {time_limit:.2f} s")
            ompl_path = setup.getSolutionPath()
            # simplifyMax runs to a fixed point rather than to a deadline, so the same seed
            # gives the same path however loaded the machine is.
            setup.getPathSimplifier().simplifyMax(ompl_path)
            path = np.repeat(template[None], ompl_path.getStateCount(), axis=0)
            for k in range(ompl_path.getStateCount()):
                state = ompl_path.getState(k)
                path[k, active] = [state[i] for i in range(n)]
        finally:
            ou.setLogLevel(level)
        path[0], path[-1] = q_start, q_goal
        return path
