"""`cell plan`: BiGraspFormer pairs for a cloud, then the first feasible pick-lift plan."""

from __future__ import annotations

import argparse
import json

from cell import arguments

HELP = "Predict bimanual grasps for an object cloud (world frame) and plan the first feasible pick-lift."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cloud", required=True, type=arguments.existing_file, metavar="FILE", help="object cloud in the cell frame [m] (.ply, .pcd, .xyz, .npy)")
    parser.add_argument("--top", type=arguments.positive_int, default=50, metavar="K", help="how many ranked pairs the planner may try (default: 50)")
    parser.add_argument("--checkpoint", default=None, type=arguments.existing_file, metavar="PATH", help="model checkpoint (default: the shipped one)")
    parser.add_argument("--cell", default=None, type=arguments.existing_file, metavar="TOML", help="cell layout file (default: the shipped one)")
    parser.add_argument("--seed", type=arguments.seed, default=0, help="planner seed (default: 0)")
    parser.add_argument("--planner", default="RRTConnect", help="OMPL planner for the transits (default: RRTConnect)")
    parser.add_argument("--no-home", action="store_true", help="stop after the retreat (no transit back to the start)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _grasp_json(grasp) -> dict:
    return {"pose": grasp.pose.round(6).tolist(), "width": round(float(grasp.width), 6)}


def run(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    import grasping
    import robots
    from perception.cloud_file import read_cloud_file
    from planning import NoFeasiblePairError, PlannerOptions, plan_pick_lift

    if args.top < 1:
        from planning.errors import PlanningError

        raise PlanningError(f"--top must be a positive number of pairs, got {args.top}")
    points = read_cloud_file(args.cloud)
    cell = robots.load_cell(args.cell)
    q_start = np.concatenate([cell.config.arm("left").home, cell.config.arm("right").home])
    predictor = grasping.load_model(args.checkpoint)
    t0 = time.perf_counter()
    pairs = predictor.predict(points, top_k=args.top)
    inference_s = time.perf_counter() - t0
    options = PlannerOptions(seed=args.seed, planner=args.planner, plan_home=not args.no_home)
    try:
        plan = plan_pick_lift(cell, pairs, points, q_start, options)
    except NoFeasiblePairError as error:
        if args.json:
            print(json.dumps({"feasible": False, "n_pairs": len(pairs), "inference_s": round(inference_s, 4),
                              "rejected": error.reasons}, indent=2))
        else:
            print(f"no feasible pair among {len(pairs)} (inference {inference_s * 1000:.0f} ms):")
            for reason in error.reasons:
                print(f"  {reason}")
        return 1
    timings = {k: round(v, 4) for k, v in plan.timings.items()}
    if args.json:
        print(json.dumps({
            "feasible": True,
            "n_pairs": len(pairs),
            "inference_s": round(inference_s, 4),
            "pair_index": plan.pair_index,
            "quality": round(float(plan.pair.quality), 6),
            "assignment": plan.assignment,
            "left": _grasp_json(plan.grasp_for("left")),
            "right": _grasp_json(plan.grasp_for("right")),
            "duration_s": round(plan.duration, 4),
            "segments": [{"name": s.name, "t0": round(s.t0, 4), "t1": round(s.t1, 4)} for s in plan.segments],
            "gripper_commands": [c.__dict__ for c in plan.gripper_commands],
            "rejected": plan.rejected,
            "timings_s": timings,
        }, indent=2))
        return 0
    print(f"{len(points)} points, {len(pairs)} pairs in {inference_s * 1000:.0f} ms")
    print(f"chosen: pair {plan.pair_index} (quality {plan.pair.quality:.3f}), "
          f"left takes {plan.assignment['left']}, right takes {plan.assignment['right']}")
    for arm in ("left", "right"):
        g = plan.grasp_for(arm)
        print(f"  {arm:5s} grasp at {np.round(g.position, 3).tolist()} approach {np.round(g.approach, 2).tolist()} width {g.width:.3f} m")
    print(f"plan: {plan.duration:.2f} s, {len(plan.t)} samples")
    for s in plan.segments:
        print(f"  {s.name:17s} {s.t0:7.2f} -> {s.t1:7.2f} s")
    if plan.rejected:
        print(f"rejected ({len(plan.rejected)}):")
        for reason in plan.rejected:
            print(f"  {reason}")
    print("timings: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in plan.timings.items()))
    return 0
