"""Two depth frames -> one registered object cloud in the cell frame.

Per camera: back-project the valid pixels into the cell frame and crop to the workspace
box (first, so everything after works on few points); voxel-downsample; fit the table
plane (RANSAC, horizontal prior) and keep what stands above it; keep the one object
cluster (refusing no object, several objects, or an object cut by the workspace border);
drop statistical outliers.

Across cameras: the second camera's cloud is refined against the first's by multi-scale
point-to-plane ICP, starting from the calibrated extrinsics (plus an alignment of the two
table planes), on the object and the strip of table around it, which both cameras see.
The fit is checked (fitness and rmse on the object, size of the correction) and a bad one
raises `IcpConvergenceError`. The clouds are merged, normals estimated and oriented
toward the cameras, and the result farthest-point sampled to `n_points`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
from perception.backproject import workspace_points
from perception.errors import NoObjectError, RegistrationError
from perception.frame import Frame
from perception.icp import (
    DEFAULT_SCALES,
    IcpPrior,
    IcpScale,
    ProjectiveTarget,
    check_convergence,
    point_cloud,
    refine_alignment,
)
from perception.object_cloud import ObjectCloud
from perception.sampling import farthest_point_sample, oriented_normals
from perception.segmentation import check_inside_workspace, select_object_cluster
from perception.table_plane import TablePlane, fit_table_plane

@dataclass(frozen=True)
class RegistrationOptions:
    """Tuning of `register_object`; lengths in [m], angles in [deg]."""

    pixel_stride: int = 2  # back-project every 2nd pixel: ~6 mm spacing at 1.4 m, 4x fewer points
    plane_threshold: float = 0.008  # RANSAC inlier distance to the table plane
    plane_iterations: int = 128
    max_table_tilt_deg: float = 10.0
    max_table_height: float = 0.05
    object_clearance: float = 0.012  # points this far above the table plane belong to objects
    cluster_voxel: float = 0.04  # gaps wider than about this split clusters
    min_object_points: int = 150
    large_cluster_fraction: float = 0.2  # a second cluster this big (vs the largest) is an object
    border_margin: float = 0.005
    outlier_neighbours: int = 16
    outlier_std_ratio: float = 4.0
    normal_neighbours: int = 16
    table_alignment: bool = True  # pre-align the second camera's table plane to the first's
    icp_scales: tuple[IcpScale, ...] = DEFAULT_SCALES
    icp_prior: IcpPrior = IcpPrior()
    min_icp_fitness: float = 0.05
    max_icp_rmse: float = 0.006
    max_correction_translation: float = 0.10
    max_correction_rotation_deg: float = 10.0


class CameraCloud(NamedTuple):
    """One camera's share of the scene, cell frame: object points (K, 3), their outward
    normals (K, 3), their flat pixel indices (K,), the table plane, the frame."""

    camera_name: str
    object_points: np.ndarray
    object_normals: np.ndarray
    object_pixels: np.ndarray
    plane: TablePlane
    camera_position: np.ndarray
    frame: Frame


def _camera_cloud(
    frame: Frame,
    workspace_min: np.ndarray,
    workspace_max: np.ndarray,
    options: RegistrationOptions,
    rng: np.random.Generator,
) -> CameraCloud:
    points, pixels = workspace_points(frame, workspace_min, workspace_max, stride=options.pixel_stride)
    if len(points) < options.min_object_points:
        raise NoObjectError(
            f"camera {frame.camera_name!r}: only {len(points)} points fall inside the workspace box "
            f"{workspace_min.tolist()} .. {workspace_max.tolist()} m; is the camera pointed at the table?"
        )
    plane = fit_table_plane(
        points,
        rng,
        distance_threshold=options.plane_threshold,
        iterations=options.plane_iterations,
        max_tilt=np.deg2rad(options.max_table_tilt_deg),
        max_height=options.max_table_height,
        camera_name=frame.camera_name,
    )
    above_table = plane.signed_distance(points) > options.object_clearance
    above, above_pixels = points[above_table], pixels[above_table]
    index = select_object_cluster(
        above,
        voxel_size=options.cluster_voxel,
        min_points=options.min_object_points,
        large_fraction=options.large_cluster_fraction,
        workspace_min=workspace_min,
        workspace_max=workspace_max,
        camera_name=frame.camera_name,
    )
    _, kept = point_cloud(above[index]).remove_statistical_outlier(options.outlier_neighbours, options.outlier_std_ratio)
    index = index[np.asarray(kept, dtype=np.int64)]
    object_points = above[index]
    camera_position = frame.T_world_camera[:3, 3].copy()
    normals = oriented_normals(object_points, camera_position, options.normal_neighbours)
    return CameraCloud(frame.camera_name, object_points, normals, above_pixels[index], plane, camera_position, frame)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a onto unit vector b."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.clip(a @ b, -1.0, 1.0))
    if s < 1e-12:
        return np.eye(3)
    k = axis / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * K + (1.0 - c) * K @ K


def table_alignment(moving: TablePlane, fixed: TablePlane, pivot: np.ndarray) -> np.ndarray:
    """(4, 4) cell-frame transform putting the `moving` table plane onto the `fixed` one.

    Rotates about the point of the moving plane under `pivot` (3,) [m], so the object
    above it barely moves sideways, then shifts along the fixed normal.
    """
    R = _rotation_between(moving.normal, fixed.normal)
    foot = pivot - moving.signed_distance(pivot[None])[0] * moving.normal  # on the moving plane
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, foot - R @ foot
    T[:3, 3] -= fixed.signed_distance(foot[None])[0] * fixed.normal
    return T


def _transform(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def _check_inputs(frames: Sequence[Frame], workspace_min: np.ndarray, workspace_max: np.ndarray) -> None:
    if len(frames) != 2:
        raise RegistrationError(f"register_object needs exactly 2 frames (reference, then second camera), got {len(frames)}")
    for i, frame in enumerate(frames):
        if not isinstance(frame, Frame):
            raise RegistrationError(f"frames[{i}] must be a perception.Frame, got {type(frame).__name__}")
    if workspace_min.shape != (3,) or workspace_max.shape != (3,):
        raise RegistrationError(
            f"workspace_min and workspace_max must be (3,) arrays [m], got {workspace_min.shape} and {workspace_max.shape}"
        )
    if not np.all(np.isfinite(workspace_min)) or not np.all(np.isfinite(workspace_max)) or np.any(workspace_min >= workspace_max):
        raise RegistrationError(
            f"workspace_min {workspace_min.tolist()} must be finite and below workspace_max {workspace_max.tolist()} on every axis"
        )


def register_object(
    frames: Sequence[Frame],
    workspace_min: np.ndarray,
    workspace_max: np.ndarray,
    n_points: int = 2048,
    rng: np.random.Generator | int | None = None,
    options: RegistrationOptions = RegistrationOptions(),
) -> ObjectCloud:
    """Register two frames into one `ObjectCloud` of exactly `n_points` points.

    frames: (reference camera, second camera); their T_world_camera are the calibrated
    extrinsics, the initial guess for ICP. workspace_min/max: (3,) corners of the crop box
    in the cell frame [m]. rng: seeds RANSAC and sampling (an int seed, a Generator, or
    None for seed 0, so the same frames give the same cloud).
    Raises a `RegistrationError` subclass (no table, no object, several objects, object
    cut by the workspace border, ICP not converged) or `CaptureError` (empty depth).
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    workspace_min = np.asarray(workspace_min, dtype=np.float64).reshape(-1)
    workspace_max = np.asarray(workspace_max, dtype=np.float64).reshape(-1)
    _check_inputs(frames, workspace_min, workspace_max)
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(0 if rng is None else rng)

    clouds = [_camera_cloud(frame, workspace_min, workspace_max, options, rng) for frame in frames]
    reference, second = clouds
    timings["segment"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    pivot = reference.object_points.mean(axis=0)
    T_init = table_alignment(second.plane, reference.plane, pivot) if options.table_alignment else np.eye(4)
    target = ProjectiveTarget(
        reference.object_points, reference.object_normals, reference.object_pixels, reference.frame, options.pixel_stride
    )
    icp = refine_alignment(
        second.object_points, second.object_normals, target, pivot, T_init, options.icp_scales, options.icp_prior
    )
    check_convergence(
        icp,
        pivot,
        min_fitness=options.min_icp_fitness,
        max_rmse=options.max_icp_rmse,
        max_translation=options.max_correction_translation,
        max_rotation=np.deg2rad(options.max_correction_rotation_deg),
        camera_name=second.camera_name,
        reference_name=reference.camera_name,
    )
    T_correction = icp.transformation
    timings["icp"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    merged = np.concatenate([reference.object_points, _transform(second.object_points, T_correction)])
    normals = np.concatenate([reference.object_normals, second.object_normals @ T_correction[:3, :3].T])
    check_inside_workspace(merged, workspace_min, workspace_max, options.border_margin)
    points, normals, n_unique = farthest_point_sample(merged, normals, n_points, rng)
    timings["merge"] = time.perf_counter() - t2
    timings["total"] = time.perf_counter() - t0

    lo, hi = merged.min(axis=0), merged.max(axis=0)
    return ObjectCloud(
        points=points,
        normals=normals,
        T_correction=T_correction,
        icp_fitness=icp.fitness,
        icp_rmse=icp.rmse,
        plane_residuals=tuple(c.plane.residual for c in clouds),
        table_planes=tuple(c.plane for c in clouds),
        points_per_camera=tuple(len(c.object_points) for c in clouds),
        camera_names=tuple(c.camera_name for c in clouds),
        centre=(lo + hi) / 2.0,
        extent=hi - lo,
        n_unique=n_unique,
        timings=timings,
    )
