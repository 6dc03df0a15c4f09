"""Projective point-to-plane ICP refining the second camera against the reference camera.

Both clouds are already in the cell frame through the calibrated extrinsics, so ICP only
corrects the calibration error, coarse to fine (correspondence distance 5 -> 2 -> 1 cm,
Tukey kernel as wide as the stage's distance).

Pairs are found by projection, not nearest neighbours: each second-camera point is
projected into the reference camera's image and paired with the reference point seen
through that pixel, if it lies within the stage's distance and its outward normal is
within 45 deg. So a pair exists only where the reference camera sees the same surface:
the overlap region. It is O(N), no k-d tree.

The two cameras face each other (y = +-1.15 m) and share mostly horizontal surfaces (the
object's top), which pin tilt and height but barely observe sliding and yaw. Measured on
the simulated Kinects (noise and per-camera depth bias), a plain Gauss-Newton / Open3D
point-to-plane or symmetric ICP then slides 1-4 cm away from a perfect calibration. Each
step here is therefore taken only along the eigen-directions of the data Hessian that the
pairs pin to better than `IcpPrior.degenerate_std` (rotations scaled to motion at
`IcpPrior.length`); the other directions keep the calibrated extrinsics. With
`degenerate_std=None` a Gaussian prior on the twist is used instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import open3d as o3d

from perception.backproject import project
from perception.errors import IcpConvergenceError
from perception.frame import Frame


class IcpScale(NamedTuple):
    """One ICP stage: max correspondence distance [m] and max iterations."""

    max_distance: float
    iterations: int


DEFAULT_SCALES: tuple[IcpScale, ...] = (IcpScale(0.05, 10), IcpScale(0.02, 10), IcpScale(0.01, 15))


class IcpPrior(NamedTuple):
    """Weights of the ICP objective.

    noise: std of a point-to-plane residual [m]; translation / rotation: 1 sigma of the
    extrinsic error [m], [rad]; min_normal_cos: pairs whose outward normals differ more
    are not the same surface; length: [m] that turns a rotation into a motion when the
    observability of the fit is reported and thresholded; degenerate_std: [m] a Gauss-Newton
    step moves only along motions the shared surfaces pin to within this (eigen-directions
    of the data Hessian), the others keep the calibration (measured on the simulated
    Kinects: unpinned motions otherwise drift 1-4 cm from a perfect calibration); None
    uses the Gaussian prior instead.
    """

    noise: float = 0.002
    translation: float = 0.03
    rotation: float = float(np.deg2rad(3.0))
    min_normal_cos: float = float(np.cos(np.deg2rad(45.0)))
    length: float = 0.3
    degenerate_std: float | None = 0.0003


class IcpResult(NamedTuple):
    """The correction (4, 4) mapping source points onto the target (cell frame) and its fit.

    fitness: fraction of source points paired at the final distance; rmse: RMS of their
    point-to-plane residuals [m]; n_correspondences; weakest_std: how well the data pins
    the least observed motion [m] (rotations counted as motion at `IcpPrior.length`).
    """

    transformation: np.ndarray
    fitness: float
    rmse: float
    n_correspondences: int
    weakest_std: float


def point_cloud(points: np.ndarray, normals: np.ndarray | None = None) -> o3d.geometry.PointCloud:
    """Open3D cloud of (N, 3) points [m] and optional (N, 3) normals."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, dtype=np.float64))
    return pcd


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


def rotation_angle(T: np.ndarray) -> float:
    """Rotation angle of the (4, 4) or (3, 3) transform [rad]."""
    return float(np.arccos(np.clip((np.trace(T[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))


def displacement_at(T: np.ndarray, point: np.ndarray) -> float:
    """How far the (4, 4) transform moves `point` (3,) [m]."""
    return float(np.linalg.norm(T[:3, :3] @ point + T[:3, 3] - point))


class ProjectiveTarget:
    """The reference camera's object points, looked up by pixel.

    points, normals: (M, 3) cell frame; pixels: (M,) flat pixel index of each point in
    `frame`'s depth image; stride: the pixel grid the points were taken on.
    """

    def __init__(self, points: np.ndarray, normals: np.ndarray, pixels: np.ndarray, frame: Frame, stride: int) -> None:
        self.points, self.normals, self.frame, self.stride = points, normals, frame, stride
        h, w = frame.depth.shape
        self.lookup = np.full(h * w, -1, dtype=np.int64)
        self.lookup[pixels] = np.arange(len(pixels))

    def pair(
        self, p: np.ndarray, n: np.ndarray, max_distance: float, min_normal_cos: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Indices (source, target) of the pairs: same pixel, within `max_distance`, compatible normals."""
        h, w = self.frame.depth.shape
        u, v, z = project(p, self.frame)
        s = self.stride
        col, row = np.rint(u / s).astype(np.int64) * s, np.rint(v / s).astype(np.int64) * s
        inside = (z > 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        src = np.flatnonzero(inside)
        tgt = self.lookup[row[src] * w + col[src]]
        seen = tgt >= 0
        src, tgt = src[seen], tgt[seen]
        close = np.einsum("ij,ij->i", p[src] - self.points[tgt], p[src] - self.points[tgt]) < max_distance**2
        src, tgt = src[close], tgt[close]
        facing = np.einsum("ij,ij->i", n[src], self.normals[tgt]) >= min_normal_cos
        return src[facing], tgt[facing]


def refine_alignment(
    source: np.ndarray,
    source_normals: np.ndarray,
    target: ProjectiveTarget,
    pivot: np.ndarray,
    T_init: np.ndarray | None = None,
    scales: Sequence[IcpScale] = DEFAULT_SCALES,
    prior: IcpPrior = IcpPrior(),
    max_points: int = 3000,
    rng: np.random.Generator | None = None,
) -> IcpResult:
    """Projective point-to-plane ICP of (N, 3) `source` (normals (N, 3)) onto `target`.

    pivot: (3,) [m], centre of the twist and of the prior (the object centre). The
    iterations use at most `max_points` source points (drawn with `rng`); the final fit is
    measured on all. Returns the cell-frame transform mapping source onto the target.
    """
    if len(scales) == 0:
        raise IcpConvergenceError("ICP needs at least one scale (max distance, iterations), got none")
    if len(source) < 6 or len(target.points) < 6:
        raise IcpConvergenceError(f"ICP needs at least 6 points per cloud, got {len(source)} and {len(target.points)}")
    T = np.eye(4) if T_init is None else np.asarray(T_init, dtype=np.float64).copy()
    all_source, all_normals = source, source_normals
    if len(source) > max_points:
        pick = (rng or np.random.default_rng(0)).choice(len(source), max_points, replace=False)
        source, source_normals = source[pick], source_normals[pick]
    P = np.concatenate([np.full(3, 1.0 / prior.rotation**2), np.full(3, 1.0 / prior.translation**2)])
    weight_scale = 1.0 / prior.noise**2
    H_data = np.zeros((6, 6))
    for scale in scales:
        c = scale.max_distance
        for _ in range(scale.iterations):
            p, n = source @ T[:3, :3].T + T[:3, 3], source_normals @ T[:3, :3].T
            src, tgt = target.pair(p, n, c, prior.min_normal_cos)
            if len(src) < 6:
                break
            normal = target.normals[tgt]
            r = np.einsum("ij,ij->i", normal, p[src] - target.points[tgt])  # (K,) point-to-plane
            w = np.where(np.abs(r) < c, (1.0 - (r / c) ** 2) ** 2, 0.0) * weight_scale  # Tukey
            J = np.concatenate([np.cross(p[src] - pivot, normal), normal], axis=1)  # (K, 6): d r / d (w, v)
            H_data = (J * w[:, None]).T @ J
            g = (J * w[:, None]).T @ r
            current = np.concatenate([rotation_to_vector(T[:3, :3]), T[:3, :3] @ pivot + T[:3, 3] - pivot])
            if prior.degenerate_std is None:
                xi = -np.linalg.solve(H_data + np.diag(P), g + P * current)  # (rotation vector, pivot shift)
            else:  # step only along directions the data pins to within degenerate_std
                S = np.concatenate([np.full(3, prior.length), np.ones(3)])
                values, vectors = np.linalg.eigh(H_data / np.outer(S, S))
                seen = 1.0 / np.sqrt(np.maximum(values, 1e-30)) <= prior.degenerate_std
                coeff = np.where(seen, -(vectors.T @ (g / S)) / np.maximum(values, 1e-30), 0.0)
                xi = (vectors @ coeff) / S
            step = np.eye(4)
            step[:3, :3] = rotation_from_vector(xi[:3])
            step[:3, 3] = xi[3:] + pivot - step[:3, :3] @ pivot
            T = step @ T
            if np.linalg.norm(xi[:3]) * prior.length < 1e-6 and np.linalg.norm(xi[3:]) < 1e-6:
                break
    p, n = all_source @ T[:3, :3].T + T[:3, 3], all_normals @ T[:3, :3].T
    final = scales[-1].max_distance
    src, tgt = target.pair(p, n, final, prior.min_normal_cos)
    r = np.einsum("ij,ij->i", target.normals[tgt], p[src] - target.points[tgt])
    rmse = float(np.sqrt(np.mean(r**2))) if len(r) else float("inf")
    S = np.concatenate([np.full(3, prior.length), np.ones(3)])
    values = np.linalg.eigvalsh(H_data / np.outer(S, S))
    weakest = float(1.0 / np.sqrt(max(values[0], 1e-30)))
    return IcpResult(T, len(src) / len(all_source), rmse, len(src), weakest)


def correction_problems(T: np.ndarray, pivot: np.ndarray, max_translation: float, max_rotation: float) -> list[str]:
    """What is implausible about a cell-frame correction T, measured at `pivot` (3,) [m]."""
    moved, angle = displacement_at(T, pivot), rotation_angle(T)
    problems = []
    if moved > max_translation:
        problems.append(f"correction moves the object {moved * 100:.1f} cm > {max_translation * 100:.0f} cm")
    if angle > max_rotation:
        problems.append(f"correction rotates {np.rad2deg(angle):.1f} deg > {np.rad2deg(max_rotation):.0f} deg")
    return problems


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
    problems = []
    if not result.fitness >= min_fitness:
        problems.append(f"fitness {result.fitness:.3f} < {min_fitness:.3f} (too little overlap)")
    if not result.rmse <= max_rmse:
        problems.append(f"rmse {result.rmse * 1000:.1f} mm > {max_rmse * 1000:.1f} mm")
    problems += correction_problems(result.transformation, pivot, max_translation, max_rotation)
    if problems:
        raise IcpConvergenceError(
            f"ICP of camera {camera_name!r} against {reference_name!r} did not converge: {'; '.join(problems)}. "
            "The two cameras' calibrations disagree more than ICP can fix; recalibrate the extrinsics."
        )
