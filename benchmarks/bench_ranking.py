"""How well the network's pair ranking predicts simulated success (Spearman rank correlation).

`cell eval`'s procedural test objects (seeds 1,000,000 and up; `--seed 7` or `8`: the
tuning objects, to choose weights on), each seen as `cell eval` sees it (the registered two-view Kinect cloud on the table); the network's `--top` best
pairs (no arm filter), every one tried in physics (the table, normal condition,
`cell.evaluation.EVAL_PARAMS`). Prints per object the success rate, whether the best pair
lifted, and the Spearman correlation of the ranking score with success; then pooled.

    .venv/bin/python benchmarks/bench_ranking.py [--objects 10] [--top 64] [--seed 0] [--checkpoint CKPT]
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.stats import spearmanr

from cell.evaluation import EVAL_PARAMS, object_seed, resolve_objects
from cell.evaluation.observation import observe
from grasping import load_model
from robots.cell_config import load_cell_config
from sim_cell.grasp_trial import TrialRunner


def _spearman(score: np.ndarray, success: np.ndarray) -> float:
    return float(spearmanr(score, success).statistic) if success.std() > 0 and score.std() > 0 else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--top", type=int, default=64, help="pairs tried per object")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped one")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0, help="cell eval's object set (0: the test objects)")
    args = parser.parse_args()

    cell = load_cell_config()
    predictor = load_model(args.checkpoint)
    scores, successes, per_object = [], [], []
    with TrialRunner(workers=args.workers) as runner:
        for factory in resolve_objects(str(args.objects), args.seed):
            obj = factory()
            cloud = observe(obj, object_seed(factory.label, args.seed), cell, 2048)
            candidates = predictor.predict_candidates(cloud.points, args.top, viewpoints=cloud.viewpoints)
            results = runner.run(obj, cloud.T_world_object, candidates, "normal", EVAL_PARAMS)
            success = np.array([r.success for r in results], dtype=float)
            rho = _spearman(candidates.quality, success)
            scores.append(candidates.quality)
            successes.append(success)
            per_object.append(rho)
            first = "-" if len(success) == 0 else ("yes" if success[0] else "no")
            print(f"{factory.label:24s} pairs {len(candidates):3d}  success {100 * success.mean():5.1f} %  "
                  f"best pair lifted: {first:3s}  spearman {rho:+.2f}", flush=True)  # fmt: skip
    score, success = np.concatenate(scores), np.concatenate(successes)
    print(f"pooled: {len(success)} trials, success {100 * success.mean():.1f} %, spearman {_spearman(score, success):+.3f}; "
          f"median over objects {np.nanmedian(per_object):+.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
