"""`cell perceive`: register a two-camera capture folder into one object cloud."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import open3d as o3d

from cell import arguments
from cell.errors import CellError
from cell.hardware.camera import calibrated_depth
from perception.capture import read_capture
from perception.registration import register_object
from perception.table_edges import TableRectangle
from robots import load_cell_config

HELP = "Register a capture folder (two depth frames) into one object cloud; print what was found."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--frames",
        required=True,
        type=arguments.existing_dir,
        metavar="DIR",
        help="capture folder (capture.json + per-camera files)",
    )
    parser.add_argument(
        "--out",
        default=None,
        type=arguments.output_file(".ply"),
        metavar="FILE",
        help="write the cloud with normals here (.ply)",
    )
    parser.add_argument(
        "--points", type=arguments.positive_int, default=2048, metavar="N", help="points in the cloud (default: 2048)"
    )
    parser.add_argument(
        "--config",
        default=None,
        type=arguments.existing_file,
        metavar="TOML",
        help="cell file (default: the shipped cell)",
    )
    parser.add_argument("--seed", type=arguments.seed, default=0, help="seed of RANSAC and sampling (default: 0)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _write_ply(path: str, points: np.ndarray, normals: np.ndarray) -> None:
    if Path(path).suffix.lower() != ".ply":
        raise CellError(f"--out must name a .ply file, got {path!r}")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.normals = o3d.utility.Vector3dVector(normals)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if not o3d.io.write_point_cloud(Path(path), cloud):
        raise CellError(f"could not write the point cloud to {path!r}")


def _print_text(summary: dict, out: str | None) -> None:
    kept = ", ".join(f"{name} {n}" for name, n in summary["points_per_camera"].items())
    extent = " x ".join(f"{v:.3f}" for v in summary["extent_m"])
    centre = ", ".join(f"{v:.3f}" for v in summary["centre_m"])
    correction = summary["correction"]
    print(f"points kept      {kept} -> {summary['n_points']} sampled ({summary['n_unique']} distinct)")
    print(f"object           {extent} m, centre ({centre}) m")
    print(
        f"correction       {correction['translation_mm']:.1f} mm, {correction['rotation_deg']:.2f} deg "
        "(second camera, at the object centre)"
    )
    icp = summary["icp"]
    print(
        f"icp              {icp['mode']}: fitness {icp['fitness']:.3f}, rmse {icp['rmse_mm']:.2f} mm, "
        f"weakest direction pinned to {icp['weakest_std_mm']:.2f} mm, free-space violations {icp['free_space_violations']:.1%}"
    )
    for name, plane in summary["table_planes"].items():
        print(
            f"table ({name})  residual {plane['residual_mm']:.2f} mm, tilt {plane['tilt_deg']:.2f} deg, "
            f"height {plane['height_mm']:.1f} mm"
        )
    for name, edges in summary["table_edges"].items():
        x, y = edges["shift_mm"]
        print(
            f"table edges ({name})  {edges['status']}: in-plane offset x {x:.1f} mm, y {y:.1f} mm, "
            f"yaw {edges['yaw_deg']:.2f} deg, rmse {edges['rmse_mm']:.2f} mm"
        )
    check = summary.get("calibration_check")
    if check:
        applied, relative = check["applied"], check["relative"]
        print(
            f"calibration      {'calibration_drift' if check['calibration_drift'] else 'ok'}: cameras disagree by "
            f"{relative['mm']:.1f} mm / {relative['deg']:.2f} deg, applied {applied['mm']:.1f} mm / {applied['deg']:.2f} deg"
            + "".join(
                f"; table: {name} {o['mm']:.1f} mm / {o['deg']:.2f} deg" for name, o in check["table_offsets"].items()
            )
        )
        for reason in check["reasons"]:
            print(f"                 {reason}")
        if check["calibration_drift"]:
            print(f"                 {check['advice']}")
        if check["unchecked"]:
            print(f"                 not checked (nothing pinned them): {', '.join(check['unchecked'])}")
    print(f"time             {summary['timings_ms']['total']:.0f} ms")
    if out:
        print(f"wrote            {out}")


def run(args: argparse.Namespace) -> int:
    if args.points <= 0:
        raise CellError(f"--points must be a positive integer, got {args.points}")
    config = load_cell_config(args.config)

    cameras = {c.name: c for c in config.cameras}
    frames = [calibrated_depth(f, cameras.get(f.camera_name)) for f in read_capture(args.frames)]
    table = TableRectangle(*config.table.size)
    cloud = register_object(
        frames, config.workspace.min, config.workspace.max, n_points=args.points, rng=args.seed, table=table
    )
    if args.out:
        _write_ply(args.out, cloud.points, cloud.normals)
    summary = {"frames": str(args.frames), **cloud.summary(), "out": args.out}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_text(summary, args.out)
    return 0
