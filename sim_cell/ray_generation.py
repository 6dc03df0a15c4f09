"""`cell dataset --ray`: one Ray task per object, on this machine or on a cluster.

A task runs the local pool's per-object function (`run_generation_task`) with a scratch
folder of its node as the output folder, and returns the result and the file's bytes; the driver writes those bytes into the dataset folder under a temporary name and
renames them into place, as `write_object_file` does. So the worker nodes need no access
to the dataset folder, and each file is byte for byte the one a local run writes (the
same writer; h5py records no timestamps). The mesh file an object needs travels with its
task (under its own name, so the object's name and source are the local run's).

Crashes: a task whose worker process or node dies is run again by Ray, up to
`max_retries` times, then reported as failed (the run goes on; a rerun redoes it). The
driver writes each file as its result arrives, so a crash of the driver loses only the
objects in flight: the same command again resumes (`generate_dataset`), never redoing a
finished object. Scheduling: `sim_cell.ray_runtime.map_unordered`.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from sim_cell.dataset_generation import GenerationTask, ObjectResult, object_file_name, run_generation_task
from sim_cell.ray_runtime import MAX_RETRIES, map_unordered, ray_session


class ShippedTask(NamedTuple):
    """What a Ray task receives: the object's task and, for a mesh object, its mesh file (name, bytes)."""

    task: GenerationTask
    mesh: tuple[str, bytes] | None


TaskOutput = tuple[ObjectResult, bytes | None]  # the result and the file (None if it failed)
RunTask = Callable[[ShippedTask], TaskOutput]  # what a task runs on its worker


def generate_in_scratch(shipped: ShippedTask) -> TaskOutput:
    """On a worker: make the object's file in a scratch folder; its result and bytes."""
    task, mesh = shipped
    with tempfile.TemporaryDirectory(prefix="bigrasp-object-") as scratch:
        folder = Path(scratch)
        mesh_paths = None
        if task.mesh_paths:
            # Only the object's own mesh is sent; the list keeps every name so that the index picks it.
            mesh_paths = [folder / path.name for path in task.mesh_paths]
            name, content = mesh
            (folder / name).write_bytes(content)
        result = run_generation_task(task._replace(out=scratch, mesh_paths=mesh_paths))
        if result.error:  # worded as the local run words it: the driver's paths
            driver_folder = task.mesh_paths[0].parent if task.mesh_paths else Path(task.out)
            return result._replace(error=result.error.replace(scratch, str(driver_folder))), None
        return result, (folder / result.file).read_bytes()


@dataclass(frozen=True)
class RayExecutor:
    """Dataset objects as Ray tasks (an `ObjectExecutor`; module doc).

    address: the Ray instance (`sim_cell.ray_runtime.ray_session`; None: this machine).
    run_task: what a task runs (`generate_in_scratch`; tests wrap it to kill a worker).
    """

    address: str | None = None
    max_retries: int = MAX_RETRIES
    run_task: RunTask = generate_in_scratch

    def __call__(self, tasks: Sequence[GenerationTask]) -> Iterator[ObjectResult]:
        with ray_session(self.address) as ray:
            shipped = (ShippedTask(task, _mesh_file(task)) for task in tasks)  # meshes read as they are sent
            for (task, _), output, error in map_unordered(ray, self.run_task, shipped, self.max_retries):
                if error:
                    yield ObjectResult(task.index, object_file_name(task.index), 0.0, 0, 0, 0, error)
                    continue
                result, content = output
                if content is not None:
                    _write_atomically(Path(task.out) / result.file, content)
                yield result


def _mesh_file(task: GenerationTask) -> tuple[str, bytes] | None:
    if not task.mesh_paths:
        return None
    path = task.mesh_paths[task.index % len(task.mesh_paths)]
    return path.name, path.read_bytes()


def _write_atomically(path: Path, content: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")  # the suffix a resume clears (`generate_dataset`)
    tmp.write_bytes(content)
    os.replace(tmp, path)
