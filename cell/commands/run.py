"""`cell run`: the pick-lift routine on the real cell (plans and previews; moves only with --execute).

Every option is checked before anything is connected. Without --execute every device is
connected read-only (RTDE receive, gripper status): nothing is sent that could move
anything. With --execute the routine asks the operator (this module, the CLI layer, asks
on the terminal; --yes answers for them) before its first command and before each plan,
and only then opens the RTDE control sessions and activates the grippers. SIGINT, SIGTERM
and SIGHUP stop both arms on every way out of the process.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from cell import arguments
from cell.commands.dry_run import print_report, progress_bar
from cell.errors import HardwareConfigError
from cell.hardware.bimanual_cell import BimanualCell
from cell.interrupt import stop_on_signals
from cell.motion_request import MotionRequest
from cell.preview import content_from_artifacts, content_from_report, write_preview
from perception.calibration_check import CalibrationCheck
from perception.errors import PerceptionError
from perception.registration import register_object
from perception.table_edges import TableRectangle
from robots import load_cell
from robots.cell_model import CellModel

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
    parser.add_argument(
        "--config",
        required=True,
        type=arguments.existing_file,
        metavar="CELL.toml",
        help="cell file with a [hardware] table",
    )
    parser.add_argument("--execute", action="store_true", help="really move the robot (default: plan and preview only)")
    parser.add_argument(
        "--checkpoint",
        default=None,
        type=arguments.existing_file,
        metavar="PATH",
        help="model checkpoint (default: the shipped one)",
    )
    parser.add_argument(
        "--grasp-source",
        default="model",
        choices=("model", "analytic", "oracle"),
        help="model: BiGraspFormer (default); analytic: antipodal + DA2 quality from the cloud alone, "
        "no network (the fallback); oracle: simulation only, refused here",
    )
    parser.add_argument(
        "--preview",
        default="cell_run_preview.html",
        type=arguments.output_file(".html"),
        metavar="OUT.html",
        help="where to write the preview page (default: cell_run_preview.html)",
    )
    parser.add_argument(
        "--grip-force",
        type=arguments.grip_force,
        default=None,
        metavar="N",
        help="grip force [N] (10-125; default: the plan's)",
    )
    parser.add_argument(
        "--attempts",
        type=arguments.positive_int,
        default=2,
        metavar="N",
        help="grasps to try when one closes on nothing (default: 2)",
    )
    parser.add_argument(
        "--yes",
        action="store_true",
        help="with --execute: give the go-ahead for every motion without asking (print what moves)",
    )
    parser.add_argument(
        "--allow-recorded-camera",
        action="store_true",
        help="with --execute: accept a recorded camera with real arms (they move to where the object "
        "was when it was recorded)",
    )
    parser.add_argument(
        "--accept-drift",
        action="store_true",
        help="go on from a capture whose calibration check reports calibration_drift (default: stop, move nothing)",
    )
    parser.add_argument(
        "--trajectory",
        default=None,
        type=arguments.existing_file,
        metavar="FILE",
        help="run a plan saved by `cell plan --trajectory` (validated against this cell and the "
        "object as seen now) instead of planning one",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def check_cameras(hardware: BimanualCell, execute: bool, allow_recorded: bool) -> None:
    """Refuse to move real arms on a recorded capture unless explicitly allowed."""
    real_arms = sorted(side for side, arm in hardware.arms.items() if arm.config.kind != "sim")
    recorded = sorted(camera.name for camera in hardware.cameras if camera.config.kind == "recorded")
    if execute and real_arms and recorded and not allow_recorded:
        raise HardwareConfigError(
            f"camera(s) {recorded} replay a recorded capture, but the {' and '.join(real_arms)} arm(s) are real: "
            "with --execute they would reach for where the object was when it was recorded. Use live cameras, "
            "or pass --allow-recorded-camera if the object has not moved since"
        )


def operator_confirmation(args: argparse.Namespace, cell: CellModel, bar: tqdm) -> Callable[[MotionRequest], bool]:
    """The routine's confirm callback: show what will move (and write its preview), then ask."""

    def confirm(request: MotionRequest) -> bool:
        bar.clear()
        print(f"\nabout to command: {request.describe()}", file=sys.stderr)
        if request.artifacts is not None:
            write_preview(args.preview, content_from_artifacts(cell, request.artifacts))
            print(f"  preview of this motion: {args.preview}", file=sys.stderr)
        if args.yes:
            print("  go-ahead given by --yes", file=sys.stderr)
            return True
        if not sys.stdin.isatty():
            print("  no terminal to ask on: nothing is sent (pass --yes to give the go-ahead without asking)",
                  file=sys.stderr)  # fmt: skip
            return False
        try:
            answer = input("  go ahead? [y/N] ")
        except EOFError:
            return False
        return answer.strip().lower() in ("y", "yes")

    return confirm


def drift_before_motion(hardware: BimanualCell, cell: CellModel) -> CalibrationCheck | None:
    """One capture, registered and checked before anything moves: its `CalibrationCheck` when it
    reports drift, else None (a capture that does not register is left to the routine to report)."""

    ws = cell.config.workspace
    try:
        cloud = register_object(
            hardware.capture(),
            ws.min,
            ws.max,
            rng=np.random.default_rng(0),
            table=TableRectangle(*cell.config.table.size),
        )
    except PerceptionError:
        return None
    return cloud.calibration_check if cloud.calibration_drift else None


def _report_drift(check: CalibrationCheck, args: argparse.Namespace) -> int:
    # Imported here, not at the top: `cell --help` imports every command module, and these load OMPL.
    from cell.pick_lift import drift_reason

    report = {
        "success": False,
        "outcome": "failed",
        "failure_stage": "perceive",
        "fault": "calibration_drift",
        "failure_reason": drift_reason(check),
        "safe_state": "nothing moved",
        "config": args.config,
        "executed": False,
        "calibration_check": check.summary(),
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"failed at perceive: {report['failure_reason']}\nnothing moved")
    return 1


def run(args: argparse.Namespace) -> int:
    from cell.grasp_sources import ModelGraspSource, analytic_source_for, check_real_cell_source
    from cell.pick_lift import PickLiftOptions, PickLiftRoutine
    from cell.report import STAGES
    from cell.saved_plan import saved_plan_planner, saved_plan_source
    from planning.planner_options import PlannerOptions
    from planning.trajectory_file import read_trajectory

    # Every option first (the paths and numbers while parsing, `cell.arguments`): nothing
    # is connected, or run, on a command line that is wrong.
    options = PickLiftOptions(
        execute=args.execute, grip_force=args.grip_force, attempts=args.attempts, accept_drift=args.accept_drift
    )
    check_real_cell_source(args.grasp_source)  # before anything connects
    cell = load_cell(args.config)
    if not cell.config.hardware:
        raise HardwareConfigError(
            f"{args.config} has no [hardware] table: the real cell needs its devices, e.g.\n{EXAMPLE_HARDWARE}"
        )
    hardware = BimanualCell.from_hardware_table(cell.config.hardware, cell.config)
    check_cameras(hardware, args.execute, args.allow_recorded_camera)
    extra = {"config": args.config, "executed": args.execute}
    planner = None  # planning.plan_pick_lift with PlannerOptions()
    if args.trajectory:
        saved = read_trajectory(args.trajectory)
        source, planner = saved_plan_source(saved), saved_plan_planner(saved)
        extra["trajectory"] = {
            "file": args.trajectory,
            "planned_for": saved.cell.path,
            "same_cell": saved.same_cell(cell),
        }
    elif args.grasp_source == "analytic":
        source = analytic_source_for(cell.config, planner_options=PlannerOptions())
    else:
        source = ModelGraspSource(args.checkpoint, cell=cell.config, planner_options=PlannerOptions())
    routine_stages = STAGES if args.execute else STAGES[1:6]
    bar, on_stage = progress_bar(len(routine_stages))
    confirm = operator_confirmation(args, cell, bar) if args.execute else None
    routine = PickLiftRoutine(hardware, cell, source, options, planner=planner, on_stage=on_stage, confirm=confirm)
    with stop_on_signals(hardware.stop):
        try:
            hardware.connect(read_only=True)  # commands are enabled by the routine after the go-ahead
            drift = None if args.accept_drift or not args.execute else drift_before_motion(hardware, cell)
            if drift is not None:  # before homing: nothing moves on a drifted calibration
                return _report_drift(drift, args)
            report = routine.run()
        finally:
            bar.close()
            hardware.disconnect()  # stops both arms first
    if report.artifacts.plan is not None or report.artifacts.cloud is not None:
        write_preview(args.preview, content_from_report(cell, report))
        extra["preview"] = args.preview
    print_report(report, args.json, extra)
    if not args.execute and report.outcome == "planned":
        print("nothing moved: check the preview, then run again with --execute", file=sys.stderr)
        return 0
    return 0 if report.success else 1
