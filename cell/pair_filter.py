"""Pairs whose fingers would close on air are dropped before planning.

A grasp can only hold the object if there is object between its pads: the cloud must
have points inside the gripper's closing region (`robotiq_2f140.closing_region`, the
volume the pads sweep from the grasp's opening). A network's pose error of a few
centimetres shows up exactly here, so the check is made on the same cloud the grasps
came from, before any motion is planned.
"""

from __future__ import annotations

import numpy as np

from grasping.grasp import BimanualGrasp
from robots import robotiq_2f140 as gripper


def points_between_fingers(poses: np.ndarray, widths: np.ndarray, points: np.ndarray, margin: float = 0.01) -> np.ndarray:
    """How many of `points` (N, 3) lie in each grasp's closing region: (G, 4, 4), (G,) -> (G,).

    margin [m] widens the region on every side: the registered cloud is sparse (2048
    points over a ~1 m object are ~2-3 cm apart) and noisy, so a thin wall between the
    pads may hold only a few points.
    """
    poses = np.asarray(poses, dtype=np.float64)
    counts = np.zeros(len(poses), dtype=int)
    for i, (T, w) in enumerate(zip(poses, np.asarray(widths, dtype=np.float64))):
        box = gripper.closing_region(float(np.clip(w, gripper.MIN_OPENING, gripper.MAX_OPENING)))
        T_world_box = T @ box.T_grasp_box
        local = (points - T_world_box[:3, 3]) @ T_world_box[:3, :3]  # (N, 3) in the box frame
        counts[i] = int(np.count_nonzero(np.all(np.abs(local) <= box.half_extents + margin, axis=1)))
    return counts


def pairs_on_object(pairs: list[BimanualGrasp], points: np.ndarray, min_points: int = 3) -> list[BimanualGrasp]:
    """The pairs (order kept) whose two grasps each have >= `min_points` cloud points between the pads."""
    if min_points <= 0 or not pairs:
        return list(pairs)
    poses = np.array([g.pose for p in pairs for g in (p.first, p.second)])
    widths = np.array([g.width for p in pairs for g in (p.first, p.second)])
    counts = points_between_fingers(poses, widths, np.asarray(points, dtype=np.float64)).reshape(-1, 2)
    keep = counts.min(axis=1) >= min_points
    return [p for p, k in zip(pairs, keep) if k]
