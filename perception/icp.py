"""Multi-scale robust ICP (Open3D) refining one camera's object cloud against another's.

Both clouds are already in the cell frame through the calibrated extrinsics, so ICP only
corrects the calibration error: it starts from the given guess (identity, or the table
planes' alignment) and runs coarse to fine, each stage on clouds voxel-thinned to its own
resolution with a shrinking correspondence distance (5 -> 2 -> 1 cm) and a Tukey kernel
as wide as that distance, so only what both cameras see pulls.

Why symmetric point-to-plane by default: two cameras facing each other share little of
the object (its top, its edges, faces seen edge-on). Most of that is horizontal, so plain
point-to-plane (residual along the target normal only) barely observes x, y and yaw and
its 6x6 solve jumps along them (measured: 90 deg flips on square box tops). The symmetric
objective (residual along the sum of both normals, Rusinkiewicz 2019) uses the edges
where the two views' normals differ and stays put; `method="point_to_plane"` is kept for
comparison in the benchmark.
"""

from __future__ import annotations

from typing import Literal, NamedTuple, Sequence

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from perception.errors import IcpConvergenceError

reg = o3d.pipelines.registration
IcpMethod = Literal["regularised", "symmetric", "point_to_plane"]
METHODS: tuple[str, ...] = ("regularised", "symmetric", "point_to_plane")


class IcpScale(NamedTuple):
    """One ICP stage: voxel size [m], max correspondence distance [m], max iterations."""

    voxel_size: float
    max_distance: float
    iterations: int


DEFAULT_SCALES: tuple[IcpScale, ...] = (
    IcpScale(0.012, 0.05, 15),
    IcpScale(0.008, 0.02, 15),
    IcpScale(0.005, 0.01, 15),
)


class IcpResult(NamedTuple):
    """The correction (4, 4) mapping source points onto the target (cell frame) and its fit.

    fitness: fraction of source points with a target point within the final distance;
    rmse: RMS distance of those pairs [m]; n_correspondences.
    """

    transformation: np.ndarray
    fitness: float
    rmse: float
    n_correspondences: int


def point_cloud(points: np.ndarray, normals: np.ndarray | None = None) -> o3d.geometry.PointCloud:
    """Open3D cloud of (N, 3) points [m] and optional (N, 3) normals."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, dtype=np.float64))
    return pcd


def _thinned(pcd: o3d.geometry.PointCloud, voxel_size: float) -> o3d.geometry.PointCloud:
    thin = pcd.voxel_down_sample(voxel_size)
    thin.normalize_normals()  # voxel thinning averages the normals
    return thin


class IcpPrior(NamedTuple):
    """How the regularised ICP weighs data and calibration.

    noise: std of a point-to-plane residual [m]; tangential: std of the in-plane offset
    of a matched pair [m] (uses the outline of faces both cameras see; inf = pure
    point-to-plane); translation / rotation: 1 sigma of the extrinsic error [m], [rad];
    min_normal_cos: pairs whose outward normals differ by more are not the same surface.
    """

    noise: float = 0.002
    tangential: float = 0.01
    translation: float = 0.03
    rotation: float = np.deg2rad(3.0)
    min_normal_cos: float = float(np.cos(np.deg2rad(45.0)))


def _skew_rows(a: np.ndarray) -> np.ndarray:
    """(K, 3, 3) with [a]_x for each row of (K, 3) a."""
    S = np.zeros((len(a), 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -a[:, 2], a[:, 1]
    S[:, 1, 0], S[:, 1, 2] = a[:, 2], -a[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -a[:, 1], a[:, 0]
    return S


def rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation matrix of rotation vector w [rad]."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    K = _skew_rows((w / angle)[None])[0]
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def rotation_to_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of rotation matrix R (angle below pi)."""
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return axis / 2.0 if angle < 1e-9 else axis * (angle / (2.0 * np.sin(angle)))


def _regularised_icp(
    source: o3d.geometry.PointCloud,
    target: o3d.geometry.PointCloud,
    T: np.ndarray,
    scales: Sequence[IcpScale],
    prior: IcpPrior,
    pivot: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Newton on  sum_i w_i e_i^T I_i e_i + prior(T)  (see the module docstring).

    e_i = T p_i - q_i for compatible nearest pairs, I_i = n n^T / noise^2 +
    (1 - n n^T) / tangential^2 with the target normal n, w_i Tukey on n . e_i; the prior
    is a Gaussian on the twist of T about `pivot` (identity = the calibrated extrinsics).
    Returns T and the final pairs' (point-to-plane residuals, source indices).
    """
    P = np.concatenate([np.full(3, 1.0 / prior.rotation**2), np.full(3, 1.0 / prior.translation**2)])
    a, b = 1.0 / prior.noise**2, 1.0 / prior.tangential**2
    residual, matched = np.zeros(0), np.zeros(0, dtype=int)
    for scale in scales:
        src, tgt = _thinned(source, scale.voxel_size), _thinned(target, scale.voxel_size)
        p0, n0 = np.asarray(src.points), np.asarray(src.normals)
        q, m = np.asarray(tgt.points), np.asarray(tgt.normals)
        tree = cKDTree(q)
        c = scale.max_distance
        for _ in range(scale.iterations):
            p, n = p0 @ T[:3, :3].T + T[:3, 3], n0 @ T[:3, :3].T
            distance, index = tree.query(p, k=1, distance_upper_bound=c)
            found = np.flatnonzero(np.isfinite(distance))
            pair = index[found]
            keep = np.einsum("ij,ij->i", n[found], m[pair]) >= prior.min_normal_cos
            found, pair = found[keep], pair[keep]
            if len(found) < 6:
                break
            e = p[found] - q[pair]  # (K, 3)
            normal = m[pair]
            r = np.einsum("ij,ij->i", normal, e)
            w = np.where(np.abs(r) < c, (1.0 - (r / c) ** 2) ** 2, 0.0)  # Tukey, width = this scale's distance
            info = (a - b) * normal[:, :, None] * normal[:, None, :] + b * np.eye(3)  # (K, 3, 3)
            info *= w[:, None, None]
            J = np.concatenate([-_skew_rows(p[found] - pivot), np.broadcast_to(np.eye(3), (len(found), 3, 3))], axis=2)
            JtI = np.einsum("kai,kab->kib", J, info)  # (K, 6, 3)
            current = np.concatenate([rotation_to_vector(T[:3, :3]), T[:3, :3] @ pivot + T[:3, 3] - pivot])
            H = np.einsum("kib,kbj->ij", JtI, J) + np.diag(P)
            g = np.einsum("kib,kb->i", JtI, e) + P * current
            xi = -np.linalg.solve(H, g)  # (rotation vector, shift of the pivot)
            step = np.eye(4)
            step[:3, :3] = rotation_from_vector(xi[:3])
            step[:3, 3] = xi[3:] + pivot - step[:3, :3] @ pivot
            T = step @ T
            residual, matched = r, found
            if np.linalg.norm(xi[:3]) < 1e-6 and np.linalg.norm(xi[3:]) < 1e-6:
                break
    return T, residual, matched


def refine_alignment(
    source: np.ndarray,
    source_normals: np.ndarray,
    target: np.ndarray,
    target_normals: np.ndarray,
    T_init: np.ndarray | None = None,
    scales: Sequence[IcpScale] = DEFAULT_SCALES,
    method: IcpMethod = "regularised",
    prior: IcpPrior = IcpPrior(),
    pivot: np.ndarray | None = None,
) -> IcpResult:
    """ICP of (N, 3) `source` onto (M, 3) `target` (cell frame [m]), coarse to fine.

    Normals are (N, 3) / (M, 3), unit, oriented outward. Returns the transform mapping
    source points onto the target, with fitness and rmse at the finest scale.
    """
    if len(scales) == 0:
        raise IcpConvergenceError("ICP needs at least one scale (voxel size, max distance, iterations), got none")
    if method not in METHODS:
        raise IcpConvergenceError(f"ICP method {method!r} does not exist. Available methods: {list(METHODS)}")
    if len(source) < 6 or len(target) < 6:
        raise IcpConvergenceError(f"ICP needs at least 6 points per cloud, got {len(source)} and {len(target)}")
    T = np.eye(4) if T_init is None else np.asarray(T_init, dtype=np.float64).copy()
    source_pcd, target_pcd = point_cloud(source, source_normals), point_cloud(target, target_normals)
    if method == "regularised":
        pivot = np.mean(target, axis=0) if pivot is None else np.asarray(pivot, dtype=np.float64)
        T, residual, matched = _regularised_icp(source_pcd, target_pcd, T, scales, prior, pivot)
        n_source = len(_thinned(source_pcd, scales[-1].voxel_size).points)
        rmse = float(np.sqrt(np.mean(residual**2))) if len(residual) else float("inf")
        return IcpResult(T, len(matched) / max(n_source, 1), rmse, len(matched))
    result = reg.RegistrationResult()
    for scale in scales:
        src, tgt = _thinned(source_pcd, scale.voxel_size), _thinned(target_pcd, scale.voxel_size)
        loss = reg.TukeyLoss(k=scale.max_distance)
        criteria = reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=scale.iterations)
        if method == "symmetric":
            result = reg.registration_symmetric_icp(
                src, tgt, scale.max_distance, T, reg.TransformationEstimationSymmetric(loss), criteria
            )
        else:
            result = reg.registration_icp(
                src, tgt, scale.max_distance, T, reg.TransformationEstimationPointToPlane(loss), criteria
            )
        T = np.asarray(result.transformation).copy()
    return IcpResult(T, float(result.fitness), float(result.inlier_rmse), len(result.correspondence_set))


def rotation_angle(T: np.ndarray) -> float:
    """Rotation angle of the (4, 4) or (3, 3) transform [rad]."""
    return float(np.arccos(np.clip((np.trace(T[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))


def displacement_at(T: np.ndarray, point: np.ndarray) -> float:
    """How far the (4, 4) transform moves `point` (3,) [m]."""
    return float(np.linalg.norm(T[:3, :3] @ point + T[:3, 3] - point))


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
    T = result.transformation
    moved, angle = displacement_at(T, pivot), rotation_angle(T)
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
