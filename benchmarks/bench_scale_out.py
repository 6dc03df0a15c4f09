"""Ray's overhead on one machine: `cell dataset` objects/s and `cell eval` trials/s, local vs Ray.

Each job runs twice with the same cores: in local processes (`--workers CORES`, as the
commands do by default) and as Ray tasks on a local Ray instance of CORES CPUs (as
`--ray` does on a cluster). Both runs start their worker processes from cold (the
local pool spawns them, Ray starts them at its first tasks), so both pay the imports;
the Ray instance's own start-up (`ray.init`) is printed apart: on a cluster it happens
once, with `ray start`. Ray's workers run at the driver's priority here, as the local
pool's do (Ray's default makes them 15 nicer, which only matters on a machine shared
with other jobs, as this one is). It also checks that the two runs wrote the same files
and the same records. Overhead = local rate / Ray rate - 1.

    .venv/bin/python benchmarks/bench_scale_out.py [--cores 2] [--objects 4] [--eval-objects 2] [--skip eval]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def same_files(a: Path, b: Path) -> bool:
    names = sorted(p.name for p in a.iterdir())
    return names == sorted(p.name for p in b.iterdir()) and all((a / n).read_bytes() == (b / n).read_bytes() for n in names)


def bench_dataset(args: argparse.Namespace) -> tuple[float, float]:
    """objects/s of `generate_dataset` in local processes and on Ray."""
    from sim_cell.dataset_generation import GenerationConfig, generate_dataset
    from sim_cell.ray_generation import RayExecutor

    config = GenerationConfig(
        n_grasps=args.grasps, n_pairs=args.pairs, n_cloud_points=args.points, dense_points=args.dense_points
    )
    with tempfile.TemporaryDirectory(prefix="bench-scale-out-") as scratch:
        runs = {"local": {"workers": args.cores}, "ray": {"executor": RayExecutor()}}
        rates = {}
        for name, how in runs.items():
            t0 = time.perf_counter()
            summary = generate_dataset(Path(scratch) / name, args.objects, args.seed, config=config, progress=False, **how)
            seconds = time.perf_counter() - t0
            if summary.failed or summary.written != args.objects:
                raise SystemExit(f"{name} run failed: {summary.failed}")
            rates[name] = args.objects / seconds
            print(
                f"cell dataset, {name:5s}: {args.objects} objects in {seconds:6.1f} s = {rates[name]:.3f} objects/s "
                f"({summary.seconds_per_object:.1f} s per object in one process)"
            )
        identical = same_files(Path(scratch) / "local", Path(scratch) / "ray")
    print(f"cell dataset: Ray overhead {100 * (rates['local'] / rates['ray'] - 1):+.1f}%; files identical: {identical}")
    return rates["local"], rates["ray"]


def bench_eval(args: argparse.Namespace) -> tuple[float, float]:
    """trials/s of `evaluate` in local processes and on Ray."""
    from dataclasses import asdict

    from cell.evaluation import EvalSettings, evaluate, resolve_objects
    from cell.evaluation.ray_executor import RayEvalExecutor

    methods = args.methods.split(",")
    settings = EvalSettings(n_pairs=args.eval_pairs, max_trials=args.max_trials, seed=args.seed)
    factories = resolve_objects(str(args.eval_objects), args.seed)
    runs = {"local": {"workers": args.cores}, "ray": {"executor": RayEvalExecutor()}}
    rates, records = {}, {}
    for name, how in runs.items():
        t0 = time.perf_counter()
        records[name] = evaluate(factories, methods, ["normal"], settings, **how)
        seconds = time.perf_counter() - t0
        trials = sum(r.n_trials for r in records[name])
        rates[name] = trials / seconds
        print(f"cell eval, {name:5s}: {trials} trials in {seconds:6.1f} s = {rates[name]:.2f} trials/s "
              f"({len(records[name])} records: {args.eval_objects} objects x {len(methods)} methods)")  # fmt: skip

    def without_time(rs):
        return [{k: v for k, v in asdict(r).items() if k != "seconds"} for r in rs]

    same = [a == b for a, b in zip(without_time(records["local"]), without_time(records["ray"]))]
    differ = sorted({r.method for r, ok in zip(records["local"], same) if not ok})
    print(f"cell eval: Ray overhead {100 * (rates['local'] / rates['ray'] - 1):+.1f}%; records identical but for the "
          f"seconds: {all(same)}" + (f" (differ: {differ})" if differ else ""))  # fmt: skip
    return rates["local"], rates["ray"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cores", type=int, default=2, help="local processes = Ray CPUs (default 2)")
    parser.add_argument("--objects", type=int, default=4, help="dataset objects (default 4)")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--grasps", type=int, default=512, help="per object, as `cell dataset --grasps` (default 512)")
    parser.add_argument("--pairs", type=int, default=2001, help="as `cell dataset --pairs` (default 2001)")
    parser.add_argument("--points", type=int, default=4096, help="as `cell dataset --points` (default 4096)")
    parser.add_argument("--dense-points", type=int, default=2048, help="as `cell dataset --dense-points` (default 2048)")
    parser.add_argument("--eval-objects", type=int, default=2, help="`cell eval --objects` (default 2)")
    parser.add_argument("--methods", default="bigraspformer,analytic,distance,oracle", help="`cell eval --methods`")
    parser.add_argument("--eval-pairs", type=int, default=512, help="`cell eval --pairs` (default 512)")
    parser.add_argument("--max-trials", type=int, default=64, help="`cell eval --max-trials` (default 64)")
    parser.add_argument("--skip", choices=("dataset", "eval"), default=None, help="leave one job out")
    args = parser.parse_args()

    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=args.cores, include_dashboard=False, _system_config={"worker_niceness": 0})
    print(f"local Ray instance of {args.cores} CPUs started in {time.perf_counter() - t0:.1f} s (not counted below)")
    try:
        if args.skip != "dataset":
            bench_dataset(args)
        if args.skip != "eval":
            bench_eval(args)
    finally:
        ray.shutdown()


if __name__ == "__main__":
    main()
