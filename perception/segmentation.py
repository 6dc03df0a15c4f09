"""The object on the table: connected clusters of the points above the table plane.

Clusters are 26-connected components of a voxel occupancy grid (a gap wider than one
voxel separates two clusters), which is linear in the number of points.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import ndimage

from perception.errors import MultipleObjectsError, NoObjectError, ObjectOutsideWorkspaceError


class Cluster(NamedTuple):
    """One connected cluster: indices into the clustered points, centroid and extent [m]."""

    indices: np.ndarray  # (K,)
    centroid: np.ndarray  # (3,)
    box_min: np.ndarray  # (3,)
    box_max: np.ndarray  # (3,)


def voxel_clusters(points: np.ndarray, voxel_size: float) -> list[Cluster]:
    """Connected clusters of (N, 3) `points`, largest first (voxel grid of `voxel_size` [m])."""
    if len(points) == 0:
        return []
    origin = points.min(axis=0)
    cells = np.floor((points - origin) / voxel_size).astype(np.int64)  # (N, 3)
    occupancy = np.zeros(cells.max(axis=0) + 1, dtype=bool)
    occupancy[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    grid_labels, n = ndimage.label(occupancy, structure=np.ones((3, 3, 3), dtype=bool))
    labels = grid_labels[cells[:, 0], cells[:, 1], cells[:, 2]] - 1  # (N,) in [0, n)
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n + 1))
    clusters = []
    for k in range(n):
        idx = order[bounds[k] : bounds[k + 1]]
        p = points[idx]
        clusters.append(Cluster(idx, p.mean(axis=0), p.min(axis=0), p.max(axis=0)))
    clusters.sort(key=lambda c: len(c.indices), reverse=True)
    return clusters


def merge_stacked(clusters: list[Cluster], points: np.ndarray, margin: float) -> list[Cluster]:
    """Join clusters whose x-y footprints (grown by `margin` [m]) overlap, largest first.

    One object's parts can come apart in a view (a bench seat above legs whose tops it
    hides); separate objects on a table stand side by side, not above one another.
    """
    merged: list[Cluster] = []
    for cluster in clusters:
        for k, other in enumerate(merged):
            if np.all(cluster.box_min[:2] - margin <= other.box_max[:2]) and np.all(
                other.box_min[:2] - margin <= cluster.box_max[:2]
            ):
                idx = np.concatenate([other.indices, cluster.indices])
                p = points[idx]
                merged[k] = Cluster(idx, p.mean(axis=0), p.min(axis=0), p.max(axis=0))
                break
        else:
            merged.append(cluster)
    if len(merged) < len(clusters):
        return merge_stacked(sorted(merged, key=lambda c: len(c.indices), reverse=True), points, margin)
    return merged


def _where(cluster: Cluster) -> str:
    c, size = cluster.centroid, cluster.box_max - cluster.box_min
    return (
        f"{len(cluster.indices)} points at ({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}) m, "
        f"{size[0]:.2f} x {size[1]:.2f} x {size[2]:.2f} m"
    )


def select_object_cluster(
    points: np.ndarray,
    voxel_size: float,
    min_points: int,
    large_fraction: float,
    workspace_min: np.ndarray,
    workspace_max: np.ndarray,
    camera_name: str = "?",
) -> np.ndarray:
    """Indices into (N, 3) above-table `points` of the one object standing on the table.

    Clusters one above the other are one object (`merge_stacked`). Clusters smaller than
    `min_points` or `large_fraction` of the largest are noise and dropped. Raises `NoObjectError` if no cluster is large enough, `MultipleObjectsError`
    if several are. (workspace_min/max only name the box in the message.)
    """
    clusters = merge_stacked(voxel_clusters(points, voxel_size), points, voxel_size)
    if not clusters or len(clusters[0].indices) < min_points:
        found = f"the largest cluster has {len(clusters[0].indices)} points" if clusters else "no points"
        raise NoObjectError(
            f"camera {camera_name!r}: no object on the table inside the workspace box "
            f"{np.round(workspace_min, 3).tolist()} .. {np.round(workspace_max, 3).tolist()} m ({found}; "
            f"an object needs at least {min_points}). Is the object outside the workspace or out of view?"
        )
    threshold = max(min_points, large_fraction * len(clusters[0].indices))
    large = [c for c in clusters if len(c.indices) >= threshold]
    if len(large) > 1:
        listing = "; ".join(f"#{i + 1}: {_where(c)}" for i, c in enumerate(large))
        raise MultipleObjectsError(
            f"camera {camera_name!r}: {len(large)} separate objects on the table ({listing}). "
            "The cell lifts one object at a time; clear the table of the others."
        )
    return large[0].indices


def check_inside_workspace(
    points: np.ndarray, workspace_min: np.ndarray, workspace_max: np.ndarray, border_margin: float
) -> None:
    """Raise `ObjectOutsideWorkspaceError` if the (N, 3) object `points` [m] come within
    `border_margin` of a side or the top of the workspace box (the crop cut the object there)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    near = np.concatenate([(lo - workspace_min)[:2], workspace_max - hi]) < border_margin  # not the table side
    if np.any(near):
        faces = np.array(["x min", "y min", "x max", "y max", "z max"])[near]
        size = hi - lo
        raise ObjectOutsideWorkspaceError(
            f"the object ({size[0]:.2f} x {size[1]:.2f} x {size[2]:.2f} m, from {np.round(lo, 3).tolist()} to "
            f"{np.round(hi, 3).tolist()} m) reaches the workspace border at {', '.join(faces)} (box "
            f"{np.round(workspace_min, 3).tolist()} .. {np.round(workspace_max, 3).tolist()} m), so part of it "
            "lies outside and its cloud is cut; move it toward the table centre"
        )
