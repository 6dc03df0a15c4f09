"""`cell run`: the pick-lift routine on the real cell (plans and previews; moves only with --execute)."""

from __future__ import annotations

import argparse
import sys

from cell import arguments

HELP = "Run the pick-lift routine on the real cell from a cell TOML with a [hardware] table; moves only with --execute."

EXAMPLE_HARDWARE = """\
[hardware.arms.left]
kind = "ur_rtde"
host = "192.168.1.101"
[hardware.arms.right]
kind = "ur_rtde"
host = "192.168.1.102"
[hardware.grippers.left]
kind = "robotiq_socket"
host = "192.168.1.101"   # the URCap socket on the arm's controller, port 63352
[hardware.grippers.right]
kind = "robotiq_socket"
host = "192.168.1.102"
[hardware.cameras.kinect_left]
kind = "azure_kinect"
device_id = 0
sync = "master"
[hardware.cameras.kinect_right]
kind = "azure_kinect"      # or kind = "recorded" with folder = "captures/run_01" to replay
device_id = 1
sync = "subordinate"
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, type=arguments.existing_file, metavar="CELL.toml", help="cell file with a [hardware] table")
    parser.add_argument("--execute", action="store_true", help="really move the robot (default: plan and preview only)")
    parser.add_argument("--checkpoint", default=None, type=arguments.existing_file, metavar="PATH", help="model checkpoint (default: the shipped one)")
    parser.add_argument("--preview", default="cell_run_preview.html", type=arguments.output_file(".html"), metavar="OUT.html",
                        help="where to write the preview page (default: cell_run_preview.html)")
    parser.add_argument("--grip-force", type=arguments.grip_force, default=None, metavar="N",
                        help="grip force [N] (10-125; default: the plan's)")
    parser.add_argument("--attempts", type=arguments.positive_int, default=2, metavar="N",
                        help="grasps to try when one closes on nothing (default: 2)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    from cell.commands.dry_run import print_report, progress_bar
    from cell.errors import HardwareConfigError
    from cell.grasp_sources import ModelGraspSource, shoulder_positions
    from cell.hardware.bimanual_cell import BimanualCell
    from cell.interrupt import stop_on_interrupt
    from cell.pick_lift import PickLiftOptions, PickLiftRoutine
    from cell.preview import content_from_report, write_preview
    from cell.report import STAGES
    from robots import load_cell

    cell = load_cell(args.config)
    if not cell.config.hardware:
        raise HardwareConfigError(
            f"{args.config} has no [hardware] table: the real cell needs its devices, e.g.\n{EXAMPLE_HARDWARE}"
        )
    hardware = BimanualCell.from_hardware_table(cell.config.hardware, cell.config)
    source = ModelGraspSource(args.checkpoint, shoulders=shoulder_positions(cell.config))
    options = PickLiftOptions(execute=args.execute, grip_force=args.grip_force, attempts=args.attempts)
    routine_stages = STAGES if args.execute else STAGES[1:6]
    bar, on_stage = progress_bar(len(routine_stages))
    with hardware, stop_on_interrupt(hardware):
        try:
            report = PickLiftRoutine(hardware, cell, source, options, on_stage=on_stage).run()
        finally:
            bar.close()
    extra = {"config": args.config, "executed": args.execute}
    if report.artifacts.plan is not None or report.artifacts.cloud is not None:
        write_preview(args.preview, content_from_report(cell, report))
        extra["preview"] = args.preview
    print_report(report, args.json, extra)
    if not args.execute and report.outcome == "planned":
        print("nothing moved: check the preview, then run again with --execute", file=sys.stderr)
        return 0
    return 0 if report.success else 1
