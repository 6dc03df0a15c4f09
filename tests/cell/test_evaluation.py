"""The benchmark: rank sampling, estimates, records, object resolution, method adapters, runs."""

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


def _record(method: str, top1: float, obj: str = "stool:1", privileged: bool = False) -> EvalRecord:
    return EvalRecord(obj, "stool", method, "normal", 500, 96, top1, 50.0, 40.0, 10.0, 12.0, 0.5, "kinect",
                      {"success": 3}, "abc", 512, privileged)  # fmt: skip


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
    assert "| 500/512 |" in table  # pairs returned of those asked for


def test_the_oracle_is_marked_privileged_in_the_table() -> None:
    from cell.evaluation import PRIVILEGED_MARK

    summaries = summarize([_record("analytic", 10.0), _record("oracle", 90.0, privileged=True)])
    assert [s.privileged for s in summaries] == [False, True]
    table = markdown_table(summaries)
    assert f"| oracle {PRIVILEGED_MARK} | 90.00 |" in table and "| analytic | 10.00 |" in table
    assert "privileged: reads the true mesh" in table


def test_missing_ranks_count_as_failures() -> None:
    """A method that returns 100 of the 512 pairs asked for is judged on all 512 ranks."""
    from cell.evaluation import MISSING_RANK, score
    from grasping.candidates import GraspCandidates
    from sim_cell.grasp_trial import TrialResult

    poses = np.tile(np.eye(4), (100, 2, 1, 1))
    candidates = GraspCandidates(poses, np.full((100, 2), 0.05), np.linspace(1.0, 0.5, 100))
    ranks = sample_ranks(512, 0)  # every top-50% rank: 0..255
    filled = ranks < len(candidates)
    results = [TrialResult(True, "success") for _ in range(int(filled.sum()))]  # every filled rank succeeds
    surface = np.random.default_rng(0).uniform(-0.1, 0.1, (64, 3))
    sc = score(candidates, 512, ranks, results, surface)
    assert sc.top1 == 100.0  # the top 5 ranks are filled
    assert sc.top30 == pytest.approx(100 * 100 / 154) and sc.top50 == pytest.approx(100 * 100 / 256)
    assert sc.reasons == {"success": 100, MISSING_RANK: 156}
    with pytest.raises(EvaluationError, match="trial results"):
        score(candidates, 512, ranks, results[:-1], surface)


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


def test_a_folder_with_a_broken_file_evaluates_the_others(tmp_path, capsys) -> None:
    import trimesh

    trimesh.creation.box(extents=(0.6, 0.3, 0.2)).export(tmp_path / "box.stl")
    (tmp_path / "broken.obj").write_text("this is not a mesh\n")
    objects = resolve_objects(str(tmp_path))
    assert [f.label for f in objects] == [str(tmp_path / "box.stl")]
    assert objects[0]().mesh.is_watertight
    assert "skipping broken.obj" in capsys.readouterr().err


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
    objects = resolve_objects("stool")
    methods = ["distance", "oracle"]
    records = evaluate(objects, methods, ["normal", "disturbance"], settings, workers=1, out=out)
    assert [(r.method, r.condition, r.n_trials) for r in records] == [
        ("distance", "normal", 3), ("distance", "disturbance", 3), ("oracle", "normal", 3), ("oracle", "disturbance", 3),
    ]  # fmt: skip
    for r in records:
        assert r.n_requested == 16 and r.n_pairs <= 16 and r.cloud == "kinect" and r.seconds > 0
        assert r.privileged == (r.method == "oracle")
        assert sum(r.reasons.values()) == 3
        assert 0.0 <= r.top1 <= 100.0 and 0.0 <= r.diversity30 <= r.diversity50 <= 100.0
        assert (r.reasons.get("success", 0) == 0) <= (r.top1 == 0.0)  # no success, no rate
        assert 0 <= r.cube_hits <= r.cube_drops <= (3 if r.condition == "disturbance" else 0)
    lines = out.read_text().splitlines()
    assert len(lines) == 4
    again = evaluate(objects, methods, ["normal", "disturbance"], settings, workers=1, out=out)
    assert again == records and len(out.read_text().splitlines()) == 4  # resumed, nothing rerun


def _box_cloud(centre: tuple[float, float, float], size=(0.3, 0.06, 0.2), n: int = 2000):
    """A slab's visible faces as a cloud, with outward normals, standing on the table at `centre` (x, y)."""
    import trimesh

    box = trimesh.creation.box(size)
    box.apply_translation([centre[0], centre[1], size[2] / 2])
    points, faces = trimesh.sample.sample_surface_even(box, 4 * n, seed=0)
    normals = box.face_normals[faces]
    seen = np.flatnonzero(normals[:, 2] > -0.5)[:n]
    return box, points[seen], normals[seen]


@pytest.mark.parametrize("method", ["analytic", "distance", "approach", "random"])
def test_the_cloud_baselines_follow_the_cloud_not_the_mesh(method: str) -> None:
    """The context's true mesh (a board elsewhere) disagrees with the cloud (a slab): the grasps are on the slab."""
    import trimesh

    from cell.evaluation import MethodContext, build_methods
    from cell.evaluation.methods import GroundTruth

    slab, points, normals = _box_cloud((0.2, 0.1, 0.0))
    board = trimesh.creation.box((0.8, 0.3, 0.03))
    board.apply_translation([-0.3, -0.3, 0.015])
    truth = GroundTruth(board, np.array([-0.3, -0.3, 0.015]))
    (adapter,) = build_methods([method])
    assert not adapter.privileged
    pairs = adapter.propose(points, MethodContext(normals, 32, 48, seed=3, truth=truth))
    assert len(pairs) == 32 and pairs.source == method
    centres = pairs.poses[:, :, :3, 3] + gripper_depth() * pairs.poses[:, :, :3, 2]  # (M, 2, 3) between the pads
    lo, hi = slab.bounds
    assert np.all((centres >= lo - 0.02) & (centres <= hi + 0.02))
    again = adapter.propose(points, MethodContext(normals, 32, 48, seed=3, truth=None))  # no truth at all
    assert np.array_equal(again.poses, pairs.poses)


def gripper_depth() -> float:
    from robots import robotiq_2f140

    return robotiq_2f140.GRASP_DEPTH


def test_the_oracle_reads_the_truth_and_says_so() -> None:
    from cell.evaluation import MethodContext, build_methods
    from cell.evaluation.methods import GroundTruth

    slab, points, normals = _box_cloud((0.2, 0.1, 0.0))
    (oracle,) = build_methods(["oracle"])
    assert oracle.privileged
    pairs = oracle.propose(points, MethodContext(normals, 16, 32, seed=1, truth=GroundTruth(slab, slab.center_mass)))
    assert len(pairs) == 16 and pairs.source == "oracle"
    with pytest.raises(EvaluationError, match="true mesh"):
        oracle.propose(points, MethodContext(normals, 16, 32, seed=1))


def test_cell_eval_prints_json(tmp_path, capsys) -> None:
    import json

    from cell.cli import main

    code = main(["eval", "--objects", "stool", "--methods", "distance,oracle", "--pairs", "8", "--max-trials", "2",
                 "--singles", "16", "--workers", "1", "--json", "--out", str(tmp_path / "r.jsonl")])  # fmt: skip
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert [s["method"] for s in result["summary"]] == ["distance", "oracle"]
    assert [s["privileged"] for s in result["summary"]] == [False, True]
    assert result["privileged_methods"] == ["oracle"] and result["records"][1]["privileged"] is True
    assert result["records"][0]["n_trials"] == 2 and result["records"][0]["n_requested"] == 8 and "sampling" in result
    assert result["cube_hit_rate"] is None and result["wall_seconds"] > 0 and result["cpu_seconds"] > 0


def test_cell_eval_rejects_unknown_methods(capsys) -> None:
    from cell.cli import main

    assert main(["eval", "--objects", "long_board", "--methods", "magic", "--workers", "1"]) == 2
    assert "Available methods" in capsys.readouterr().err


def test_the_network_rows_keep_off_the_table_and_the_cell_row_within_the_arms() -> None:
    """`bigraspformer` pairs no gripper into the table (the rule every cloud method's sampler
    applies); `bigraspformer_cell` is the cell's own grasp source: only pairs its arms can take."""
    from dataclasses import replace

    from cell.evaluation import MethodContext, build_methods
    from grasping.cloud_sampler import TABLE_CLEARANCE, FingerClearance
    from grasping.gripper_collision import lowest_box_z
    from planning.deployability import deployable_pairs
    from robots.cell_config import load_cell_config

    cell = load_cell_config()
    raw, cell_row = build_methods(["bigraspformer", "bigraspformer_cell"])
    # The table rule alone: the finger clearance leaves none of this synthetic board's pairs
    # (their fingers' backs graze its sides), which says nothing about the table.
    deployed_selection = raw.predictor.selection  # the two rows share one predictor
    raw.predictor.selection = replace(deployed_selection, finger_clearance=FingerClearance())
    # a 5 cm board lying flat: a third of the network's own grasps on its rim reach into the table
    _, board, board_normals = _box_cloud((0.0, 0.0, 0.0), size=(0.8, 0.4, 0.05), n=2048)
    pairs = raw.propose(board, MethodContext(board_normals, 64, 0, seed=0))
    assert len(pairs) > 0
    poses, widths = pairs.poses.reshape(-1, 4, 4), pairs.widths.reshape(-1)
    assert np.all(lowest_box_z(poses, widths) >= TABLE_CLEARANCE - 1e-9)
    raw.predictor.selection = deployed_selection
    _, points, normals = _box_cloud((0.0, 0.0, 0.0), size=(0.7, 0.08, 0.25), n=2048)
    deployed = cell_row.propose(points, MethodContext(normals, 64, 0, seed=0, cell=cell))
    assert len(deployed) > 0 and deployed.source == "bigraspformer"
    assert np.all(deployable_pairs(deployed, cell, points).ok)
    with pytest.raises(EvaluationError, match="layout"):
        cell_row.propose(points, MethodContext(normals, 64, 0, seed=0))


def test_outcomes_of_the_network_s_own_pairs_are_collected_for_the_ranker(tmp_path) -> None:
    from cell.evaluation.outcomes import collect, seed_range
    from grasping.train.outcome_ranker import load_outcomes

    assert seed_range("10-12,15") == [10, 11, 12, 15]
    with pytest.raises(EvaluationError, match="--seeds"):
        seed_range("ten")
    out = tmp_path / "s10.npz"
    collect([10], n_objects=1, top=3, out=out)
    with np.load(out) as data:
        assert str(data["condition"]) == "normal" and list(data["labels"]) == ["chair:1010000"]
        assert sorted(set(data["row"].tolist())) == [0, 1] and data["points"].shape == (1, 2048, 3)
        assert np.array_equal(data["success"], data["reason"] == "success")
        for row in (0, 1):
            ranking = data["ranking"][data["row"] == row]
            assert len(ranking) == 3 and np.all(np.diff(ranking) <= 0)
    pairs = load_outcomes([out])
    assert len(pairs["success"]) == 6 and np.isnan(pairs["disturbance"]).all()
