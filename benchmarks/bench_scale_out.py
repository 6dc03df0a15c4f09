"""Ray's overhead on one machine: `cell dataset` objects/s and `cell eval` trials/s, local vs Ray.

Each job runs in local processes (`--workers CORES`, as the commands do by default) and
as Ray tasks on a local Ray instance of CORES CPUs (as `--ray` does on a cluster), in
the order local, Ray, Ray, local, ... (`--repeats` pairs: a drift of the machine's load
during the benchmark falls on both alike); rates are the means over the runs.

Like with like: a new Ray instance is started for each Ray run and is up before the
clock starts (on a cluster that happens once, with `ray start`): `ray.init`, its CORES
workers started and `--settle` seconds for its daemons to finish starting, not counted.
Its workers then hold what the local pool's workers hold when they start: for the
dataset nothing of the project (the pool spawns them: both import it in the timed run),
for eval the modules of `cell.evaluation.run` (the trial workers fork from the driver
inside `evaluate`); torch, which only the Ray workers need (the network travels with
their tasks), is counted. Every process gets one BLAS/OpenMP thread (Ray gives its
1-CPU tasks one; OMP_NUM_THREADS and friends are set to 1 before anything starts), and
Ray's workers run at the driver's priority, as the local pool's do (Ray's default makes
them 15 nicer, which only matters on a machine shared with other jobs). The runs' files
and records are compared. Overhead = local rate / Ray rate - 1.

    .venv/bin/python benchmarks/bench_scale_out.py [--cores 2] [--objects 6] [--eval-objects 4] [--repeats 2]
"""

from __future__ import annotations

import argparse
import importlib
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def same_files(a: Path, b: Path) -> bool:
    names = sorted(p.name for p in a.iterdir())
    same_names = names == sorted(p.name for p in b.iterdir())
    return same_names and all((a / n).read_bytes() == (b / n).read_bytes() for n in names)


def alternating(repeats: int) -> list[str]:
    """local, ray, ray, local, ... (`repeats` pairs)."""
    return [name for k in range(repeats) for name in (("local", "ray") if k % 2 == 0 else ("ray", "local"))]


def _start_worker(preload: str, seconds: float) -> int:
    """A Ray worker, held `seconds` so that every worker gets one, with `preload` imported."""
    if preload:
        importlib.import_module(preload)
    time.sleep(seconds)
    return os.getpid()


def start_ray(cores: int, settle: float, preload: str) -> str:
    """A new local Ray instance of `cores` CPUs, its `cores` workers started (with the module
    `preload` imported, what the local pool's workers start with) and its daemons given
    `settle` seconds to finish starting (as on a cluster, where `ray start` ran long
    before); a note saying so."""
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=cores, include_dashboard=False, _system_config={"worker_niceness": 0})
    pids = ray.get([ray.remote(num_cpus=1)(_start_worker).remote(preload, 1.0) for _ in range(cores)])
    started = time.perf_counter() - t0
    time.sleep(settle)
    what = f"{len(set(pids))} workers" + (f" with {preload} imported" if preload else "")
    return f" (Ray instance and {what} started in {started:.1f} s, then {settle:.0f} s to settle, not counted)"


def timed_runs(
    job: str, unit: str, args: argparse.Namespace, run: Callable[[str, int], tuple[int, object]], preload: str = ""
) -> tuple[dict, dict]:
    """Mean rate [unit/s] per way of running, and each way's last output; prints every run.

    preload: the module the local pool's workers hold when they start (`start_ray`).
    """
    seconds: dict[str, list[float]] = {"local": [], "ray": []}
    counts: dict[str, int] = {}
    outputs: dict[str, object] = {}
    for k, name in enumerate(alternating(args.repeats)):
        started = start_ray(args.cores, args.settle, preload) if name == "ray" else ""
        t0 = time.perf_counter()
        try:
            counts[name], outputs[name] = run(name, k)
            seconds[name].append(time.perf_counter() - t0)
        finally:
            if name == "ray":
                import ray

                ray.shutdown()
        print(f"{job}, {name:5s}: {counts[name]} {unit} in {seconds[name][-1]:6.1f} s = "
              f"{counts[name] / seconds[name][-1]:.3f} {unit}/s{started}")  # fmt: skip
    rates = {name: counts[name] * len(s) / sum(s) for name, s in seconds.items()}
    return rates, outputs


def bench_dataset(args: argparse.Namespace) -> None:
    """objects/s of `generate_dataset` in local processes and on Ray."""
    from sim_cell.dataset_generation import GenerationConfig, generate_dataset
    from sim_cell.ray_generation import RayExecutor

    config = GenerationConfig(
        n_grasps=args.grasps, n_pairs=args.pairs, n_cloud_points=args.points, dense_points=args.dense_points
    )
    ways = {"local": {"workers": args.cores}, "ray": {"executor": RayExecutor()}}
    with tempfile.TemporaryDirectory(prefix="bench-scale-out-") as scratch:

        def run(name: str, k: int) -> tuple[int, Path]:
            out = Path(scratch) / f"{name}_{k}"
            summary = generate_dataset(out, args.objects, args.seed, config=config, progress=False, **ways[name])
            if summary.failed or summary.written != args.objects:
                raise SystemExit(f"{name} run failed: {summary.failed}")
            print(f"  {summary.seconds_per_object:.1f} s per object in its process")
            return summary.written, out

        rates, folders = timed_runs("cell dataset", "objects", args, run)
        identical = same_files(folders["local"], folders["ray"])
    print(f"cell dataset: local {rates['local']:.3f}, Ray {rates['ray']:.3f} objects/s; "
          f"Ray overhead {100 * (rates['local'] / rates['ray'] - 1):+.1f}%; files identical: {identical}")  # fmt: skip


def bench_eval(args: argparse.Namespace) -> None:
    """trials/s of `evaluate` in local processes and on Ray."""
    from dataclasses import asdict

    from cell.evaluation import EvalSettings, evaluate, resolve_objects
    from cell.evaluation.ray_executor import RayEvalExecutor

    methods = args.methods.split(",")
    settings = EvalSettings(n_pairs=args.eval_pairs, max_trials=args.max_trials, seed=args.seed)
    factories = resolve_objects(str(args.eval_objects), args.seed)
    ways = {"local": {"workers": args.cores}, "ray": {"executor": RayEvalExecutor()}}

    def run(name: str, k: int) -> tuple[int, list]:
        records = evaluate(factories, methods, ["normal"], settings, **ways[name])
        return sum(r.n_trials for r in records), records

    print(f"cell eval: {args.eval_objects} objects x {len(methods)} methods ({args.methods}), normal condition")
    # The local trial workers fork from this process inside `evaluate`: they start with its modules.
    rates, records = timed_runs("cell eval", "trials", args, run, preload="cell.evaluation.run")

    def without_time(rs: list) -> list[dict]:
        return [{k: v for k, v in asdict(r).items() if k != "seconds"} for r in rs]

    same = [a == b for a, b in zip(without_time(records["local"]), without_time(records["ray"]))]
    differ = sorted({r.method for r, ok in zip(records["local"], same) if not ok})
    print(f"cell eval: local {rates['local']:.2f}, Ray {rates['ray']:.2f} trials/s; "
          f"Ray overhead {100 * (rates['local'] / rates['ray'] - 1):+.1f}%; records identical but for the seconds: "
          f"{all(same)}" + (f" (differ: {differ})" if differ else ""))  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cores", type=int, default=2, help="local processes = Ray CPUs (default 2)")
    parser.add_argument("--repeats", type=int, default=2, help="pairs of runs per job (default 2)")
    parser.add_argument(
        "--settle", type=float, default=10.0, help="seconds a new Ray instance is left to settle (default 10)"
    )
    parser.add_argument("--objects", type=int, default=6, help="dataset objects (default 6)")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--grasps", type=int, default=512, help="per object, as `cell dataset --grasps` (default 512)")
    parser.add_argument("--pairs", type=int, default=2001, help="as `cell dataset --pairs` (default 2001)")
    parser.add_argument("--points", type=int, default=4096, help="as `cell dataset --points` (default 4096)")
    parser.add_argument(
        "--dense-points", type=int, default=2048, help="as `cell dataset --dense-points` (default 2048)"
    )
    parser.add_argument("--eval-objects", type=int, default=4, help="`cell eval --objects` (default 4)")
    parser.add_argument("--methods", default="bigraspformer,analytic,distance,oracle", help="`cell eval --methods`")
    parser.add_argument("--eval-pairs", type=int, default=512, help="`cell eval --pairs` (default 512)")
    parser.add_argument("--max-trials", type=int, default=64, help="`cell eval --max-trials` (default 64)")
    parser.add_argument("--skip", choices=("dataset", "eval"), default=None, help="leave one job out")
    args = parser.parse_args()
    for name in THREAD_VARIABLES:  # before numpy and torch are imported, and inherited by every worker
        os.environ[name] = "1"

    if args.skip != "dataset":
        bench_dataset(args)
    if args.skip != "eval":
        bench_eval(args)


if __name__ == "__main__":
    main()
