"""Registration checks the calibration: a good one is left alone, a drifted camera is flagged.

Run on the simulated Kinects with two error settings: `kinect` (device bias, flying
pixels, multipath; what the defaults were chosen on) and `kinect_b` (another device,
never tuned on), and on the tests' own independent renderer.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from perception.calibration_check import CalibrationCheckOptions, check_calibration
from perception.depth_correction import DepthCorrection
from perception.registration import register_object
from perception.table_edges import TableRectangle
from robots.cell_config import load_cell_config
from sim_cell.kinect import render_object_views
from sim_cell.kinect_noise import KINECT_ERRORS
from sim_cell.objects import make_object
from sim_cell.placement import random_table_pose
from tests.perception.synthetic import perturbation, residual_error, with_pose_error

CELL = load_cell_config()
TABLE = TableRectangle(*CELL.table.size)


def _calibrated(frames, model):
    """The frames with each camera's depth bias removed, as `cell calibrate` measures it."""
    out = []
    for frame in frames:
        scale, offset = model.camera_bias(frame.camera_name)
        out.append(DepthCorrection(1.0 + scale, offset).apply(frame))
    return out


def _scene(errors: str, family: str, seed: int):
    model = KINECT_ERRORS[errors]
    obj = make_object(family, seed=seed)
    rng = np.random.default_rng(seed)
    T = random_table_pose(obj, rng, CELL)
    frames = _calibrated(render_object_views(obj, T, CELL, rng, noise_model=model), model)
    mesh = obj.mesh.copy().apply_transform(T)
    return frames, mesh.bounds.mean(axis=0)


def _register(frames):
    return register_object(frames, CELL.workspace.min, CELL.workspace.max, n_points=1024, rng=0, table=TABLE)


@pytest.mark.parametrize(
    "errors,family,seed",
    [
        ("kinect", "toy_box", 1),
        ("kinect_b", "stool", 2),
        ("kinect_b", "chair", 3),
        # a table hides most of the right camera's far edge, and the table pixels seen
        # under its top end at its silhouette across a band of dropped pixels: not an edge
        ("kinect", "table", 0),
        ("default", "table", 0),
    ],
)
def test_a_good_calibration_is_left_alone(errors, family, seed) -> None:
    frames, _ = _scene(errors, family, seed)
    cloud = _register(frames)
    check = cloud.calibration_check
    assert not cloud.calibration_drift, check.reasons
    assert check.applied[0] <= 2.0 and check.applied[1] <= 0.2  # [mm], [deg]
    assert cloud.summary()["calibration_drift"] is False


@pytest.mark.parametrize("errors,seed", [("kinect", 5), ("kinect_b", 6)])
@pytest.mark.parametrize("camera", [0, 1])
def test_a_drifted_camera_is_flagged(errors, seed, camera) -> None:
    frames, _pivot = _scene(errors, "toy_box", seed)
    T_error = perturbation(0.02, np.deg2rad(2.0), np.random.default_rng(seed))
    frames[camera] = with_pose_error(frames[camera], T_error)
    cloud = _register(frames)
    summary = cloud.summary()["calibration_check"]
    assert cloud.calibration_drift and summary["calibration_drift"]
    assert "cell calibrate" in summary["advice"] and summary["reasons"]


def test_a_slightly_off_camera_is_corrected_only_where_it_is_significant() -> None:
    frames, pivot = _scene("kinect", "toy_box", 1)
    T_error = perturbation(0.004, np.deg2rad(0.0), np.random.default_rng(0))
    T_error[:3, 3] = [0.0, 0.0, 0.004]  # 4 mm too high: the shared surfaces see it
    frames[1] = with_pose_error(frames[1], T_error)
    cloud = _register(frames)
    assert not cloud.calibration_drift
    assert residual_error(cloud.T_correction, T_error, pivot)[0] < 0.002  # corrected to within 2 mm


def test_an_uncorrected_depth_bias_is_not_taken_for_drift() -> None:
    """The 0.15 % scale bias the issue measured with: a few mm, below the drift limit, not applied as a correction."""
    model = replace(KINECT_ERRORS["kinect"], camera_scale_std=0.0, camera_offset_std=0.0, scale_max=0.0)
    obj = make_object("toy_box", seed=4)
    rng = np.random.default_rng(4)
    frames = render_object_views(obj, random_table_pose(obj, rng, CELL), CELL, rng, noise_model=model)
    frames = [DepthCorrection(1.0 / 1.0015, 0.0).apply(f) for f in frames]  # reads 0.15 % long
    cloud = _register(frames)
    assert not cloud.calibration_drift, cloud.calibration_check.reasons


def _table_correction(shift_y: float) -> np.ndarray:
    T = np.eye(4)
    T[1, 3] = shift_y
    return T


@pytest.mark.parametrize("shift_y,std_y,drift", [(0.010, 0.0, True), (0.010, 0.004, False), (0.022, 0.004, True)])
def test_the_table_check_counts_how_well_the_edges_read_the_camera(shift_y, std_y, drift) -> None:
    # A far edge read at a grazing angle is known to a few mm only (`TableEdgeFit.std`): a
    # 10 mm reading is drift when the edges pin y exactly, noise when they read it to 4 mm,
    # and 22 mm is drift either way.
    pivot = np.array([0.0, 0.1, 0.2])
    reading = _table_correction(shift_y)
    std = np.array([0.001, std_y, 1e-4])
    check = check_calibration(
        ("kinect_left", "kinect_right"),
        (np.eye(4), reading),
        (np.zeros(3), std),
        np.eye(4),
        np.eye(4),
        pivot,
        (),
        CalibrationCheckOptions(),
    )
    assert check.drift is drift
    assert check.table_offsets["kinect_right"][0] == pytest.approx(shift_y * 1000.0)
    assert all("kinect_right" in reason for reason in check.reasons)
