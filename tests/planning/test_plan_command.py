"""`cell plan`: cloud file -> network pairs -> planner -> printed result.

The network's checkpoint is H5's to ship; here its predictor is replaced at its output
(the ranked pairs for the cloud) so the command's own logic runs for real.
"""

import json

import numpy as np
import pytest

from cell.cli import main

from .conftest import side_pair


class _BoxPredictor:
    def __init__(self, pairs):
        self.pairs = pairs

    def predict(self, points, top_k=None):
        return self.pairs[:top_k]


@pytest.fixture()
def cloud_file(tmp_path, box_points):
    path = tmp_path / "box.npy"
    np.save(path, box_points)
    return path


def test_plan_json_names_the_chosen_pair_rejections_and_timings(cloud_file, monkeypatch, capsys):
    import grasping
    from grasping.grasp import BimanualGrasp

    good = side_pair()
    crossed = BimanualGrasp(good.first, good.first, 0.99)  # both hands on one spot
    monkeypatch.setattr(grasping, "load_model", lambda *a, **k: _BoxPredictor([crossed, good]))
    assert main(["plan", "--cloud", str(cloud_file), "--json", "--no-home"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["feasible"] and out["pair_index"] == 1
    assert out["assignment"] == {"left": "first", "right": "second"}
    assert any(r.startswith("pair 0") for r in out["rejected"])
    assert out["segments"][-1]["name"] == "retreat"
    assert out["timings_s"]["total"] > 0


def test_plan_reports_when_nothing_is_feasible(cloud_file, monkeypatch, capsys):
    import grasping
    from grasping.grasp import BimanualGrasp

    good = side_pair()
    monkeypatch.setattr(grasping, "load_model", lambda *a, **k: _BoxPredictor([BimanualGrasp(good.first, good.first, 0.9)]))
    assert main(["plan", "--cloud", str(cloud_file)]) == 1
    assert "no feasible pair" in capsys.readouterr().out


def test_missing_cloud_is_an_error(tmp_path, capsys):
    assert main(["plan", "--cloud", str(tmp_path / "nope.ply")]) == 2
    assert "does not exist" in capsys.readouterr().err
