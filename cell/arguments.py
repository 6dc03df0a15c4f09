"""Argument types of the `cell` command line: every number and path is checked while parsing.

Each is an argparse `type=`: it turns the option's text into a value or raises
`argparse.ArgumentTypeError` with what was wrong and what is allowed, so a bad option
ends the command (exit 2, "cell X: error: argument --opt: ...") before any work starts.
Light imports only: `cell --help` builds every subcommand's parser.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

ArgumentType = Callable[[str], object]


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def _real(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def int_at_least(least: int) -> ArgumentType:
    """An integer >= `least`."""

    def parse(text: str) -> int:
        value = _integer(text)
        if value < least:
            raise argparse.ArgumentTypeError(f"must be an integer >= {least}, got {value}")
        return value

    parse.__name__ = f"integer >= {least}"
    return parse


positive_int = int_at_least(1)
non_negative_int = int_at_least(0)
seed = int_at_least(0)  # numpy's generators take non-negative seeds only


def finite_float(text: str) -> float:
    """Any finite number."""
    return _real(text)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _real(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {value:g}")
    return value


def float_in(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """A finite number in [low, high]."""

    def parse(text: str) -> float:
        value = _real(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be within {low:g}-{high:g}{unit}, got {value:g}")
        return value

    return parse


def grip_force(text: str) -> float:
    """A grip force [N] within the 2F-140's range."""
    from robots.robotiq_2f140 import GRIP_FORCE_RANGE  # only when the option is given: robots is heavy

    return float_in(*GRIP_FORCE_RANGE, unit=" N")(text)


def existing_file(text: str) -> str:
    """A path to a file that exists."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"file {text!r} does not exist")
    return text


def existing_dir(text: str) -> str:
    """A path to a folder that exists."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(
            f"{text!r} is a file, not a folder" if path.exists() else f"folder {text!r} does not exist"
        )
    return text


def output_file(*suffixes: str) -> ArgumentType:
    """A file path that can be written: not a folder, ending in one of `suffixes` (any if none)."""

    def parse(text: str) -> str:
        path = Path(text)
        if not text or path.is_dir() or text.endswith(("/", os.sep)):
            raise argparse.ArgumentTypeError(f"{text!r} is a folder; give a file name")
        if suffixes and path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"{text!r} must end in {' or '.join(suffixes)}")
        _check_writable_parent(path.parent, text)
        return text

    return parse


def output_dir(text: str) -> str:
    """A folder that exists or can be made."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    _check_writable_parent(path if path.is_dir() else path.parent, text)
    return text


def _check_writable_parent(folder: Path, text: str) -> None:
    """The nearest existing ancestor of `folder` must be a writable folder (the rest can be made)."""
    existing = folder if str(folder) else Path(".")
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise argparse.ArgumentTypeError(f"cannot write {text!r}: {str(existing)!r} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot write {text!r}: folder {str(existing)!r} is not writable")


RAY_THIS_MACHINE = ""  # `--ray` given without an address: `ray.init()` on this machine


def ray_address(text: str) -> str:
    """A Ray instance to join: auto, local, HOST:PORT (a head node) or ray://HOST:PORT (Ray Client);
    "" (the option without a value) for `ray.init()` on this machine."""
    if text in (RAY_THIS_MACHINE, "auto", "local"):
        return text
    host, _, port = text.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a Ray address; give auto, local, HOST:PORT or ray://HOST:PORT (or nothing: this machine)"
        )
    return text
