"""Diversity: coverage of the object's surface points by successful grippers' closing regions."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grasping.grasp import BimanualGrasp, Grasp
from robots import robotiq_2f140 as gripper
from sim_cell.diversity import covered_points, diversity, surface_points
from sim_cell.errors import DiversityError

MESH = trimesh.creation.box((1.0, 0.3, 0.04))
POINTS = surface_points(MESH, 2048, seed=0)


def top_grasp(x: float) -> Grasp:
    """Pinching the board's 4 cm thickness at x, approaching from +y (closing along z)."""
    approach = np.array([0.0, -1.0, 0.0])
    closing = np.array([0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = np.stack([closing, np.cross(approach, closing), approach], axis=1)
    T[:3, 3] = (x, 0.15 + 0.02, 0.0)
    return Grasp(T, 0.06)


def test_points_inside_the_closing_region_are_found() -> None:
    grasp = top_grasp(0.0)
    region = gripper.closing_region(grasp.width)
    centre = grasp.pose[:3, :3] @ region.T_grasp_box[:3, 3] + grasp.pose[:3, 3]
    outside = centre + np.array([0.0, 0.0, grasp.width])  # beyond a pad
    mask = covered_points(np.stack([centre, outside]), grasp.pose[None], np.array([grasp.width]))
    assert mask.tolist() == [True, False]


def test_no_successful_grasps_give_zero() -> None:
    assert diversity(POINTS, []) == 0.0


def test_diversity_grows_when_grasps_spread_out() -> None:
    together = [
        BimanualGrasp(top_grasp(0.0), top_grasp(0.02), 1.0),
        BimanualGrasp(top_grasp(0.01), top_grasp(0.03), 1.0),
    ]
    spread = [
        BimanualGrasp(top_grasp(-0.4), top_grasp(-0.15), 1.0),
        BimanualGrasp(top_grasp(0.15), top_grasp(0.4), 1.0),
    ]
    d_together = diversity(POINTS, together)
    d_spread = diversity(POINTS, spread)
    assert 0.0 < d_together < d_spread < 100.0
    # A point covered twice counts once: duplicating the pairs changes nothing.
    assert diversity(POINTS, spread + spread) == pytest.approx(d_spread)


def test_bad_points_raise() -> None:
    with pytest.raises(DiversityError):
        diversity(np.zeros((0, 3)), [])
    with pytest.raises(DiversityError):
        covered_points(np.full((3, 3), np.nan), np.eye(4)[None], np.array([0.05]))
