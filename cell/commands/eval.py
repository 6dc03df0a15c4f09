"""`cell eval`: the paper's simulated grasp benchmark (success and diversity tables)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict

from cell import arguments

HELP = "Benchmark grasp methods in simulated bimanual trials: top-1/30/50% success, diversity, time."

SAMPLING_NOTE = (
    "Every method gets the same observed cloud (the object on the table, two simulated Kinects, "
    "the cell's registration) and is asked for --pairs ranked pairs; buckets are cut from that "
    "number and a rank a method left empty counts as a failure (pairs: returned/asked, mean over "
    "objects). Ranks tried per object, method and condition: the top 1% in full, then --max-trials "
    "minus that, split between the rest of the top 30% and the rest of the top 50% in proportion to "
    "their sizes, evenly spaced within each (deterministic). Top-30/50% success is the "
    "stratum-weighted estimate; diversity counts the tried successful pairs only (a lower bound "
    "under sampling). --max-trials 0 tries every top-50% rank. Time: seconds per object to "
    "propose the pairs (cloud baselines: sampling 256 antipodal grasps on the cloud + pairing; "
    "oracle: sampling on the true mesh + pairing; network: its forward pass). Trials put the "
    "object on the table (a gripper in it fails as gripper_in_table) and use "
    "cell.evaluation.EVAL_PARAMS (4 ms step, 10 cm lift at 0.2 m/s, 0.5 s hold, 60 N, friction "
    "1.0); the disturbance cube is aimed at the object's top surface. See benchmarks/bench_trials.py."
)
DEFAULT_METHODS = "bigraspformer,bigraspformer_cell,analytic,distance,approach,random,oracle"


def _cpu_seconds() -> float:
    """CPU seconds of this process so far."""
    t = os.times()
    return t.user + t.system


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from cell.evaluation.ranks import DEFAULT_MAX_TRIALS

    parser.epilog = SAMPLING_NOTE
    parser.add_argument(
        "--methods", default=DEFAULT_METHODS,
        help="comma-separated methods: bigraspformer (the network's pairs, none into the table), "
             "bigraspformer_cell (the grasp source the cell deploys: only pairs its arms can take), "
             "bigraspformer_refined (snapped onto the cloud, for a DETR-head checkpoint), analytic, distance, "
             "approach, random (cloud-only sampler + pairing rule), oracle (privileged: true mesh and com)",
    )  # fmt: skip
    parser.add_argument(
        "--condition",
        default="normal",
        choices=("normal", "disturbance", "both"),
        help="trial condition; 'disturbance' drops a 1 kg cube from 60 cm during the lift",
    )
    parser.add_argument(
        "--objects",
        default="20",
        help="a count N of seeded procedural test objects, a comma-separated family list, "
        "or a folder of mesh files (default: 20)",
    )
    parser.add_argument(
        "--target-size",
        type=arguments.positive_float,
        default=0.8,
        help="largest extent [m] imported meshes are scaled to (default 0.8)",
    )
    parser.add_argument(
        "--pairs", type=arguments.positive_int, default=512, help="ranked pairs per object and method (default 512)"
    )
    parser.add_argument(
        "--max-trials",
        type=arguments.non_negative_int,
        default=DEFAULT_MAX_TRIALS,
        help=f"trials per object, method and condition (default {DEFAULT_MAX_TRIALS}; 0 = all top-50%% ranks)",
    )
    parser.add_argument(
        "--singles",
        type=arguments.int_at_least(2),
        default=256,
        help="single grasp candidates the baselines pair (default 256, as in the paper)",
    )
    parser.add_argument(
        "--cloud-points",
        type=arguments.int_at_least(16),
        default=2048,
        help="points of the observed cloud every method gets (default 2048, the cell's)",
    )
    where = parser.add_mutually_exclusive_group()
    # default None, not 2: argparse takes an explicit `--workers 2` for its default and would let it pass with --ray
    where.add_argument("--workers", type=arguments.positive_int, default=None, help="trial processes (default 2)")
    where.add_argument(
        "--ray", nargs="?", const=arguments.RAY_THIS_MACHINE, default=None, type=arguments.ray_address, metavar="ADDRESS",
        help="one Ray task per object (all its methods and conditions) on the Ray cluster at ADDRESS "
        "(auto, HOST:PORT, ray://HOST:PORT; none: ray.init() on this machine); needs the ray extra",
    )  # fmt: skip
    parser.add_argument(
        "--seed", type=arguments.seed, default=0, help="seed of objects, sampling and poses (default 0)"
    )
    parser.add_argument(
        "--checkpoint",
        default=None,
        type=arguments.existing_file,
        help="BiGraspFormer checkpoint (default: the shipped one)",
    )
    parser.add_argument(
        "--protocol",
        default="eval",
        choices=("eval", "full"),
        help="trial timing: 'eval' (default, cell.evaluation.EVAL_PARAMS: 4 ms step, 10 cm lift "
        "at 0.2 m/s, 0.5 s hold) or 'full' (sim_cell.grasp_trial.TrialParams(): 2 ms step, "
        "20 cm lift at 0.1 m/s, 1 s hold; about 5x slower)",
    )
    parser.add_argument(
        "--timestep",
        type=arguments.float_in(1e-4, 0.02, " s"),
        default=None,
        help="trial time step [s] (overrides the protocol's)",
    )
    parser.add_argument(
        "--grip-force", type=arguments.grip_force, default=None, help="grip force [N] within 10-125 (default 60)"
    )
    parser.add_argument(
        "--friction", type=arguments.positive_float, default=None, help="pad/object friction (default 1.0)"
    )
    parser.add_argument(
        "--out",
        type=arguments.output_file(),
        default=None,
        help="JSONL file: each result is appended, and a rerun skips what it holds",
    )
    parser.add_argument("--json", action="store_true", help="print the results as JSON")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cell.errors import EvaluationError
    from cell.evaluation import (
        EvalSettings,
        RunCost,
        cube_hit_rate,
        evaluate,
        markdown_table,
        resolve_objects,
        summarize,
    )  # fmt: skip

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    conditions = ["normal", "disturbance"] if args.condition == "both" else [args.condition]
    if args.max_trials < 0:
        raise EvaluationError(f"--max-trials {args.max_trials} must be >= 0")
    workers = 2 if args.workers is None else args.workers
    if workers < 1:
        raise EvaluationError(f"--workers {workers} must be >= 1")
    params: dict = {}
    if args.protocol == "full":
        from sim_cell.grasp_trial import TrialParams

        params = asdict(TrialParams())
    params |= {
        name: value
        for name, value in (("timestep", args.timestep), ("grip_force", args.grip_force), ("friction", args.friction))
        if value is not None
    }
    executor = None
    if args.ray is not None:
        from cell.evaluation.ray_executor import RayEvalExecutor
        from sim_cell.ray_runtime import import_ray

        import_ray()  # a missing extra is reported before any work
        executor = RayEvalExecutor(args.ray or None)
    factories = resolve_objects(args.objects, args.seed, args.target_size)
    settings = EvalSettings(
        n_pairs=args.pairs, max_trials=args.max_trials, n_single=args.singles, seed=args.seed,
        cloud_points=args.cloud_points, params=params,
    )  # fmt: skip
    total = len(factories) * len(methods) * len(conditions)
    with tqdm(total=total, desc="eval", unit="run", file=sys.stderr, dynamic_ncols=True) as bar:

        def progress(label: str) -> None:
            bar.set_postfix_str(label, refresh=False)
            bar.update(1)

        def warn(message: str) -> None:
            tqdm.write(f"cell eval: warning: {message}; leaving it out", file=sys.stderr)

        t0, cpu0, cost = time.perf_counter(), _cpu_seconds(), RunCost()
        records = evaluate(factories, methods, conditions, settings, workers, args.out, args.checkpoint,
                           progress, warn, cost=cost, executor=executor)  # fmt: skip
        wall, cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0 + cost.worker_cpu_seconds
    summaries = summarize(records)
    clouds = sorted({r.cloud for r in records})
    disturbed = [r for r in records if r.condition == "disturbance"]
    hits = cube_hit_rate(disturbed)
    note = (
        f"{len(factories)} objects, {settings.n_pairs} pairs asked of every method, max {settings.max_trials or 'all'} "
        f"trials per object/method/condition; observed cloud: {', '.join(clouds)} ({settings.cloud_points} points)."
        + (f" Cube hit rate over all disturbed trials: {hits:.1f}%." if disturbed else "")
        + f" Wall time {wall:.0f} s, CPU time {cpu:.0f} s (this process and its trial workers or Ray tasks)."
        + f"\n{SAMPLING_NOTE}"
    )
    if args.json:
        print(json.dumps(
            {"summary": [asdict(s) for s in summaries], "records": [asdict(r) for r in records],
             "settings": asdict(settings), "sampling": SAMPLING_NOTE,
             "privileged_methods": sorted({r.method for r in records if r.privileged}),
             "cube_hit_rate": hits if disturbed else None, "wall_seconds": wall, "cpu_seconds": cpu},
            indent=2, default=float,
        ))  # fmt: skip
    else:
        print(markdown_table(summaries, note))
    return 0
