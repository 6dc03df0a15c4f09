"""`cell grasp`: predict bimanual grasps for a point cloud file with BiGraspFormer."""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

import grasping
from cell import arguments
from cell.torch_device import check_device
from grasping.grasp import Grasp
from perception.cloud_file import read_cloud_file

HELP = "Predict ranked bimanual grasps for a point cloud (.ply/.pcd/.xyz/.npy, metres, any frame)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--cloud",
        required=True,
        type=arguments.existing_file,
        metavar="FILE",
        help="object point cloud in metres (.ply, .pcd, .xyz, .npy)",
    )
    parser.add_argument(
        "--top", type=arguments.positive_int, default=10, metavar="K", help="how many pairs to print (default: 10)"
    )
    parser.add_argument(
        "--checkpoint",
        default=None,
        type=arguments.existing_file,
        metavar="PATH",
        help="model checkpoint (default: the shipped one)",
    )
    parser.add_argument("--device", default="cpu", help="cpu or cuda")
    parser.add_argument(
        "--views",
        type=arguments.positive_int,
        default=1,
        metavar="V",
        help="pool the pairs of V yaw turns of the cloud (default: 1)",
    )
    parser.add_argument(
        "--threads", type=arguments.positive_int, default=None, help="torch CPU threads (default: torch's choice)"
    )
    parser.add_argument(
        "--viewpoint",
        action="append",
        nargs=3,
        type=arguments.finite_float,
        default=None,
        metavar=("X", "Y", "Z"),
        help="where a camera that saw the cloud stood, in its frame [m]; once per camera. The ranking then "
        "knows which fingers would lie where no camera saw (default: none known)",
    )
    parser.add_argument("--json", action="store_true", help="print the pairs as JSON")


def _grasp_json(grasp: Grasp) -> dict[str, Any]:
    return {"pose": grasp.pose.round(6).tolist(), "width": round(grasp.width, 6)}


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `cell --help` imports every command module, and these load torch.
    import torch

    check_device(args.device)  # an unknown device is named as such, not as an unreadable checkpoint
    if args.threads:
        torch.set_num_threads(args.threads)
    points = read_cloud_file(args.cloud)
    predictor = grasping.load_model(args.checkpoint, device=args.device, views=args.views)
    start = time.perf_counter()
    viewpoints = None if args.viewpoint is None else np.array(args.viewpoint, dtype=np.float64)
    pairs = predictor.predict(points, top_k=args.top, viewpoints=viewpoints)
    seconds = time.perf_counter() - start
    if args.json:
        print(
            json.dumps(
                {
                    "cloud": args.cloud,
                    "n_points": int(len(points)),
                    "inference_s": round(seconds, 4),
                    "pairs": [
                        {
                            "rank": i,
                            "quality": round(p.quality, 6),
                            "first": _grasp_json(p.first),
                            "second": _grasp_json(p.second),
                        }
                        for i, p in enumerate(pairs)
                    ],
                },
                indent=2,
            )
        )
        return 0
    print(f"{len(points)} points, {len(pairs)} pairs in {seconds * 1000:.0f} ms")
    print(f"{'rank':>4} {'quality':>7}  {'first xyz [m]':>24} {'w1 [m]':>6}  {'second xyz [m]':>24} {'w2 [m]':>6}")
    for i, p in enumerate(pairs):
        a, b = p.first.position, p.second.position
        print(
            f"{i:>4} {p.quality:7.3f}  {a[0]:7.3f} {a[1]:7.3f} {a[2]:7.3f}  {p.first.width:6.3f}  "
            f"{b[0]:7.3f} {b[1]:7.3f} {b[2]:7.3f}  {p.second.width:6.3f}"
        )
    return 0
