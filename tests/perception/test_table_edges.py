"""The known table rectangle fixes the in-plane slide and yaw that the shared surfaces miss."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from perception.backproject import world_points
from perception.frame import Frame
from perception.registration import RegistrationOptions, register_object
from perception.table_edges import TableEdgeOptions, TableRectangle, fit_table_edges
from perception.table_plane import fit_table_plane
from tests.perception.conftest import BOX_POSE, BOX_SIZE
from tests.perception.synthetic import render_scene, residual_error, with_pose_error, yaw_pose


def _table(cell) -> TableRectangle:
    return TableRectangle(*cell.table.size)


def _in_plane_error(slide_x: float, slide_y: float, yaw_deg: float, tilt_deg: float, pivot: np.ndarray) -> np.ndarray:
    """Cell-frame extrinsic error: yaw, then a small roll, about `pivot` (3,), then a slide [m]."""
    yaw, tilt = np.deg2rad(yaw_deg), np.deg2rad(tilt_deg)
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(tilt), -np.sin(tilt)], [0.0, np.sin(tilt), np.cos(tilt)]])
    T = np.eye(4)
    T[:3, :3] = Rx @ Rz
    T[:3, 3] = pivot - T[:3, :3] @ pivot + (slide_x, slide_y, 0.0)
    return T


def _table_points(frame: Frame) -> np.ndarray:
    points = world_points(frame, stride=2)
    return points[np.abs(points[:, 2]) < 0.05]


@pytest.mark.parametrize("error", [(0.015, -0.012, 1.5, 0.5), (-0.02, 0.01, -2.0, 0.0)])
def test_slide_and_yaw_are_measured_by_the_table_edges(cell, box_frames, box_centre, error) -> None:
    # The facing cameras' shared surfaces do not see this error at all (slide and yaw);
    # the table edges each camera sees measure it to within 5 mm and 0.5 deg, and the
    # capture is flagged (the edges check the calibration; they do not replace it).
    T_error = _in_plane_error(*error, pivot=box_centre)
    frames = [box_frames[0], with_pose_error(box_frames[1], T_error)]
    cloud = register_object(frames, cell.workspace.min, cell.workspace.max, n_points=1024, rng=0, table=_table(cell))
    assert [fit.status for fit in cloud.table_edges] == ["fitted", "fitted"]
    second = cloud.table_edges[1]
    assert second.pinned == (True, True, True) and second.rmse < 0.004
    T = second.T_correction @ T_error  # the edges' in-plane correction undoes slide and yaw
    slide = (T[:3, :3] @ box_centre + T[:3, 3] - box_centre)[:2]
    assert np.linalg.norm(slide) < 0.005 and np.rad2deg(abs(np.arctan2(T[1, 0], T[0, 0]))) < 0.5
    assert sum(n > 100 for n in second.points_per_edge) == 3  # far edge and both side edges
    assert cloud.calibration_drift and cloud.summary()["table_edges"]["kinect_right"]["status"] == "fitted"
    # nothing the shared surfaces did not see was applied
    assert residual_error(cloud.T_correction, np.eye(4), box_centre)[0] < 0.002


def test_a_good_calibration_is_confirmed_by_the_edges(cell, box_frames, box_centre) -> None:
    # Both cameras are right: each edge fit must stay near the identity, which also checks
    # the boundary model (ignoring the invalidated edge pixel puts the far edge ~1.5 px, 2 cm, off).
    cloud = register_object(box_frames, cell.workspace.min, cell.workspace.max, n_points=512, rng=0, table=_table(cell))
    for fit in cloud.table_edges:
        assert fit.status == "fitted"
        assert np.linalg.norm(fit.shift) < 0.003 and np.rad2deg(abs(fit.yaw)) < 0.1
    moved, angle = residual_error(cloud.T_correction, np.eye(4), box_centre)
    assert moved < 0.003 and np.rad2deg(angle) < 0.15


def test_the_far_edge_reads_y_only_as_well_as_the_plane_is_known(cell, box_frames) -> None:
    # A boundary point is its pixel's ray cut with the fitted plane: a plane a little too
    # high slides it along the ray, by the cotangent of the ray's elevation (about 2 at the
    # far edge, 2.1 m away). That error is systematic along an edge, so the far edge's y
    # is uncertain by about twice the plane's height error however many points it has;
    # the side edges, seen more steeply across, read x much better.
    frame = box_frames[1]
    plane = fit_table_plane(_table_points(frame), np.random.default_rng(0))
    pivot = np.array([0.1, 0.05, 0.17])
    stds = []
    for height_std in (0.001, 0.002):
        options = TableEdgeOptions(plane_height_std=height_std)
        fit = fit_table_edges(frame, plane, np.eye(4), _table(cell), pivot, options)
        assert fit.status == "fitted" and fit.points_per_edge[3] > 100
        assert 1.5 * height_std < fit.std[1] < 3.0 * height_std
        assert fit.std[0] < fit.std[1] / 2.0
        stds.append(fit.std[1])
    assert stds[1] == pytest.approx(2.0 * stds[0], rel=0.2)


def test_without_the_table_size_slide_and_yaw_keep_the_calibration(cell, box_frames, box_centre) -> None:
    T_error = _in_plane_error(0.015, -0.012, 1.5, 0.0, pivot=box_centre)
    frames = [box_frames[0], with_pose_error(box_frames[1], T_error)]
    cloud = register_object(frames, cell.workspace.min, cell.workspace.max, n_points=512, rng=0)
    assert [fit.status for fit in cloud.table_edges] == ["no_table_given", "no_table_given"]
    assert residual_error(cloud.T_correction, T_error, box_centre)[0] > 0.01


def test_edges_out_of_view_are_named_not_guessed(cell, box_centre) -> None:
    # The real table is much larger than the one configured: no edge lies where the
    # configured rectangle says, so nothing is pinned and the calibration is kept.
    big = replace(cell, table=replace(cell.table, size=(3.0, 3.4)))
    frames = render_scene([(BOX_SIZE, BOX_POSE)], big, np.random.default_rng(8), scale=2)
    T_error = _in_plane_error(0.015, 0.0, 1.0, 0.0, pivot=box_centre)
    frames = [frames[0], with_pose_error(frames[1], T_error)]
    cloud = register_object(frames, cell.workspace.min, cell.workspace.max, n_points=256, rng=0, table=_table(cell))
    assert [fit.status for fit in cloud.table_edges] == ["not_visible", "not_visible"]
    assert all(fit.pinned == (False, False, False) for fit in cloud.table_edges)
    assert np.allclose(cloud.table_edges[1].T_correction, np.eye(4))
    assert residual_error(cloud.T_correction, T_error, box_centre)[0] > 0.01  # honestly not fixed


def test_hidden_far_edge_pins_x_and_yaw_only(cell, box_centre) -> None:
    frames = render_scene([(BOX_SIZE, BOX_POSE)], cell, np.random.default_rng(9), scale=2)
    T_error = _in_plane_error(0.012, 0.015, 1.5, 0.0, pivot=box_centre)
    frames = [frames[0], with_pose_error(frames[1], T_error)]
    depth = frames[1].depth.copy()
    depth[:130] = 0.0  # the image above row 130 (of 288) dark: the far edge (row ~110) is gone
    frames[1] = replace(frames[1], depth=depth)
    cloud = register_object(frames, cell.workspace.min, cell.workspace.max, n_points=256, rng=0, table=_table(cell))
    fit = cloud.table_edges[1]
    assert fit.status == "partial" and fit.pinned == (True, False, True)
    T = cloud.T_correction @ T_error
    shift = T[:3, :3] @ box_centre + T[:3, 3] - box_centre
    T_edges = fit.T_correction @ T_error  # the edges measured x and yaw
    edge_shift = T_edges[:3, :3] @ box_centre + T_edges[:3, 3] - box_centre
    assert abs(edge_shift[0]) < 0.004 and abs(np.rad2deg(np.arctan2(T_edges[1, 0], T_edges[0, 0]))) < 0.3
    assert abs(shift[1]) > 0.01  # nothing applied along y: nothing saw it
    assert cloud.calibration_drift  # x and yaw, which the edges saw, are off: flagged
    assert "kinect_right y" in cloud.calibration_check.unchecked


def test_edge_fit_refuses_a_rectangle_the_edges_contradict(cell, box_frames) -> None:
    frame = box_frames[0]
    points = _table_points(frame)
    plane = fit_table_plane(points, np.random.default_rng(0))
    wrong = TableRectangle(cell.table.size[0] - 0.06, cell.table.size[1])  # 3 cm too narrow on each side
    options = TableEdgeOptions(max_rmse=0.004)
    fit = fit_table_edges(frame, plane, np.eye(4), wrong, np.array([0.1, 0.05, 0.17]), options)
    assert fit.status in ("poor_fit", "partial")
    assert not fit.pinned[0]  # x can not be trusted from edges 6 cm apart from the model
    good = fit_table_edges(frame, plane, np.eye(4), _table(cell), np.array([0.1, 0.05, 0.17]), options)
    assert good.status == "fitted"


def test_registration_options_carry_the_edge_options(cell, box_frames) -> None:
    options = RegistrationOptions(table_edges=TableEdgeOptions(min_points=10**6))
    cloud = register_object(
        box_frames, cell.workspace.min, cell.workspace.max, n_points=128, rng=0, options=options, table=_table(cell)
    )
    assert [fit.status for fit in cloud.table_edges] == ["not_visible", "not_visible"]


def test_box_on_the_table_is_not_an_edge(cell) -> None:
    # A wide box close to the far edge of the right camera hides half of it; the occluder
    # check must keep its silhouette out of the fit. (Full resolution: at half, the far
    # edge, which runs along a pixel row, is only known to +-0.5 px, 11 mm.)
    frames = render_scene([((0.5, 0.2, 0.4), yaw_pose(0.0, 0.45, 0.0))], cell, np.random.default_rng(10))
    cloud = register_object(frames, cell.workspace.min, cell.workspace.max, n_points=128, rng=0, table=_table(cell))
    fit = cloud.table_edges[1]
    assert fit.status == "fitted" and fit.points_per_edge[3] < 200  # part of the far edge hidden
    assert np.linalg.norm(fit.shift) < 0.002 and np.rad2deg(abs(fit.yaw)) < 0.05
