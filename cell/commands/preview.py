"""`cell preview`: a meshcat page of what the cell is about to do, planned in the simulated cell."""

from __future__ import annotations

import argparse
import json
import sys
import threading

from cell import arguments
from cell.commands.dry_run import progress_bar
from cell.dry_run import DEFAULT_OBJECT, DryRunSetup, dry_run
from cell.interrupt import stop_on_signals
from cell.preview import PreviewContent, build_scene, content_from_report, meshcat_visualizer, write_preview

HELP = "Plan a pick-lift in the simulated cell and write (or --serve) the meshcat preview: cell, cloud, pairs, motion."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--object",
        default=DEFAULT_OBJECT,
        metavar="FAMILY|MESH",
        help=f"object family or a mesh file (default: {DEFAULT_OBJECT})",
    )
    parser.add_argument("--seed", type=arguments.seed, default=0, help="object instance and pose (default: 0)")
    parser.add_argument(
        "--grasp-source",
        default="auto",
        choices=("auto", "model", "analytic", "oracle"),
        help="where the pairs come from (default: the model if its checkpoint exists)",
    )
    parser.add_argument(
        "--checkpoint",
        default=None,
        type=arguments.existing_file,
        metavar="PATH",
        help="model checkpoint (default: the shipped one)",
    )
    parser.add_argument(
        "--top", type=arguments.positive_int, default=10, metavar="N", help="pairs to draw (default: 10)"
    )
    parser.add_argument(
        "--out",
        default="preview.html",
        type=arguments.output_file(".html"),
        metavar="OUT.html",
        help="page to write (default: preview.html)",
    )
    parser.add_argument("--serve", action="store_true", help="also show it live in the meshcat server until Ctrl-C")
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        metavar="ADDRESS",
        help="with --serve: the address the live page is served on (default: 127.0.0.1, this "
        "machine only; 0.0.0.0 serves every network the machine is on)",
    )
    parser.add_argument("--json", action="store_true", help="print what was drawn as JSON")


def serve(content: PreviewContent, host: str = "127.0.0.1") -> None:
    """Show `content` on a live meshcat server, its page on `host`, until Ctrl-C, SIGTERM or SIGHUP;
    the server is stopped on every way out."""

    try:
        with stop_on_signals(), meshcat_visualizer(host) as vis:
            build_scene(vis, content)
            print(f"meshcat: {vis.url()}  (Ctrl-C to stop)", file=sys.stderr, flush=True)
            threading.Event().wait()  # until a stop signal raises out of it
    except KeyboardInterrupt:
        pass


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `cell --help` imports every command module, and these load OMPL.
    from cell.pick_lift import PickLiftOptions
    from cell.report import STAGES

    setup = DryRunSetup(
        object=args.object,
        seed=args.seed,
        grasp_source=args.grasp_source,
        checkpoint=args.checkpoint,
        options=PickLiftOptions(execute=False),
    )
    bar, on_stage = progress_bar(len(STAGES[1:6]))
    try:
        report, scene = dry_run(setup, on_stage=on_stage)
    finally:
        bar.close()
    content = content_from_report(scene.cell, report, scene.obj.mesh_in_world(scene.T_world_object), args.top)
    counts = write_preview(args.out, content)
    result = {"object": scene.obj.name, "out": args.out, "planned": report.outcome == "planned", **counts}
    if report.outcome != "planned":
        result["failure"] = report.summary()
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"wrote {args.out}: {counts['points']} cloud points, {counts['pairs']} pairs, {counts['frames']} animation frames"
        )
        if report.outcome != "planned":
            print(f"no motion to show: {report.summary()}")
    if args.serve:
        serve(content, args.host)
    return 0
