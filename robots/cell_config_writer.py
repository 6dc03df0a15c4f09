"""Writing a cell file: the layout with the poses `cell calibrate` measured.

`cell_config_toml` turns a `CellConfig` back into the TOML `load_cell_config` reads:
cameras with their calibrated `T_world_camera` (4 x 4, row-major) and
`depth_correction`, arms with `base_xyz` / `base_rpy` (URDF roll-pitch-yaw), the
`[hardware]` table as it was, and a `[calibration]` table of what was measured.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from robots.cell_config import CellConfig, load_cell_config
from robots.errors import CellConfigError


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw [rad] of a rotation matrix (inverse of `rpy_to_matrix`, R = Rz Ry Rx)."""
    pitch = -math.asin(float(np.clip(R[2, 0], -1.0, 1.0)))
    if abs(R[2, 0]) < 1.0 - 1e-9:
        roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: yaw and roll share one axis; put it all in yaw
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v)) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, np.ndarray):
        return _value(v.tolist())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise CellConfigError(f"cannot write {type(v).__name__} {v!r} to a cell file")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _value(k)


def _table(name: str, values: dict[str, Any]) -> list[str]:
    """`[name]` with its plain keys, then its sub-tables as `[name.sub]`."""
    plain = {k: v for k, v in values.items() if not isinstance(v, dict)}
    nested = {k: v for k, v in values.items() if isinstance(v, dict)}
    lines = [f"[{name}]"] + [f"{_key(k)} = {_value(v)}" for k, v in plain.items()]
    for k, v in nested.items():
        lines += [""] + _table(f"{name}.{_key(k)}", v)
    return lines


def cell_config_toml(config: CellConfig, calibration: dict[str, Any], header: str = "") -> str:
    """The cell file of `config` (with its current camera and arm poses) and a `[calibration]` table."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()] + [""]
    lines += _table(
        "table", {"size": list(config.table.size), "height": config.table.height, "thickness": config.table.thickness}
    )
    lines += [""] + _table("workspace", {"min": config.workspace.min, "max": config.workspace.max})
    for arm in config.arms:
        lines += ["", "[[arms]]", f"name = {_value(arm.name)}"]
        lines += [
            f"base_xyz = {_value(arm.T_world_base[:3, 3])}",
            f"base_rpy = {_value(matrix_to_rpy(arm.T_world_base[:3, :3]))}",
        ]
        lines += [f"home = {_value(arm.home)}", f"gripper = {_value(arm.gripper)}"]
    for camera in config.cameras:
        lines += ["", "[[cameras]]", f"name = {_value(camera.name)}"]
        lines += ["T_world_camera = [" + ", ".join(_value(row) for row in camera.T_world_camera) + "]"]
        for key in ("width", "height", "fx", "fy", "cx", "cy", "depth_range"):
            lines.append(f"{key} = {_value(getattr(camera, key))}")
        scale, offset = camera.depth_correction
        lines.append(f"depth_correction = {_value({'scale': scale, 'offset': offset})}")
    if config.hardware:
        lines += [""] + _table("hardware", config.hardware)
    if calibration:
        lines += [""] + _table("calibration", calibration)
    return "\n".join(lines) + "\n"


def write_cell_config(
    path: str | Path, config: CellConfig, calibration: dict[str, Any], header: str = ""
) -> CellConfig:
    """Write the cell file and read it back (so what was written is what loads); returns it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(cell_config_toml(config, calibration, header))
    return load_cell_config(path)
