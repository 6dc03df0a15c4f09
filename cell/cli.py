"""The `cell` command line.

Each subcommand lives in `cell/commands/<name>.py` and defines `HELP` (one line),
`add_arguments(parser)` and `run(args) -> int`. Modules keep their heavy imports inside
`run`, so `cell --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from cell.blas_threads import hold_blas_to_one_thread

COMMANDS: tuple[str, ...] = (
    "info",
    "calibrate",
    "dataset",
    "train",
    "grasp",
    "perceive",
    "plan",
    "eval",
    "dry_run",
    "run",
    "preview",
)


def _command_name(module_name: str) -> str:
    return module_name.replace("_", "-")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cell", description="BiGrasp Cell: dual-arm pick-lift of large objects.")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module_name in COMMANDS:
        try:
            module = importlib.import_module(f"cell.commands.{module_name}")
        except ModuleNotFoundError as error:
            if error.name != f"cell.commands.{module_name}":
                raise
            continue  # not built yet
        help_text = module.HELP.replace("%", "%%")  # argparse formats help strings with %
        sub = subparsers.add_parser(_command_name(module_name), help=help_text, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(handler=module.run)
    return parser


def _error_roots() -> tuple[type[BaseException], ...]:
    # Imported when a command has run: each error module loads its package (planning: OMPL,
    # Open3D), and `cell --help` must stay fast.
    from cell.errors import CellError
    from grasping.errors import GraspingError
    from perception.errors import PerceptionError
    from robots.errors import RobotsError

    roots: list[type[BaseException]] = [CellError, GraspingError, PerceptionError, RobotsError]
    for module, name in (("planning.errors", "PlanningError"), ("sim_cell.errors", "SimCellError")):
        try:
            roots.append(getattr(importlib.import_module(module), name))
        except (ImportError, AttributeError):
            pass
    return tuple(roots)


def main(argv: list[str] | None = None) -> int:
    hold_blas_to_one_thread()  # before the commands load numpy
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit:  # argparse's usage error (2) or --help (0), already printed
        code = exit.code if isinstance(exit.code, int) else 2
        if argv is None:
            raise
        return code
    try:
        code = int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("cell: interrupted", file=sys.stderr)
        code = 130
    except _error_roots() as error:
        print(f"cell {args.command}: error: {error}", file=sys.stderr)
        code = 2
    if argv is None:
        # Leave without interpreter teardown: OMPL's nanobind bindings print
        # "nanobind: leaked ..." at shutdown, which is noise to a user.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    main()
