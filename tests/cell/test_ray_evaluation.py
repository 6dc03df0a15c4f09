"""`cell eval --ray`: Ray tasks give the local run's records and resume from a partial file."""

from __future__ import annotations

from dataclasses import asdict

import pytest

from cell.evaluation import EvalSettings, evaluate, read_records, resolve_objects
from cell.evaluation.ray_executor import RayEvalExecutor
from cell.evaluation.run import MethodWork, run_here
from tests.ray_local import RAY_MISSING, local_ray  # noqa: F401 (fixture)

pytest.importorskip("ray", reason=RAY_MISSING)

SETTINGS = EvalSettings(n_pairs=16, max_trials=3, n_single=24, seed=0)
METHODS = ["distance", "oracle"]
CONDITIONS = ["normal", "disturbance"]


def _run(out, executor=None):
    return evaluate(resolve_objects("stool"), METHODS, CONDITIONS, SETTINGS, workers=1, out=out, executor=executor)


def _without_time(records):
    return [{k: v for k, v in asdict(r).items() if k != "seconds"} for r in records]  # the measured proposal time


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "results.jsonl"
    records = _run(out)
    assert len(records) == len(METHODS) * len(CONDITIONS)
    return out, records


def test_ray_tasks_give_the_local_runs_records(local_ray, local_run, tmp_path):
    out = tmp_path / "results.jsonl"
    records = _run(out, RayEvalExecutor())
    assert _without_time(records) == _without_time(local_run[1])  # in the run's order
    assert sorted(r.to_json() for r in read_records(out)) == sorted(
        r.to_json() for r in records
    )  # streamed to the file


def test_a_ray_run_resumes_from_partial_records(local_ray, local_run, tmp_path):
    local_out, local_records = local_run
    out = tmp_path / "results.jsonl"
    kept = local_out.read_text().splitlines()[:1]
    out.write_text(kept[0] + "\n" + '{"object": "sto')  # one record, then a line a killed driver cut
    records = _run(out, RayEvalExecutor())
    lines = out.read_text().splitlines()
    assert lines[0] == kept[0] and len(read_records(out)) == len(local_records)  # the kept one not recomputed
    assert records[0] == local_records[0]  # resumed as it was, its time too
    assert _without_time(records) == _without_time(local_records)


def test_an_executor_gets_one_unit_per_object_with_its_pending_work(local_run, tmp_path):
    units = []

    def recording(todo, run_unit):  # an executor as Ray's, run here
        units.extend(todo)
        return run_here(todo, run_unit)

    out = tmp_path / "results.jsonl"
    out.write_text(local_run[0].read_text().splitlines()[0] + "\n")  # distance, normal done
    records = _run(out, recording)
    assert [u.index for u in units] == [0]  # the one object, observed once for every method
    assert [(w.method, w.conditions) for w in units[0].work] == [
        ("distance", ("disturbance",)),
        ("oracle", ("normal", "disturbance")),
    ]
    assert all(isinstance(w, MethodWork) for w in units[0].work)
    assert _without_time(records) == _without_time(local_run[1])
