"""`cell dataset --ray`: Ray tasks write the local run's files, survive killed workers, resume."""

from __future__ import annotations

import functools
import os
import shutil
import signal
from pathlib import Path

import pytest

from sim_cell.dataset_generation import GenerationConfig, generate_dataset, object_file_name
from sim_cell.ray_generation import RayExecutor, generate_in_scratch
from tests.ray_local import RAY_MISSING, local_ray  # noqa: F401 (fixture)

pytest.importorskip("ray", reason=RAY_MISSING)

TINY = GenerationConfig(n_grasps=16, n_pairs=8, n_cloud_points=256, dense_points=16, dense_partners=2)
SEED = 3
N_OBJECTS = 2


@pytest.fixture(scope="module")
def local_run(tmp_path_factory) -> Path:
    """The reference: the same dataset made in this process without Ray."""
    out = tmp_path_factory.mktemp("local")
    summary = generate_dataset(out, N_OBJECTS, SEED, workers=1, config=TINY, progress=False)
    assert summary.written == N_OBJECTS and not summary.failed
    return out


def _same_files(a: Path, b: Path) -> None:
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def _die_once(marker: Path, index: int, shipped):
    """Object `index`'s first run makes its file, then its worker is killed before it can answer."""
    output = generate_in_scratch(shipped)
    if shipped.task.index == index:
        try:
            os.close(os.open(marker, os.O_CREAT | os.O_EXCL))
        except FileExistsError:  # the retry
            return output
        os.kill(os.getpid(), signal.SIGKILL)
    return output


def _always_die(shipped):
    os.kill(os.getpid(), signal.SIGKILL)


def test_a_ray_run_writes_byte_for_byte_the_local_runs_files(local_ray, local_run, tmp_path):
    summary = generate_dataset(tmp_path, N_OBJECTS, SEED, config=TINY, progress=False, executor=RayExecutor())
    assert summary.written == N_OBJECTS and not summary.failed
    _same_files(local_run, tmp_path)  # objects, dataset.json, splits.json


def test_a_task_killed_mid_way_is_redone_and_the_folder_ends_complete(local_ray, local_run, tmp_path):
    marker = tmp_path / "killed_once"
    out = tmp_path / "data"
    executor = RayExecutor(run_task=functools.partial(_die_once, marker, 1))
    summary = generate_dataset(out, N_OBJECTS, SEED, config=TINY, progress=False, executor=executor)
    assert marker.exists()  # the worker of object 1 really died
    assert summary.written == N_OBJECTS and not summary.failed
    _same_files(local_run, out)


def _crashed_driver_folder(local_run: Path, out: Path) -> Path:
    """A folder as a driver killed after object 0 leaves it: object 1 half written, no splits."""
    out.mkdir()
    for name in ("dataset.json", object_file_name(0)):
        shutil.copy2(local_run / name, out / name)
    (out / (object_file_name(1) + ".tmp")).write_bytes(b"\x89HDF half")
    return out


def test_a_run_after_a_driver_crash_redoes_only_the_unfinished_objects(local_ray, local_run, tmp_path):
    out = _crashed_driver_folder(local_run, tmp_path / "data")
    finished = (out / object_file_name(0)).stat()
    summary = generate_dataset(out, N_OBJECTS, SEED, config=TINY, progress=False, executor=RayExecutor())
    assert (summary.skipped, summary.written, summary.failed) == (1, 1, [])
    after = (out / object_file_name(0)).stat()
    assert (after.st_ino, after.st_mtime_ns) == (finished.st_ino, finished.st_mtime_ns)  # never redone
    _same_files(local_run, out)


def test_a_task_whose_retries_are_used_up_is_reported_and_left_for_a_rerun(local_ray, local_run, tmp_path):
    out = _crashed_driver_folder(local_run, tmp_path / "data")
    executor = RayExecutor(max_retries=0, run_task=_always_die)
    summary = generate_dataset(out, N_OBJECTS, SEED, config=TINY, progress=False, executor=executor)
    assert summary.written == 0 and len(summary.failed) == 1
    assert summary.failed[0].startswith(f"{object_file_name(1)}: WorkerCrashedError after 0 retries")
    assert not (out / object_file_name(1)).exists()
    assert sum(summary.splits.values()) == 1  # the splits list what is there
