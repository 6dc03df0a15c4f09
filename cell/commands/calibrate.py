"""`cell calibrate`: both cameras and the right arm's base from a ChArUco board on the flanges."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from cell.calibration_hardware import HardwareRig
from cell.errors import CellError
from robots import load_cell_config
from robots.cell_config import CellConfig
from robots.cell_config_writer import write_cell_config
from sim_cell.kinect_noise import KINECT_ERRORS

if TYPE_CHECKING:  # types only: these modules load OMPL, torch or MuJoCo, which run() imports when it needs them
    from cell.calibration import CalibrationOptions, CalibrationResult
    from sim_cell.calibration_rig import SimulatedRig


HELP = "Calibrate both cameras (pose, depth bias) and the right arm's base with a ChArUco board on the flanges; writes a cell file."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", default=None, metavar="CELL.toml", help="the nominal cell file (default: the shipped cell)"
    )
    parser.add_argument(
        "--out", default="cell_calibrated.toml", metavar="CELL.toml", help="where to write the calibrated cell file"
    )
    parser.add_argument("--sim", action="store_true", help="calibrate the simulated cell (MuJoCo-rendered infrared)")
    parser.add_argument(
        "--execute", action="store_true", help="real cell: really move the arms through the board poses"
    )
    parser.add_argument(
        "--views", type=int, default=10, metavar="N", help="board poses per arm facing each camera (default: 10)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the poses (and of the simulated cell's errors)")
    parser.add_argument(
        "--camera-error",
        default="50,5",
        metavar="MM,DEG",
        help="--sim: how far the true cameras stand from the cell file (default: 50 mm, 5 deg)",
    )
    parser.add_argument(
        "--base-error",
        default="10,1",
        metavar="MM,DEG",
        help="--sim: how far the true right base stands from the cell file (default: 10 mm, 1 deg)",
    )
    parser.add_argument(
        "--errors", default="kinect", metavar="NAME", help="--sim: the Kinects' error setting (default: kinect)"
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _pair(text: str, name: str) -> tuple[float, float]:
    try:
        mm, deg = (float(v) for v in text.split(","))
    except ValueError:
        raise CellError(f"{name} must be 'MM,DEG' (two numbers), got {text!r}") from None
    return mm / 1000.0, float(np.deg2rad(deg))


def _simulated(
    args: argparse.Namespace, nominal: CellConfig, options: CalibrationOptions
) -> tuple[SimulatedRig, CellConfig]:
    # Imported here, not at the top: `cell --help` imports every command module, and these load OMPL and MuJoCo.
    from cell.calibration import nominal_mount
    from sim_cell.calibration_rig import SimulatedRig, perturbed_cell, random_rigid

    if args.errors not in KINECT_ERRORS:
        raise CellError(f"--errors {args.errors!r} is unknown. Available: {sorted(KINECT_ERRORS)}")
    rng = np.random.default_rng(args.seed)
    truth = perturbed_cell(
        nominal, rng, _pair(args.camera_error, "--camera-error"), _pair(args.base_error, "--base-error")
    )
    mounts = {
        arm: nominal_mount(options.board) @ random_rigid(0.005, np.deg2rad(2.0), rng) for arm in ("left", "right")
    }
    return SimulatedRig(truth, mounts, rng, options.board, KINECT_ERRORS[args.errors]), truth


def _truth_errors(result: CalibrationResult, truth: CellConfig) -> dict[str, dict[str, float]]:
    def error(T_true: np.ndarray, T: np.ndarray) -> dict[str, float]:
        D = np.linalg.inv(T_true) @ T
        return {
            "mm": float(np.linalg.norm(D[:3, 3]) * 1000),
            "deg": float(np.rad2deg(Rotation.from_matrix(D[:3, :3]).magnitude())),
        }

    out = {c.name: error(c.T_world_camera, result.config.camera(c.name).T_world_camera) for c in truth.cameras}
    out["right_base"] = error(truth.arm("right").T_world_base, result.config.arm("right").T_world_base)
    return out


def _print_text(summary: dict, written: str | None) -> None:
    for name, c in summary["cameras"].items():
        d = c["depth"]
        print(
            f"camera {name:14s} {c['views']:3d} views  reprojection {c['rms_px']:.2f} px ({c['rms_mm']:.2f} mm)  "
            f"pose +- {c['std_mm']:.2f} mm / {c['std_deg']:.3f} deg  depth scale {d['scale']:.5f} offset {d['offset_mm']:+.2f} mm"
        )
    for arm, a in summary["arms"].items():
        print(
            f"arm {arm:17s} {a['views']:3d} views  reprojection {a['rms_px']:.2f} px ({a['rms_mm']:.2f} mm)  "
            f"base +- {a['std_mm']:.2f} mm / {a['std_deg']:.3f} deg"
        )
    for name, e in summary.get("truth_error", {}).items():
        print(f"sim truth error {name:14s} {e['mm']:.2f} mm / {e['deg']:.3f} deg")
    for problem in summary["problems"]:
        print(f"problem: {problem}")
    print(f"wrote {written}" if written else "not written: the residuals are too poor (see the problems above)")


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from cell.calibration import CalibrationOptions, run_calibration

    if args.views < 3:
        raise CellError(f"--views must be at least 3, got {args.views}")
    nominal = load_cell_config(args.config)
    options = CalibrationOptions(views_per_camera=args.views, seed=args.seed)
    truth = None
    rig: SimulatedRig | HardwareRig
    if args.sim:
        rig, truth = _simulated(args, nominal, options)
    else:
        if not args.execute:
            raise CellError(
                "calibrating the real cell moves both arms through the board poses: run again with --execute"
            )
        rig = HardwareRig(nominal)
    try:
        with rig:
            result = run_calibration(rig, nominal, options)
    finally:
        pass
    summary = {"config": nominal.source, **result.summary()}
    if truth is not None:
        summary["truth_error"] = _truth_errors(result, truth)
    written = None
    if result.ok:
        header = f"Calibrated by `cell calibrate`{' --sim' if args.sim else ''} from {nominal.source}."
        write_cell_config(
            args.out, result.config, {k: v for k, v in summary.items() if k not in ("config", "problems")}, header
        )
        written = args.out
    summary["written"] = written
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_text(summary, written)
    if not result.ok:
        print("cell calibrate: the calibration is too poor to write; " + "; ".join(result.problems), file=sys.stderr)
        return 1
    return 0
