"""Two depth frames -> one registered object cloud in the cell frame, and a check of the calibration.

Per camera (`_camera_cloud`): drop mixed ("flying") pixels at depth edges whatever the
sensor did (`perception.mixed_pixels`); back-project every 2nd pixel into the cell frame
and crop to the workspace box first, so everything after works on few points; fit the
table plane (own vectorised RANSAC with a horizontal prior, least-squares refit; refuses
a table tilted or shifted beyond the limits, i.e. a camera far off); keep what stands
above it; keep the one object cluster (voxel connectivity; refuses no object or
several); drop statistical outliers on the pixel grid; estimate normals facing the camera.

The calibration (`cell calibrate`: a board, both arms, both cameras) is trusted; the
capture checks it (`perception.calibration_check`). Each camera against the table: its
plane gives tilt and height, its view of the known rectangle's edges slide and yaw
(`perception.table_edges`). The pair: projective point-to-plane ICP on the surfaces both
cameras see (`perception.icp`: 5 -> 2 -> 1 cm, Tukey kernel; only along motions those
surfaces pin), started from the table-based alignment. A correction of the second camera
is applied only from what the shared surfaces say and only in components larger than
their uncertainty; a camera or the pair off by more than 5 mm / 0.5 deg at the object is
reported as `calibration_drift` (the cloud still comes back; `cell run` stops). A poor
fit or cameras that see through each other's points (`perception.consistency`) still
raise `IcpConvergenceError`. The clouds are merged, the object checked against the
workspace border, and the result farthest-point sampled to exactly `n_points` with unit
normals.

Measured in benchmarks/bench_perception.py (the simulated Kinects with named error
settings, a simulated `cell calibrate` first): see the report of that script.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from perception.backproject import workspace_points
from perception.calibration_check import (
    CalibrationCheckOptions,
    check_calibration,
    shared_surface_part,
    significant_part,
)
from perception.consistency import free_space_violations
from perception.errors import IcpConvergenceError, NoObjectError, RegistrationError
from perception.frame import Frame
from perception.icp import (
    DEFAULT_SCALES,
    IcpPrior,
    IcpScale,
    ProjectiveTarget,
    check_convergence,
    correction_problems,
    refine_alignment,
    rotation_from_vector,
    rotation_to_vector,
)
from perception.mixed_pixels import drop_mixed_pixels
from perception.object_cloud import ObjectCloud
from perception.organized import PixelGrid, grid_inliers
from perception.sampling import farthest_point_sample, oriented_normals
from perception.segmentation import check_inside_workspace, select_object_cluster
from perception.table_edges import TableEdgeFit, TableEdgeOptions, TableRectangle, fit_table_edges, no_table_fit
from perception.table_plane import TablePlane, fit_table_plane

TABLE_TOP = TablePlane(np.array([0.0, 0.0, 1.0]), 0.0, 0.0, 0, 0.0, 0.0)  # the cell's table: z = 0


@dataclass(frozen=True)
class RegistrationOptions:
    """Tuning of `register_object`; lengths in [m], angles in [deg]."""

    pixel_stride: int = 2  # back-project every 2nd pixel: ~6 mm spacing at 1.4 m, 4x fewer points
    drop_mixed_pixels: bool = (
        True  # drop flying pixels at depth edges, whatever the sensor did (`perception.mixed_pixels`)
    )
    plane_threshold: float = 0.008  # RANSAC inlier distance to the table plane
    plane_iterations: int = 100
    plane_sample: int = 3000  # RANSAC scores candidate planes on this many points
    max_table_tilt_deg: float = 10.0
    max_table_height: float = 0.05
    object_clearance: float = 0.012  # points this far above the table plane belong to objects
    cluster_voxel: float = 0.04  # gaps wider than about this split clusters
    min_object_points: int = 150
    large_cluster_fraction: float = 0.2  # a second cluster this big (vs the largest) is an object
    border_margin: float = 0.005
    outlier_std_ratio: float = 3.0  # on the mean distance to the 8 pixel-grid neighbours
    normal_neighbours: int = 16
    outlier_radius: float = 0.02  # a missing grid neighbour counts as this far [m]
    table_alignment: bool = True  # pre-align the second camera's table plane to the first's
    table_edges: TableEdgeOptions = TableEdgeOptions()  # fit of the known table rectangle (slide, yaw)
    icp_scales: tuple[IcpScale, ...] = DEFAULT_SCALES
    icp_prior: IcpPrior = IcpPrior()
    icp_max_points: int = 3000
    min_icp_fitness: float = 0.05  # below: too little shared surface for ICP
    free_space_margin: float = 0.03  # a point this far in front of the other camera's surface is in its free space
    explained_radius: float = 0.025  # ... unless this close to a point the other camera saw (thin parts)
    max_free_space_violations: float = 0.25  # fraction of object points allowed there, unexplained (edges, noise)
    max_icp_rmse: float = 0.006
    max_correction_translation: float = 0.10
    max_correction_rotation_deg: float = 10.0
    check: CalibrationCheckOptions = CalibrationCheckOptions()  # what counts as drift, what is applied


class CameraCloud(NamedTuple):
    """One camera's share of the scene, cell frame: object points (K, 3), their outward
    normals (K, 3), their flat pixel indices (K,), the table plane, the frame (mixed pixels
    dropped) and the sensor's own depth image."""

    camera_name: str
    object_points: np.ndarray
    object_normals: np.ndarray
    object_pixels: np.ndarray
    plane: TablePlane
    camera_position: np.ndarray
    frame: Frame
    raw_depth: np.ndarray  # (H, W) the sensor's depth, before mixed pixels were dropped


def _camera_cloud(
    frame: Frame,
    workspace_min: np.ndarray,
    workspace_max: np.ndarray,
    options: RegistrationOptions,
    rng: np.random.Generator,
) -> CameraCloud:
    raw_depth = frame.depth
    if options.drop_mixed_pixels:
        frame = drop_mixed_pixels(frame)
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
        ransac_points=options.plane_sample,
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
    grid = PixelGrid(above[index], above_pixels[index], frame.depth.shape, options.pixel_stride)
    keep = grid_inliers(grid, options.outlier_std_ratio, options.outlier_radius)
    index = index[keep]
    object_points = above[index]
    camera_position = frame.T_world_camera[:3, 3].copy()
    normals = oriented_normals(object_points, camera_position, options.normal_neighbours)
    return CameraCloud(
        frame.camera_name, object_points, normals, above_pixels[index], plane, camera_position, frame, raw_depth
    )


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


def _table_edge_fits(
    clouds: Sequence[CameraCloud],
    T_planes: Sequence[np.ndarray],
    table: TableRectangle | None,
    pivot: np.ndarray,
    options: TableEdgeOptions,
) -> tuple[TableEdgeFit, ...]:
    """Each camera's in-plane fit of the known table rectangle, after its plane alignment."""
    if table is None:
        return tuple(no_table_fit("no_table_given") for _ in clouds)
    return tuple(
        fit_table_edges(c.frame, c.plane, T, table, pivot, options, c.raw_depth) for c, T in zip(clouds, T_planes)
    )


def _keep_edge_pinned(T_icp: np.ndarray, T_init: np.ndarray, edges: TableEdgeFit, pivot: np.ndarray) -> np.ndarray:
    """T_icp with the motions the table edges pinned (x, y, yaw at `pivot`) put back to T_init's.

    Facing cameras' shared surfaces observe slide and yaw poorly (a flat top, a thin
    frame): where the edges saw them, ICP's estimate of them is the worse one.
    """
    if not any(edges.pinned):
        return T_icp
    delta = T_icp @ np.linalg.inv(T_init)
    rotation = rotation_to_vector(delta[:3, :3])
    shift = delta[:3, :3] @ pivot + delta[:3, 3] - pivot
    x, y, yaw = edges.pinned
    rotation[2] = 0.0 if yaw else rotation[2]
    shift[0], shift[1] = (0.0 if x else shift[0]), (0.0 if y else shift[1])
    kept = np.eye(4)
    kept[:3, :3] = rotation_from_vector(rotation)
    kept[:3, 3] = pivot + shift - kept[:3, :3] @ pivot
    return kept @ T_init


def _corrected(frame: Frame, T_correction: np.ndarray) -> Frame:
    return replace(frame, T_world_camera=T_correction @ frame.T_world_camera)


def _transform(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def _check_inputs(frames: Sequence[Frame], workspace_min: np.ndarray, workspace_max: np.ndarray) -> None:
    if len(frames) != 2:
        raise RegistrationError(
            f"register_object needs exactly 2 frames (reference, then second camera), got {len(frames)}"
        )
    for i, frame in enumerate(frames):
        if not isinstance(frame, Frame):
            raise RegistrationError(f"frames[{i}] must be a perception.Frame, got {type(frame).__name__}")
    if workspace_min.shape != (3,) or workspace_max.shape != (3,):
        raise RegistrationError(
            f"workspace_min and workspace_max must be (3,) arrays [m], got {workspace_min.shape} and {workspace_max.shape}"
        )
    if (
        not np.all(np.isfinite(workspace_min))
        or not np.all(np.isfinite(workspace_max))
        or np.any(workspace_min >= workspace_max)
    ):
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
    table: TableRectangle | None = None,
) -> ObjectCloud:
    """Register two frames into one `ObjectCloud` of exactly `n_points` points.

    frames: (reference camera, second camera); their T_world_camera are the calibrated
    extrinsics, the initial guess for ICP. workspace_min/max: (3,) corners of the crop box
    in the cell frame [m]. rng: seeds RANSAC and sampling (an int seed, a Generator, or
    None for seed 0, so the same frames give the same cloud). table: the table top's size
    (centred on the cell origin, axis-aligned, top at z = 0); with it each camera's view of
    the table edges fixes its in-plane slide and yaw (`perception.table_edges`), without it
    those keep the calibration (the fits' status is "no_table_given").
    Raises a `RegistrationError` subclass (no table, no object, several objects, object
    cut by the workspace border, ICP not converged) or `CaptureError` (empty depth).
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    workspace_min = np.asarray(workspace_min, dtype=np.float64).reshape(-1)
    workspace_max = np.asarray(workspace_max, dtype=np.float64).reshape(-1)
    _check_inputs(frames, workspace_min, workspace_max)
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points <= 0:
        raise RegistrationError(f"n_points must be a positive integer, got {n_points!r}")
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(0 if rng is None else rng)

    clouds = [_camera_cloud(frame, workspace_min, workspace_max, options, rng) for frame in frames]
    reference, second = clouds
    timings["segment"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    pivot = reference.object_points.mean(axis=0)
    # each camera against the table: its plane (tilt, height), then its edges (slide, yaw)
    T_planes = [table_alignment(c.plane, TABLE_TOP, pivot) if options.table_alignment else np.eye(4) for c in clouds]
    edge_fits = _table_edge_fits(clouds, T_planes, table, pivot, options.table_edges)
    T_table = [fit.T_correction @ T for fit, T in zip(edge_fits, T_planes)]
    T_init = np.linalg.inv(T_table[0]) @ T_table[1]  # the second camera into the reference's view of the table
    target = ProjectiveTarget(
        reference.object_points,
        reference.object_normals,
        reference.object_pixels,
        reference.frame,
        options.pixel_stride,
    )
    icp = refine_alignment(
        second.object_points,
        second.object_normals,
        target,
        pivot,
        T_init,
        options.icp_scales,
        options.icp_prior,
        max_points=options.icp_max_points,
        rng=rng,
    )
    icp = icp._replace(transformation=_keep_edge_pinned(icp.transformation, T_init, edge_fits[1], pivot))
    shared_enough = icp.fitness >= options.min_icp_fitness
    # Too little shared surface for ICP (an open bin's walls are seen from inside by one
    # camera and from outside by the other): keep the table alignment, if consistent.
    T_correction = icp.transformation if shared_enough else T_init
    second_points = _transform(second.object_points, T_correction)
    margin = options.free_space_margin
    violations = max(
        free_space_violations(
            second_points, reference.frame, margin, reference.object_points, options.explained_radius
        ),
        free_space_violations(
            reference.object_points,
            _corrected(second.frame, T_correction),
            margin,
            second_points,
            options.explained_radius,
        ),
    )
    consistent = violations <= options.max_free_space_violations
    max_rotation = np.deg2rad(options.max_correction_rotation_deg)
    if shared_enough:
        check_convergence(
            icp,
            pivot,
            min_fitness=options.min_icp_fitness,
            max_rmse=options.max_icp_rmse,
            max_translation=options.max_correction_translation,
            max_rotation=max_rotation,
            camera_name=second.camera_name,
            reference_name=reference.camera_name,
        )
    elif problems := correction_problems(T_init, pivot, options.max_correction_translation, max_rotation):
        raise IcpConvergenceError(
            f"the table planes of {second.camera_name!r} and {reference.camera_name!r} need a correction that is too "
            f"large ({'; '.join(problems)}) and the views share too little surface to check it: recalibrate."
        )
    if not consistent:
        overlap = "" if shared_enough else f" and they share almost no surface (ICP fitness {icp.fitness:.3f})"
        raise IcpConvergenceError(
            f"cameras {reference.camera_name!r} and {second.camera_name!r} disagree: {violations:.0%} of one camera's "
            f"object points lie where the other sees through to a farther surface, far from anything it saw (allowed: "
            f"{options.max_free_space_violations:.0%}){overlap}. ICP did not converge to a consistent alignment; "
            "the calibrations are off by more than it can correct (e.g. several cm sideways): run `cell calibrate`."
        )
    mode = "icp" if shared_enough else "table_only"
    T_estimate = shared_surface_part(T_correction, pivot, edge_fits[1].pinned)
    # ICP steps only along motions pinned to `degenerate_std`, the rest come from the table
    # edges (pinned to `max_std`): the fit's own uncertainty is at most the larger of them.
    fit_std = max(options.icp_prior.degenerate_std or 0.0, options.table_edges.max_std)
    T_correction = significant_part(T_estimate, pivot, fit_std, options.icp_prior.length, options.check)
    second_points = _transform(second.object_points, T_correction)
    unchecked = tuple(
        f"{cloud.camera_name} {axis}"
        for cloud, fit in zip(clouds, edge_fits)
        for axis, pinned in zip(("x", "y", "yaw"), fit.pinned)
        if not pinned
    )
    calibration = check_calibration(
        (reference.camera_name, second.camera_name),
        (T_table[0], T_table[1]),
        (edge_fits[0].std, edge_fits[1].std),
        T_estimate,
        T_correction,
        pivot,
        unchecked,
        options.check,
    )
    timings["icp"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    merged = np.concatenate([reference.object_points, second_points])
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
        icp_weakest_std=icp.weakest_std,
        free_space_violations=violations,
        registration_mode=mode,
        plane_residuals=tuple(c.plane.residual for c in clouds),
        table_planes=tuple(c.plane for c in clouds),
        table_edges=edge_fits,
        calibration_check=calibration,
        points_per_camera=tuple(len(c.object_points) for c in clouds),
        camera_names=tuple(c.camera_name for c in clouds),
        centre=(lo + hi) / 2.0,
        extent=hi - lo,
        n_unique=n_unique,
        timings=timings,
    )
