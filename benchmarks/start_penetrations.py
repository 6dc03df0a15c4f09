"""Where the cell's grippers start inside the object, and whether the cameras saw that material.

For each object of `--objects N --seed S` (made, placed and observed as `cell eval` makes,
places and observes them), the grasp source the cell deploys (`bigraspformer_cell`)
proposes its pairs. Its best `--top` pairs are placed in the trial scene as a trial places
them (nothing is simulated), and every gripper geom that starts deeper than the trial's
tolerance inside the object is counted (`TrialSimulator.start_penetrations`). Each is also
checked against a denser cloud of the same cameras (`--dense-points`): does it hold a point
of it, grown by `--grow`? A geom that holds none sits in material no camera saw, so no
check of the observed cloud can refuse it. The figures of grasping/checkpoints/TRAINING.md,
sixteenth session, come from seeds 7 and 8.

    .venv/bin/python benchmarks/start_penetrations.py [--objects 36] [--seed 7] [--top 5]
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from cell.evaluation import (
    EVAL_PARAMS,
    EvalSettings,
    MethodContext,
    build_methods,
    object_seed,
    observe,
    resolve_objects,
)
from robots.cell_config import load_cell_config
from sim_cell.grasp_trial import StartPenetration, TrialSimulator, trial_model_xml


def holds_a_point(hit: StartPenetration, points: np.ndarray, grow: float) -> bool:
    """Whether the geom's box, grown by `grow` [m] on every side, holds one of `points` (N, 3) [m, world]."""
    local = (points - hit.T_world_box[:3, 3]) @ hit.T_world_box[:3, :3]
    return bool(np.all(np.abs(local) <= hit.half_extents + grow, axis=1).any())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="36", help="as `cell eval --objects`")
    parser.add_argument("--seed", type=int, default=7, help="as `cell eval --seed` (7 and 8: the tuning seeds)")
    parser.add_argument("--top", type=int, default=5, help="best pairs placed per object (5: the top 1 %% of 512)")
    parser.add_argument("--dense-points", type=int, default=16384, help="points of the denser cloud")
    parser.add_argument("--grow", type=float, default=0.003, help="[m] each geom's box grown by this")
    parser.add_argument("--checkpoint", default=None)
    args = parser.parse_args()

    cell_config = load_cell_config()
    settings = EvalSettings(seed=args.seed)
    (method,) = build_methods(["bigraspformer_cell"], args.checkpoint)
    pairs, inside = 0, 0
    geoms: Counter[str] = Counter()
    seen: Counter[str] = Counter()
    for factory in resolve_objects(args.objects, args.seed):
        obj = factory()
        label = str(getattr(factory, "label", ""))
        seed = object_seed(label, args.seed)
        cloud = observe(obj, seed, cell_config, settings.cloud_points)
        context = MethodContext(cloud.normals, settings.n_pairs, settings.n_single, seed, cell=cell_config)
        candidates = method.propose(cloud.points, context).top(args.top)
        if len(candidates) == 0:
            print(f"{label}: no pair")
            continue
        dense = observe(obj, seed, cell_config, args.dense_points).points
        simulator = TrialSimulator(trial_model_xml(obj, cloud.T_world_object, "normal", EVAL_PARAMS), EVAL_PARAMS)
        starting = 0
        for k in range(len(candidates)):
            hits = simulator.start_penetrations(candidates.poses[k], candidates.widths[k])
            starting += bool(hits)
            for hit in hits:
                geoms[hit.geom] += 1
                seen[hit.geom] += holds_a_point(hit, dense, args.grow)
        pairs, inside = pairs + len(candidates), inside + starting
        print(f"{label}: {starting} of {len(candidates)} pairs start with a gripper in the object")

    print(f"\n{inside} of {pairs} pairs start with a gripper in the object")
    print(
        f"| geom | starts inside | holds a point of the {args.dense_points}-point cloud (grown {args.grow * 1e3:g} mm) |"
    )
    print("|---|---:|---:|")
    for name, count in geoms.most_common():
        print(f"| {name} | {count} | {seen[name]} |")
    total = sum(geoms.values())
    if total:
        print(
            f"unseen by the cameras: {total - sum(seen.values())} of {total} ({100 * (1 - sum(seen.values()) / total):.0f} %)"
        )


if __name__ == "__main__":
    main()
