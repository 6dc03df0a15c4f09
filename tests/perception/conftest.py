"""Shared synthetic scenes for the perception tests (rendered once per session)."""

from __future__ import annotations

import numpy as np
import pytest

from robots.cell_config import CellConfig, load_cell_config
from tests.perception.synthetic import render_scene, yaw_pose

BOX_SIZE = (0.40, 0.30, 0.35)  # [m]
BOX_POSE = yaw_pose(0.10, 0.05, 0.4)


@pytest.fixture(scope="session")
def cell() -> CellConfig:
    return load_cell_config()


@pytest.fixture(scope="session")
def box_frames(cell: CellConfig) -> list:
    """Both cameras' noisy frames of one box on the table, true extrinsics."""
    return render_scene([(BOX_SIZE, BOX_POSE)], cell, np.random.default_rng(7))


@pytest.fixture(scope="session")
def box_centre() -> np.ndarray:
    return BOX_POSE[:3, 3] + np.array([0.0, 0.0, BOX_SIZE[2] / 2])
