"""The one observed cloud of an object that every method of a benchmark run gets.

The object rests on the table at a seeded stable pose (`sim_cell.placement`); both
simulated Azure Kinects (`sim_cell.kinect`, with their noise model) take a depth frame
of it, and the cell's own perception (`perception.registration.register_object`: crop,
table removal, object cluster, ICP, farthest-point sampling) turns them into one cloud
in the world frame with outward normals, as the cell would see it. The same seed gives
the same pose, the same noise and the same cloud; the trials run at that same pose.

Where registration refuses the frames (a cloud the cell itself would stop on), the
fallback is the two frames' points cropped to the workspace and above the table, sampled
at random, with PCA normals turned towards the camera each point came from; the record
says which (`ObservedCloud.source`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasping.cloud_sampler import estimate_normals
from perception.backproject import world_points
from perception.errors import PerceptionError
from perception.registration import register_object
from perception.table_edges import TableRectangle
from robots.cell_config import CellConfig
from sim_cell.kinect import render_object_views
from sim_cell.objects import SimObject
from sim_cell.placement import random_table_pose

TABLE_CROP_HEIGHT = 0.012  # [m] above the table top: clears the Kinect's depth noise on the table (fallback only)


@dataclass(frozen=True, eq=False)
class ObservedCloud:
    """What the cameras saw of one object, and where it lay.

    points (N, 3) [m] and normals (N, 3) outward, world frame; viewpoints (C, 3) [m] the
    cameras' positions; T_world_object: the table pose the frames were rendered at (the
    trials' pose; methods other than the oracle never read it); source: "kinect"
    (registered) or "kinect-crop" (registration refused, cropped frames).
    """

    points: np.ndarray
    normals: np.ndarray
    viewpoints: np.ndarray
    T_world_object: np.ndarray
    source: str


def observe(obj: SimObject, seed: int, cell_config: CellConfig, n_points: int) -> ObservedCloud:
    """The observed cloud of `obj` resting on the table of `cell_config` (see module doc)."""
    rng = np.random.default_rng(seed)
    T_world_object = random_table_pose(obj, rng, cell_config)
    frames = render_object_views(obj, T_world_object, cell_config, rng)
    viewpoints = cell_config.camera_positions()
    workspace = cell_config.workspace
    try:
        cloud = register_object(
            frames, workspace.min, workspace.max, n_points, rng=np.random.default_rng(seed),
            table=TableRectangle(*cell_config.table.size),
        )  # fmt: skip
        return ObservedCloud(np.asarray(cloud.points), np.asarray(cloud.normals), viewpoints, T_world_object, "kinect")
    except PerceptionError:
        pass
    per_camera = []
    for frame in frames:
        p = world_points(frame)
        per_camera.append(p[workspace.contains(p) & (p[:, 2] > TABLE_CROP_HEIGHT)])
    points = np.concatenate(per_camera)  # (N, 3)
    cameras = np.concatenate([np.full(len(p), k) for k, p in enumerate(per_camera)])  # (N,) which camera saw each
    if len(points) > n_points:
        pick = np.sort(rng.choice(len(points), n_points, replace=False))
        points, cameras = points[pick], cameras[pick]
    normals = estimate_normals(points, viewpoints[cameras]) if len(points) >= 16 else np.zeros_like(points)
    return ObservedCloud(points, normals, viewpoints, T_world_object, "kinect-crop")
