"""`cell plan`: cloud file -> the cell's grasp source (network, refinement, deployability
filter) -> planner -> printed result and trajectory file.

Here the network is replaced at its output (the ranked pairs for the cloud) so the
command's own path runs for real; `tests/cell/test_plan_matches_dry_run.py` runs it with
the shipped network against `cell dry-run`.
"""

import json

import numpy as np
import pytest

import grasping
from cell.cli import main
from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp
from planning.example_scenes import side_pair
from planning.trajectory_file import read_trajectory
from tests.cell.fixed_predictor import FixedPredictor


@pytest.fixture()
def cloud_file(tmp_path, box_points):
    path = tmp_path / "box.npy"
    np.save(path, box_points)
    return path


def test_plan_json_names_the_chosen_pair_and_writes_the_trajectory(cloud_file, tmp_path, monkeypatch, capsys, cell):
    good = side_pair()
    crossed = BimanualGrasp(good.first, good.first, 0.99)  # both hands on one spot: the filter drops it
    proposed = GraspCandidates.from_pairs([crossed, good], "bigraspformer")
    monkeypatch.setattr(grasping, "load_model", lambda *a, **k: FixedPredictor(proposed))
    trajectory = tmp_path / "plan.csv"
    assert (
        main(
            [
                "plan",
                "--cloud",
                str(cloud_file),
                "--json",
                "--no-home",
                "--rate",
                "250",
                "--trajectory",
                str(trajectory),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["feasible"] and out["source"] == "bigraspformer" and out["n_pairs"] == 1
    assert out["pair_index"] == 0 and out["assignment"] == {"left": "first", "right": "second"}
    assert out["segments"][-1]["name"] == "retreat"
    assert out["timings_s"]["total"] > 0 and out["rejections"] == {}
    saved = read_trajectory(trajectory)
    assert saved.same_cell(cell) and len(saved.plan.t) == out["samples"] and saved.rate == pytest.approx(250.0)
    assert np.allclose(saved.plan.pair.first.pose, out["left"]["pose"], atol=1e-6)


def test_plan_reports_when_nothing_is_feasible(cloud_file, monkeypatch, capsys):
    good = side_pair()
    monkeypatch.setattr(
        grasping,
        "load_model",
        lambda *a, **k: FixedPredictor(GraspCandidates.from_pairs([BimanualGrasp(good.first, good.first, 0.9)])),
    )
    assert main(["plan", "--cloud", str(cloud_file)]) == 1
    assert "no feasible pair" in capsys.readouterr().out


def test_missing_cloud_is_an_error(tmp_path, capsys):
    assert main(["plan", "--cloud", str(tmp_path / "nope.ply")]) == 2
    assert "does not exist" in capsys.readouterr().err
