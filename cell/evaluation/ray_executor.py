"""`cell eval --ray`: one Ray task per object (all its methods and conditions), on this machine or a cluster.

Each task runs the local run's unit function (`run.UnitRunner`, which travels to the
workers once, with the method adapters and the loaded network) on one object: it
builds and observes the object once, every method proposes from that cloud (sharing
their sampling as locally) and the trials run in the worker's own process; the task
returns the records, which the driver appends to the `--out` JSONL file as they arrive,
so the records are the local run's (all but `seconds`, the measured proposal time) and
the file resumes as a local one. A task whose worker or node dies is run again
(`sim_cell.ray_runtime.map_unordered`); one given up leaves its object's records
missing, and a rerun computes only those."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from cell.evaluation.run import EvalUnit, UnitOutput
from sim_cell.ray_runtime import MAX_RETRIES, TaskOutcome, map_unordered, ray_session


@dataclass(frozen=True)
class RayEvalExecutor:
    """Evaluation units as Ray tasks (a `run.EvalExecutor`).

    address: the Ray instance (`sim_cell.ray_runtime.ray_session`; None: this machine).
    """

    address: str | None = None
    max_retries: int = MAX_RETRIES

    def __call__(self, units: Sequence[EvalUnit], run_unit: Callable[[EvalUnit], UnitOutput]) -> Iterator[TaskOutcome]:
        if not units:
            return
        with ray_session(self.address) as ray:
            yield from map_unordered(ray, run_unit, units, self.max_retries)
