"""Coordinated Cartesian segments of both arms: straight approach, lift, set-down, retreat.

A segment is a sequence of tool0 targets for both arms, one per path-parameter knot
(`cartesian_step` apart along the motion). Two solvers:

- "analytic" (the default): the closed-form IK of `planning.ik` at every knot, keeping
  each arm on the IK branch it started on and taking the +-2 pi copy nearest the last
  knot. Every knot is reached exactly (FK error < 1e-9), so during the lift the two TCPs'
  relative pose is the grasp's to ~1e-12 m at the knots. Where the closed form jumps
  (near the wrist singularity it splits wrist 1 / wrist 3 arbitrarily) Pinocchio's
  damped closed-loop IK from the last knot takes over (knots to 1e-6); a jump larger than
  `max_joint_step` that they cannot avoid either rejects the segment.
- "mink": differential IK over both arms at once on the cell's MuJoCo model
  (`CellModel.mjcf()`): a FrameTask per grasp site, ConfigurationLimit and
  VelocityLimit, solved with daqp, integrated until each knot converges. Kept for the
  comparison in `benchmarks/bench_planning.py --cartesian`: it tracks the line to ~1e-4 m
  and costs tens of ms per segment, against the analytic solver's exact knots in ~1 ms,
  so the analytic one is the default (see the report in the benchmark).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from planning import ik
from planning.errors import CartesianError
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.arm_kinematics import ur5e_kinematics
from spatial import inverse


class CartesianPath(NamedTuple):
    """Joint knots (K, 12) [rad] of a coordinated segment and the poses they reach.

    T_world_grasp: (K, 2, 4, 4) the target grasp poses per knot (left, right).
    """

    q: np.ndarray
    T_world_grasp: np.ndarray


def line_targets(T_world_grasp: np.ndarray, displacement: np.ndarray, step: float) -> np.ndarray:
    """Grasp poses (K, 2, 4, 4) moving both grasps (2, 4, 4) by displacement (2, 3) [m] in K knots.

    Knot k is the start pose translated by k/(K-1) of each arm's displacement; K is set
    so no knot is more than `step` [m] from the next.
    """
    T_world_grasp = np.asarray(T_world_grasp, float)
    displacement = np.asarray(displacement, float).reshape(2, 3)
    length = float(np.linalg.norm(displacement, axis=1).max())
    K = max(2, int(np.ceil(length / step - 1e-9)) + 1)
    s = np.linspace(0.0, 1.0, K)
    targets = np.repeat(T_world_grasp[None], K, axis=0).copy()
    targets[:, :, :3, 3] += s[:, None, None] * displacement[None]
    return targets


class AnalyticCartesianSolver:
    """Closed-form IK per knot with branch continuity, for both arms.

    Args:
        T_world_base: (2, 4, 4) the arms' base poses (left, right).
        max_joint_step: largest joint change [rad] allowed between consecutive knots.
    """

    def __init__(self, T_world_base: np.ndarray, max_joint_step: float = 0.25):
        self.T_world_base = np.asarray(T_world_base, float)
        self.T_base_world = inverse(self.T_world_base)
        self.max_joint_step = float(max_joint_step)

    def solve_arm(self, arm: int, targets: np.ndarray, q0: np.ndarray) -> np.ndarray:
        """Joint knots (K, 6) of one arm (0 left, 1 right) along grasp targets (K, 4, 4) from q0 (6,).

        Raises:
            CartesianError: naming the arm and knot where the path breaks.
        """
        name = ("left", "right")[arm]
        targets = np.asarray(targets, float)
        K = len(targets)
        T_base_tool0 = self.T_base_world[arm] @ targets @ ik.T_GRASP_FLANGE  # (K, 4, 4)
        sols = ik.solve_batch(T_base_tool0, q6_default=np.full(K, q0[5]))
        fast = self._follow_branch(sols, np.asarray(q0, float))
        if fast is not None:
            return fast
        q = np.empty((K, 6))
        prev = np.asarray(q0, float)
        for k in range(K):
            cand = ik.nearest_duplicate(sols.q[k], prev)  # (8, 6)
            step = np.where(sols.valid[k], np.abs(cand - prev).max(axis=1), np.inf)
            best = int(np.argmin(step))
            if not np.isfinite(step[best]) or step[best] > self.max_joint_step:
                # Near the wrist singularity the closed form splits wrist 1 / wrist 3
                # arbitrarily; damped Newton steps from the last knot follow the line.
                tracked = self._track(T_base_tool0, q0)
                if tracked is not None:
                    return tracked
            if not np.isfinite(step[best]):
                raise CartesianError(f"{name} arm: no IK solution at knot {k}/{K - 1} of the straight line")
            if step[best] > self.max_joint_step:
                raise CartesianError(
                    f"{name} arm: joint jump {step[best]:.3f} rad at knot {k}/{K - 1} "
                    f"(> {self.max_joint_step} rad; a singularity lies on the straight line)"
                )
            q[k] = cand[best]
            prev = cand[best]
        return q

    def _track(
        self, T_base_tool0: np.ndarray, q0: np.ndarray, damping: float = 1e-3, tolerance: float = 1e-6
    ) -> np.ndarray | None:
        """Damped closed-loop IK along tool0 targets (K, 4, 4) from q0 (6,); None if it fails.

        Each knot starts from the last one's solution, so the path stays continuous; a
        knot must reach `tolerance` (twist norm) within the step and joint limits.
        """
        kinematics = ur5e_kinematics()
        q = np.asarray(q0, float).copy()
        out = np.empty((len(T_base_tool0), 6))
        for k, T in enumerate(T_base_tool0):
            start = q
            q, error, _ = kinematics.clik(T, start, iterations=8, tolerance=tolerance * 1e-3, damping=damping)
            if error > tolerance or np.abs(q - start).max() > self.max_joint_step:
                return None
            if np.any(q < ur5e.Q_MIN) or np.any(q > ur5e.Q_MAX):
                return None
            out[k] = q
        return out

    def _follow_branch(self, sols: ik.IKSolutions, q0: np.ndarray) -> np.ndarray | None:
        """Vectorised common case: knot 0's branch index stays valid and continuous to the end.

        Away from singularities the closed-form branch labels do not swap, so the whole
        line is that branch, unwrapped to the +-2 pi copy continuing from q0. Returns None
        when that is not so (the knot-by-knot search then decides).
        """
        first = ik.nearest_duplicate(sols.q[0], q0)
        gaps = np.where(sols.valid[0], np.abs(first - q0).max(axis=1), np.inf)
        b = int(np.argmin(gaps))
        if not np.isfinite(gaps[b]) or gaps[b] > self.max_joint_step or not sols.valid[:, b].all():
            return None
        steps = ik._wrap(np.diff(sols.q[:, b], axis=0))  # (K-1, 6)
        q = first[b] + np.concatenate([np.zeros((1, 6)), np.cumsum(steps, axis=0)])
        if np.abs(steps).max(initial=0.0) > self.max_joint_step:
            return None
        if np.any(q < ur5e.Q_MIN) or np.any(q > ur5e.Q_MAX):
            return None
        return q

    def solve(self, targets: np.ndarray, q_start: np.ndarray) -> CartesianPath:
        """Follow grasp targets (K, 2, 4, 4) of both arms from q_start (12,), which reaches knot 0."""
        targets = np.asarray(targets, float)
        q_start = np.asarray(q_start, float)
        q = np.concatenate([self.solve_arm(a, targets[:, a], q_start[6 * a : 6 * a + 6]) for a in range(2)], axis=1)
        return CartesianPath(q, targets)


def grasp_poses(T_world_base: np.ndarray, q12: np.ndarray) -> np.ndarray:
    """World grasp-frame poses (2, 4, 4) of both arms at q12 (12,)."""
    T = ur5e_kinematics().tool_poses_batch(np.asarray(q12, float).reshape(2, 6))
    return np.asarray(T_world_base, float) @ T @ gripper.T_FLANGE_GRASP


class MinkCartesianSolver:
    """Differential IK (mink) over both arms at once on the cell's MuJoCo model.

    Args:
        mjcf: MuJoCo XML of the cell (`CellModel.mjcf()`), with sites `left_grasp` and
            `right_grasp` and the 12 arm joints named `left_shoulder_pan_joint` ...
        dt: integration step [s] of the differential IK.
        max_iterations: per knot.
        tolerance: position error [m] at which a knot counts as reached.
    """

    def __init__(self, mjcf: str, dt: float = 0.01, max_iterations: int = 50, tolerance: float = 1e-4):
        # Imported here: only the benchmark's comparison builds this solver, and the two
        # cost ~0.3 s to import.
        import mink
        import mujoco

        self._mink = mink
        self.model = mujoco.MjModel.from_xml_string(mjcf)
        self.dt, self.max_iterations, self.tolerance = dt, max_iterations, tolerance
        self.joint_names = [f"{arm}_{name}" for arm in ("left", "right") for name in ur5e.JOINT_NAMES]
        self.qpos_index = np.array([self.model.jnt_qposadr[self.model.joint(n).id] for n in self.joint_names])
        self.configuration = mink.Configuration(self.model)
        self.tasks = [
            mink.FrameTask(f"{arm}_grasp", "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-6)
            for arm in ("left", "right")
        ]
        self.limits = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, dict.fromkeys(self.joint_names, np.pi)),
        ]

    def solve(self, targets: np.ndarray, q_start: np.ndarray) -> CartesianPath:
        """Track grasp targets (K, 2, 4, 4) [world frame] from q_start (12,)."""
        mink = self._mink
        qpos = self.configuration.q.copy()
        qpos[self.qpos_index] = q_start
        self.configuration.update(qpos)
        K = len(targets)
        q = np.empty((K, 12))
        q[0] = q_start
        for k in range(1, K):
            for task, T in zip(self.tasks, targets[k]):
                task.set_target(mink.SE3.from_matrix(T))
            for _ in range(self.max_iterations):
                vel = mink.solve_ik(self.configuration, self.tasks, self.dt, solver="daqp", limits=self.limits)
                self.configuration.integrate_inplace(vel, self.dt)
                err = max(np.linalg.norm(task.compute_error(self.configuration)[:3]) for task in self.tasks)
                if err < self.tolerance:
                    break
            else:
                raise CartesianError(f"mink did not converge at knot {k}/{K - 1} (error {err:.2e} m)")
            q[k] = self.configuration.q[self.qpos_index]
        return CartesianPath(q, targets)
