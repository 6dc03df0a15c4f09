"""Two synthetic Kinect frames -> one object cloud, and the scenes it must refuse."""

from __future__ import annotations

import numpy as np
import pytest

from perception.errors import (
    IcpConvergenceError,
    MultipleObjectsError,
    NoObjectError,
    ObjectOutsideWorkspaceError,
    RegistrationError,
    TablePlaneError,
)
from perception.icp import rotation_to_vector
from perception.registration import RegistrationOptions, register_object
from tests.perception.conftest import BOX_POSE, BOX_SIZE
from tests.perception.synthetic import perturbation, render_scene, with_pose_error, yaw_pose


def _register(frames, cell, **kwargs):
    return register_object(frames, cell.workspace.min, cell.workspace.max, **kwargs)


def _distance_to_box(points: np.ndarray, size, T_world_box: np.ndarray) -> np.ndarray:
    """Unsigned distance [m] of (N, 3) points to the surface of the box (bottom-centred pose)."""
    T = np.linalg.inv(T_world_box)
    p = points @ T[:3, :3].T + T[:3, 3]
    p[:, 2] -= size[2] / 2
    q = np.abs(p) - np.asarray(size) / 2
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = np.minimum(q.max(axis=1), 0)
    return np.abs(outside + inside)


def _components(T: np.ndarray, pivot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vector [deg] and displacement of `pivot` [mm] of a cell-frame transform."""
    return np.rad2deg(rotation_to_vector(T[:3, :3])), (T[:3, :3] @ pivot + T[:3, 3] - pivot) * 1000


@pytest.mark.parametrize("seed", [11, 13])
def test_corrects_what_both_cameras_see(cell, box_frames, box_centre, seed) -> None:
    # 2 cm / 2 deg off in the cell frame. The facing cameras share the box top and the
    # table: they pin tilt (roll, pitch) and height, which must come back to < 0.1 deg and
    # 1 mm (noise 1.5 mm over thousands of pairs); sliding and yaw are not observed by
    # the shared surfaces, so those stay as calibrated (the benchmark reports them).
    T_error = perturbation(0.02, np.deg2rad(2.0), np.random.default_rng(seed))
    frames = [box_frames[0], with_pose_error(box_frames[1], T_error)]
    cloud = _register(frames, cell, n_points=1024, rng=0)
    tilt_before, shift_before = _components(T_error, box_centre)
    tilt_after, shift_after = _components(cloud.T_correction @ T_error, box_centre)
    assert np.linalg.norm(tilt_before[:2]) > 0.3 or abs(shift_before[2]) > 5.0  # there was something to fix
    assert np.all(np.abs(tilt_after[:2]) < 0.1) and abs(shift_after[2]) < 1.0
    assert abs(tilt_after[2]) <= abs(tilt_before[2]) + 0.1  # yaw: no worse than calibrated
    assert np.linalg.norm(shift_after[:2]) <= np.linalg.norm(shift_before[:2]) + 5.0
    assert cloud.registration_mode == "icp" and cloud.icp_rmse < 0.006 and cloud.icp_fitness > 0.1


def test_good_calibration_is_left_alone(cell, box_frames, box_centre) -> None:
    cloud = _register(box_frames, cell, n_points=1024, rng=0)
    tilt, shift = _components(cloud.T_correction, box_centre)
    assert np.linalg.norm(tilt) < 0.1 and np.linalg.norm(shift) < 1.0


def test_cloud_has_exactly_n_points_with_outward_unit_normals(cell, box_frames) -> None:
    cloud = _register(box_frames, cell, n_points=2048, rng=0)
    assert cloud.points.shape == (2048, 3) and cloud.normals.shape == (2048, 3)
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-6)
    distance = _distance_to_box(cloud.points, BOX_SIZE, BOX_POSE)
    assert np.median(distance) < 0.003
    top = cloud.points[:, 2] > BOX_SIZE[2] - 0.01
    assert top.sum() > 100 and np.median(cloud.normals[top, 2]) > 0.95  # top faces up
    centre_xy = BOX_POSE[:2, 3]
    side = cloud.points[:, 2] < BOX_SIZE[2] - 0.03
    outward = np.einsum("ij,ij->i", cloud.normals[side, :2], cloud.points[side, :2] - centre_xy)
    assert np.mean(outward > 0) > 0.95
    assert np.allclose(cloud.extent, [0.47, 0.43, 0.34], atol=0.03)  # yawed box, clearance cut at the bottom
    assert all(n > 500 for n in cloud.points_per_camera)
    assert all(r < 0.003 for r in cloud.plane_residuals)


def test_same_seed_same_cloud(cell, box_frames) -> None:
    a = _register(box_frames, cell, n_points=256, rng=5)
    b = _register(box_frames, cell, n_points=256, rng=5)
    assert np.allclose(a.points, b.points, atol=1e-6)


def test_small_object_is_padded_to_n_points(cell) -> None:
    frames = render_scene([((0.12, 0.12, 0.12), yaw_pose(0.0, 0.0, 0.3))], cell, np.random.default_rng(2))
    cloud = _register(frames, cell, n_points=4096, rng=0)
    assert cloud.points.shape == (4096, 3)
    assert cloud.n_unique < 4096
    assert cloud.extent.max() < 0.2


def test_empty_table_has_no_object(cell) -> None:
    frames = render_scene([], cell, np.random.default_rng(3), scale=2)
    with pytest.raises(NoObjectError, match="no object on the table"):
        _register(frames, cell)


def test_object_outside_the_workspace(cell, box_frames) -> None:
    workspace_min = cell.workspace.min.copy()
    workspace_min[0] = 0.40  # the box (x < 0.35) lies outside this box
    with pytest.raises(NoObjectError, match="outside the workspace"):
        register_object(box_frames, workspace_min, cell.workspace.max)


def test_object_cut_by_the_workspace_border(cell) -> None:
    frames = render_scene([((0.30, 0.30, 0.30), yaw_pose(0.55, 0.0, 0.0))], cell, np.random.default_rng(4), scale=2)
    with pytest.raises(ObjectOutsideWorkspaceError, match="x max"):
        _register(frames, cell)


def test_two_objects_are_refused(cell) -> None:
    boxes = [((0.25, 0.25, 0.3), yaw_pose(-0.15, 0.25, 0.0)), ((0.25, 0.25, 0.3), yaw_pose(0.3, -0.3, 0.5))]
    frames = render_scene(boxes, cell, np.random.default_rng(5), scale=2)
    with pytest.raises(MultipleObjectsError, match="2 separate objects"):
        _register(frames, cell)


def test_calibration_far_off_does_not_converge(cell, box_frames) -> None:
    T_error = np.eye(4)
    # 25 cm along the camera baseline: the table and the box top still fit their planes
    # (ICP cannot see the slide), but the second camera now puts the box where the first
    # sees through to the table.
    T_error[:3, 3] = (0.0, 0.25, 0.0)
    frames = [box_frames[0], with_pose_error(box_frames[1], T_error)]
    with pytest.raises(IcpConvergenceError, match="'kinect_right' disagree.*sees through.*did not converge"):
        _register(frames, cell)


def test_large_correction_is_refused(cell, box_frames) -> None:
    T_error = np.eye(4)
    T_error[2, 3] = 0.04  # 4 cm up: the table plane still passes (< 5 cm), the correction does not (> 3 cm)
    frames = [box_frames[0], with_pose_error(box_frames[1], T_error)]
    options = RegistrationOptions(max_correction_translation=0.03)
    with pytest.raises(IcpConvergenceError, match="correction moves the object 4.0 cm > 3 cm"):
        register_object(frames, cell.workspace.min, cell.workspace.max, options=options)


def test_tilted_camera_has_no_table(cell, box_frames) -> None:
    T_error = perturbation(0.0, np.deg2rad(25.0), np.random.default_rng(1))
    frames = [box_frames[0], with_pose_error(box_frames[1], T_error)]
    with pytest.raises(TablePlaneError, match="kinect_right.*calibration"):
        _register(frames, cell)


def test_bad_arguments(cell, box_frames) -> None:
    with pytest.raises(RegistrationError, match="exactly 2 frames"):
        _register(box_frames[:1], cell)
    with pytest.raises(RegistrationError, match="below workspace_max"):
        register_object(box_frames, cell.workspace.max, cell.workspace.min)
