"""The cell's latency from what the cameras see to a plan it may execute, in the simulated cell.

For each object (seeded, as `cell dry-run --object FAMILY --seed S` builds it) the routine
runs with `execute=False` (capture, perceive, predict, plan, validate; nothing moves), and
prints the wall time of each stage and of capture -> validated plan; then the grasp source
alone (`cell.grasp_sources.ModelGraspSource`: network, pair choice, the planner's
deployability filter) is called `--runs` times on the registered cloud: the predict stage.
Goals (issue 15): predict stage <= 150 ms for the `small` network on this 2-core CPU;
capture -> validated plan <= 1 s. numpy's BLAS runs on one thread, as the `cell` command
holds it (`cell.blas_threads`); `OPENBLAS_NUM_THREADS=2` in the environment measures without.

    .venv/bin/python benchmarks/bench_cell_latency.py [--objects tote:0 crate:1 ...] [--runs 20] [--checkpoint CKPT]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from cell.blas_threads import hold_blas_to_one_thread
from cell.dry_run import DryRunSetup, build_scene, dry_run
from cell.grasp_sources import ModelGraspSource
from cell.pick_lift import PickLiftOptions
from cell.report import STAGES
from planning.planner_options import PlannerOptions
from robots.cell_config import CellConfig

DEFAULT_OBJECTS = ("tote:0", "crate:0", "bench:0", "chair:1", "long_board:1", "barrel:2")
TO_PLAN = ("capture", "perceive", "predict", "plan", "validate")


def routine_timings(
    family: str, seed: int, checkpoint: str | None
) -> tuple[dict[str, float], str, np.ndarray | None, CellConfig]:
    """(stage -> wall seconds up to the validated plan, outcome, the registered cloud, the cell config)."""
    scene = build_scene(family, seed)
    setup = DryRunSetup(family, seed, grasp_source="model", checkpoint=checkpoint,
                        options=PickLiftOptions(execute=False, seed=seed))  # fmt: skip
    report, _ = dry_run(setup, scene)
    timings = {name: float(report.stage_timings.get(name, np.nan)) for name in TO_PLAN}
    cloud = None if report.artifacts.cloud is None else np.asarray(report.artifacts.cloud.points)
    return timings, report.outcome, cloud, scene.cell.config


def source_times(source: ModelGraspSource, cloud: np.ndarray, runs: int) -> tuple[np.ndarray, np.ndarray]:
    """(runs,) wall seconds and (runs,) CPU seconds of this process (all its threads) of the
    grasp source on `cloud`, after one warm-up call. On a loaded machine the CPU time is
    the better measure of the work; on an idle one the wall time is what the cell waits."""
    source(cloud)
    wall, cpu = [], []
    for _ in range(runs):
        start, start_cpu = time.perf_counter(), time.process_time()
        source(cloud)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return np.asarray(wall), np.asarray(cpu)


def _ms(seconds: float) -> str:
    return f"{1000 * seconds:7.0f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=list(DEFAULT_OBJECTS), help="FAMILY:SEED ...")
    parser.add_argument("--runs", type=int, default=20, help="calls of the grasp source per object")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped one")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's, one per core)")
    args = parser.parse_args()
    blas = "1 (as in `cell`)" if hold_blas_to_one_thread() else "as the environment sets"
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    assert set(TO_PLAN) <= set(STAGES)

    print(
        f"torch threads: {torch.get_num_threads()}; BLAS threads: {blas}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; times in ms"
    )
    header = " ".join(f"{s:>8s}" for s in TO_PLAN)
    print(f"{'object':16s} {'outcome':9s} {header} {'to plan':>8s} {'source p50':>10s} {'p90':>7s} {'cpu p50':>8s}")
    predict, predict_cpu, to_plan = [], [], []
    for spec in args.objects:
        family, seed = spec.split(":")
        timings, outcome, cloud, cell_config = routine_timings(family, int(seed), args.checkpoint)
        source = ModelGraspSource(args.checkpoint, cell=cell_config, planner_options=PlannerOptions())
        calls, cpu = source_times(source, cloud, args.runs) if cloud is not None else (np.full(1, np.nan),) * 2
        total = sum(timings.values())
        predict.append(np.median(calls))
        predict_cpu.append(np.median(cpu))
        to_plan.append(total)
        stages = " ".join(f"{_ms(timings[s]):>8s}" for s in TO_PLAN)
        print(f"{spec:16s} {outcome:9s} {stages} {_ms(total):>8s} {_ms(np.median(calls)):>10s} "
              f"{_ms(np.percentile(calls, 90)):>7s} {_ms(np.median(cpu)):>8s}")  # fmt: skip
    print(f"predict stage (grasp source), median over objects: {_ms(np.nanmedian(predict)).strip()} ms wall, "
          f"{_ms(np.nanmedian(predict_cpu)).strip()} ms CPU (goal <= 150)")  # fmt: skip
    print(f"capture -> validated plan, median over objects: {_ms(np.nanmedian(to_plan)).strip()} ms (goal <= 1000)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
