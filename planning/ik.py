"""Inverse kinematics of one UR5e: every closed-form solution, refined to machine precision.

The UR wrist (three intersecting-free but parallel-axis joints 2-4 and a spherical-like
wrist offset) admits the classic 8-branch analytic solution (shoulder left/right x wrist
up/down x elbow up/down) from the DH parameters in `robots.ur5e` (Hawkins, "Analytic
inverse kinematics for the Universal Robots UR-5/UR-10 arms", 2013). Each branch is
refined with a few Gauss-Newton steps on the DH chain's geometric Jacobian so the forward
kinematics error falls below 1e-9; then the +-2 pi duplicates inside the joint limits are
expanded and everything is sorted by distance to a reference configuration.

Why closed form rather than an iterative solver from many seeds: it finds every branch
in one shot (an iterative solver from seeds misses branches and needs ~100 seeds to find
most), costs a few hundred microseconds for a whole batch of poses, and is deterministic
(`benchmarks/bench_planning.py --ik` prints the comparison against Pinocchio's CLIK).

Frames: `T_base_tool0` is the tool flange in the arm's `base_link` (DH convention, as
`robots.ur5e.forward_kinematics`). `T_base_grasp` poses use the fixed flange-to-grasp
offset `robots.robotiq_2f140.T_FLANGE_GRASP`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from planning.errors import UnreachableError
from robots import robotiq_2f140 as gripper
from robots import ur5e

N_BRANCHES = 8
T_GRASP_FLANGE = np.linalg.inv(gripper.T_FLANGE_GRASP)
_SINGULAR_EPS = 1e-9
_CA, _SA = np.cos(ur5e.DH_ALPHA), np.sin(ur5e.DH_ALPHA)
_DH_A, _DH_D = ur5e.DH_A, ur5e.DH_D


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


def _dh_batch(theta: np.ndarray, i: int) -> np.ndarray:
    """DH transform of joint `i` for a batch of angles (...,) -> (..., 4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(ur5e.DH_ALPHA[i]), np.sin(ur5e.DH_ALPHA[i])
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, ur5e.DH_A[i] * ct
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, ur5e.DH_A[i] * st
    T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, ur5e.DH_D[i]
    T[..., 3, 3] = 1.0
    return T


def _inv_rigid(T: np.ndarray) -> np.ndarray:
    R = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = R
    out[..., :3, 3] = -(R @ T[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def link_frames_batch(q: np.ndarray) -> np.ndarray:
    """Poses of the six DH frames in `base_link` for a batch: (..., 6) -> (..., 6, 4, 4)."""
    q = np.asarray(q, dtype=np.float64)
    if q.size > 6 * 64:
        # Large batches: one joint at a time keeps every array contiguous.
        frames = np.empty(q.shape[:-1] + (6, 4, 4))
        T = _dh_batch(q[..., 0], 0)
        frames[..., 0, :, :] = T
        for i in range(1, 6):
            T = T @ _dh_batch(q[..., i], i)
            frames[..., i, :, :] = T
        return frames
    # Small batches (a single check): all six link transforms in one array build.
    q = np.moveaxis(q, -1, 0)  # (6, ...)
    ca, sa, a, d = (x.reshape((6,) + (1,) * (q.ndim - 1)) for x in (_CA, _SA, _DH_A, _DH_D))
    ct, st = np.cos(q), np.sin(q)
    # All six link transforms at once (one array build instead of six).
    A = np.zeros(q.shape + (4, 4))
    A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = sa, ca, d
    A[..., 3, 3] = 1.0
    frames = [A[0]]
    for i in range(1, 6):
        frames.append(frames[-1] @ A[i])
    return np.stack(frames, axis=-3)


def fk_batch(q: np.ndarray) -> np.ndarray:
    """T_base_tool0 for a batch of joint vectors: (..., 6) -> (..., 4, 4)."""
    return link_frames_batch(q)[..., -1, :, :]


def jacobian_batch(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Geometric Jacobian of tool0 in `base_link` (linear rows first), and the FK.

    Returns:
        J: (..., 6, 6), twist [v; w] of tool0 (at its origin, base axes) per joint rate.
        T: (..., 4, 4) T_base_tool0.
    """
    frames = link_frames_batch(q)
    T = frames[..., -1, :, :]
    origins = np.concatenate([np.zeros(q.shape[:-1] + (1, 3)), frames[..., :-1, :3, 3]], axis=-2)
    z0 = np.broadcast_to(np.array([0.0, 0.0, 1.0]), q.shape[:-1] + (1, 3))
    axes = np.concatenate([z0, frames[..., :-1, :3, 2]], axis=-2)  # (..., 6, 3)
    p_end = T[..., None, :3, 3]
    J = np.empty(q.shape[:-1] + (6, 6))
    J[..., :3, :] = np.swapaxes(np.cross(axes, p_end - origins), -1, -2)
    J[..., 3:, :] = np.swapaxes(axes, -1, -2)
    return J, T


def _rotation_log(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector of rotation matrices (..., 3, 3) -> (..., 3) (small-angle safe)."""
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin = np.sin(angle)
    small = sin < 1e-6
    scale = np.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * np.where(small, 1.0, sin)))
    out = vee * scale[..., None]
    # Near pi the vee vanishes; such errors never survive to refinement (branches start
    # within ~1e-6 of the target), so no special case is needed for them.
    return out


def pose_error(T_target: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Twist [dp; dw] (..., 6) that moves T onto T_target, in base axes."""
    dp = T_target[..., :3, 3] - T[..., :3, 3]
    dw = _rotation_log(T_target[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2))
    return np.concatenate([dp, dw], axis=-1)


def refine(q: np.ndarray, T_target: np.ndarray, iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton steps on the DH chain: (..., 6) -> refined q, remaining error norm (...)."""
    q = q.copy()
    for _ in range(iterations):
        J, T = jacobian_batch(q)
        e = pose_error(T_target, T)
        # Damped least squares: tiny damping keeps wrist-singular branches finite.
        JJt = J @ np.swapaxes(J, -1, -2) + 1e-12 * np.eye(6)
        q += (np.swapaxes(J, -1, -2) @ np.linalg.solve(JJt, e[..., None]))[..., 0]
    T = fk_batch(q)
    return q, np.linalg.norm(pose_error(T_target, T), axis=-1)


def _closed_form(T: np.ndarray, q6_default: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 8 analytic branches of (B, 4, 4) tool0 poses: q (B, 8, 6), exists (B, 8)."""
    d1, d4, d5, d6 = ur5e.DH_D[0], ur5e.DH_D[3], ur5e.DH_D[4], ur5e.DH_D[5]
    a2, a3 = ur5e.DH_A[1], ur5e.DH_A[2]
    B = T.shape[0]
    q = np.zeros((B, 8, 6))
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
    s5 = np.sin(th5)

    # Wrist 3 from the base x/y axes seen from the tool (undefined at the wrist singularity).
    R = T[:, None, :3, :3]
    xx, xy, yx, yy = R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1]
    singular = np.abs(s5) < _SINGULAR_EPS
    s5_safe = np.where(singular, 1.0, s5)
    th6 = np.arctan2((-xy * s1 + yy * c1) / s5_safe, (xx * s1 - yx * c1) / s5_safe)
    th6 = np.where(singular, q6_default[:, None], th6)

    # Planar 3R (joints 2-4): the wrist-1 origin seen from frame 1.
    T01 = _dh_batch(th1, 0)
    T45 = _dh_batch(th5, 4)
    T56 = _dh_batch(th6, 5)
    T14 = _inv_rigid(T01) @ T[:, None] @ _inv_rigid(T45 @ T56)
    px, py = T14[..., 0, 3], T14[..., 1, 3]  # frame 1's x and y span the arm plane
    dist2 = px**2 + py**2
    c3 = (dist2 - a2**2 - a3**2) / (2 * a2 * a3)
    exists &= np.abs(c3) <= 1.0 + 1e-9
    th3 = elbow[None] * np.arccos(np.clip(c3, -1.0, 1.0))
    th2 = np.arctan2(py, px) - np.arctan2(a3 * np.sin(th3), a2 + a3 * np.cos(th3))
    T12 = _dh_batch(th2, 1)
    T23 = _dh_batch(th3, 2)
    T34 = _inv_rigid(T12 @ T23) @ T14
    th4 = np.arctan2(T34[..., 1, 0], T34[..., 0, 0])

    q = np.stack([th1, th2, th3, th4, th5, th6], axis=-1)
    return _wrap(q), exists


def solve_batch(
    T_base_tool0: np.ndarray, q6_default: np.ndarray | None = None, tolerance: float = 1e-9
) -> IKSolutions:
    """All 8 closed-form branches for a batch of tool0 poses, refined and limit-checked.

    Args:
        T_base_tool0: (B, 4, 4) or (4, 4) target flange poses in `base_link`.
        q6_default: (B,) wrist-3 angle [rad] used where the wrist is singular (else 0).
        tolerance: FK error (twist norm) a branch must reach to count as valid.
    """
    T = np.asarray(T_base_tool0, dtype=np.float64)
    if T.ndim == 2:
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4) or not np.all(np.isfinite(T)):
        raise UnreachableError(f"IK needs finite (B, 4, 4) poses, got shape {T.shape}")
    B = T.shape[0]
    q6 = np.zeros(B) if q6_default is None else np.broadcast_to(np.asarray(q6_default, float), (B,))
    q, exists = _closed_form(T, q6)
    T_target = np.broadcast_to(T[:, None], (B, 8, 4, 4))
    error = np.linalg.norm(pose_error(T_target, fk_batch(q)), axis=-1)
    # The closed form is exact to ~1e-13 away from singularities; Newton steps polish
    # only the branches it left above a hundredth of the tolerance.
    rough = exists & (error >= tolerance * 1e-2)
    if rough.any():
        q_fix, err_fix = refine(q[rough], T_target[rough])
        q[rough], error[rough] = q_fix, err_fix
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
        reach = np.linalg.norm(T[:3, 3] - np.array([0, 0, ur5e.DH_D[0]]))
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
