"""Analytic check of predicted pairs on held-out objects (needs their meshes).

For each object of a split: predict on its recorded two-view cloud (world frame), take
the top-k pairs by predicted quality, move them into the object frame and score each
with the Bimanual Pair Matcher's DA2 metrics: a pair is admissible when both grasps
touch the object from outside with both pads, neither gripper collides with the object,
the grasps are at least `min_distance` apart and the grippers do not overlap. Also the
precision of the predictions: how far each grasp's pad centre is from the nearest
labelled grasp's (median per object, then over objects), and the share of the top-k
pairs' grasps that approach from above (a network that collapses onto one mode shows it).

    .venv/bin/python -m grasping.train.pair_evaluation --data DIR [--split val] [--checkpoint CKPT] [--top 10] [--open]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from grasping.grasp_set import GraspSet
from grasping.predictor import load_model
from grasping.train.dataset_objects import load_training_objects
from grasping.train.pair_targets import default_matcher_factory
from robots import robotiq_2f140 as gripper


def pad_centres(poses: np.ndarray) -> np.ndarray:
    """(..., 3) pad centres (TCP) of grasp poses (..., 4, 4)."""
    return poses[..., :3, 3] + gripper.GRASP_DEPTH * poses[..., :3, 2]


def distance_to_labels(poses: np.ndarray, label_poses: np.ndarray) -> float:
    """Median over grasps (N, 4, 4) of the pad-centre distance to the nearest label [m]."""
    d = np.linalg.norm(pad_centres(poses)[:, None] - pad_centres(label_poses)[None], axis=-1)
    return float(np.median(d.min(axis=1)))


def evaluate_pairs(predictor, objects, top_k: int = 10, open_width: bool = False) -> dict[str, float]:
    """Mean over objects of: admissible fraction of the top-k, their mean analytic
    quality (0 for inadmissible pairs), and the best annotated quality for reference.

    open_width: score the grasps at the gripper's full opening instead of the predicted
    width (the gripper approaches open and closes until contact, so the predicted width
    only matters for clearance)."""
    admissible, quality, annotated_best, annotated_mean, single_valid = [], [], [], [], []
    single_precision, pair_precision, from_above = [], [], []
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
        top = prediction.pair_poses[:top_k].reshape(-1, 4, 4)
        single_precision.append(distance_to_labels(prediction.single_poses, obj.single_poses))
        pair_precision.append(distance_to_labels(top, obj.single_poses))
        from_above.append(float(np.mean(top[:, 2, 2] < -0.5)))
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
        "single_pad_to_label_mm": 1000 * float(np.median(single_precision)),
        "pair_pad_to_label_mm": 1000 * float(np.median(pair_precision)),
        "pair_grasps_from_above": float(np.mean(from_above)),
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

    predictor = load_model(Path(args.checkpoint) if args.checkpoint else None)
    result = evaluate_pairs(predictor, load_training_objects(args.data, args.split), args.top, args.open)
    result["step"] = predictor.checkpoint.get("step")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
