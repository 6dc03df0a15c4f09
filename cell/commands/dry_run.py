"""`cell dry-run`: the pick-lift routine in the simulated cell, physics deciding success."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from cell import arguments
from cell.dry_run import DEFAULT_OBJECT, SIM_FAULTS, DryRunSetup, dry_run, resolved_source_name
from cell.preview import MotionTrack, content_from_report, write_preview

if TYPE_CHECKING:  # types only: these modules load OMPL, torch or MuJoCo, which run() imports when it needs them
    from cell.report import Report


HELP = "Run the pick-lift routine in the simulated cell (MuJoCo); physics decides whether the object is lifted."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--object",
        default=DEFAULT_OBJECT,
        metavar="FAMILY|MESH",
        help=f"object family or a mesh file (default: {DEFAULT_OBJECT})",
    )
    parser.add_argument(
        "--seed", type=arguments.seed, default=0, help="object instance, pose, sensor noise (default: 0)"
    )
    parser.add_argument(
        "--grasp-source",
        default="auto",
        choices=("auto", "model", "analytic", "oracle"),
        help="model: BiGraspFormer; analytic: antipodal + DA2 quality from the cloud alone (the "
        "real cell's network-free fallback); oracle: the same on the simulator's true mesh and "
        "com (simulation only); auto: the model if its checkpoint exists, else analytic (default)",
    )
    parser.add_argument(
        "--checkpoint",
        default=None,
        type=arguments.existing_file,
        metavar="PATH",
        help="model checkpoint (default: the shipped one)",
    )
    parser.add_argument("--inject", default=None, choices=SIM_FAULTS, help="inject a fault to see it caught")
    parser.add_argument("--no-noise", action="store_true", help="noise-free simulated depth cameras")
    parser.add_argument(
        "--attempts",
        type=arguments.positive_int,
        default=2,
        metavar="N",
        help="grasps to try when one closes on nothing (default: 2)",
    )
    parser.add_argument(
        "--preview",
        default=None,
        type=arguments.output_file(".html"),
        metavar="OUT.html",
        help="also write the meshcat preview page",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def progress_bar(total_stages: int) -> tuple[tqdm, Callable[[str], None]]:
    """A tqdm bar over the routine's stages (stderr) and the `on_stage` callback that advances it."""
    bar = tqdm(total=total_stages, desc="pick-lift", unit="stage", file=sys.stderr, leave=False)

    def on_stage(stage: str) -> None:
        bar.set_postfix_str(stage)
        bar.update(1)

    return bar, on_stage


def print_report(report: Report, as_json: bool, extra: dict[str, Any] | None = None) -> None:
    if as_json:
        print(json.dumps({**(extra or {}), **report.to_dict()}, indent=2))
        return
    for key, value in (extra or {}).items():
        print(f"{key}: {value}")
    print(report.summary())
    for stage in report.stages:
        mark = "ok " if stage.ok else "FAIL"
        robot = f"  (robot {stage.robot_time:5.2f} s)" if stage.robot_time is not None else ""
        print(f"  {mark} {stage.name:<12} {stage.wall_time:7.2f} s{robot}  {stage.detail}")
    for event in report.events:
        print(f"  event: {event}")


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `cell --help` imports every command module, and these load OMPL.
    from cell.pick_lift import PickLiftOptions
    from cell.report import STAGES

    setup = DryRunSetup(
        object=args.object,
        seed=args.seed,
        grasp_source=args.grasp_source,
        checkpoint=args.checkpoint,
        fault=args.inject,
        camera_noise=not args.no_noise,
        options=PickLiftOptions(attempts=args.attempts, seed=args.seed),
    )
    bar, on_stage = progress_bar(len(STAGES))
    try:
        report, scene = dry_run(setup, on_stage=on_stage)
    finally:
        bar.close()
    extra = {"object": scene.obj.name, "seed": args.seed, "grasp_source": resolved_source_name(setup)}
    if args.preview:
        track = MotionTrack.from_samples(scene.world.track)  # what physics did, object included
        write_preview(args.preview, content_from_report(scene.cell, report, scene.obj.mesh, track=track))
        extra["preview"] = args.preview
    print_report(report, args.json, extra)
    return 0 if report.success else 1
