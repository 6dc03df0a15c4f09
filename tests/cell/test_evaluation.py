"""The benchmark's rank sampling, estimates, records and object resolution."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cell.errors import EvaluationError
from cell.evaluation import (
    EvalRecord,
    append_record,
    bucket_size,
    markdown_table,
    read_records,
    resolve_objects,
    sample_ranks,
    strata,
    success_rates,
    summarize,
)


def test_buckets_of_512_pairs() -> None:
    assert [bucket_size(512, f) for f in (0.01, 0.3, 0.5)] == [5, 154, 256]
    assert bucket_size(10, 0.01) == 1 and bucket_size(0, 0.5) == 0
    assert strata(512) == ((0, 5), (5, 154), (154, 256))


def test_sample_ranks_keeps_top_1_percent_and_spreads_the_rest() -> None:
    ranks = sample_ranks(512, 96)
    assert len(ranks) == 96 and len(set(ranks.tolist())) == 96
    assert set(range(5)) <= set(ranks.tolist())
    assert ranks.max() < 256
    in_s2 = ((ranks >= 5) & (ranks < 154)).sum()
    in_s3 = (ranks >= 154).sum()
    assert in_s2 + in_s3 == 91 and in_s2 > in_s3  # proportional to 149 : 102
    assert 5 in ranks and 154 in ranks  # each stratum's first rank
    assert np.array_equal(sample_ranks(512, 0), np.arange(256))
    assert np.array_equal(sample_ranks(512, 1000), np.arange(256))
    assert np.array_equal(sample_ranks(512, 96), ranks)  # deterministic


def test_full_evaluation_gives_exact_rates() -> None:
    ranks = np.arange(256)
    success = ranks % 2 == 0  # every other rank succeeds
    top1, top30, top50 = success_rates(512, ranks, success)
    assert top1 == pytest.approx(100 * 3 / 5)
    assert top30 == pytest.approx(100 * 77 / 154)
    assert top50 == pytest.approx(50.0)


def test_sampled_rates_weight_strata_by_size() -> None:
    ranks = sample_ranks(512, 20)
    success = ranks < 154  # all of S1 and S2 succeed, S3 fails
    top1, top30, top50 = success_rates(512, ranks, success)
    assert (top1, top30) == (100.0, 100.0)
    assert top50 == pytest.approx(100 * 154 / 256)


def _record(method: str, top1: float, obj: str = "stool:1") -> EvalRecord:
    return EvalRecord(obj, "stool", method, "normal", 512, 96, top1, 50.0, 40.0, 10.0, 12.0, 0.5, "mesh",
                      {"success": 3}, "abc")  # fmt: skip


def test_records_round_trip_and_survive_a_torn_line(tmp_path) -> None:
    path = tmp_path / "results.jsonl"
    append_record(path, _record("distance", 80.0))
    append_record(path, _record("random", 20.0))
    with path.open("a") as f:
        f.write('{"object": "tor')  # a run killed mid-write
    records = read_records(path)
    assert [r.method for r in records] == ["distance", "random"]
    assert records[0] == _record("distance", 80.0)


def test_summary_and_markdown_table() -> None:
    records = [_record("distance", 80.0), _record("distance", 60.0, "chair:2"), _record("random", 20.0)]
    summaries = summarize(records)
    assert [(s.method, s.n_objects) for s in summaries] == [("distance", 2), ("random", 1)]
    assert summaries[0].top1 == pytest.approx(70.0)
    table = markdown_table(summaries, "note")
    assert "| distance | 70.00 |" in table and "Top 1%" in table and table.endswith("note")


def test_nan_rates_are_left_out_of_means() -> None:
    summary = summarize([_record("random", math.nan), _record("random", 30.0, "chair:2")])[0]
    assert summary.top1 == pytest.approx(30.0)


def test_bad_object_specs_raise(tmp_path) -> None:
    with pytest.raises(EvaluationError, match="Available families"):
        resolve_objects("unicorn")
    with pytest.raises(EvaluationError, match="no mesh files"):
        resolve_objects(str(tmp_path))
    with pytest.raises(EvaluationError, match="at least one"):
        resolve_objects("0")


def test_counted_objects_cycle_through_families() -> None:
    from sim_cell.objects import FAMILIES

    factories = resolve_objects("3", seed=1)
    labels = [f.label for f in factories]
    assert [label.split(":")[0] for label in labels] == list(FAMILIES[:3])
    assert labels == [f.label for f in resolve_objects("3", seed=1)]
    assert labels != [f.label for f in resolve_objects("3", seed=2)]


def test_a_small_benchmark_runs_and_resumes(tmp_path) -> None:
    from cell.evaluation import EvalSettings, evaluate

    out = tmp_path / "results.jsonl"
    settings = EvalSettings(n_pairs=16, max_trials=3, n_single=24, seed=0)
    objects = resolve_objects("long_board")
    records = evaluate(objects, ["distance", "random"], ["normal"], settings, workers=1, out=out)
    assert [(r.method, r.condition, r.n_trials) for r in records] == [("distance", "normal", 3), ("random", "normal", 3)]
    for r in records:
        assert r.n_pairs == 16 and r.cloud == "mesh" and r.seconds > 0
        assert sum(r.reasons.values()) == 3
        assert 0.0 <= r.top1 <= 100.0 and 0.0 <= r.diversity30 <= r.diversity50 <= 100.0
        assert (r.reasons.get("success", 0) == 0) <= (r.top1 == 0.0)  # no success, no rate
    lines = out.read_text().splitlines()
    assert len(lines) == 2
    again = evaluate(objects, ["distance", "random"], ["normal"], settings, workers=1, out=out)
    assert again == records and len(out.read_text().splitlines()) == 2  # resumed, nothing rerun


def test_cell_eval_prints_json(tmp_path, capsys) -> None:
    import json

    from cell.cli import main

    code = main(["eval", "--objects", "long_board", "--methods", "distance", "--pairs", "8", "--max-trials", "2",
                 "--singles", "16", "--workers", "1", "--json", "--out", str(tmp_path / "r.jsonl")])  # fmt: skip
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert [s["method"] for s in result["summary"]] == ["distance"]
    assert result["records"][0]["n_trials"] == 2 and "sampling" in result


def test_cell_eval_rejects_unknown_methods(capsys) -> None:
    from cell.cli import main

    assert main(["eval", "--objects", "long_board", "--methods", "magic", "--workers", "1"]) == 2
    assert "Available methods" in capsys.readouterr().err
