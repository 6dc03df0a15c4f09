"""`cell dry-run` end to end: simulated cameras, real perception, a grasp source (the oracle on
the true mesh, or the cloud-only analytic one), the real planner, MuJoCo deciding whether
the object rises."""

from __future__ import annotations

import json

import numpy as np

from cell import grasp_sources
from cell.cli import main


def _run_cli(capsys, *argv: str) -> tuple[int, dict]:
    code = main(["dry-run", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_dry_run_lifts_a_tote(capsys):
    code, report = _run_cli(capsys, "--object", "tote", "--seed", "0", "--grasp-source", "oracle")
    assert code == 0, report["failure_reason"]
    assert report["success"] and report["outcome"] == "lifted"
    assert report["object"] == "tote_0000" and report["grasp_source"] == "oracle"
    assert report["object_lift"] > 0.5 * report["planned_lift"] > 0.0
    assert set(report["grip_widths"]) == {"left", "right"} and all(w > 0.005 for w in report["grip_widths"].values())
    assert report["stages"][-1]["name"] == "home_return"


def test_dry_run_with_the_analytic_source_uses_the_cloud_alone(capsys, monkeypatch):
    """`--grasp-source analytic` runs the cloud-only source on the registered cloud and its normals."""

    calls = []
    original = grasp_sources.AnalyticGraspSource.__call__

    def spy(self, points, normals=None):
        calls.append((np.asarray(points).shape, None if normals is None else np.asarray(normals).shape))
        return original(self, points, normals)

    monkeypatch.setattr(grasp_sources.AnalyticGraspSource, "__call__", spy)
    monkeypatch.setattr(grasp_sources, "sample_antipodal", _refuse("the mesh sampler"))
    monkeypatch.setattr(grasp_sources, "OracleGraspSource", _refuse("the oracle source"))
    _code, report = _run_cli(capsys, "--object", "stool", "--seed", "0", "--grasp-source", "analytic")
    assert report["grasp_source"] == "analytic"
    assert calls and calls[0][0] == calls[0][1] and calls[0][0][1] == 3  # the cloud and one normal per point
    predict = next(s for s in report["stages"] if s["name"] == "predict")
    assert predict["ok"], predict["detail"]


def _refuse(what: str):
    def refuse(*args, **kwargs):
        raise AssertionError(f"the analytic source must not use {what}")

    return refuse


def test_dry_run_reports_an_injected_fault(capsys):
    code, report = _run_cli(capsys, "--seed", "1", "--inject", "camera_empty", "--grasp-source", "analytic")
    assert code == 1
    assert report["fault"] == "camera_empty" and report["failure_stage"] == "capture"


def test_bad_object_is_a_clear_error(capsys):
    assert main(["dry-run", "--object", "spaceship"]) == 2
    assert "Families" in capsys.readouterr().err
