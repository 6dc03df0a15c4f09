"""Defect 5: what happens before the first motion, and what is sent.

Every option is checked before anything is connected; nothing is sent before the
operator's go-ahead (the CLI asks, the library takes a `confirm` callback); a recorded
camera with real arms needs an explicit flag; the homing move is planned (collision-free
path, validated) like any other; every segment sent is validated, blended ones included.
"""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

import cell.backends.ur_rtde_arm as ur_rtde_arm
from cell.backends.sim import sim_bimanual_cell
from cell.cli import main
from cell.pick_lift import PickLiftOptions, PickLiftRoutine
from planning.errors import PlanValidationError
from robots import load_cell
from sim_cell.sim_cell import SimCell
from tests.cell.scripted_plan import bar_candidates, bar_object, scripted_plan
from tests.cell.test_run_command import real_cell  # noqa: F401  (the fixture)

# The left arm reaching across to the right arm's gripper: the straight joint line home
# sweeps its wrist through that gripper; a collision-free path exists.
Q_AWAY_LEFT = [5.505, -2.597, -0.653, -0.608, -2.082, 0.151]


@pytest.fixture(scope="module")
def cell():
    return load_cell()


def _nothing_reached_the_devices(controls, servers) -> bool:
    return controls == {} and all(server.received == [] for server in servers)


def test_a_wrong_preview_suffix_fails_before_anything_is_connected(real_cell, capsys):
    config, controls, servers = real_cell
    code = main(
        ["run", "--config", str(config), "--execute", "--yes", "--allow-recorded-camera", "--preview", "out.png"]
    )
    assert code == 2 and ".html" in capsys.readouterr().err
    assert _nothing_reached_the_devices(controls, servers)


def test_a_recorded_camera_with_real_arms_needs_an_explicit_flag(real_cell, tmp_path, capsys):
    config, controls, servers = real_cell
    code = main(["run", "--config", str(config), "--execute", "--yes", "--preview", str(tmp_path / "p.html")])
    err = capsys.readouterr().err
    assert code == 2 and "recorded capture" in err and "--allow-recorded-camera" in err
    assert _nothing_reached_the_devices(controls, servers)


def test_without_a_go_ahead_nothing_is_sent_not_even_the_gripper_activation(real_cell, tmp_path, monkeypatch, capsys):
    config, controls, servers = real_cell
    sessions = []
    monkeypatch.setattr(ur_rtde_arm, "_rtde_control", lambda host, *args: sessions.append(host))
    monkeypatch.setattr("sys.stdin", io.StringIO("y\n"))  # not a terminal: no one is there to confirm
    code = main(["run", "--config", str(config), "--execute", "--allow-recorded-camera",
                 "--preview", str(tmp_path / "p.html"), "--json"])  # fmt: skip
    out = capsys.readouterr()
    report = json.loads(out.out)
    assert code == 1 and (report["failure_stage"], report["fault"]) == ("home", "not_confirmed")
    assert report["safe_state"] == "nothing moved"
    assert "both grippers are activated" in out.err and "pass --yes" in out.err  # it said what would move
    assert sessions == [] and all(c.servo == [] for c in controls.values())
    assert all(line.startswith("GET ") for s in servers for line in s.received)


def _sim(cell, q_start=None):
    world = SimCell(cell, bar_object(), np.eye(4), q_start=q_start)
    world.advance(0.2)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    hardware.connect()
    return world, hardware


def test_the_library_asks_its_confirm_callback_before_the_first_command_and_before_the_plan(cell):
    world, hardware = _sim(cell)
    widths = {s: hardware.grippers[s].width for s in ("left", "right")}
    asked = []

    def refuse(request):
        asked.append(request)
        return False

    report = PickLiftRoutine(hardware, cell, bar_candidates, planner=scripted_plan, validate=lambda *a, **k: None,
                             confirm=refuse).run()  # fmt: skip
    assert (report.failure_stage, report.fault, report.safe_state) == ("home", "not_confirmed", "nothing moved")
    assert [r.stage for r in asked] == ["home"]
    assert {s: hardware.grippers[s].width for s in ("left", "right")} == widths
    assert [s.name for s in report.stages] == ["home"]  # no capture, no plan: it stopped there

    world, hardware = _sim(cell)
    asked.clear()

    def approve(request):
        asked.append(request)
        return True

    report = PickLiftRoutine(hardware, cell, bar_candidates, planner=scripted_plan, validate=lambda *a, **k: None,
                             lift_probe=world.object_lift, confirm=approve).run()  # fmt: skip
    assert report.success, report.summary()
    assert [r.stage for r in asked] == ["home", "approach"]
    plan_request = asked[1]
    assert (
        plan_request.artifacts.plan is report.artifacts.plan and plan_request.duration == report.artifacts.plan.duration
    )
    assert "left arm takes" in plan_request.describe() and "lift 10 cm" in plan_request.summary


def test_the_homing_move_is_planned_around_what_the_straight_line_would_hit(cell):
    q_start = cell.q_home.copy()
    q_start[:6] = Q_AWAY_LEFT
    line = [(1 - a) * q_start + a * cell.q_home for a in np.linspace(0.0, 1.0, 25)]
    assert any(cell.collisions(q) for q in line) and not cell.collisions(q_start)  # the situation of the test
    _world, hardware = _sim(cell, q_start)
    checked, at_capture = [], {}

    def validate(cell_model, plan, points, carry_from=None):
        checked.append(tuple(s.name for s in plan.segments))
        if checked[-1] == ("home",):
            assert not any(cell.collisions(q) for q in plan.q)  # (the validator checks it densely too)

    def on_stage(stage):
        if stage == "capture":
            at_capture["q"] = hardware.joint_positions()

    report = PickLiftRoutine(hardware, cell, bar_candidates, PickLiftOptions(execute=True), planner=scripted_plan,
                             validate=validate, on_stage=on_stage).run()  # fmt: skip
    assert report.stages[0].name == "home" and report.stages[0].ok, report.summary()
    assert checked[0] == ("home",)  # validated before it was sent
    np.testing.assert_allclose(at_capture["q"], cell.q_home, atol=5e-3)


def test_a_blended_segment_is_validated_before_it_is_sent(cell):
    world, hardware = _sim(cell)
    seen = []

    def validate(cell_model, plan, points, carry_from=None):
        names = tuple(s.name for s in plan.segments)
        seen.append((names, plan.q[0].copy()))
        if names == ("lift",):
            raise PlanValidationError("at t = 0.100 s (segment lift): left_forearm collides with table")

    q_before_lift = {}

    def on_stage(stage):
        if stage == "lift":
            q_before_lift["q"] = hardware.joint_positions()

    report = PickLiftRoutine(hardware, cell, bar_candidates, planner=scripted_plan, validate=validate,
                             lift_probe=world.object_lift, on_stage=on_stage).run()  # fmt: skip
    assert (report.failure_stage, report.fault) == ("lift", "trajectory_rejected"), report.summary()
    assert "failed validation" in report.failure_reason
    lift_pieces = [q for names, q in seen if names == ("lift",)]
    assert len(lift_pieces) == 1
    np.testing.assert_allclose(lift_pieces[0], q_before_lift["q"], atol=1e-9)  # it starts where the arms are
    assert world.object_lift() < 0.01  # nothing was lifted
