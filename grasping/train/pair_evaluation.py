"""Analytic check of predicted pairs on held-out objects (needs their meshes).

For each object of a split: predict on its recorded two-view cloud (world frame), take
the top-k pairs by predicted quality, move them into the object frame and score each
with the Bimanual Pair Matcher's DA2 metrics: a pair is admissible when both grasps
touch the object from outside with both pads, neither gripper collides with the object,
the grasps are at least `min_distance` apart and the grippers do not overlap.

    .venv/bin/python -m grasping.train.pair_evaluation --data DIR [--split val] [--checkpoint CKPT] [--top 10] [--open]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from grasping.grasp_set import GraspSet
from grasping.train.dataset_objects import load_training_objects
from grasping.train.pair_targets import default_matcher_factory
from robots import robotiq_2f140 as gripper


def evaluate_pairs(predictor, objects, top_k: int = 10, open_width: bool = False) -> dict[str, float]:
    """Mean over objects of: admissible fraction of the top-k, their mean analytic
    quality (0 for inadmissible pairs), and the best annotated quality for reference.

    open_width: score the grasps at the gripper's full opening instead of the predicted
    width (the gripper approaches open and closes until contact, so the predicted width
    only matters for clearance)."""
    admissible, quality, annotated_best, annotated_mean, single_valid = [], [], [], [], []
    for obj in objects:
        matcher = default_matcher_factory(obj)
        T_object_world = np.linalg.inv(obj.T_world_object)
        prediction = predictor.predict_arrays(obj.cloud)
        if open_width:
            prediction = prediction._replace(
                pair_widths=np.full_like(prediction.pair_widths, gripper.MAX_OPENING),
                single_widths=np.full_like(prediction.single_widths, gripper.MAX_OPENING),
            )
        ok, q = [], []
        for k in range(min(top_k, len(prediction.quality))):
            grasps = GraspSet(T_object_world @ prediction.pair_poses[k], prediction.pair_widths[k])
            scores = matcher.score_pairs(grasps)
            ok.append(len(scores.quality) > 0)
            q.append(float(scores.quality[0]) if len(scores.quality) else 0.0)
        singles = GraspSet(T_object_world @ prediction.single_poses, prediction.single_widths)
        single_valid.append(float(matcher.grasp_validity(singles)[1].mean()))
        admissible.append(np.mean(ok))
        quality.append(np.mean(q))
        annotated_best.append(float(obj.pair_quality.max()))
        annotated_mean.append(float(obj.pair_quality.mean()))
    return {
        "objects": len(objects),
        "top_k": top_k,
        "open_width": open_width,
        "admissible_fraction": float(np.mean(admissible)),
        "mean_quality_topk": float(np.mean(quality)),
        "single_valid_fraction": float(np.mean(single_valid)),
        "annotated_best_quality": float(np.mean(annotated_best)),
        "annotated_mean_quality": float(np.mean(annotated_mean)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--split", default="val")
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--top", type=int, default=10)
    parser.add_argument("--open", action="store_true", help="score at full opening, not the predicted width")
    args = parser.parse_args()
    from grasping.predictor import load_model

    predictor = load_model(Path(args.checkpoint) if args.checkpoint else None)
    result = evaluate_pairs(predictor, load_training_objects(args.data, args.split), args.top, args.open)
    result["step"] = predictor.checkpoint.get("step")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
