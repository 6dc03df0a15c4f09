"""Physics outcomes of the network's own best pairs, the outcome ranker's training data.

    python -m cell.evaluation.outcomes --seeds 10-19 --objects 36 --out data/outcomes/s10.npz

For every object (`--objects N` procedural objects of each `--seeds` seed, as `cell eval
--objects N --seed S` makes them: keep them apart from the benchmark's test seed 0 and
the tuning seeds 7 and 8), the cloud is observed as the benchmark observes it, the
network's two rows (`bigraspformer`: every pair clear of the table; `bigraspformer_cell`:
those the cell's arms can take) propose their best `--top` pairs with the outcome ranker
off, and each pair is tried in the trial simulator (`--condition`: normal, or
disturbance, where a cube drops on the held object). The file holds
each object's cloud (`points`, (O, N, 3)), the cameras it was seen from (`viewpoints`,
(O, C, 3)) and one row per trial: the pair (`poses`,
`widths`), the network's `ranking`, whether it lifted, why not, its rank, its row and
its object, so that the ranker's features (`grasping.outcome_ranker.pair_features`) are
computed when it is trained.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import grasping
from cell.errors import EvaluationError
from cell.evaluation.methods import MethodContext, NetworkMethod
from cell.evaluation.objects import resolve_objects
from cell.evaluation.observation import observe
from cell.evaluation.run import EVAL_PARAMS, EvalSettings, object_seed
from grasping.errors import GraspingError
from robots.cell_config import load_cell_config
from sim_cell.errors import SimCellError
from sim_cell.grasp_trial import CONDITIONS, Condition, TrialRunner

ROWS = ("bigraspformer", "bigraspformer_cell")


def seed_range(text: str) -> list[int]:
    """'10-19' or '10,12' -> the seeds."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        if not lo.isdigit() or not (hi or lo).isdigit() or int(hi or lo) < int(lo):
            raise EvaluationError(f"--seeds {text!r}: give seeds as '10-19' or '10,12,15'")
        seeds += list(range(int(lo), int(hi or lo) + 1))
    return seeds


def collect(
    seeds: list[int], n_objects: int, top: int, out: Path, workers: int = 1, checkpoint: str | None = None,
    condition: Condition = "normal",
) -> None:  # fmt: skip
    """Trials of both rows' best `top` pairs on `n_objects` objects of each seed under
    `condition`, saved to `out`."""
    cell_config = load_cell_config()
    predictor = grasping.load_model(checkpoint)
    predictor.ranker = None  # the network's own ranking: what the ranker learns to reorder
    methods = [NetworkMethod(name, predictor, "") for name in ROWS]
    settings = EvalSettings()
    rows: dict[str, list[np.ndarray]] = {
        k: [] for k in ("poses", "widths", "ranking", "success", "rank", "row", "object")
    }
    clouds: list[np.ndarray] = []
    viewpoints: list[np.ndarray] = []
    reasons: list[str] = []
    labels: list[str] = []
    with TrialRunner(workers) as runner:
        for seed in seeds:
            for factory in resolve_objects(str(n_objects), seed=seed):
                label = str(getattr(factory, "label", ""))
                t0 = time.perf_counter()
                try:
                    obj = factory()
                    cloud = observe(obj, object_seed(label, seed), cell_config, settings.cloud_points)
                except (SimCellError, GraspingError) as error:
                    print(f"{label}: skipped ({error})", file=sys.stderr)
                    continue
                T = cloud.T_world_object
                context = MethodContext(cloud.normals, top, settings.n_single, seed, cell=cell_config)
                labels.append(label)
                n_before = len(rows["success"])
                clouds.append(cloud.points.astype(np.float32))
                viewpoints.append(cloud.viewpoints.astype(np.float32))
                for row, method in enumerate(methods):
                    try:
                        candidates = method.propose(cloud.points, context).top(top)
                    except GraspingError:
                        continue
                    if len(candidates) == 0:
                        continue
                    try:
                        results = runner.run(obj, T, candidates, condition, EVAL_PARAMS)
                    except SimCellError as error:
                        print(f"{label}: trials failed ({error})", file=sys.stderr)
                        break
                    rows["poses"].append(candidates.poses.astype(np.float32))
                    rows["widths"].append(candidates.widths.astype(np.float32))
                    rows["ranking"].append(candidates.quality.astype(np.float32))
                    rows["success"].append(np.array([r.success for r in results]))
                    rows["rank"].append(np.arange(len(candidates)))
                    rows["row"].append(np.full(len(candidates), row))
                    rows["object"].append(np.full(len(candidates), len(labels) - 1))
                    reasons += [r.reason for r in results]
                tried = np.concatenate(rows["success"][n_before:] or [np.zeros(0)])
                print(
                    f"{label}: {time.perf_counter() - t0:.1f} s, {int(tried.sum())} of {len(tried)} lifted", flush=True
                )
    out.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {k: np.concatenate(v) for k, v in rows.items()}
    arrays.update(reason=np.array(reasons), labels=np.array(labels), points=np.stack(clouds), seeds=np.array(seeds))
    arrays["viewpoints"] = np.stack(viewpoints)
    arrays["condition"] = np.array(condition)
    np.savez_compressed(out, **arrays)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", required=True, help="e.g. 10-19 (not 0, 7 or 8: those are benchmark seeds)")
    parser.add_argument("--objects", type=int, default=36)
    parser.add_argument("--top", type=int, default=64)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--checkpoint", default=None, help="network weights (default: the shipped ones)")
    parser.add_argument("--condition", default="normal", choices=CONDITIONS)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        seeds = seed_range(args.seeds)
    except EvaluationError as error:
        parser.error(str(error))
    try:
        collect(seeds, args.objects, args.top, args.out, args.workers, args.checkpoint, args.condition)
    except (EvaluationError, GraspingError, SimCellError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
