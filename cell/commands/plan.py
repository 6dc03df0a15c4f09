"""`cell plan`: a cloud through the cell's own path (grasp source, deployability filter,
planner), the chosen pair, why others were rejected, and the timed plan to a file."""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

from cell import arguments
from cell.pick_lift_options import PickLiftOptions
from grasping.grasp import Grasp
from perception.cloud_file import read_cloud_file
from robots import load_cell

HELP = ("Plan a pick-lift for an object cloud (cell frame) exactly as `cell run` would: the network, "
        "its filters, the planner; optionally write the timed plan to a trajectory file.")  # fmt: skip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    top_k = PickLiftOptions().top_k
    parser.add_argument(
        "--cloud",
        required=True,
        type=arguments.existing_file,
        metavar="FILE",
        help="object cloud in the cell frame [m] (.ply, .pcd, .xyz, .npy)",
    )
    parser.add_argument(
        "--top",
        type=arguments.positive_int,
        default=top_k,
        metavar="K",
        help=f"how many ranked pairs the planner may try (default: {top_k}, as the routine)",
    )
    parser.add_argument(
        "--checkpoint",
        default=None,
        type=arguments.existing_file,
        metavar="PATH",
        help="model checkpoint (default: the shipped one)",
    )
    parser.add_argument(
        "--cell",
        default=None,
        type=arguments.existing_file,
        metavar="TOML",
        help="cell layout file (default: the shipped one)",
    )
    parser.add_argument(
        "--seed", type=arguments.seed, default=0, help="planner seed (default: 0; `cell dry-run --seed S` uses S)"
    )
    parser.add_argument("--planner", default="RRTConnect", help="OMPL planner for the transits (default: RRTConnect)")
    parser.add_argument(
        "--rate",
        type=arguments.positive_float,
        default=None,
        metavar="HZ",
        help="sample rate of the timed plan (default: the planner's, 125 Hz)",
    )
    parser.add_argument("--no-home", action="store_true", help="stop after the retreat (no transit back to the start)")
    parser.add_argument(
        "--trajectory",
        default=None,
        type=arguments.output_file(".json", ".csv"),
        metavar="FILE",
        help="write the timed plan to FILE: JSON, or CSV when FILE ends in .csv (format: README)",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _grasp_json(grasp: Grasp) -> dict[str, Any]:
    return {"pose": grasp.pose.round(6).tolist(), "width": round(float(grasp.width), 6)}


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `cell --help` imports every command module, and these load OMPL.
    from cell.grasp_sources import ModelGraspSource
    from cell.pick_lift import default_planner
    from planning import NoFeasiblePairError, PlannerOptions, count_by_code
    from planning.trajectory_file import write_trajectory

    points = read_cloud_file(args.cloud)
    cell = load_cell(args.cell)
    options = PlannerOptions(seed=args.seed, planner=args.planner, plan_home=not args.no_home)
    if args.rate is not None:
        options = dataclasses.replace(options, sample_rate=args.rate)
    # The routine's path (`PickLiftRoutine._predict`, `._plan`): the same source, filter and planner.
    source = ModelGraspSource(args.checkpoint, cell=cell.config, planner_options=options)
    t0 = time.perf_counter()
    candidates = source(points)
    inference_s = time.perf_counter() - t0
    head = {"n_pairs": len(candidates), "source": candidates.source, "inference_s": round(inference_s, 4)}
    try:
        if len(candidates) == 0:
            raise NoFeasiblePairError("the grasp source proposed no deployable pair for this cloud")
        plan = default_planner(options)(cell, candidates.top(args.top), points, cell.q_home)
    except NoFeasiblePairError as error:
        if args.json:
            print(json.dumps({"feasible": False, **head, "reason": str(error),
                              "rejections": count_by_code(error.rejections),
                              "rejected": [r.to_dict() for r in error.rejections]}, indent=2))  # fmt: skip
        else:
            print(f"no feasible pair among {len(candidates)} (inference {inference_s * 1000:.0f} ms): {error}")
            for rejection in error.rejections:
                print(f"  {rejection}")
        return 1
    if args.trajectory:
        write_trajectory(args.trajectory, plan, cell)
    if args.json:
        print(json.dumps({
            "feasible": True,
            **head,
            "pair_index": plan.pair_index,
            "origin": plan.origin,
            "quality": round(float(plan.pair.quality), 6),
            "assignment": plan.assignment,
            "left": _grasp_json(plan.grasp_for("left")),
            "right": _grasp_json(plan.grasp_for("right")),
            "duration_s": round(plan.duration, 4),
            "samples": len(plan.t),
            "segments": [{"name": s.name, "t0": round(s.t0, 4), "t1": round(s.t1, 4)} for s in plan.segments],
            "gripper_commands": [dataclasses.asdict(c) for c in plan.gripper_commands],
            "rejections": count_by_code(plan.rejected),
            "rejected": [r.to_dict() for r in plan.rejected],
            "timings_s": {k: round(v, 4) for k, v in plan.timings.items()},
            "trajectory": args.trajectory,
        }, indent=2))  # fmt: skip
        return 0
    print(f"{len(points)} points, {len(candidates)} pairs from {candidates.source} in {inference_s * 1000:.0f} ms")
    print(f"chosen: pair {plan.pair_index} (quality {plan.pair.quality:.3f}), "
          f"left takes {plan.assignment['left']}, right takes {plan.assignment['right']}")  # fmt: skip
    for arm in ("left", "right"):
        g = plan.grasp_for(arm)
        print(
            f"  {arm:5s} grasp at {g.position.round(3).tolist()} approach {g.approach.round(2).tolist()} width {g.width:.3f} m"
        )
    print(f"plan: {plan.duration:.2f} s, {len(plan.t)} samples")
    for s in plan.segments:
        print(f"  {s.name:17s} {s.t0:7.2f} -> {s.t1:7.2f} s")
    if plan.rejected:
        print(
            f"rejected ({len(plan.rejected)}): "
            + ", ".join(f"{k} {n}" for k, n in count_by_code(plan.rejected).items())
        )
        for rejection in plan.rejected:
            print(f"  {rejection}")
    if args.trajectory:
        print(f"trajectory: {args.trajectory}")
    print("timings: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in plan.timings.items()))
    return 0
