"""Ray, an optional extra, imported only when a command is asked to use it (`--ray`).

`ray_session(address)` joins a Ray instance for the length of a block: the cluster at
`address` ("auto", "HOST:PORT" of a head node, "ray://HOST:10001" for Ray Client), or,
with None, `ray.init()` on this machine (it joins the instance `ray start` left running
here, if any, and starts one otherwise). An instance this process has already joined
(a benchmark's or a test's, with its own CPU count) is used as it is and left running.
Every node must run this project's code at the same version as the driver.

`map_unordered(ray, function, tasks)` runs `function(task)` as one Ray task per task and
yields each outcome as it finishes: the one scheduler of `cell dataset --ray` and `cell
eval --ray`.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import Any, NamedTuple

from sim_cell.errors import SimCellError

MAX_RETRIES = 3  # runs of a task after the first whose worker process or node died
IN_FLIGHT_PER_CPU = 2  # tasks submitted ahead per cluster CPU: results do not pile up in the object store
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


class TaskOutcome(NamedTuple):
    """What became of one task: its output, or why it has none (retries used up, cancelled)."""

    task: Any
    output: Any
    error: str  # '' when it ran


def map_unordered(
    ray: ModuleType, function: Callable[[Any], Any], tasks: Iterable[Any], max_retries: int = MAX_RETRIES
) -> Iterator[TaskOutcome]:
    """`function(task)` for every task, one Ray task each (1 CPU), outcomes in the order they finish.

    A task whose worker dies is run again up to `max_retries` times, then given up with
    its error. An exception raised by `function` is not retried: it is raised here, an
    instance of its own class, as a local call would raise it. `function` may be any
    picklable callable (a `functools.partial`, an object with `__call__`).
    """
    remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_call)
    function_ref = ray.put(function)  # sent to the object store once, not with every task
    window = IN_FLIGHT_PER_CPU * max(1, int(ray.cluster_resources().get("CPU", 1)))
    queue = iter(tasks)
    in_flight: dict = {}  # ObjectRef -> task
    while True:
        for task in itertools.islice(queue, window - len(in_flight)):
            in_flight[remote.remote(function_ref, task)] = task
        if not in_flight:
            return
        [ref], _ = ray.wait(list(in_flight), num_returns=1)
        task = in_flight.pop(ref)
        try:
            output = ray.get(ref)
        except ray.exceptions.RayTaskError as error:  # `function` raised: raise it here, as a local run would
            raise (error.cause if isinstance(error.cause, Exception) else error) from None
        except ray.exceptions.RayError as error:  # the task was lost: its worker or node died, or it was cancelled
            lines = str(error).strip().splitlines()
            yield TaskOutcome(
                task, None, f"{type(error).__name__} after {max_retries} retries: {lines[0] if lines else ''}"
            )
            continue
        yield TaskOutcome(task, output, "")


def _call(function: Callable[[Any], Any], task: Any) -> Any:
    return function(task)  # a plain function for ray.remote, whatever callable `function` is
