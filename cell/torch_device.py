"""The `--device` of the commands that run the network: checked before anything is loaded."""

from __future__ import annotations

from cell.errors import RoutineError


def available_devices() -> list[str]:
    """The torch devices this machine can run on: "cpu", then "cuda" and "cuda:<i>" per GPU."""
    import torch  # torch loads only when a device is asked for: `cell --help` stays fast

    devices = ["cpu"]
    if torch.cuda.is_available():
        devices += ["cuda", *(f"cuda:{i}" for i in range(torch.cuda.device_count()))]
    return devices


def check_device(name: str) -> str:
    """`name` if it is a torch device this machine has, else `RoutineError` listing the ones it has."""
    import torch

    available = available_devices()
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError, ValueError):
        raise RoutineError(f"--device {name!r} is not a torch device. Available here: {available}") from None
    usable = device.type == "cpu" or (
        device.type == "cuda" and "cuda" in available and (device.index is None or f"cuda:{device.index}" in available)
    )
    if not usable:
        raise RoutineError(f"--device {name!r} is not available on this machine. Available here: {available}")
    return name
