"""`cell grasp`: predict bimanual grasps for a point cloud file with BiGraspFormer."""

from __future__ import annotations

import argparse
import json

HELP = "Predict ranked bimanual grasps for a point cloud (.ply/.pcd/.xyz/.npy, metres, any frame)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cloud", required=True, metavar="FILE", help="object point cloud in metres (.ply, .pcd, .xyz, .npy)")
    parser.add_argument("--top", type=int, default=10, metavar="K", help="how many pairs to print (default: 10)")
    parser.add_argument("--checkpoint", default=None, metavar="PATH", help="model checkpoint (default: the shipped one)")
    parser.add_argument("--device", default="cpu", help="cpu or cuda")
    parser.add_argument("--views", type=int, default=1, metavar="V", help="pool the pairs of V yaw turns of the cloud (default: 1)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--json", action="store_true", help="print the pairs as JSON")


def read_cloud(path: str):
    """(N, 3) float64 points from a point-cloud file; `InvalidCloudError` if unreadable."""
    from pathlib import Path

    import numpy as np

    from grasping.errors import InvalidCloudError

    file = Path(path)
    if not file.is_file():
        raise InvalidCloudError(f"point cloud file {path!r} does not exist")
    if file.suffix.lower() == ".npy":
        return np.load(file)
    if file.suffix.lower() not in (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts"):
        raise InvalidCloudError(f"cannot read {path!r}: supported formats are .ply, .pcd, .xyz, .xyzn, .xyzrgb, .pts, .npy")
    import open3d as o3d

    cloud = o3d.io.read_point_cloud(str(file))
    return np.asarray(cloud.points, dtype=np.float64)


def _grasp_json(grasp) -> dict:
    return {"pose": grasp.pose.round(6).tolist(), "width": round(grasp.width, 6)}


def run(args: argparse.Namespace) -> int:
    import time

    import torch

    import grasping

    if args.threads:
        torch.set_num_threads(args.threads)
    points = read_cloud(args.cloud)
    predictor = grasping.load_model(args.checkpoint, device=args.device, views=args.views)
    start = time.perf_counter()
    pairs = predictor.predict(points, top_k=args.top)
    seconds = time.perf_counter() - start
    if args.json:
        print(
            json.dumps(
                {
                    "cloud": args.cloud,
                    "n_points": int(len(points)),
                    "inference_s": round(seconds, 4),
                    "pairs": [
                        {"rank": i, "quality": round(p.quality, 6), "first": _grasp_json(p.first), "second": _grasp_json(p.second)}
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
