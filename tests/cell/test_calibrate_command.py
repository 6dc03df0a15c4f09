"""`cell calibrate --sim`: the simulated cell's cameras (5 cm / 5 deg off the cell file) and
right base come back from MuJoCo-rendered board views; the written cell file loads."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cell.calibration import CalibrationLimits, _check
from cell.cli import main
from perception.calibration.hand_eye import HandEyeSolution, PoseStd, ResidualStats
from robots.cell_config import load_cell_config


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibrate") / "cell.toml"
    code = main(["calibrate", "--sim", "--views", "6", "--seed", "1", "--out", str(out), "--json"])
    return code, out


def test_simulated_calibration_recovers_the_cameras_and_the_right_base(calibrated, capsys) -> None:
    code, out = calibrated
    assert code == 0 and out.is_file()
    config = load_cell_config(out)
    nominal = load_cell_config()
    for camera in config.cameras:  # the file holds the calibrated poses, not the nominal ones
        assert np.linalg.norm(camera.T_world_camera[:3, 3] - nominal.camera(camera.name).T_world_camera[:3, 3]) > 0.01
        assert camera.depth_correction != (1.0, 0.0)
    assert config.calibration["cameras"]["kinect_left"]["rms_px"] < 0.5
    assert config.calibration["truth_error"]["right_base"]["mm"] < 1.0


def test_targets_in_the_json_report(tmp_path, capsys) -> None:
    out = tmp_path / "c.toml"
    assert main(["calibrate", "--sim", "--views", "6", "--seed", "2", "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for name in ("kinect_left", "kinect_right"):
        assert report["truth_error"][name]["mm"] < 2.0 and report["truth_error"][name]["deg"] < 0.2
        assert report["cameras"][name]["std_mm"] < 1.0
    assert report["truth_error"]["right_base"]["mm"] < 1.0 and report["truth_error"]["right_base"]["deg"] < 0.1
    assert report["written"] == str(out) and report["problems"] == []


def test_poor_residuals_are_refused() -> None:
    r = ResidualStats(12, 200, 1.5, 4.0)
    solution = HandEyeSolution(
        "left",
        {"k": np.eye(4)},
        {"left": np.eye(4), "right": np.eye(4)},
        {},
        {"k": r},
        {"left": r, "right": r},
        {"k": PoseStd(0.002, 0.001)},
        {"left": PoseStd(0, 0), "right": PoseStd(0.001, 0.002)},
    )
    problems = _check(solution, CalibrationLimits())
    assert any("reprojection RMS 1.50 px" in p for p in problems)
    assert any("camera 'k': pose uncertain to 2.00 mm" in p for p in problems)
    assert any("right arm's base: uncertain" in p for p in problems)


def test_the_real_cell_needs_execute(capsys) -> None:
    assert main(["calibrate"]) == 2
    assert "--execute" in capsys.readouterr().err
