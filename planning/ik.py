"""Inverse kinematics of one UR5e: every closed-form solution, polished by Pinocchio.

The UR arm (three parallel axes, joints 2-4, and an offset wrist) admits the classic
8-branch analytic solution (shoulder left/right x wrist up/down x elbow up/down) from
the DH parameters in `robots.ur5e` (Hawkins, "Analytic inverse kinematics for the
Universal Robots UR-5/UR-10 arms", 2013). It seeds the IK; the arm's one kinematic model,
Pinocchio's (`robots.arm_kinematics`), checks every branch (forward kinematics of the
batch) and polishes, with its closed-loop IK, only the branches the closed form left
above a hundredth of the tolerance (near singularities: elsewhere it is exact to
~1e-13, and a Python-level Pinocchio polish of all 8 branches would cost ~8x the closed
form). Then the +-2 pi duplicates inside the joint limits are expanded and everything
is sorted by distance to a reference configuration.

Why closed form rather than an iterative solver from many seeds: it finds every branch
in one shot (an iterative solver from seeds misses branches and needs ~100 seeds to find
most), costs tens of microseconds per pose in a batch, and is deterministic
(`benchmarks/bench_ik.py` prints the timings, `benchmarks/bench_planning.py --only ik` the
comparison against Pinocchio's CLIK from random seeds). CLIK
(`ArmKinematics.clik`) stays the general solver for an arm or mount without a closed form.

Frames: `T_base_tool0` is the tool flange in the arm's `base_link`. `T_base_grasp` poses
use the fixed flange-to-grasp offset `robots.robotiq_2f140.T_FLANGE_GRASP`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from planning.errors import UnreachableError
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.arm_kinematics import ur5e_kinematics
from spatial import inverse, rotation_vector

N_BRANCHES = 8
T_GRASP_FLANGE = inverse(gripper.T_FLANGE_GRASP)
_SINGULAR_EPS = 1e-9


class IKSolutions(NamedTuple):
    """Closed-form IK of a batch of poses.

    q: (B, 8, 6) joint angles [rad], each wrapped into (-pi, pi] (not yet duplicated).
    valid: (B, 8) bool, the branch exists, is within the joint limits and its refined
        FK error is below the tolerance.
    error: (B, 8) remaining pose error after refinement ([m] + [rad], norm of the twist).
    """

    q: np.ndarray
    valid: np.ndarray
    error: np.ndarray


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] into (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2 * np.pi)


def pose_error(T_target: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Twist [dp; dw] (..., 6) that moves T onto T_target, in base axes ([m], [rad])."""
    dp = T_target[..., :3, 3] - T[..., :3, 3]
    dw = rotation_vector(T_target[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2))
    return np.concatenate([dp, dw], axis=-1)


def polish(q: np.ndarray, T_target: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Pinocchio CLIK steps from seeds q (M, 6) toward tool0 targets (M, 4, 4): refined q (M, 6)."""
    kinematics = ur5e_kinematics()
    polished = [kinematics.clik(T, seed, iterations=iterations).q for seed, T in zip(q, T_target, strict=True)]
    return np.array(polished).reshape(q.shape)


def _closed_form(T: np.ndarray, q6_default: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 8 analytic branches of (B, 4, 4) tool0 poses: q (B, 8, 6), exists (B, 8)."""
    d4, d6 = ur5e.DH_D[3], ur5e.DH_D[5]
    a2, a3 = ur5e.DH_A[1], ur5e.DH_A[2]
    dh = ur5e.DH
    B = T.shape[0]
    exists = np.ones((B, 8), dtype=bool)

    # Shoulder pan: the wrist centre p05 lies on a circle of radius d4 about base z.
    p05 = T[:, :3, 3] - d6 * T[:, :3, 2]
    r = np.hypot(p05[:, 0], p05[:, 1])
    ratio = d4 / np.maximum(r, 1e-12)
    exists &= (ratio <= 1.0)[:, None]
    phi = np.arccos(np.clip(ratio, -1.0, 1.0))
    psi = np.arctan2(p05[:, 1], p05[:, 0])
    shoulder = np.array([1, 1, 1, 1, -1, -1, -1, -1])
    wrist = np.array([1, 1, -1, -1, 1, 1, -1, -1])
    elbow = np.array([1, -1, 1, -1, 1, -1, 1, -1])
    th1 = psi[:, None] + shoulder[None] * phi[:, None] + np.pi / 2  # (B, 8)
    s1, c1 = np.sin(th1), np.cos(th1)

    # Wrist 2 from the tool position seen along the pan's normal.
    p06 = T[:, None, :3, 3]
    c5 = (p06[..., 0] * s1 - p06[..., 1] * c1 - d4) / d6
    exists &= np.abs(c5) <= 1.0 + 1e-9
    th5 = wrist[None] * np.arccos(np.clip(c5, -1.0, 1.0))

    # Wrist 3 from the base x/y axes seen from the tool (undefined at the wrist singularity).
    R = T[:, None, :3, :3]
    xx, xy, yx, yy = R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1]
    # Both terms are s5 times a unit vector's components: with s5's sign (the wrist
    # branch's) in place of dividing by s5, th6 stays exact while they exceed round-off,
    # also where c5 was clipped to 1 and th5 came out exactly 0.
    y6, x6 = wrist[None] * (-xy * s1 + yy * c1), wrist[None] * (xx * s1 - yx * c1)
    singular = np.hypot(y6, x6) < _SINGULAR_EPS  # |s5|
    th6 = np.where(singular, q6_default[:, None], np.arctan2(y6, x6))

    # Planar 3R (joints 2-4): the wrist-1 frame seen from frame 1. It depends on the
    # shoulder and wrist branches alone: solved for one branch of each elbow pair (2k, 2k + 1).
    one = slice(None, None, 2)
    T45_56 = dh.transform(4, th5[:, one]) @ dh.transform(5, th6[:, one])
    T14 = np.repeat(inverse(dh.transform(0, th1[:, one])) @ T[:, None] @ inverse(T45_56), 2, axis=1)
    px, py = T14[..., 0, 3], T14[..., 1, 3]  # frame 1's x and y span the arm plane
    dist2 = px**2 + py**2
    c3 = (dist2 - a2**2 - a3**2) / (2 * a2 * a3)
    exists &= np.abs(c3) <= 1.0 + 1e-9
    th3 = elbow[None] * np.arccos(np.clip(c3, -1.0, 1.0))
    th2 = np.arctan2(py, px) - np.arctan2(a3 * np.sin(th3), a2 + a3 * np.cos(th3))
    T12 = dh.transform(1, th2)
    T23 = dh.transform(2, th3)
    T34 = inverse(T12 @ T23) @ T14
    th4 = np.arctan2(T34[..., 1, 0], T34[..., 0, 0])

    q = np.stack([th1, th2, th3, th4, th5, th6], axis=-1)
    return _wrap(q), exists


def solve_batch(
    T_base_tool0: np.ndarray, q6_default: np.ndarray | None = None, tolerance: float = 1e-9, verify: bool = True
) -> IKSolutions:
    """All 8 closed-form branches for a batch of tool0 poses, refined and limit-checked.

    Args:
        T_base_tool0: (B, 4, 4) or (4, 4) target flange poses in `base_link`.
        q6_default: (B,) wrist-3 angle [rad] used where the wrist is singular (else 0).
        tolerance: FK error (twist norm) a branch must reach to count as valid.
        verify: False trusts the closed form (exact away from singularities) without the
            forward-kinematics check and polish, for a quick feasibility screen (`error` NaN).
    """
    T = np.asarray(T_base_tool0, dtype=np.float64)
    if T.ndim == 2:
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4) or not np.all(np.isfinite(T)):
        raise UnreachableError(f"IK needs finite (B, 4, 4) poses, got shape {T.shape}")
    B = T.shape[0]
    q6 = np.zeros(B) if q6_default is None else np.broadcast_to(np.asarray(q6_default, float), (B,))
    q, exists = _closed_form(T, q6)
    if not verify:
        q = _wrap(q)
        within = np.all((q >= ur5e.Q_MIN) & (q <= ur5e.Q_MAX), axis=-1)
        return IKSolutions(q=q, valid=exists & within, error=np.full(exists.shape, np.nan))
    T_target = np.broadcast_to(T[:, None], (B, 8, 4, 4))
    kinematics = ur5e_kinematics()
    error = np.linalg.norm(pose_error(T_target, kinematics.tool_poses_batch(q)), axis=-1)
    # The closed form is exact to ~1e-13 away from singularities; Pinocchio polishes
    # only the branches it left above a hundredth of the tolerance.
    rough = exists & (error >= tolerance * 1e-2)
    if rough.any():
        q[rough] = polish(q[rough], T_target[rough])
        error[rough] = np.linalg.norm(pose_error(T_target[rough], kinematics.tool_poses_batch(q[rough])), axis=-1)
    q = _wrap(q)
    valid = exists & (error < tolerance) & np.all((q >= ur5e.Q_MIN) & (q <= ur5e.Q_MAX), axis=-1)
    return IKSolutions(q=q, valid=valid, error=error)


def expand_duplicates(q: np.ndarray) -> np.ndarray:
    """Every +-2 pi copy of the (M, 6) solutions that stays within the joint limits."""
    out = [np.asarray(q, float).reshape(-1, 6)]
    for j in range(6):
        copies = [out[-1]]
        for shift in (-2 * np.pi, 2 * np.pi):
            shifted = out[-1].copy()
            shifted[:, j] += shift
            copies.append(shifted[(shifted[:, j] >= ur5e.Q_MIN[j]) & (shifted[:, j] <= ur5e.Q_MAX[j])])
        out.append(np.concatenate(copies))
    return out[-1]


def nearest_duplicate(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Per joint, the +-2 pi copy of q (..., 6) closest to q_ref (6,) within the limits."""
    best = np.asarray(q, float).copy()
    for shift in (-2 * np.pi, 2 * np.pi):
        cand = q + shift
        ok = (cand >= ur5e.Q_MIN) & (cand <= ur5e.Q_MAX) & (np.abs(cand - q_ref) < np.abs(best - q_ref))
        best = np.where(ok, cand, best)
    return best


def solve(
    T_base_tool0: np.ndarray,
    q_ref: np.ndarray | None = None,
    duplicates: bool = True,
    tolerance: float = 1e-9,
) -> np.ndarray:
    """Every IK solution of one tool0 pose within the joint limits, nearest `q_ref` first.

    Args:
        T_base_tool0: (4, 4) flange pose in the arm's `base_link`.
        q_ref: (6,) [rad] configuration to sort by (joint-space Euclidean distance);
            zeros when None.
        duplicates: include the +-2 pi copies of each branch inside the limits.
    Returns:
        (M, 6) solutions [rad], M >= 1.
    Raises:
        UnreachableError: no branch exists within the joint limits.
    """
    q_ref = np.zeros(6) if q_ref is None else ur5e.check_joint_vector(q_ref)
    sols = solve_batch(T_base_tool0, q6_default=np.array([q_ref[5]]), tolerance=tolerance)
    q = sols.q[0][sols.valid[0]]
    if len(q) == 0:
        T = np.asarray(T_base_tool0, float)
        reach = np.linalg.norm(T[:3, 3] - np.array([0.0, 0.0, ur5e.DH_D[0]]))
        raise UnreachableError(
            f"no UR5e IK solution within the joint limits for tool0 at {np.round(T[:3, 3], 4).tolist()} m "
            f"in base_link ({reach:.3f} m from the shoulder; reach is {ur5e.REACH} m)"
        )
    q = expand_duplicates(q) if duplicates else nearest_duplicate(q, q_ref)
    order = np.argsort(np.linalg.norm(q - q_ref, axis=1), kind="stable")
    return q[order]


def solve_grasp(T_base_grasp: np.ndarray, q_ref: np.ndarray | None = None, duplicates: bool = True) -> np.ndarray:
    """IK for a grasp-frame pose (4, 4) in `base_link`: the flange is `T_FLANGE_GRASP` behind it."""
    return solve(np.asarray(T_base_grasp, float) @ T_GRASP_FLANGE, q_ref, duplicates)
