"""What the cameras saw: how deep a point lies in the shadow the observed cloud casts.

A depth camera sees along rays. A point in front of the first surface on its ray is free
space, seen to be empty. A point behind it is unknown: it may be inside the object or
in open space behind it. The registered cloud holds the first surfaces of every camera.
So a point is hidden from a camera when some cloud point lies near the camera's ray to
it, in front of it (`shadow_depth`). Both cameras' clouds count for each camera: a
surface the other camera saw is still a surface.

The object's unseen faces are where the network's fingers most often start inside the
object: the back panel of a closed cabinet, the inside of a lid. The cloud holds no point
there, so the cloud check (`grasping.cloud_sampler.points_in_gripper`) cannot refuse them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

# [m] a cloud point this near the camera's ray to a query, at the query's range, hides it.
# The cloud's points are about 1 cm apart on a big object (2,048 of them): a finer ray
# slips between them.
RAY_RADIUS = 0.01
SURFACE_SLACK = 0.01  # [m] a query this little behind the surface is on it (depth noise)


def shadow_depth(
    points: np.ndarray, viewpoints: np.ndarray, queries: np.ndarray,
    ray_radius: float = RAY_RADIUS, slack: float = SURFACE_SLACK,
) -> np.ndarray:  # fmt: skip
    """(Q,) [m] how far behind the observed surface each query point lies, as the camera that
    sees it best has it: the least over the cameras at `viewpoints` (C, 3) of the query's
    range minus the range of the nearest cloud point of `points` (N, 3) within `ray_radius`
    of that camera's ray to it. 0 where some camera sees the query (no cloud point in front
    of it on the ray, or one less than `slack` in front); every camera counts, and none
    (C = 0) leaves every query unknown at `inf`."""
    queries = np.asarray(queries, np.float64).reshape(-1, 3)
    points = np.asarray(points, np.float64).reshape(-1, 3)
    depth = np.full(len(queries), np.inf)
    for viewpoint in np.asarray(viewpoints, np.float64).reshape(-1, 3):
        depth = np.minimum(depth, _behind_surface(points, viewpoint, queries, ray_radius, slack))
    return depth


def _behind_surface(
    points: np.ndarray, viewpoint: np.ndarray, queries: np.ndarray, ray_radius: float, slack: float
) -> np.ndarray:
    """(Q,) [m] how far each query lies behind the first cloud point on the ray from one camera."""
    depth = np.zeros(len(queries))
    if len(points) == 0 or len(queries) == 0:
        return depth
    point_range, point_direction = _polar(points - viewpoint)
    query_range, query_direction = _polar(queries - viewpoint)
    # Rays are compared by direction: a cloud point is near the ray when the angle between
    # the two directions is within ray_radius / range (chords on the unit sphere).
    chord = 2.0 * np.sin(0.5 * ray_radius / np.maximum(query_range, 1e-6))
    near = cKDTree(query_direction).sparse_distance_matrix(
        cKDTree(point_direction), float(chord.max()), output_type="ndarray"
    )
    q, n = near["i"].astype(np.int64), near["j"].astype(np.int64)
    keep = near["v"] <= chord[q]
    q, n = q[keep], n[keep]
    nearest = np.full(len(queries), np.inf)
    np.minimum.at(nearest, q, point_range[n])
    behind = query_range - nearest
    hidden = behind > slack
    depth[hidden] = behind[hidden]
    return depth


def _polar(offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ranges (N,), unit directions (N, 3)) of offsets (N, 3) from a camera."""
    ranges = np.linalg.norm(offsets, axis=1)
    return ranges, offsets / np.maximum(ranges, 1e-9)[:, None]
