"""Point-to-plane ICP refining one camera's object cloud against another's.

Both clouds are already in the cell frame through the calibrated extrinsics, so ICP only
corrects the calibration error, coarse to fine (correspondence distance 5 -> 2 -> 1 cm).

Why not plain 6-DOF point-to-plane: two cameras facing each other share little of the
object (its top, the edges, faces seen edge-on). Most shared surface is horizontal, so
x, y and yaw are barely observed, and an unregularised point-to-plane step jumps in
those directions (measured: 90 deg flips on square tops with Open3D's
`registration_icp`). Here each step is a Gauss-Newton solve of

    sum_i w_i (n_i . (T p_i - q_i))^2  +  prior(T)

where correspondences whose normals disagree (a top-face point against a side-face
point) are rejected, w_i is a Tukey weight, and the prior keeps T near the calibrated
extrinsics (identity) with a standard deviation of `prior_translation` / `prior_rotation`:
in directions the data cannot see, the calibration stands. The twist is taken about the
object's centre, which keeps rotation and translation decoupled.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from perception.errors import IcpConvergenceError


class IcpScale(NamedTuple):
    """One ICP stage: max correspondence distance [m], iterations, max source points."""

    max_distance: float
    iterations: int
    max_points: int


DEFAULT_SCALES: tuple[IcpScale, ...] = (
    IcpScale(0.05, 8, 1500),
    IcpScale(0.02, 8, 3000),
    IcpScale(0.01, 12, 6000),
)


class IcpResult(NamedTuple):
    """The correction (4, 4) mapping source points onto the target (cell frame) and its fit.

    fitness: fraction of source points with a compatible target point within the final
    distance; rmse: RMS point-to-plane distance of those [m]; n_correspondences.
    """

    transformation: np.ndarray
    fitness: float
    rmse: float
    n_correspondences: int


def point_cloud(points: np.ndarray) -> o3d.geometry.PointCloud:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64)))


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation matrix of the rotation vector w [rad]."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3) + _skew(w)
    K = _skew(w / angle)
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def rotation_to_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of the rotation matrix R (angles below pi)."""
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return axis / 2.0
    return axis * (angle / (2.0 * np.sin(angle)))


def twist_about(T: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """(6,) (rotation vector [rad], displacement of `pivot` [m]) of the cell-frame transform T."""
    return np.concatenate([rotation_to_vector(T[:3, :3]), T[:3, :3] @ pivot + T[:3, 3] - pivot])


def _step(xi: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    R = rotation_from_vector(xi[:3])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, xi[3:] + pivot - R @ pivot
    return T


def _correspondences(
    tree: cKDTree,
    target: np.ndarray,
    target_normals: np.ndarray,
    source: np.ndarray,
    source_normals: np.ndarray,
    max_distance: float,
    min_normal_cos: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of matched source points, their target partners, and point-to-plane residuals."""
    distance, index = tree.query(source, k=1, distance_upper_bound=max_distance)
    found = np.isfinite(distance)
    src, tgt = np.flatnonzero(found), index[found]
    compatible = np.einsum("ij,ij->i", source_normals[src], target_normals[tgt]) >= min_normal_cos
    src, tgt = src[compatible], tgt[compatible]
    residual = np.einsum("ij,ij->i", target_normals[tgt], source[src] - target[tgt])
    return src, tgt, residual


def refine_alignment(
    source: np.ndarray,
    source_normals: np.ndarray,
    target: np.ndarray,
    target_normals: np.ndarray,
    pivot: np.ndarray,
    T_init: np.ndarray | None = None,
    scales: Sequence[IcpScale] = DEFAULT_SCALES,
    rng: np.random.Generator | None = None,
    min_normal_cos: float = np.cos(np.deg2rad(45.0)),
    noise: float = 0.002,
    prior_translation: float = 0.03,
    prior_rotation: float = np.deg2rad(3.0),
    tangential: float = np.inf,
    symmetric: bool = False,
) -> IcpResult:
    """Robust point-to-plane ICP of (N, 3) `source` onto (M, 3) `target`, coarse to fine.

    Normals (N, 3) / (M, 3) are unit and oriented outward. pivot: (3,) [m], centre of the
    twist and of the prior. noise: expected point-to-plane noise [m]; prior_*: how far the
    calibrated extrinsics may be off (1 sigma) [m], [rad].
    """
    if len(scales) == 0:
        raise IcpConvergenceError("ICP needs at least one scale (max distance, iterations, points), got none")
    if len(source) < 6 or len(target) < 6:
        raise IcpConvergenceError(f"ICP needs at least 6 points per cloud, got {len(source)} and {len(target)}")
    rng = rng or np.random.default_rng(0)
    T = np.eye(4) if T_init is None else np.asarray(T_init, dtype=np.float64).copy()
    tree = cKDTree(target)
    prior = np.concatenate([np.full(3, 1.0 / prior_rotation**2), np.full(3, 1.0 / prior_translation**2)])
    for scale in scales:
        if len(source) > scale.max_points:
            pick = rng.choice(len(source), scale.max_points, replace=False)
            src_all, nrm_all = source[pick], source_normals[pick]
        else:
            src_all, nrm_all = source, source_normals
        for _ in range(scale.iterations):
            p = src_all @ T[:3, :3].T + T[:3, 3]
            n = nrm_all @ T[:3, :3].T
            src, tgt, r = _correspondences(tree, target, target_normals, p, n, scale.max_distance, min_normal_cos)
            if len(src) < 6:
                break
            normal = target_normals[tgt]
            if symmetric:  # mean of both normals: less biased where the surface curves
                normal = normal + n[src]
                normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
            d = p[src] - target[tgt]  # (K, 3)
            r = np.einsum("ij,ij->i", normal, d)
            c = scale.max_distance
            w = np.where(np.abs(r) < c, (1.0 - (r / c) ** 2) ** 2, 0.0)  # Tukey on the normal residual
            # Information per correspondence: 1 / noise^2 along the normal, 1 / tangential^2 across it.
            info = (w / noise**2 - w / tangential**2)[:, None, None] * normal[:, :, None] * normal[:, None, :]
            info += (w / tangential**2)[:, None, None] * np.eye(3)
            arm = p[src] - pivot
            J = np.zeros((len(src), 3, 6))  # d p / d (w, v) for p' = p + w x (p - pivot) + v
            J[:, 0, 1], J[:, 0, 2] = arm[:, 2], -arm[:, 1]
            J[:, 1, 0], J[:, 1, 2] = -arm[:, 2], arm[:, 0]
            J[:, 2, 0], J[:, 2, 1] = arm[:, 1], -arm[:, 0]
            J[:, :, 3:] = np.eye(3)
            JtI = np.einsum("kai,kab->kib", J, info)  # (K, 6, 3)
            current = twist_about(T, pivot)
            H = np.einsum("kib,kbj->ij", JtI, J) + np.diag(prior)
            g = np.einsum("kib,kb->i", JtI, d) + prior * current
            xi = -np.linalg.solve(H, g)
            T = _step(xi, pivot) @ T
            if np.linalg.norm(xi[:3]) < 1e-6 and np.linalg.norm(xi[3:]) < 1e-6:
                break
    final = scales[-1].max_distance
    p = source @ T[:3, :3].T + T[:3, 3]
    n = source_normals @ T[:3, :3].T
    src, _, r = _correspondences(tree, target, target_normals, p, n, final, min_normal_cos)
    rmse = float(np.sqrt(np.mean(r**2))) if len(src) else float("inf")
    return IcpResult(T, len(src) / len(source), rmse, len(src))


def check_convergence(
    result: IcpResult,
    pivot: np.ndarray,
    min_fitness: float,
    max_rmse: float,
    max_translation: float,
    max_rotation: float,
    camera_name: str,
    reference_name: str,
) -> None:
    """Raise `IcpConvergenceError` if the ICP fit is poor or its correction implausibly large.

    The correction's size is measured at `pivot` (3,) [m] (the object's centre), since a
    rotation about the cell origin moves points far from it more than points near it.
    """
    twist = twist_about(result.transformation, pivot)
    angle, moved = float(np.linalg.norm(twist[:3])), float(np.linalg.norm(twist[3:]))
    problems = []
    if not result.fitness >= min_fitness:
        problems.append(f"fitness {result.fitness:.3f} < {min_fitness:.3f} (too little overlap)")
    if not result.rmse <= max_rmse:
        problems.append(f"rmse {result.rmse * 1000:.1f} mm > {max_rmse * 1000:.1f} mm")
    if moved > max_translation:
        problems.append(f"correction moves the object {moved * 100:.1f} cm > {max_translation * 100:.0f} cm")
    if angle > max_rotation:
        problems.append(f"correction rotates {np.rad2deg(angle):.1f} deg > {np.rad2deg(max_rotation):.0f} deg")
    if problems:
        raise IcpConvergenceError(
            f"ICP of camera {camera_name!r} against {reference_name!r} did not converge: {'; '.join(problems)}. "
            "The two cameras' calibrations disagree more than ICP can fix; recalibrate the extrinsics."
        )
