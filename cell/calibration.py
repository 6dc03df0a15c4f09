"""The calibration procedure behind `cell calibrate`: board views from both arms, solve, check.

A ChArUco board is mounted on an arm's flange (anyhow: the mount is solved for). Each
arm in turn moves it through poses that face one camera or the other (planned from the
nominal cell file: IK, a collision-free straight joint move). At each pose every camera
takes its infrared image (the board's corners) and its depth image (the board's face).
`perception.calibration.hand_eye` then solves both cameras and the right arm's base in the
left arm's base frame, `perception.calibration.depth_bias` each camera's depth scale and
offset. The left arm's base stays where the cell file puts it: it defines the cell frame
the cameras and the right base are written in. Poor residuals refuse the result.

The rig is the hardware (`HardwareRig`: the cell file's arms and Kinects) or the
simulated cell (`sim_cell.calibration_rig.SimulatedRig`, MuJoCo-rendered infrared).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from perception.calibration.charuco import CharucoBoardSpec, detect_board
from perception.calibration.depth_bias import DepthBiasFit, board_face_samples, fit_depth_bias
from perception.calibration.hand_eye import BoardView, HandEyeSolution, solve_hand_eye
from perception.frame import CameraIntrinsics, Frame
from perception.infrared_image import InfraredImage
from planning.errors import PlanningError
from planning.ik import solve
from robots.arm_kinematics import ur5e_kinematics
from robots.cell_config import CellConfig
from robots.cell_model import CellModel, build_cell_model

ARMS = ("left", "right")


def nominal_mount(spec: CharucoBoardSpec, standoff: float = 0.10) -> np.ndarray:
    """T_flange_board of the intended mount: the board's face looks out along the tool
    axis, its centre `standoff` [m] in front of the flange."""
    R = np.diag([1.0, -1.0, -1.0])  # board z (into the board) = -tool z
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.array([0.0, 0.0, standoff]) - R @ spec.centre
    return T


@dataclass(frozen=True)
class CalibrationLimits:
    """The worst residuals a calibration may have to be written: reprojection RMS [px],
    camera pose 1-sigma [mm, deg], right base 1-sigma [mm, deg], views per camera and arm."""

    max_rms_px: float = 0.8
    max_camera_std_mm: float = 1.0
    max_camera_std_deg: float = 0.1
    max_base_std_mm: float = 0.5
    max_base_std_deg: float = 0.05
    min_views: int = 6


@dataclass(frozen=True)
class CalibrationOptions:
    """views_per_camera: board poses per arm facing each camera; board, mount (nominal
    T_flange_board); region: (min, max) corners [m] of the board centres in the cell frame
    (mirrored in y toward each camera); max_tilt, max_roll [deg]: spread of the board's
    face about facing the camera; seed: of the poses."""

    views_per_camera: int = 12
    board: CharucoBoardSpec = CharucoBoardSpec()
    region: tuple[tuple[float, float, float], tuple[float, float, float]] = ((-0.35, 0.0, 0.25), (0.05, 0.35, 0.5))
    max_tilt: float = 25.0
    max_roll: float = 40.0
    seed: int = 0
    limits: CalibrationLimits = CalibrationLimits()


class CalibrationRig(Protocol):
    """What the procedure drives: the arms (one at a time) and the cameras' images."""

    intrinsics: dict[str, CameraIntrinsics]

    def move_arm(self, arm: str, q: np.ndarray) -> np.ndarray:
        """Move `arm` to joint angles q (6,) [rad] (the other arm stays); returns the measured q."""

    def capture(self) -> tuple[dict[str, InfraredImage], list[Frame]]:
        """Each camera's infrared image (by name) and depth frame."""


def _board_pose_facing(
    camera_position: np.ndarray, centre: np.ndarray, spec: CharucoBoardSpec, rotation: np.ndarray
) -> np.ndarray:
    """T_world_board with the face centred at `centre` looking at the camera, turned by `rotation` (3, 3)."""
    z = centre - camera_position
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1) @ rotation
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, centre - R @ spec.centre
    return T


def plan_views(config: CellConfig, arm: str, options: CalibrationOptions, q_other: np.ndarray) -> list[np.ndarray]:
    """Joint targets (6,) of `arm` that show the board to each camera in turn, reachable and
    collision-free with the other arm at `q_other` (planned on the nominal `config`)."""
    cell = _cell_model(config)
    rng = np.random.default_rng([options.seed, ARMS.index(arm)])
    T_base_world = np.linalg.inv(config.arm(arm).T_world_base)
    mount = nominal_mount(options.board)
    lo, hi = (np.array(c) for c in options.region)
    targets: list[np.ndarray] = []
    for camera in config.cameras:
        position = camera.T_world_camera[:3, 3]
        side = 1.0 if position[1] >= 0 else -1.0
        found, tries = 0, 0
        while found < options.views_per_camera and tries < 20 * options.views_per_camera:
            tries += 1
            centre = rng.uniform(lo, hi) * np.array([1.0, side, 1.0])
            tilt = Rotation.from_rotvec(np.deg2rad(options.max_tilt) * rng.uniform(-1, 1, 3) * [1, 1, 0])
            roll = Rotation.from_rotvec([0.0, 0.0, np.deg2rad(rng.uniform(-options.max_roll, options.max_roll))])
            T_world_board = _board_pose_facing(position, centre, options.board, (tilt * roll).as_matrix())
            T_base_flange = T_base_world @ T_world_board @ np.linalg.inv(mount)
            try:
                q = solve(T_base_flange, q_ref=config.arm(arm).home)[0]
            except PlanningError:
                continue
            both = np.concatenate([q, q_other] if arm == "left" else [q_other, q])
            if cell.collisions(both, margin=0.02):
                continue
            targets.append(q)
            found += 1
    return targets


_CELLS: dict[str, CellModel] = {}


def _cell_model(config: CellConfig) -> CellModel:
    """The nominal cell's collision model, built once per cell file."""
    key = config.source
    if key not in _CELLS:
        _CELLS[key] = build_cell_model(config)
    return _CELLS[key]


@dataclass(frozen=True)
class CalibrationResult:
    """What `run_calibration` measured; `config` is the calibrated cell (cameras' poses and
    depth corrections, right base), `problems` why it must not be written (empty: fine)."""

    solution: HandEyeSolution
    depth: dict[str, DepthBiasFit]
    config: CellConfig
    problems: tuple[str, ...]
    views: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self) -> dict:
        s = self.solution
        return {
            "method": "ChArUco board on each flange, eye-to-hand (OpenCV robot-world hand-eye, joint reprojection refinement)",
            "cameras": {
                name: {
                    **s.camera_residuals[name].summary(),
                    **s.camera_std[name].summary(),
                    "depth": self.depth[name].summary(),
                }
                for name in s.T_ref_camera
            },
            "arms": {arm: {**s.arm_residuals[arm].summary(), **s.base_std[arm].summary()} for arm in s.T_ref_base},
            "problems": list(self.problems),
        }


def _check(solution: HandEyeSolution, limits: CalibrationLimits) -> list[str]:
    problems = []
    for name, r in solution.camera_residuals.items():
        std = solution.camera_std[name]
        if r.rms_px > limits.max_rms_px:
            problems.append(f"camera {name!r}: reprojection RMS {r.rms_px:.2f} px > {limits.max_rms_px} px")
        if std.translation * 1000 > limits.max_camera_std_mm or np.rad2deg(std.rotation) > limits.max_camera_std_deg:
            problems.append(
                f"camera {name!r}: pose uncertain to {std.translation * 1000:.2f} mm / {np.rad2deg(std.rotation):.3f} deg "
                f"(allowed {limits.max_camera_std_mm} mm / {limits.max_camera_std_deg} deg): add views"
            )
    for arm, r in solution.arm_residuals.items():
        std = solution.base_std[arm]
        if r.n_views < limits.min_views:
            problems.append(f"the {arm} arm's board was seen {r.n_views} times; at least {limits.min_views} needed")
        if r.rms_px > limits.max_rms_px:
            problems.append(f"the {arm} arm's views: reprojection RMS {r.rms_px:.2f} px > {limits.max_rms_px} px")
        if std.translation * 1000 > limits.max_base_std_mm or np.rad2deg(std.rotation) > limits.max_base_std_deg:
            problems.append(
                f"the {arm} arm's base: uncertain to {std.translation * 1000:.2f} mm / {np.rad2deg(std.rotation):.3f} deg "
                f"(allowed {limits.max_base_std_mm} mm / {limits.max_base_std_deg} deg)"
            )
    return problems


def calibrated_config(nominal: CellConfig, solution: HandEyeSolution, depth: dict[str, DepthBiasFit]) -> CellConfig:
    """`nominal` with the solved camera poses, depth corrections and right base, in the cell
    frame the left base's pose defines."""
    T_world_ref = nominal.arm(solution.reference_arm).T_world_base
    cameras = tuple(
        replace(
            c,
            T_world_camera=T_world_ref @ solution.T_ref_camera[c.name],
            depth_correction=(depth[c.name].correction.scale, depth[c.name].correction.offset)
            if c.name in depth
            else c.depth_correction,
        )
        for c in nominal.cameras
    )
    arms = tuple(replace(a, T_world_base=T_world_ref @ solution.T_ref_base[a.name]) for a in nominal.arms)
    return replace(nominal, cameras=cameras, arms=arms)


def collect_views(
    rig: CalibrationRig, config: CellConfig, options: CalibrationOptions, on_view: Callable[[], None] | None = None
) -> tuple[dict[str, list[BoardView]], dict[str, list[tuple[BoardView, Frame]]]]:
    """Move each arm through its planned views; the board detections per camera, and the depth
    frame that goes with each detection."""
    views: dict[str, list[BoardView]] = {c.name: [] for c in config.cameras}
    depth: dict[str, list[tuple[BoardView, Frame]]] = {c.name: [] for c in config.cameras}
    for arm in ARMS:
        other = "right" if arm == "left" else "left"
        targets = plan_views(config, arm, options, config.arm(other).home)
        for q in targets:
            q_measured = rig.move_arm(arm, q)
            T_base_flange = ur5e_kinematics().tool_pose(q_measured)
            images, frames = rig.capture()
            by_name = {f.camera_name: f for f in frames}
            for name, image in images.items():
                detection = detect_board(image.as_uint8(), options.board, rig.intrinsics[name], name)
                if detection is None:
                    continue
                view = BoardView(arm, T_base_flange, detection)
                views[name].append(view)
                if name in by_name:
                    depth[name].append((view, by_name[name]))
            if on_view is not None:
                on_view()
        rig.move_arm(arm, config.arm(arm).home)
    return views, depth


def run_calibration(
    rig: CalibrationRig,
    nominal: CellConfig,
    options: CalibrationOptions = CalibrationOptions(),
    on_view: Callable[[], None] | None = None,
) -> CalibrationResult:
    """The whole procedure on `rig`, planned on the `nominal` cell file."""
    views, depth_views = collect_views(rig, nominal, options, on_view)
    solution = solve_hand_eye(
        views, rig.intrinsics, options.board, reference_arm="left", min_views=options.limits.min_views
    )
    depth = {}
    for name, pairs in depth_views.items():
        samples = [
            board_face_samples(frame, solution.T_camera_board(name, view.arm, view.T_base_flange), options.board)
            for view, frame in pairs
        ]
        depth[name] = fit_depth_bias(samples)
    problems = _check(solution, options.limits)
    counts = {name: len(v) for name, v in views.items()}
    return CalibrationResult(solution, depth, calibrated_config(nominal, solution, depth), tuple(problems), counts)
