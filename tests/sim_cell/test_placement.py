"""Random stable table poses: resting on z = 0, near the centre, inside the workspace, stable in MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robots.cell_config import load_cell_config
from sim_cell.errors import ObjectError
from sim_cell.objects import make_object
from sim_cell.placement import WORKSPACE_CLEARANCE, XY_OFFSET, random_table_pose, stable_orientations

CONFIG = load_cell_config()


@pytest.mark.parametrize("family", ["chair", "long_board", "barrel", "shelf", "bench"])
def test_upright_pose_rests_on_the_table_near_the_centre(family: str) -> None:
    obj = make_object(family, 2)
    rng = np.random.default_rng(0)
    yaws = []
    for _ in range(5):
        T = random_table_pose(obj, rng, CONFIG)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
        np.testing.assert_allclose(T[:3, 2], [0, 0, 1], atol=1e-12)  # upright
        vertices = obj.mesh_in_world(T).vertices
        assert vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)
        centre = (vertices.min(axis=0) + vertices.max(axis=0))[:2] / 2
        assert np.all(np.abs(centre) <= XY_OFFSET + 1e-9)
        assert np.all(vertices[:, :2].min(axis=0) >= CONFIG.workspace.min[:2] + WORKSPACE_CLEARANCE - 1e-9)
        assert np.all(vertices[:, :2].max(axis=0) <= CONFIG.workspace.max[:2] - WORKSPACE_CLEARANCE + 1e-9)
        yaws.append(np.arctan2(T[1, 0], T[0, 0]))
    assert np.ptp(yaws) > 0.1


def test_a_frame_as_wide_as_the_reach_is_moved_clear_of_the_workspace_border() -> None:
    # 0.80 m across x, where the workspace is 1.05 m from x = -0.40: about the cell origin
    # it touches the border the cell's perception refuses; moved by a few cm it is clear.
    obj = make_object("picture_frame", 1)
    for seed in range(6):
        vertices = obj.mesh_in_world(random_table_pose(obj, np.random.default_rng(seed), CONFIG)).vertices
        lo, hi = vertices[:, :2].min(axis=0), vertices[:, :2].max(axis=0)
        assert np.all(lo >= CONFIG.workspace.min[:2] + WORKSPACE_CLEARANCE - 1e-9), seed
        assert np.all(hi <= CONFIG.workspace.max[:2] - WORKSPACE_CLEARANCE + 1e-9), seed


def test_same_generator_seed_gives_the_same_pose() -> None:
    obj = make_object("stool", 0)
    a = random_table_pose(obj, np.random.default_rng(3), CONFIG, tip_probability=0.5)
    b = random_table_pose(obj, np.random.default_rng(3), CONFIG, tip_probability=0.5)
    np.testing.assert_array_equal(a, b)


def test_tipped_pose_is_a_stable_face_in_mujoco() -> None:
    obj = make_object("chair", 4)
    rotations, probabilities = stable_orientations(obj)
    assert len(rotations) >= 1 and np.all(probabilities > 0)
    T = random_table_pose(obj, np.random.default_rng(1), CONFIG, tip_probability=1.0)
    assert T[2, 2] < 0.9  # not upright
    assert obj.mesh_in_world(T).vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    xml = obj.mjcf_model(T).replace("<worldbody>", '<worldbody><geom name="table" type="plane" size="2 2 0.1"/>')
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    start = data.qpos[3:7].copy()
    for _ in range(500):
        mujoco.mj_step(model, data)
    turned = 2 * np.degrees(np.arccos(min(1.0, abs(float(np.dot(start, data.qpos[3:7]))))))
    assert turned < 3.0


def test_bad_probability_raises() -> None:
    with pytest.raises(ObjectError, match="tip_probability"):
        random_table_pose(make_object("tray", 0), np.random.default_rng(0), CONFIG, tip_probability=1.5)
