"""`cell info`: print the cell layout (arms, gripper, cameras, table, workspace)."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from cell import arguments
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.arm_kinematics import ur5e_kinematics
from robots.cell_config import CellConfig, load_cell_config
from robots.urdf import matrix_to_rpy

HELP = "Print the cell: arms (base poses, home, limits), gripper, cameras, table, workspace."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        default=None,
        type=arguments.existing_file,
        metavar="PATH",
        help="cell TOML file (default: the shipped cell)",
    )
    parser.add_argument("--json", action="store_true", help="print the description as JSON")


def _round(values: Any, digits: int = 6) -> Any:
    return np.round(np.asarray(values, dtype=np.float64), digits).tolist()


def describe_cell(config: CellConfig) -> dict[str, Any]:
    """The cell `config` (a `robots.CellConfig`) as plain JSON-ready data."""
    arms = []
    for arm in config.arms:
        T_world_tcp = arm.T_world_base @ ur5e_kinematics().tool_pose(arm.home) @ gripper.T_FLANGE_TCP
        arms.append(
            {
                "name": arm.name,
                "model": "UR5e",
                "base_xyz": _round(arm.T_world_base[:3, 3]),
                "base_rpy": _round(matrix_to_rpy(arm.T_world_base[:3, :3])),
                "home": _round(arm.home),
                "home_tcp_xyz": _round(T_world_tcp[:3, 3]),
                "gripper": arm.gripper,
                "joints": list(ur5e.JOINT_NAMES),
                "q_min": _round(ur5e.Q_MIN),
                "q_max": _round(ur5e.Q_MAX),
                "qd_max": _round(ur5e.QD_MAX),
                "qdd_max": _round(ur5e.QDD_MAX),
                "qddd_max": _round(ur5e.QDDD_MAX),
                "tau_max": _round(ur5e.TAU_MAX),
                "payload_max": ur5e.PAYLOAD_MAX,
                "reach": ur5e.REACH,
            }
        )
    cameras = []
    for camera in config.cameras:
        cameras.append(
            {
                "name": camera.name,
                "width": camera.width,
                "height": camera.height,
                "fx": camera.fx,
                "fy": camera.fy,
                "cx": camera.cx,
                "cy": camera.cy,
                "fov_deg": [
                    round(math.degrees(2 * math.atan(camera.width / (2 * camera.fx))), 2),
                    round(math.degrees(2 * math.atan(camera.height / (2 * camera.fy))), 2),
                ],
                "position": _round(camera.T_world_camera[:3, 3]),
                "T_world_camera": _round(camera.T_world_camera),
                "depth_range": list(camera.depth_range),
            }
        )
    return {
        "source": config.source,
        "arms": arms,
        "gripper": {
            "model": "Robotiq 2F-140",
            "stroke": [gripper.MIN_OPENING, gripper.MAX_OPENING],
            "force_range": list(gripper.GRIP_FORCE_RANGE),
            "speed_range": list(gripper.SPEED_RANGE),
            "mass": gripper.MASS,
            "finger_length": gripper.FINGER_LENGTH,
            "T_flange_grasp": _round(gripper.T_FLANGE_GRASP),
            "T_flange_tcp": _round(gripper.T_FLANGE_TCP),
        },
        "cameras": cameras,
        "table": {"size": list(config.table.size), "height": config.table.height, "thickness": config.table.thickness},
        "workspace": {"min": _round(config.workspace.min), "max": _round(config.workspace.max)},
    }


def _vec(values: list[float], digits: int = 3) -> str:
    return "[" + ", ".join(f"{v:.{digits}f}" for v in values) + "]"


def _print_text(info: dict[str, Any]) -> None:
    print(f"cell: {info['source']}")
    table = info["table"]
    print(f"table: {table['size'][0]:.2f} x {table['size'][1]:.2f} m top at z = 0, {table['height']:.2f} m high")
    print(f"workspace: min {_vec(info['workspace']['min'])} max {_vec(info['workspace']['max'])} m")
    for arm in info["arms"]:
        print(f"arm {arm['name']} ({arm['model']}, {arm['gripper']}):")
        print(f"  base xyz {_vec(arm['base_xyz'])} m, rpy {_vec(arm['base_rpy'])} rad")
        print(f"  home {_vec(arm['home'])} rad -> tcp at {_vec(arm['home_tcp_xyz'])} m")
        print(f"  q limits {_vec(arm['q_min'], 2)} .. {_vec(arm['q_max'], 2)} rad")
        print(f"  qd max {_vec(arm['qd_max'], 2)} rad/s, qdd max {_vec(arm['qdd_max'], 1)} rad/s^2, "
              f"qddd max {_vec(arm['qddd_max'], 1)} rad/s^3")  # fmt: skip
        print(f"  torque max {_vec(arm['tau_max'], 0)} N m, payload {arm['payload_max']} kg, reach {arm['reach']} m")
    g = info["gripper"]
    print(
        f"gripper: {g['model']}, stroke {g['stroke'][0]:.3f}-{g['stroke'][1]:.3f} m, force "
        f"{g['force_range'][0]:.0f}-{g['force_range'][1]:.0f} N, speed {g['speed_range'][0]:.3f}-"
        f"{g['speed_range'][1]:.3f} m/s, {g['mass']} kg"
    )
    print(
        f"  mount: grasp frame {g['T_flange_grasp'][2][3]:.3f} m and tcp {g['T_flange_tcp'][2][3]:.3f} m along the flange z"
    )
    for camera in info["cameras"]:
        print(
            f"camera {camera['name']}: {camera['width']}x{camera['height']} px, fx {camera['fx']:.1f} fy "
            f"{camera['fy']:.1f} cx {camera['cx']:.1f} cy {camera['cy']:.1f} (fov {camera['fov_deg'][0]:.1f} x "
            f"{camera['fov_deg'][1]:.1f} deg), at {_vec(camera['position'])} m, depth "
            f"{camera['depth_range'][0]}-{camera['depth_range'][1]} m"
        )


def run(args: argparse.Namespace) -> int:
    info = describe_cell(load_cell_config(args.config))
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        _print_text(info)
    return 0
