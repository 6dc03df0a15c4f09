"""BiGraspFormer inference latency: median over repeated runs, 2048-point clouds.

Prints, for each preset and device (CPU at 1 and 2 threads; CUDA when available), the
median and the 10th/90th percentile of the wall time of
`GraspPredictor.predict_candidates(cloud, 512)` (input checks, subsampling,
normalisation, network, choosing and ranking 512 pairs, poses back in the caller's
frame) and of the bare network forward. Goals: small < 60 ms and paper < 1 s on the
2-core CPU, paper < 20 ms on an H100. The cell's whole predict stage (with the reach
filter) is timed by benchmarks/bench_cell_latency.py. numpy's BLAS runs on one thread, as
in the `cell` command (`cell.blas_threads`).

    .venv/bin/python benchmarks/bench_inference.py [--presets small large paper] [--runs 20] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
import trimesh

from cell.blas_threads import hold_blas_to_one_thread
from grasping.model import PRESETS, build_model, count_parameters
from grasping.predictor import GraspPredictor


def board_cloud(n: int, rng: np.random.Generator) -> np.ndarray:
    """A 0.6 x 0.4 x 0.5 m box's visible surface, n points [m] (stands in for a Kinect cloud)."""
    mesh = trimesh.creation.box([0.6, 0.4, 0.5])
    points, faces = trimesh.sample.sample_surface(mesh, 2 * n, seed=int(rng.integers(1 << 31)))
    points = points[mesh.face_normals[faces][:, 2] > -0.5][:n]
    return points + np.array([0.1, 0.0, 0.25])


def _time(fn, runs: int, sync) -> np.ndarray:
    fn()  # warm up (allocations, lazy init)
    fn()
    times = []
    for _ in range(runs):
        sync()
        start = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - start)
    return np.array(times)


def bench(preset: str, device: str, threads: int | None, runs: int, n_points: int) -> dict:
    if threads is not None:
        torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    model = build_model(preset)
    predictor = GraspPredictor(model, device=device)
    cloud = board_cloud(n_points, rng)
    x = torch.rand(1, predictor.n_points, 3, device=device) * 2 - 1
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)

    @torch.no_grad()
    def forward():
        model(x)

    wrapper = _time(lambda: predictor.predict_candidates(cloud, 512), runs, sync)
    network = _time(forward, runs, sync)
    return {
        "preset": preset,
        "device": device if not device.startswith("cuda") else torch.cuda.get_device_name(),
        "threads": threads if device == "cpu" else None,
        "params": count_parameters(model),
        "input_points": n_points,
        "network_points": predictor.n_points,
        "median_ms": round(1000 * float(np.median(wrapper)), 1),
        "p10_ms": round(1000 * float(np.percentile(wrapper, 10)), 1),
        "p90_ms": round(1000 * float(np.percentile(wrapper, 90)), 1),
        "network_median_ms": round(1000 * float(np.median(network)), 1),
        "runs": runs,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["small", "large", "paper"], choices=sorted(PRESETS))
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--paper-runs", type=int, default=5, help="runs for the paper-sized presets on the CPU")
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    hold_blas_to_one_thread()  # numpy's BLAS as the `cell` command holds it
    rows = []
    for preset in args.presets:
        for threads in args.threads:
            runs = args.paper_runs if preset in ("paper", "large") else args.runs
            rows.append(bench(preset, "cpu", threads, runs, args.points))
            if not args.json:
                print(_line(rows[-1]), flush=True)
        if torch.cuda.is_available():
            rows.append(bench(preset, "cuda", None, args.runs, args.points))
            if not args.json:
                print(_line(rows[-1]), flush=True)
    if args.json:
        print(json.dumps(rows, indent=2))
    elif not torch.cuda.is_available():
        print("(no CUDA device here: GPU figures not measured)")


def _line(r: dict) -> str:
    where = f"{r['device']}" + (f" x{r['threads']} threads" if r["threads"] else "")
    return (
        f"{r['preset']:>10} on {where:<28} params {r['params'] / 1e6:6.2f} M  "
        f"predict median {r['median_ms']:8.1f} ms (p10 {r['p10_ms']:.1f}, p90 {r['p90_ms']:.1f})  "
        f"network {r['network_median_ms']:8.1f} ms  [{r['input_points']} -> {r['network_points']} points, {r['runs']} runs]"
    )


if __name__ == "__main__":
    main()
