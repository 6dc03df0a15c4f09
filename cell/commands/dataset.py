"""`cell dataset`: generate (or resume) a training set of annotated objects."""

from __future__ import annotations

import argparse
import json
import sys

from cell import arguments

HELP = "Generate training data: objects on the table, two Kinect views, antipodal grasps, 2,001 DA2-scored pairs each."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", required=True, type=arguments.output_dir, metavar="DIR", help="output folder (resumes if it has files)"
    )
    parser.add_argument("--objects", type=arguments.positive_int, required=True, metavar="N", help="number of objects")
    parser.add_argument("--seed", type=arguments.seed, default=0, metavar="S", help="dataset seed (default 0)")
    parser.add_argument(
        "--mesh-dir",
        default=None,
        type=arguments.existing_dir,
        metavar="DIR",
        help="use these mesh files instead of procedural objects",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=arguments.positive_int, default=None, metavar="W", help="processes (default: all cores)"
    )
    where.add_argument(
        "--ray", nargs="?", const=arguments.RAY_THIS_MACHINE, default=None, type=arguments.ray_address, metavar="ADDRESS",
        help="one Ray task per object on the Ray cluster at ADDRESS (auto, HOST:PORT, ray://HOST:PORT; none: ray.init() "
        "on this machine); needs the ray extra",
    )  # fmt: skip
    parser.add_argument(
        "--grasps",
        type=arguments.int_at_least(2),
        default=512,
        metavar="K",
        help="single grasps per object (default 512)",
    )
    parser.add_argument(
        "--pairs",
        type=arguments.positive_int,
        default=2001,
        metavar="M",
        help="bimanual pairs per object (default 2001)",
    )
    parser.add_argument(
        "--points",
        type=arguments.positive_int,
        default=4096,
        metavar="N",
        help="cloud points per object (default 4096)",
    )
    parser.add_argument(
        "--dense-points",
        type=arguments.non_negative_int,
        default=2048,
        metavar="L",
        help="cloud points given dense labels (default 2048; 0: none)",
    )
    parser.add_argument(
        "--dense-partners",
        type=arguments.positive_int,
        default=16,
        metavar="P",
        help="scored partners per densely labelled point (default 16)",
    )
    parser.add_argument(
        "--friction", type=arguments.positive_float, default=0.5, help="pad friction coefficient (default 0.5)"
    )
    parser.add_argument("--no-noise", action="store_true", help="render depth without the Kinect noise model")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from sim_cell.dataset_generation import GenerationConfig, generate_dataset

    config = GenerationConfig(
        n_grasps=args.grasps,
        n_pairs=args.pairs,
        n_cloud_points=args.points,
        friction=args.friction,
        noise=not args.no_noise,
        dense_points=args.dense_points,
        dense_partners=args.dense_partners,
    )
    executor = None
    if args.ray is not None:
        from sim_cell.ray_generation import RayExecutor
        from sim_cell.ray_runtime import import_ray

        import_ray()  # a missing extra is reported before any work
        executor = RayExecutor(args.ray or None)
    summary = generate_dataset(
        args.out,
        args.objects,
        args.seed,
        mesh_dir=args.mesh_dir,
        workers=args.workers,
        config=config,
        progress=not args.json or sys.stderr.isatty(),
        executor=executor,
    )
    if args.json:
        print(json.dumps(asdict(summary), indent=1))
    else:
        print(
            f"{summary.out}: {summary.written} objects written, {summary.skipped} already there, "
            f"{len(summary.failed)} failed, {summary.seconds:.1f} s ({summary.seconds_per_object:.2f} s per object "
            f"in one process); splits {summary.splits}"
        )
        for line in summary.redone:
            print(f"  redone {line}", file=sys.stderr)
        for line in summary.failed:
            print(f"  failed {line}", file=sys.stderr)
    return 1 if summary.failed else 0
