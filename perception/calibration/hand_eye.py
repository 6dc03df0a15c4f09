"""Eye-to-hand calibration: both cameras and the right arm's base from views of an arm-held board.

Each view: one arm holds the board (its flange at `T_base_flange`, from the arm's joint
readings), one camera sees some of its corners. The unknowns, in the reference arm's
base frame ("ref", the left arm): each camera's pose `T_ref_camera`, the other arm's base
`T_ref_base`, and where the board sits on each arm's flange `T_flange_board` (the mount
is not measured: it is solved for, so the board may be bolted on anyhow).

1. Start: per camera and arm, OpenCV's `calibrateRobotWorldHandEye` (Shah's method) on
   the per-view PnP poses, with the board in OpenCV's "camera" role and the camera in its
   "world" role (eye-to-hand): T_board_camera = T_board_flange T_flange_base T_base_camera.
2. Refine: one least-squares fit of every corner's reprojection error [px] over all views
   (soft-L1 loss at 1 px), all unknowns together, so both arms' views constrain both
   cameras and the cameras tie the two bases.
3. Report: reprojection RMS per camera and per arm [px, and mm at the board], and the
   1-sigma uncertainty of each camera's pose and of the right base [mm, deg] from the fit's
   covariance.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from perception.calibration.charuco import BoardDetection, CharucoBoardSpec, board_pose_pnp, project_points
from perception.errors import CalibrationError
from perception.frame import CameraIntrinsics


class BoardView(NamedTuple):
    """One camera's detection of the board while `arm` held it with its flange at
    `T_base_flange` (4, 4), in that arm's base frame [m]."""

    arm: str
    T_base_flange: np.ndarray
    detection: BoardDetection


@dataclass(frozen=True)
class ResidualStats:
    """How well one group of views fits: reprojection RMS [px] and its size at the board [mm]
    (RMS x mean distance / focal length), over `n_views` views and `n_corners` corners."""

    n_views: int
    n_corners: int
    rms_px: float
    rms_mm: float

    def summary(self) -> dict:
        return {"views": self.n_views, "corners": self.n_corners, "rms_px": self.rms_px, "rms_mm": self.rms_mm}


@dataclass(frozen=True)
class PoseStd:
    """1-sigma uncertainty of a solved pose: translation [m] and rotation [rad] (norms of the 3 axes)."""

    translation: float
    rotation: float

    def summary(self) -> dict:
        return {"std_mm": self.translation * 1000.0, "std_deg": float(np.rad2deg(self.rotation))}


@dataclass(frozen=True)
class HandEyeSolution:
    """The solved cell, in the reference arm's base frame.

    T_ref_camera: camera name -> (4, 4); T_ref_base: arm -> (4, 4) (the reference arm's is
    the identity); T_flange_board: arm -> (4, 4) board mount; camera_residuals /
    arm_residuals: reprojection fit per camera and per arm; camera_std / base_std: pose
    uncertainty per camera and per arm base (zero for the reference arm).
    """

    reference_arm: str
    T_ref_camera: dict[str, np.ndarray]
    T_ref_base: dict[str, np.ndarray]
    T_flange_board: dict[str, np.ndarray]
    camera_residuals: dict[str, ResidualStats]
    arm_residuals: dict[str, ResidualStats]
    camera_std: dict[str, PoseStd]
    base_std: dict[str, PoseStd]

    def T_camera_board(self, camera: str, arm: str, T_base_flange: np.ndarray) -> np.ndarray:
        """(4, 4) the board's pose in `camera` when `arm`'s flange is at T_base_flange."""
        return (
            np.linalg.inv(self.T_ref_camera[camera]) @ self.T_ref_base[arm] @ T_base_flange @ self.T_flange_board[arm]
        )


def _pose(x: np.ndarray) -> np.ndarray:
    """(4, 4) from a 6-vector (rotation vector [rad], translation [m])."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    T[:3, 3] = x[3:]
    return T


def _vector(T: np.ndarray) -> np.ndarray:
    return np.concatenate([Rotation.from_matrix(T[:3, :3]).as_rotvec(), T[:3, 3]])


def _initial_hand_eye(
    views: Sequence[BoardView], spec: CharucoBoardSpec, intrinsics: CameraIntrinsics
) -> tuple[np.ndarray, np.ndarray]:
    """(T_base_camera, T_flange_board) of one camera and arm from OpenCV's robot-world hand-eye solve."""
    R_board_camera, t_board_camera, R_flange_base, t_flange_base = [], [], [], []
    for view in views:
        T_camera_board = board_pose_pnp(view.detection, spec, intrinsics)
        if T_camera_board is None:
            continue
        T_board_camera = np.linalg.inv(T_camera_board)
        T_flange_base = np.linalg.inv(view.T_base_flange)
        R_board_camera.append(T_board_camera[:3, :3])
        t_board_camera.append(T_board_camera[:3, 3])
        R_flange_base.append(T_flange_base[:3, :3])
        t_flange_base.append(T_flange_base[:3, 3])
    if len(R_board_camera) < 3:
        raise CalibrationError(f"the hand-eye start needs 3 views with a board pose, got {len(R_board_camera)}")
    R_camera_base, t_camera_base, R_board_flange, t_board_flange = cv2.calibrateRobotWorldHandEye(
        R_board_camera, t_board_camera, R_flange_base, t_flange_base, method=cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH
    )
    T_camera_base, T_board_flange = np.eye(4), np.eye(4)
    T_camera_base[:3, :3], T_camera_base[:3, 3] = R_camera_base, np.ravel(t_camera_base)
    T_board_flange[:3, :3], T_board_flange[:3, 3] = R_board_flange, np.ravel(t_board_flange)
    return np.linalg.inv(T_camera_base), np.linalg.inv(T_board_flange)


class _Layout(NamedTuple):
    cameras: list[str]
    arms: list[str]  # reference arm first

    def size(self) -> int:
        return 6 * (len(self.cameras) + len(self.arms) + len(self.arms) - 1)

    def unpack(self, x: np.ndarray) -> tuple[dict, dict, dict]:
        k = 0
        cameras, mounts, bases = {}, {}, {self.arms[0]: np.eye(4)}
        for name in self.cameras:
            cameras[name], k = _pose(x[k : k + 6]), k + 6
        for arm in self.arms:
            mounts[arm], k = _pose(x[k : k + 6]), k + 6
        for arm in self.arms[1:]:
            bases[arm], k = _pose(x[k : k + 6]), k + 6
        return cameras, mounts, bases

    def pack(self, cameras: dict, mounts: dict, bases: dict) -> np.ndarray:
        parts = [_vector(cameras[c]) for c in self.cameras] + [_vector(mounts[a]) for a in self.arms]
        return np.concatenate(parts + [_vector(bases[a]) for a in self.arms[1:]])


def _residuals(
    x: np.ndarray,
    layout: _Layout,
    views: Sequence[tuple[str, BoardView]],
    corners: np.ndarray,
    intrinsics: dict[str, CameraIntrinsics],
) -> np.ndarray:
    cameras, mounts, bases = layout.unpack(x)
    out = []
    for camera, view in views:
        T = np.linalg.inv(cameras[camera]) @ bases[view.arm] @ view.T_base_flange @ mounts[view.arm]
        p = corners[view.detection.ids] @ T[:3, :3].T + T[:3, 3]
        out.append((project_points(p, intrinsics[camera]) - view.detection.pixels).ravel())
    return np.concatenate(out)


def _stats(residual: np.ndarray, distance: float, focal: float, n_views: int) -> ResidualStats:
    e = residual.reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum(e**2, axis=1)))) if len(e) else float("nan")
    return ResidualStats(n_views, len(e), rms, rms * distance / focal * 1000.0)


def _pose_std(covariance: np.ndarray, start: int) -> PoseStd:
    block = covariance[start : start + 6, start : start + 6]
    rotation = float(np.sqrt(max(np.trace(block[:3, :3]), 0.0)))
    translation = float(np.sqrt(max(np.trace(block[3:, 3:]), 0.0)))
    return PoseStd(translation, rotation)


def solve_hand_eye(
    views: Mapping[str, Sequence[BoardView]],
    intrinsics: dict[str, CameraIntrinsics],
    spec: CharucoBoardSpec,
    reference_arm: str = "left",
    min_views: int = 4,
) -> HandEyeSolution:
    """Solve every camera's pose, every arm's board mount and the other arms' bases.

    views: camera name -> its `BoardView`s (either arm); intrinsics: camera name -> the
    camera's (factory) intrinsics. Every camera needs at least `min_views` views of the
    reference arm's board, and every other arm at least `min_views` views in some camera.
    Raises `CalibrationError` when a camera or arm has too few views.
    """
    cameras = sorted(views)
    arms = sorted({v.arm for vs in views.values() for v in vs}, key=lambda a: (a != reference_arm, a))
    if not cameras or not arms or arms[0] != reference_arm:
        raise CalibrationError(f"no views of the reference arm {reference_arm!r}'s board; arms seen: {arms}")
    corners = spec.corner_points()
    cam_init, mount_init, base_init = {}, {}, {reference_arm: np.eye(4)}
    for camera in cameras:
        ref_views = [v for v in views[camera] if v.arm == reference_arm]
        if len(ref_views) < min_views:
            raise CalibrationError(
                f"camera {camera!r} saw the {reference_arm} arm's board in {len(ref_views)} views; it needs {min_views}"
            )
        cam_init[camera], mount = _initial_hand_eye(ref_views, spec, intrinsics[camera])
        mount_init.setdefault(reference_arm, mount)
    for arm in arms[1:]:
        best = max(cameras, key=lambda c: sum(v.arm == arm for v in views[c]))
        arm_views = [v for v in views[best] if v.arm == arm]
        if len(arm_views) < min_views:
            raise CalibrationError(
                f"the {arm} arm's board was seen in {len(arm_views)} views at most; it needs {min_views}"
            )
        T_base_camera, mount_init[arm] = _initial_hand_eye(arm_views, spec, intrinsics[best])
        base_init[arm] = cam_init[best] @ np.linalg.inv(T_base_camera)
    layout = _Layout(cameras, arms)
    flat = [(c, v) for c in cameras for v in views[c]]
    fit = least_squares(
        _residuals,
        layout.pack(cam_init, mount_init, base_init),
        args=(layout, flat, corners, intrinsics),
        loss="soft_l1",
        f_scale=1.0,
        x_scale="jac",
    )
    T_cameras, T_mounts, T_bases = layout.unpack(fit.x)
    residual = _residuals(fit.x, layout, flat, corners, intrinsics)
    dof = max(len(residual) - len(fit.x), 1)
    sigma2 = float(np.sum(residual**2) / dof)
    covariance = np.linalg.pinv(fit.jac.T @ fit.jac) * sigma2
    sizes = np.cumsum([0] + [2 * len(v.detection) for _, v in flat])

    def group(select) -> tuple[np.ndarray, float, float, int]:
        chosen = [i for i, (c, v) in enumerate(flat) if select(c, v)]
        parts = [residual[sizes[i] : sizes[i + 1]] for i in chosen]
        distances = [
            np.linalg.norm(
                (
                    np.linalg.inv(T_cameras[flat[i][0]])
                    @ T_bases[flat[i][1].arm]
                    @ flat[i][1].T_base_flange
                    @ T_mounts[flat[i][1].arm]
                )[:3, 3]
            )
            for i in chosen
        ]
        focal = float(np.mean([intrinsics[flat[i][0]].fx for i in chosen])) if chosen else 1.0
        return (
            (np.concatenate(parts) if parts else np.zeros(0)),
            float(np.mean(distances) if distances else 0.0),
            focal,
            len(chosen),
        )

    camera_residuals = {c: _stats(*group(lambda cam, v, c=c: cam == c)) for c in cameras}
    arm_residuals = {a: _stats(*group(lambda cam, v, a=a: v.arm == a)) for a in arms}
    camera_std = {c: _pose_std(covariance, 6 * i) for i, c in enumerate(cameras)}
    base_offset = 6 * (len(cameras) + len(arms))
    base_std = {reference_arm: PoseStd(0.0, 0.0)}
    base_std.update({a: _pose_std(covariance, base_offset + 6 * i) for i, a in enumerate(arms[1:])})
    return HandEyeSolution(
        reference_arm, T_cameras, T_bases, T_mounts, camera_residuals, arm_residuals, camera_std, base_std
    )
