"""Benchmark of two-camera registration on simulated Azure Kinect captures.

For each scene: a procedural object (`sim_cell.objects.make_object`, families in turn) on
the table at `sim_cell.placement.random_table_pose`, both default cameras rendered with
the Kinect noise model (`sim_cell.kinect.render_object_views`), then the second camera's
extrinsic is put off by a cell-frame error (rotation `--angle` about a random axis through
the object centre, shift `--shift` in a random direction). Prints, per scene and over all:

- correction error: how far the refined correction is from undoing the injected error,
  measured at the object centre [mm] and as a rotation angle [deg] (goal 5 mm, 0.5 deg);
  and split into tilt (roll, pitch) [deg] and height [mm], which the shared surfaces
  observe, and yaw [deg] and horizontal slide [mm], which two facing cameras barely do
  and the table edges pin (the table size is passed; `--no-table-edges` leaves it out);
- table edges: each camera's fit status ("fitted", "partial": an object hides the far
  edge, y not pinned, ...) and how far the edges say the reference camera is off;
- cloud accuracy: median (goal 5 mm) and 90th percentile distance of the sampled cloud
  to the true mesh surface [mm];
- time of `register_object` on two 640 x 576 frames [ms] (goal 150 ms on 2 cores), the
  fastest of `--repeat` runs, wall clock and this process's CPU time (the machine is
  shared: with OMP_NUM_THREADS=1 the CPU time is what an idle machine's wall clock shows).

- calibration check: how many captures report `calibration_drift`, the correction applied
  [mm, deg], and "silent": captures not flagged whose object is more than 5 mm / 0.5 deg
  off (goal: none);

`--errors NAME` renders with a named Kinect error setting (`sim_cell.kinect_noise.
KINECT_ERRORS`: "kinect", "kinect_b" with per-camera depth bias, flying pixels, multipath);
`--calibrate N` first runs `cell calibrate`'s procedure in the simulated cell (N board
poses per arm and camera) and registers with what it measured: the cameras' poses and
depth corrections (a correct calibration, as a real cell has one).

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_perception.py --scenes 36
     OMP_NUM_THREADS=1 MUJOCO_GL=egl .venv/bin/python benchmarks/bench_perception.py --errors kinect --calibrate 6 --shift 0 --angle 0
(Open3D's OpenMP threads spin when the 2 cores are shared; one thread is faster then.)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import functools

import trimesh

import sim_cell.kinect
from cell.calibration import CalibrationOptions, nominal_mount, run_calibration
from cell.hardware.camera import calibrated_depth
from perception.errors import PerceptionError
from perception.icp import IcpScale
from perception.registration import RegistrationOptions, register_object
from perception.table_edges import TableRectangle
from robots import load_cell_config
from sim_cell.calibration_rig import SimulatedRig, random_rigid
from sim_cell.kinect import render_object_views
from sim_cell.kinect_noise import KINECT_ERRORS, KinectNoiseModel
from sim_cell.objects import FAMILIES, make_object
from sim_cell.placement import random_table_pose


def _error_transform(shift: float, angle: float, pivot: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Cell-frame rigid error: rotation `angle` [rad] about a random axis through `pivot`, then `shift` [m]."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    R = np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, pivot - R @ pivot + shift * direction
    return T


def _residual(T_correction: np.ndarray, T_error: np.ndarray, pivot: np.ndarray) -> tuple[float, float]:
    T = T_correction @ T_error
    moved = float(np.linalg.norm(T[:3, :3] @ pivot + T[:3, 3] - pivot))
    angle = float(np.arccos(np.clip((np.trace(T[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    return moved, angle


def _components(T: np.ndarray, pivot: np.ndarray) -> dict[str, float]:
    """Residual split into what two facing cameras' shared surfaces observe and what not."""
    angle = float(np.arccos(np.clip((np.trace(T[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    axis = np.array([T[2, 1] - T[1, 2], T[0, 2] - T[2, 0], T[1, 0] - T[0, 1]])
    rotvec = axis / (2.0 * np.sin(angle)) * angle if angle > 1e-9 else axis / 2.0
    shift = T[:3, :3] @ pivot + T[:3, 3] - pivot
    return {
        "tilt_deg": float(np.rad2deg(np.linalg.norm(rotvec[:2]))),
        "height_mm": float(abs(shift[2]) * 1000),
        "yaw_deg": float(np.rad2deg(abs(rotvec[2]))),
        "slide_mm": float(np.linalg.norm(shift[:2]) * 1000),
    }


def _calibrated(truth, noise_model, views: int):
    """The cell as `cell calibrate` measures it in the simulated cell whose truth is `truth`."""
    rng = np.random.default_rng(123)
    options = CalibrationOptions(views_per_camera=views)
    mounts = {
        arm: nominal_mount(options.board) @ random_rigid(0.005, np.deg2rad(2.0), rng) for arm in ("left", "right")
    }
    with SimulatedRig(truth, mounts, rng, options.board, noise_model) as rig:
        result = run_calibration(rig, truth, options)
    print(f"calibrated: {json.dumps(result.summary()['cameras'])}", file=sys.stderr)
    return result.config


def _as_calibrated(frames, cell):
    """Frames as the calibrated cell reads them: its extrinsics, its depth corrections."""
    out = []
    for frame in frames:
        camera = cell.camera(frame.camera_name)
        out.append(replace(calibrated_depth(frame, camera), T_world_camera=camera.T_world_camera))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=36)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--shift", type=float, default=0.02, help="injected translation error [m]")
    parser.add_argument("--angle", type=float, default=2.0, help="injected rotation error [deg]")
    parser.add_argument("--families", default=None, help="comma-separated families (default: all)")

    parser.add_argument("--no-noise", action="store_true", help="render ideal depth")
    parser.add_argument(
        "--scales", default=None, help="ICP stages 'distance:iterations,...' [m] (default: the library's)"
    )
    parser.add_argument("--prior", default=None, help="ICP prior 'translation_m:rotation_deg' (default: the library's)")
    parser.add_argument(
        "--degenerate",
        type=float,
        default=None,
        help="ICP: step only along directions with std below this [m]; 0: Gaussian prior instead",
    )
    parser.add_argument(
        "--noise", default=None, help="Kinect noise model overrides 'field=value,...' (e.g. field_max=0)"
    )
    parser.add_argument(
        "--no-table-edges", action="store_true", help="do not give the table size (slide and yaw keep the calibration)"
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="time each registration this many times, keep the fastest"
    )
    parser.add_argument(
        "--errors", default=None, help="a named Kinect error setting (sim_cell.kinect_noise.KINECT_ERRORS)"
    )
    parser.add_argument(
        "--calibrate",
        type=int,
        default=0,
        metavar="N",
        help="calibrate the simulated cell first (N poses per arm and camera)",
    )
    parser.add_argument("--camera", type=int, default=1, help="which camera the pose error is put on (0 or 1)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    if args.noise:
        overrides = {k: float(v) for k, v in (item.split("=") for item in args.noise.split(","))}
        sim_cell.kinect.KinectNoiseModel = functools.partial(KinectNoiseModel, **overrides)
        sim_cell.kinect._KINECTS.clear()

    truth = load_cell_config()
    noise_model = None
    if args.errors:
        noise_model = KINECT_ERRORS[args.errors]
    cell = _calibrated(truth, noise_model, args.calibrate) if args.calibrate else truth
    families = args.families.split(",") if args.families else list(FAMILIES)
    options = RegistrationOptions()
    if args.scales:
        stages = tuple(IcpScale(float(d), int(n)) for d, n in (item.split(":") for item in args.scales.split(",")))
        options = replace(options, icp_scales=stages)
    if args.degenerate is not None:
        std = None if args.degenerate <= 0 else args.degenerate
        options = replace(options, icp_prior=options.icp_prior._replace(degenerate_std=std))
    if args.prior:
        t, r = (float(x) for x in args.prior.split(":"))
        options = replace(options, icp_prior=options.icp_prior._replace(translation=t, rotation=float(np.deg2rad(r))))
    table = None if args.no_table_edges else TableRectangle(*cell.table.size)
    rng = np.random.default_rng(args.seed)
    rows = []
    for i in range(args.scenes):
        family = families[i % len(families)]
        obj = make_object(family, seed=args.seed * 1000 + i)
        T_world_object = random_table_pose(obj, rng, truth)
        frames = render_object_views(obj, T_world_object, truth, rng, noise=not args.no_noise, noise_model=noise_model)
        frames = _as_calibrated(frames, cell)
        mesh = obj.mesh.copy().apply_transform(T_world_object)
        pivot = mesh.bounds.mean(axis=0)
        T_error = _error_transform(args.shift, np.deg2rad(args.angle), pivot, rng)
        k = args.camera
        frames[k] = replace(frames[k], T_world_camera=T_error @ frames[k].T_world_camera)
        row = {"scene": i, "family": family, "size_m": np.round(mesh.extents, 3).tolist()}
        try:
            ms = cpu_ms = np.inf
            for _ in range(max(1, args.repeat)):  # the fastest run is the least disturbed by other load
                start, cpu_start = time.perf_counter(), time.process_time()
                cloud = register_object(
                    frames, cell.workspace.min, cell.workspace.max, n_points=2048, rng=i, options=options, table=table
                )
                ms = min(ms, (time.perf_counter() - start) * 1000)
                cpu_ms = min(cpu_ms, (time.process_time() - cpu_start) * 1000)
        except PerceptionError as error:
            row.update(ok=False, error=f"{type(error).__name__}: {error}")
            rows.append(row)
            print(f"{i:3d} {family:14s} FAILED {row['error'][:150]}", file=sys.stderr)
            continue
        # how far the merged object is off: the second camera's error after its correction,
        # or the first camera's (never corrected: it is the reference)
        moved, angle = _residual(cloud.T_correction, T_error, pivot) if k == 1 else _residual(np.eye(4), T_error, pivot)
        check = cloud.calibration_check
        _, distance, _ = trimesh.proximity.closest_point(mesh, cloud.points)
        row.update(
            ok=True,
            error_mm=moved * 1000,
            error_deg=float(np.rad2deg(angle)),
            **_components(cloud.T_correction @ T_error, pivot),
            surface_median_mm=float(np.median(distance) * 1000),
            surface_p90_mm=float(np.percentile(distance, 90) * 1000),
            fitness=cloud.icp_fitness,
            free_space=cloud.free_space_violations,
            mode=cloud.registration_mode,
            table_edges=[fit.status for fit in cloud.table_edges],
            reference_offset=_components(cloud.table_edges[0].T_correction, pivot),
            rmse_mm=cloud.icp_rmse * 1000,
            ms=ms,
            cpu_ms=cpu_ms,
            drift=check.drift,
            applied_mm=check.applied[0],
            applied_deg=check.applied[1],
            silent=bool(not check.drift and (moved * 1000 > 5.0 or np.rad2deg(angle) > 0.5)),
            stages_ms={k: round(v * 1000, 1) for k, v in cloud.timings.items()},
        )
        rows.append(row)
        print(
            f"{i:3d} {family:14s} err {row['error_mm']:5.1f} mm {row['error_deg']:5.2f} deg  "
            f"surface {row['surface_median_mm']:4.1f} mm  fit {cloud.icp_fitness:.2f} rmse {row['rmse_mm']:4.1f} mm  "
            f"free {cloud.free_space_violations:.2f} {cloud.registration_mode} edges {'/'.join(row['table_edges'])}  "
            f"{'DRIFT' if check.drift else 'ok'} applied {check.applied[0]:.1f} mm  "
            f"{ms:4.0f} ms (cpu {cpu_ms:4.0f} ms) {row['stages_ms']}",
            file=sys.stderr,
        )
    ok = [r for r in rows if r["ok"]]
    summary = {"scenes": len(rows), "registered": len(ok), "shift_m": args.shift, "angle_deg": args.angle}
    if ok:

        def stats_of(values: list[float]) -> dict:
            v = np.array(values)
            return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90)), "max": float(v.max())}

        def stats(key: str) -> dict:
            return stats_of([r[key] for r in ok])

        summary.update(
            error_mm=stats("error_mm"),
            error_deg=stats("error_deg"),
            tilt_deg=stats("tilt_deg"),
            height_mm=stats("height_mm"),
            yaw_deg=stats("yaw_deg"),
            slide_mm=stats("slide_mm"),
            surface_median_mm=stats("surface_median_mm"),
            surface_p90_mm=stats("surface_p90_mm"),
            ms=stats("ms"),
            cpu_ms=stats("cpu_ms"),
            table_edges_second={
                s: sum(r["table_edges"][1] == s for r in ok) for s in sorted({r["table_edges"][1] for r in ok})
            },
            reference_offset_mm=stats_of([r["reference_offset"]["slide_mm"] for r in ok]),
            reference_offset_deg=stats_of([r["reference_offset"]["yaw_deg"] for r in ok]),
            within_goal=int(sum(r["error_mm"] <= 5.0 and r["error_deg"] <= 0.5 for r in ok)),
            flagged_drift=int(sum(r["drift"] for r in ok)),
            silent_off=int(sum(r["silent"] for r in ok)),
            applied_mm=stats("applied_mm"),
            applied_deg=stats("applied_deg"),
            failed=len(rows) - len(ok),
        )
    if args.json:
        print(json.dumps({"summary": summary, "scenes": rows}, indent=2))
    else:
        print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
