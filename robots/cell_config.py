"""The cell layout: table, arms, cameras and workspace, loaded from a TOML file.

This is the one source of truth for where things stand. `load_cell_config(path)` reads
and validates a file; every mistake raises `CellConfigError` naming the field, what was
found and what is allowed.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from robots import ur5e
from robots.errors import CellConfigError

GRIPPERS = ("robotiq_2f140",)
ARM_NAMES = ("left", "right")
DEFAULT_CELL_FILE = "default_cell.toml"

_TOP_KEYS = {"table", "workspace", "arms", "cameras", "hardware", "calibration"}
_TABLE_KEYS = {"size", "height", "thickness"}
_WORKSPACE_KEYS = {"min", "max"}
_ARM_KEYS = {"name", "base_xyz", "base_rpy", "home", "gripper"}
_CAMERA_KEYS = {"name", "position", "look_at", "width", "height", "fx", "fy", "cx", "cy", "depth_range"}
_CALIBRATED_CAMERA_KEYS = {"T_world_camera", "depth_correction"}  # written by `cell calibrate`

# Layout limits (`check_layout`): loose enough for any sensible cell, tight enough to
# catch a typo'd or swapped coordinate before anything is planned or moved.
MIN_BASE_SEPARATION = 0.30  # [m] between the two bases: each UR5e base is 0.15 m across
MAX_BASE_OFF_TABLE = 0.50  # [m] horizontally beyond the table top's edge: a UR5e reaches 0.85 m
MAX_BASE_ABOVE_TABLE = 0.50  # [m] above the table top (a pedestal, not a ceiling)
BASE_BELOW_TOP_TOLERANCE = 0.005  # [m] a calibrated base a few millimetres low still stands on the top
MIN_CAMERA_ABOVE_TABLE = 0.10  # [m] a camera looks down at the table from above it
MIN_CAMERA_SEPARATION = 0.10  # [m] two cameras at one place are one view


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix of roll-pitch-yaw angles [rad] (URDF convention: R = Rz Ry Rx)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def look_at_pose(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_world_camera for a camera at `position` looking at `target` (OpenCV axes).

    Camera frame: z along the optical axis, x to the right of the image, y down. The
    image's "up" is kept as close to world +z as the viewing direction allows.
    """
    z = np.asarray(target, float) - np.asarray(position, float)
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:  # looking straight down or up
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, position
    return T


@dataclass(frozen=True)
class TableConfig:
    """The table: top centred on the cell origin, top surface at z = 0."""

    size: tuple[float, float]  # x, y extent [m]
    height: float  # floor to top [m]
    thickness: float  # [m]


@dataclass(frozen=True)
class WorkspaceConfig:
    """An axis-aligned box in the cell frame [m]."""

    min: np.ndarray  # (3,)
    max: np.ndarray  # (3,)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of which of the (N, 3) `points` lie inside the box."""
        return np.all((points >= self.min) & (points <= self.max), axis=-1)


@dataclass(frozen=True)
class ArmConfig:
    """One UR5e arm: its base pose in the cell and its home configuration."""

    name: str  # "left" or "right"
    T_world_base: np.ndarray  # (4, 4)
    home: np.ndarray  # (6,) [rad]
    gripper: str


@dataclass(frozen=True)
class CameraConfig:
    """One depth camera: pinhole intrinsics and its pose in the cell frame."""

    name: str
    width: int  # [px]
    height: int  # [px]
    fx: float
    fy: float
    cx: float
    cy: float
    T_world_camera: np.ndarray  # (4, 4), OpenCV axes (z forward, y down)
    depth_range: tuple[float, float]  # [m]
    depth_correction: tuple[float, float] = (1.0, 0.0)  # (scale, offset [m]): measured = scale * true + offset

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CellConfig:
    """The whole cell layout."""

    table: TableConfig
    workspace: WorkspaceConfig
    arms: tuple[ArmConfig, ...]
    cameras: tuple[CameraConfig, ...]
    source: str
    hardware: dict[str, Any] = field(default_factory=dict)  # raw; read by cell/ only
    calibration: dict[str, Any] = field(default_factory=dict)  # raw: what `cell calibrate` measured (residuals)

    def arm(self, name: str) -> ArmConfig:
        for arm in self.arms:
            if arm.name == name:
                return arm
        raise CellConfigError(f"arm {name!r} does not exist. Available arms: {[a.name for a in self.arms]}")

    def camera(self, name: str) -> CameraConfig:
        for camera in self.cameras:
            if camera.name == name:
                return camera
        raise CellConfigError(f"camera {name!r} does not exist. Available cameras: {[c.name for c in self.cameras]}")

    def camera_positions(self) -> np.ndarray:
        """(C, 3) [m] where the cameras stand, in the cell frame."""
        return np.array([camera.T_world_camera[:3, 3] for camera in self.cameras])


def _check_keys(where: str, table: Any, allowed: set[str], required: set[str]) -> None:
    if not isinstance(table, dict):
        raise CellConfigError(f"{where} must be a table, got {type(table).__name__}")
    unknown = set(table) - allowed
    if unknown:
        raise CellConfigError(f"unknown key(s) {sorted(unknown)} in {where}. Allowed keys: {sorted(allowed)}")
    missing = required - set(table)
    if missing:
        raise CellConfigError(f"missing key(s) {sorted(missing)} in {where}. Required keys: {sorted(required)}")


def _vector(where: str, value: Any, n: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CellConfigError(f"{where} must be a list of {n} numbers, got {value!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise CellConfigError(f"{where} must be a list of {n} finite numbers, got {value!r}")
    return v


def _number(where: str, value: Any) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
        raise CellConfigError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _positive(where: str, value: Any) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
        raise CellConfigError(f"{where} must be a positive number, got {value!r}")
    return float(value)


def _parse_table(raw: Any) -> TableConfig:
    _check_keys("[table]", raw, _TABLE_KEYS, _TABLE_KEYS)
    size = _vector("table.size", raw["size"], 2)
    if np.any(size <= 0):
        raise CellConfigError(f"table.size must be positive, got {raw['size']!r}")
    return TableConfig(
        size=(float(size[0]), float(size[1])),
        height=_positive("table.height", raw["height"]),
        thickness=_positive("table.thickness", raw["thickness"]),
    )


def _parse_workspace(raw: Any) -> WorkspaceConfig:
    _check_keys("[workspace]", raw, _WORKSPACE_KEYS, _WORKSPACE_KEYS)
    lo, hi = _vector("workspace.min", raw["min"], 3), _vector("workspace.max", raw["max"], 3)
    if np.any(lo >= hi):
        raise CellConfigError(f"workspace.min {lo.tolist()} must be below workspace.max {hi.tolist()} on every axis")
    return WorkspaceConfig(min=lo, max=hi)


def _parse_arm(i: int, raw: Any) -> ArmConfig:
    where = f"arms[{i}]"
    _check_keys(where, raw, _ARM_KEYS, _ARM_KEYS)
    name = raw["name"]
    if name not in ARM_NAMES:
        raise CellConfigError(f"{where}.name is {name!r}. Allowed names: {list(ARM_NAMES)}")
    gripper = raw["gripper"]
    if gripper not in GRIPPERS:
        raise CellConfigError(f"{where}.gripper is {gripper!r}. Allowed grippers: {list(GRIPPERS)}")
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(_vector(f"{where}.base_rpy", raw["base_rpy"], 3))
    T[:3, 3] = _vector(f"{where}.base_xyz", raw["base_xyz"], 3)
    home = _vector(f"{where}.home", raw["home"], 6)
    outside = (home < ur5e.Q_MIN) | (home > ur5e.Q_MAX)
    if np.any(outside):
        j = int(np.argmax(outside))
        raise CellConfigError(
            f"{where}.home joint {ur5e.JOINT_NAMES[j]} = {home[j]:.3f} rad is outside its limits "
            f"[{ur5e.Q_MIN[j]:.3f}, {ur5e.Q_MAX[j]:.3f}]"
        )
    return ArmConfig(name=name, T_world_base=T, home=home, gripper=gripper)


def _calibrated_camera_pose(where: str, raw: dict[str, Any]) -> np.ndarray:
    """A calibrated camera's T_world_camera (4, 4), a rigid transform, from `cell calibrate`."""
    try:
        T = np.asarray(raw["T_world_camera"], dtype=np.float64)
    except (TypeError, ValueError):
        raise CellConfigError(f"{where}.T_world_camera must be a 4 x 4 list of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise CellConfigError(f"{where}.T_world_camera must be a finite 4 x 4 rigid transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise CellConfigError(f"{where}.T_world_camera: its rotation part is not a rotation matrix")
    return T


def _depth_correction(where: str, raw: dict[str, Any]) -> tuple[float, float]:
    """(scale, offset [m]) of `depth_correction = {scale = ..., offset = ...}`; the identity when absent."""
    value = raw.get("depth_correction", {"scale": 1.0, "offset": 0.0})
    _check_keys(f"{where}.depth_correction", value, {"scale", "offset"}, {"scale", "offset"})
    scale, offset = (
        _number(f"{where}.depth_correction.scale", value["scale"]),
        _number(f"{where}.depth_correction.offset", value["offset"]),
    )
    if not 0.9 < scale < 1.1 or abs(offset) > 0.1:
        raise CellConfigError(
            f"{where}.depth_correction must have scale in (0.9, 1.1) and |offset| <= 0.1 m, got {value!r}"
        )
    return scale, offset


def _camera_pose(where: str, raw: dict[str, Any]) -> np.ndarray:
    """T_world_camera from a calibrated `T_world_camera`, or from `position` and `look_at`."""
    if "T_world_camera" in raw:
        return _calibrated_camera_pose(where, raw)
    for key in ("position", "look_at"):
        if key not in raw:
            raise CellConfigError(f"{where} needs `position` and `look_at` (or a calibrated `T_world_camera`)")
    position = _vector(f"{where}.position", raw["position"], 3)
    look_at = _vector(f"{where}.look_at", raw["look_at"], 3)
    if np.linalg.norm(look_at - position) < 1e-6:
        raise CellConfigError(f"{where}.look_at must differ from {where}.position")
    return look_at_pose(position, look_at)


def _parse_camera(i: int, raw: Any) -> CameraConfig:
    where = f"cameras[{i}]"
    _check_keys(
        where, raw, _CAMERA_KEYS | _CALIBRATED_CAMERA_KEYS, _CAMERA_KEYS - {"depth_range", "position", "look_at"}
    )
    T_world_camera = _camera_pose(where, raw)
    width, height = raw["width"], raw["height"]
    for key, value in (("width", width), ("height", height)):
        if not isinstance(value, int) or value <= 0:
            raise CellConfigError(f"{where}.{key} must be a positive integer [px], got {value!r}")
    depth_range = _vector(f"{where}.depth_range", raw.get("depth_range", [0.5, 3.86]), 2)
    if not 0 < depth_range[0] < depth_range[1]:
        raise CellConfigError(
            f"{where}.depth_range must be [near, far] with 0 < near < far, got {depth_range.tolist()}"
        )
    return CameraConfig(
        name=str(raw["name"]),
        width=width,
        height=height,
        fx=_positive(f"{where}.fx", raw["fx"]),
        fy=_positive(f"{where}.fy", raw["fy"]),
        cx=_number(f"{where}.cx", raw["cx"]),
        cy=_number(f"{where}.cy", raw["cy"]),
        T_world_camera=T_world_camera,
        depth_range=(float(depth_range[0]), float(depth_range[1])),
        depth_correction=_depth_correction(where, raw),
    )


def parse_cell_config(raw: dict[str, Any], source: str = "<dict>") -> CellConfig:
    """Validate a cell description already read from TOML."""
    _check_keys("the cell file", raw, _TOP_KEYS, {"table", "workspace", "arms", "cameras"})
    arms_raw, cameras_raw = raw["arms"], raw["cameras"]
    if not isinstance(arms_raw, list) or len(arms_raw) != 2:
        n = len(arms_raw) if isinstance(arms_raw, list) else 0
        raise CellConfigError(f"the cell needs exactly 2 [[arms]] entries (left and right), found {n}")
    arms = tuple(_parse_arm(i, a) for i, a in enumerate(arms_raw))
    names = sorted(a.name for a in arms)
    if names != sorted(ARM_NAMES):
        raise CellConfigError(f"the arms must be named {list(ARM_NAMES)}, found {names}")
    if not isinstance(cameras_raw, list) or len(cameras_raw) != 2:
        n = len(cameras_raw) if isinstance(cameras_raw, list) else 0
        raise CellConfigError(f"the cell needs exactly 2 [[cameras]] entries, found {n}")
    cameras = tuple(_parse_camera(i, c) for i, c in enumerate(cameras_raw))
    if cameras[0].name == cameras[1].name:
        raise CellConfigError(f"the two cameras share the name {cameras[0].name!r}; give them different names")
    hardware = raw.get("hardware", {})
    if not isinstance(hardware, dict):
        raise CellConfigError("[hardware] must be a table")
    calibration = raw.get("calibration", {})
    if not isinstance(calibration, dict):
        raise CellConfigError("[calibration] must be a table")
    config = CellConfig(
        table=_parse_table(raw["table"]),
        workspace=_parse_workspace(raw["workspace"]),
        arms=tuple(sorted(arms, key=lambda a: ARM_NAMES.index(a.name))),
        cameras=cameras,
        source=source,
        hardware=hardware,
        calibration=calibration,
    )
    check_layout(config)
    return config


def check_layout(config: CellConfig) -> None:
    """Refuse a cell whose parts cannot stand where the file puts them (`CellConfigError`).

    Every field may be well-formed while the layout is impossible: both arms on one base,
    a base metres away or under the floor, a camera inside the table or looking away.
    """
    check_table(config.table)
    check_arm_bases(config.arms, config.table)
    check_cameras(config.cameras, config.table, config.workspace)


def check_table(table: TableConfig) -> None:
    if table.thickness >= table.height:
        raise CellConfigError(
            f"table.thickness {table.thickness} m must be less than table.height {table.height} m (floor to top)"
        )


def check_arm_bases(arms: tuple[ArmConfig, ...], table: TableConfig) -> None:
    """Bases apart, on or beside the table (within `MAX_BASE_OFF_TABLE`), above the floor, not in or under the top."""
    for arm in arms:
        x, y, z = arm.T_world_base[:3, 3]
        where = f"the {arm.name} arm's base_xyz {_rounded(arm.T_world_base[:3, 3])}"
        off_table = _distance_beyond_table(x, y, table)
        if off_table > MAX_BASE_OFF_TABLE:
            raise CellConfigError(
                f"{where} is {off_table:.2f} m beyond the table's edge; a base stands on or beside the table, "
                f"at most {MAX_BASE_OFF_TABLE} m off it (the table top is {table.size[0]} x {table.size[1]} m "
                "centred on the origin)"
            )
        if z < -table.height:
            raise CellConfigError(f"{where} is under the floor (z = {-table.height} m); the table top is at z = 0")
        if z > MAX_BASE_ABOVE_TABLE:
            raise CellConfigError(
                f"{where} is {z:.2f} m above the table top; at most {MAX_BASE_ABOVE_TABLE} m is allowed"
            )
        if off_table == 0.0 and z < -BASE_BELOW_TOP_TOLERANCE:
            inside = "inside the table top" if z > -table.thickness else "under the table top"
            raise CellConfigError(f"{where} is {inside}; a base over the table stands on it (z >= 0)")
    left, right = (arm.T_world_base[:3, 3] for arm in arms)
    apart = float(np.linalg.norm(left - right))
    if apart < MIN_BASE_SEPARATION:
        raise CellConfigError(
            f"the arms' bases {_rounded(left)} and {_rounded(right)} are {apart:.2f} m apart; two UR5e "
            f"bases need at least {MIN_BASE_SEPARATION} m"
        )


def check_cameras(cameras: tuple[CameraConfig, ...], table: TableConfig, workspace: WorkspaceConfig) -> None:
    """Cameras above the table top, apart, and with the optical axis into the workspace within depth range."""
    for camera in cameras:
        position = camera.T_world_camera[:3, 3]
        axis = camera.T_world_camera[:3, 2]
        where = f"camera {camera.name!r} at {_rounded(position)}"
        if position[2] < MIN_CAMERA_ABOVE_TABLE:
            raise CellConfigError(
                f"{where} is not above the table: a camera stands at least {MIN_CAMERA_ABOVE_TABLE} m above the "
                "table top (z = 0)"
            )
        entry = _ray_box_entry(position, axis, workspace.min, workspace.max)
        if entry is None:
            raise CellConfigError(
                f"{where} looks along {_rounded(axis)}, past the workspace box {_rounded(workspace.min)} .. "
                f"{_rounded(workspace.max)}; aim look_at into the workspace"
            )
        if entry > camera.depth_range[1]:
            raise CellConfigError(
                f"{where} is {entry:.2f} m from the workspace along its optical axis, beyond its depth range "
                f"{list(camera.depth_range)} m"
            )
    first, second = (camera.T_world_camera[:3, 3] for camera in cameras)
    if np.linalg.norm(first - second) < MIN_CAMERA_SEPARATION:
        raise CellConfigError(
            f"cameras {cameras[0].name!r} and {cameras[1].name!r} stand at the same place {_rounded(first)}; "
            f"two views need cameras at least {MIN_CAMERA_SEPARATION} m apart"
        )


def _distance_beyond_table(x: float, y: float, table: TableConfig) -> float:
    """Horizontal distance [m] from (x, y) to the table top's rectangle (0 on or over it)."""
    half = np.array(table.size) / 2
    return float(np.linalg.norm(np.maximum(np.abs([x, y]) - half, 0.0)))


def _ray_box_entry(origin: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float | None:
    """Distance [m] along the unit ray origin + t * direction (t >= 0) to the box lo..hi; None if it misses."""
    t_near, t_far = 0.0, np.inf
    for o, d, a, b in zip(origin, direction, lo, hi):
        if abs(d) < 1e-12:
            if not a <= o <= b:
                return None
            continue
        t1, t2 = sorted(((a - o) / d, (b - o) / d))
        t_near, t_far = max(t_near, t1), min(t_far, t2)
        if t_near > t_far:
            return None
    return float(t_near)


def _rounded(v: np.ndarray) -> list[float]:
    return [round(float(c), 3) for c in v]


def load_cell_config(path: str | Path | None = None) -> CellConfig:
    """Read and validate a cell TOML file; the shipped default when `path` is None."""
    if path is None:
        text = resources.files("robots.data").joinpath(DEFAULT_CELL_FILE).read_text()
        source = f"robots/data/{DEFAULT_CELL_FILE}"
    else:
        path = Path(path)
        if not path.is_file():
            raise CellConfigError(f"cell file {str(path)!r} does not exist")
        source = str(path)
        try:
            text = path.read_bytes().decode("utf-8")
        except OSError as error:
            raise CellConfigError(f"cell file {source!r} cannot be read: {error}") from None
        except UnicodeDecodeError:
            raise CellConfigError(f"cell file {source!r} is not a text (UTF-8 TOML) file") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise CellConfigError(f"cell file {source!r} is not valid TOML: {error}") from None
    return parse_cell_config(raw, source)
