"""Shared fixtures: the default cell and a box scene with two opposed side grasps."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from grasping.grasp import BimanualGrasp, Grasp

BOX_CENTER = np.array([0.0, 0.0, 0.15])  # [m], world
BOX_HALF = np.array([0.05, 0.25, 0.15])  # a 0.1 m thick panel standing on the table


def box_cloud(center: np.ndarray, half: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Points (M, 3) on the faces of a box (bottom face left out: it lies on the table)."""
    pts = rng.uniform(-1.0, 1.0, (n, 3)) * half
    axis = rng.integers(0, 3, n)
    side = rng.choice([-1.0, 1.0], n)
    pts[np.arange(n), axis] = side * half[axis]
    pts += center
    return pts[pts[:, 2] > 0.003]


def grasp_pose(position: np.ndarray, approach: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """T_world_grasp with z = approach and x = closing."""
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


@pytest.fixture(scope="session")
def cell() -> robots.CellModel:
    return robots.load_cell()


@pytest.fixture(scope="session")
def q_home(cell) -> np.ndarray:
    return np.concatenate([cell.config.arm("left").home, cell.config.arm("right").home])


@pytest.fixture(scope="session")
def box_points() -> np.ndarray:
    return box_cloud(BOX_CENTER, BOX_HALF, 3000, np.random.default_rng(0))


@pytest.fixture(scope="session")
def box_plan(cell, box_points, q_home):
    from planning import plan_pick_lift

    return plan_pick_lift(cell, [side_pair()], box_points, q_home)
