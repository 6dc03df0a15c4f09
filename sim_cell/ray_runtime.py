"""Ray, an optional extra, imported only when a command is asked to use it (`--ray`).

`ray_session(address)` joins a Ray instance for the length of a block: the cluster at
`address` ("auto", "HOST:PORT" of a head node, "ray://HOST:10001" for Ray Client), or,
with None, `ray.init()` on this machine (it joins the instance `ray start` left running
here, if any, and starts one otherwise). An instance this process has already joined
(a benchmark's or a test's, with its own CPU count) is used as it is and left running.
Every node must run this project's code at the same version as the driver.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from types import ModuleType
from typing import Iterator

from sim_cell.errors import SimCellError

RAY_EXTRA = "pip install 'bigrasp-cell[ray]' (in a checkout: pip install '.[ray]')"


class RayUnavailableError(SimCellError):
    """Ray is not installed, or the Ray instance at the given address cannot be joined."""


def import_ray() -> ModuleType:
    """The `ray` module, or `RayUnavailableError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise RayUnavailableError(f"--ray needs Ray, an optional extra: {RAY_EXTRA}") from None
    return ray


@contextmanager
def ray_session(address: str | None = None) -> Iterator[ModuleType]:
    """`ray`, joined to the instance at `address` (module doc) inside the block."""
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    try:
        ray.init(address=address, logging_level=logging.WARNING)
    except (ConnectionError, RuntimeError, ValueError) as error:
        where = f"at {address!r}" if address else "on this machine"
        raise RayUnavailableError(f"cannot join a Ray instance {where}: {error}") from None
    try:
        yield ray
    finally:
        ray.shutdown()
