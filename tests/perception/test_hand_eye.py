"""The eye-to-hand solve recovers known cameras, mounts and the right base from synthetic detections."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from perception.calibration.charuco import BoardDetection, CharucoBoardSpec, project_points
from perception.calibration.hand_eye import BoardView, solve_hand_eye
from perception.errors import CalibrationError
from perception.frame import CameraIntrinsics
from robots.cell_config import load_cell_config

SPEC = CharucoBoardSpec()
INTRINSICS = CameraIntrinsics(640, 576, 440.0, 440.0, 320.0, 288.0)


def _pose(rotvec, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.from_rotvec(rotvec).as_matrix(), t
    return T


def _truth():
    cell = load_cell_config()
    T_world_left = cell.arm("left").T_world_base
    T_world_right = cell.arm("right").T_world_base @ _pose([0.0, 0.0, 0.01], [0.004, -0.003, 0.002])
    cameras = {c.name: np.linalg.inv(T_world_left) @ c.T_world_camera for c in cell.cameras}
    mounts = {"left": _pose([0.1, -0.2, 0.3], [-0.15, -0.21, 0.05]), "right": _pose([3.0, 0.1, 0.0], [0.1, -0.2, 0.04])}
    return T_world_left, np.linalg.inv(T_world_left) @ T_world_right, cameras, mounts


def _views(rng: np.random.Generator, noise_px: float):
    """Board views: flange poses that put the board's face toward a camera, corners projected with noise."""
    T_world_left, T_left_right, cameras, mounts = _truth()
    bases = {"left": np.eye(4), "right": T_left_right}
    corners = SPEC.corner_points()
    views: dict[str, list[BoardView]] = {name: [] for name in cameras}
    for arm in ("left", "right"):
        for name, T_ref_camera in cameras.items():
            for _ in range(10):
                camera_position = T_ref_camera[:3, 3]
                centre = (
                    np.linalg.inv(T_world_left)[:3, :3] @ rng.uniform([-0.2, -0.2, 0.2], [0.2, 0.2, 0.5])
                    + np.linalg.inv(T_world_left)[:3, 3]
                )
                z = centre - camera_position  # board z (into the board) points away from the camera
                z /= np.linalg.norm(z)
                R = Rotation.from_rotvec(rng.normal(0, 0.35, 3)).as_matrix() @ _look(z)
                T_ref_board = np.eye(4)
                T_ref_board[:3, :3] = R
                T_ref_board[:3, 3] = centre - R @ SPEC.centre
                T_base_flange = np.linalg.inv(bases[arm]) @ T_ref_board @ np.linalg.inv(mounts[arm])
                T_camera_board = np.linalg.inv(T_ref_camera) @ T_ref_board
                p = corners @ T_camera_board[:3, :3].T + T_camera_board[:3, 3]
                if np.any(p[:, 2] <= 0):
                    continue
                pixels = project_points(p, INTRINSICS) + rng.normal(0, noise_px, (len(p), 2))
                ids = np.arange(len(p))
                views[name].append(BoardView(arm, T_base_flange, BoardDetection(name, ids, pixels)))
    return views, T_left_right, cameras, mounts


def _look(z: np.ndarray) -> np.ndarray:
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    D = np.linalg.inv(T_a) @ T_b
    return float(np.linalg.norm(D[:3, 3])), float(np.rad2deg(Rotation.from_matrix(D[:3, :3]).magnitude()))


def test_hand_eye_recovers_a_known_cell_from_synthetic_detections() -> None:
    views, T_left_right, cameras, mounts = _views(np.random.default_rng(0), noise_px=0.2)
    solution = solve_hand_eye(views, dict.fromkeys(views, INTRINSICS), SPEC)
    for name, T in cameras.items():
        mm, deg = _error(T, solution.T_ref_camera[name])
        assert mm < 1e-3 and deg < 0.05, (name, mm, deg)
        assert solution.camera_residuals[name].rms_px == pytest.approx(0.2 * np.sqrt(2), rel=0.2)
        assert solution.camera_std[name].translation < 1e-3
    mm, deg = _error(T_left_right, solution.T_ref_base["right"])
    assert mm < 5e-4 and deg < 0.05
    for arm in ("left", "right"):
        mm, deg = _error(mounts[arm], solution.T_flange_board[arm])
        assert mm < 1e-3 and deg < 0.2  # the mount is seen through one board pose per view


def test_exact_detections_give_an_exact_solution() -> None:
    views, T_left_right, _cameras, _ = _views(np.random.default_rng(1), noise_px=0.0)
    solution = solve_hand_eye(views, dict.fromkeys(views, INTRINSICS), SPEC)
    mm, deg = _error(T_left_right, solution.T_ref_base["right"])
    assert mm < 1e-6 and deg < 1e-5
    assert max(r.rms_px for r in solution.camera_residuals.values()) < 1e-4


def test_too_few_views_are_refused() -> None:
    views, *_ = _views(np.random.default_rng(2), noise_px=0.2)
    few = {
        name: [v for v in vs if v.arm == "right"] + [v for v in vs if v.arm == "left"][:2] for name, vs in views.items()
    }
    with pytest.raises(CalibrationError, match="needs 4"):
        solve_hand_eye(few, dict.fromkeys(views, INTRINSICS), SPEC)
