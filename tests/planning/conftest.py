"""Shared fixtures: the default cell and the box scene of `planning.example_scenes`."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from grasping.candidates import GraspCandidates
from planning import plan_pick_lift
from planning.example_scenes import BOX_CENTER, BOX_HALF, box_cloud, side_pair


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
    return plan_pick_lift(cell, GraspCandidates.from_pairs([side_pair()]), box_points, q_home)
