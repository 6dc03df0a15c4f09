"""Grasp-trial throughput on this machine, and what it means for `cell eval`'s budget.

Puts a few procedural objects on the table at their benchmark pose, samples antipodal
grasps on their meshes (clear of the table), pairs them (distance baseline, the
cheapest), and runs the same pairs under the full trial parameters (`TrialParams()`) and
under `cell eval`'s default parameters (`cell.evaluation.EVAL_PARAMS`), in `--workers`
processes. Prints trials/s for each, how often the two agree, the outcome mix, and the
projected trial time of the default `cell eval` without the network (20 objects x the
cloud baselines and the oracle).

    .venv/bin/python benchmarks/bench_trials.py [--objects 3] [--pairs 48] [--workers 2]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from cell.evaluation import (
    DEFAULT_MAX_TRIALS,
    EVAL_PARAMS,
    METHODS,
    NETWORK_METHODS,
    object_seed,
    resolve_objects,
    sample_ranks,
)
from grasping.baselines import distance_pairs
from grasping.gripper_collision import lowest_box_z
from grasping.sampler import sample_antipodal
from robots.cell_config import load_cell_config
from sim_cell.grasp_trial import TrialParams, TrialRunner
from sim_cell.placement import random_table_pose


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=3)
    parser.add_argument("--pairs", type=int, default=48, help="pairs per object")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--condition", default="normal", choices=("normal", "disturbance"))
    args = parser.parse_args()

    profiles = {"full (TrialParams())": TrialParams(), "eval (EVAL_PARAMS)": EVAL_PARAMS}
    config = load_cell_config()
    work = []
    for k, factory in enumerate(resolve_objects(str(args.objects))):
        obj = factory()
        T = random_table_pose(obj, np.random.default_rng(object_seed(factory.label, 0)), config)
        found = sample_antipodal(obj.mesh_in_world(T), 384, np.random.default_rng(k))
        found = found.select(np.flatnonzero(lowest_box_z(found.grasps.poses, found.grasps.widths) >= 0.005))
        pairs = distance_pairs(found.grasps[:256], 512)
        ranks = sample_ranks(len(pairs), args.pairs)
        work.append((obj, T, pairs[ranks[ranks < len(pairs)]]))
    n_trials = sum(len(p) for _, _, p in work)
    outcomes: dict[str, list[bool]] = {}
    rates: dict[str, float] = {}
    with TrialRunner(args.workers) as runner:
        runner.run(
            work[0][0], work[0][1], work[0][2][: args.workers], args.condition, TrialParams()
        )  # start the workers
        for name, params in profiles.items():
            t0 = time.perf_counter()
            results = [r for obj, T, pairs in work for r in runner.run(obj, T, pairs, args.condition, params)]
            seconds = time.perf_counter() - t0
            rates[name] = n_trials / seconds
            outcomes[name] = [r.success for r in results]
            reasons = Counter(r.reason for r in results)
            sim = sum(r.sim_time for r in results)
            print(
                f"{name:22s} {n_trials} trials in {seconds:6.1f} s = {rates[name]:6.2f} trials/s "
                f"({args.workers} workers, {sim / n_trials:.2f} s simulated per trial, dt {params.timestep} s); "
                f"success {100 * np.mean(outcomes[name]):.1f}%  {dict(reasons)}"
            )
    full, fast = outcomes.values()
    print(f"agreement eval vs full: {100 * np.mean(np.array(full) == np.array(fast)):.1f}% of pairs")
    trials = 20 * len([m for m in METHODS if m not in NETWORK_METHODS]) * DEFAULT_MAX_TRIALS
    for name, rate in rates.items():
        print(
            f"projected default `cell eval` trial time with {name}: {trials} trials / {rate:.2f} = {trials / rate / 60:.1f} min"
        )


if __name__ == "__main__":
    main()
