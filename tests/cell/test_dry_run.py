"""`cell dry-run` end to end: simulated cameras, real perception, the analytic grasp source,
the real planner, MuJoCo deciding whether the object rises."""

from __future__ import annotations

import json

import pytest

from cell.cli import main


def _run_cli(capsys, *argv: str) -> tuple[int, dict]:
    code = main(["dry-run", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_dry_run_lifts_a_tote(capsys):
    code, report = _run_cli(capsys, "--object", "tote", "--seed", "0", "--grasp-source", "analytic")
    assert code == 0, report["failure_reason"]
    assert report["success"] and report["outcome"] == "lifted"
    assert report["object"] == "tote_0000" and report["grasp_source"] == "analytic"
    assert report["object_lift"] > 0.5 * report["planned_lift"] > 0.0
    assert set(report["grip_widths"]) == {"left", "right"} and all(w > 0.005 for w in report["grip_widths"].values())
    assert report["stages"][-1]["name"] == "home_return"


def test_dry_run_reports_an_injected_fault(capsys):
    code, report = _run_cli(capsys, "--seed", "1", "--inject", "camera_empty", "--grasp-source", "analytic")
    assert code == 1
    assert report["fault"] == "camera_empty" and report["failure_stage"] == "capture"


def test_bad_object_is_a_clear_error(capsys):
    assert main(["dry-run", "--object", "spaceship"]) == 2
    assert "Families" in capsys.readouterr().err
