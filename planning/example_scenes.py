"""Small hand-made planning scenes, shared by the tests and the benchmarks.

A 0.1 m thick panel standing on the table with a grasp on each end (`side_pair`), and a
wall of points across a transit of the left arm (`wall_world`). They are built from the
cell's own models, so what the tests check and what the benchmarks time is the real
planner on a scene a person can picture.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from grasping.grasp import BimanualGrasp, Grasp
from planning.collision_world import CollisionWorld
from planning.ik import solve_grasp
from robots.cell_model import CellModel

BOX_CENTER = np.array([0.0, 0.0, 0.15])  # [m], world
BOX_HALF = np.array([0.05, 0.25, 0.15])  # a 0.1 m thick panel standing on the table


def box_cloud(center: np.ndarray, half: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Points (M, 3) [m] on the faces of a box (bottom face left out: it lies on the table)."""
    pts = rng.uniform(-1.0, 1.0, (n, 3)) * half
    axis = rng.integers(0, 3, n)
    side = rng.choice([-1.0, 1.0], n)
    pts[np.arange(n), axis] = side * half[axis]
    pts += center
    return pts[pts[:, 2] > 0.003]


def grasp_pose(position: ArrayLike, approach: ArrayLike, closing: ArrayLike) -> np.ndarray:
    """T_world_grasp (4, 4) with z = approach and x = closing, at `position` [m]."""
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    x = np.asarray(closing, float) / np.linalg.norm(closing)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = position
    return T


def side_pair(center: np.ndarray = BOX_CENTER, half: np.ndarray = BOX_HALF, width: float = 0.13) -> BimanualGrasp:
    """Two grasps on the box's +y and -y ends, approaching along -y and +y, closing along x."""
    left = grasp_pose(center + [0.0, half[1], 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0])
    right = grasp_pose(center - [0.0, half[1], 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    return BimanualGrasp(Grasp(left, width), Grasp(right, width), 0.9)


def left_at(cell: CellModel, q_home: np.ndarray, position: np.ndarray) -> np.ndarray:
    """q_home (12,) with the left arm's grasp frame at `position` [m], pointing down (nearest IK)."""
    T_base = np.linalg.inv(cell.config.arm("left").T_world_base) @ grasp_pose(position, [0, 0, -1], [1, 0, 0])
    q = np.array(q_home, float)
    q[:6] = solve_grasp(T_base, q_ref=q[:6])[0]
    return q


def wall_world(cell: CellModel, q_a: np.ndarray, q_b: np.ndarray, half_size: float = 0.12) -> CollisionWorld:
    """The cell with a square wall of points across the left TCP's straight way from q_a to q_b (12,)."""
    mid = (q_a + q_b) / 2
    tcp = CollisionWorld(cell.config).tcp_positions(np.stack([mid - 0.01 * (q_b - q_a), mid]))[:, 0]
    normal = (tcp[1] - tcp[0]) / np.linalg.norm(tcp[1] - tcp[0])
    u = np.cross(normal, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    st = np.random.default_rng(0).uniform(-half_size, half_size, (1500, 2))
    return CollisionWorld(cell.config, tcp[1] + st[:, :1] * u + st[:, 1:] * v, voxel_size=0.02)
