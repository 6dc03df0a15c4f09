"""The table top as a plane: RANSAC with a horizontal prior, least-squares refit, checks.

A camera whose extrinsic is badly off sees the table tilted or shifted; the fit reports
how much (`tilt`, `height`), so a caller can tell a bad calibration from a good one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from perception.errors import TablePlaneError


class TablePlane(NamedTuple):
    """A plane n . p + d = 0 in the cell frame, normal pointing up.

    normal: (3,) unit; offset: d [m]; residual: RMS distance of the inliers [m];
    n_inliers: points within the fit threshold; tilt: angle of the normal to +z [rad];
    height: z of the plane above the cell origin (x = y = 0) [m].
    """

    normal: np.ndarray
    offset: float
    residual: float
    n_inliers: int
    tilt: float
    height: float

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) height of each of the (N, 3) `points` above the plane [m]."""
        return points @ self.normal + self.offset


def _planes_from_triplets(points: np.ndarray, triplets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (K, 3), pointing up, and offsets (K,) of the planes through each triplet."""
    p0, p1, p2 = points[triplets[:, 0]], points[triplets[:, 1]], points[triplets[:, 2]]
    normals = np.cross(p1 - p0, p2 - p0)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 1e-12)
    normals *= np.where(normals[:, 2:3] < 0, -1.0, 1.0)
    return normals, -np.einsum("kj,kj->k", normals, p0)


def _refit(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane through (N, 3) points: unit normal (up) and offset."""
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    normal = vt[-1] * (1.0 if vt[-1, 2] >= 0 else -1.0)
    return normal, -float(normal @ centroid)


def _describe(normal: np.ndarray, offset: float) -> tuple[float, float]:
    tilt = float(np.arccos(np.clip(normal[2], -1.0, 1.0)))
    height = -offset / normal[2] if abs(normal[2]) > 1e-9 else float("inf")
    return tilt, float(height)


def fit_table_plane(
    points: np.ndarray,
    rng: np.random.Generator,
    distance_threshold: float = 0.01,
    iterations: int = 128,
    max_tilt: float = np.deg2rad(10.0),
    max_height: float = 0.05,
    min_inlier_fraction: float = 0.15,
    camera_name: str = "?",
    ransac_points: int = 6000,
) -> TablePlane:
    """Find the table top in (N, 3) cell-frame points [m].

    RANSAC scores only candidate planes within `max_tilt` [rad] of horizontal whose height
    at the cell origin is within `max_height` [m] of z = 0, so a large horizontal object
    face (a box top) cannot win. The winner is refitted by least squares to its inliers
    (within `distance_threshold` [m]). Raises `TablePlaneError` if no plane passes,
    naming the best unconstrained plane it saw.
    """
    if len(points) < 3:
        raise TablePlaneError(f"camera {camera_name!r}: only {len(points)} points in the workspace, no table to fit")
    sample = points if len(points) <= ransac_points else points[rng.choice(len(points), ransac_points, replace=False)]
    triplets = rng.integers(0, len(sample), size=(iterations, 3))
    normals, offsets = _planes_from_triplets(sample, triplets)
    counts = (np.abs(sample @ normals.T + offsets) < distance_threshold).sum(axis=0)  # (K,)
    counts[np.linalg.norm(normals, axis=1) == 0] = 0
    tilts = np.arccos(np.clip(normals[:, 2], -1.0, 1.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        heights = -offsets / normals[:, 2]
    plausible = (tilts <= max_tilt) & (np.abs(heights) <= max_height)
    need = max(3, int(min_inlier_fraction * len(sample)))
    if not np.any(plausible & (counts >= need)):
        best = int(np.argmax(counts))
        raise TablePlaneError(
            f"camera {camera_name!r}: no table plane within {np.rad2deg(max_tilt):.0f} deg of horizontal and "
            f"{max_height * 100:.0f} cm of z = 0; the largest plane seen is tilted {np.rad2deg(tilts[best]):.1f} deg "
            f"at height {heights[best]:.3f} m with {counts[best]} of {len(sample)} points. "
            "Is the camera's T_world_camera (calibration) far off, or is the table out of view?"
        )
    best = int(np.argmax(np.where(plausible, counts, -1)))
    normal, offset = normals[best], float(offsets[best])
    for _ in range(2):  # refit on the inliers, twice to settle
        inliers = np.abs(points @ normal + offset) < distance_threshold
        normal, offset = _refit(points[inliers])
    distance = points @ normal + offset
    inliers = np.abs(distance) < distance_threshold
    tilt, height = _describe(normal, offset)
    if tilt > max_tilt or abs(height) > max_height:
        raise TablePlaneError(
            f"camera {camera_name!r}: the table plane is tilted {np.rad2deg(tilt):.1f} deg at height {height:.3f} m; "
            f"allowed: up to {np.rad2deg(max_tilt):.0f} deg and {max_height * 100:.0f} cm. Check its calibration."
        )
    return TablePlane(
        normal=normal,
        offset=offset,
        residual=float(np.sqrt(np.mean(distance[inliers] ** 2))),
        n_inliers=int(inliers.sum()),
        tilt=tilt,
        height=height,
    )
