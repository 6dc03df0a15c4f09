"""`cell run` on "real" backends faked at their lowest layer: RTDE interface objects, the
Robotiq URCap socket (a loopback server), and a recorded capture folder. The plan is a
scripted one (no search), and it goes through the real validation."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import replace
from importlib import resources

import numpy as np
import pytest

import cell.backends.ur_rtde_arm as ur_rtde_arm
import cell.grasp_sources as grasp_sources
import cell.pick_lift as pick_lift
from cell.backends.sim import sim_bimanual_cell
from cell.cli import main
from cell.grasp_sources import AnalyticGraspSource, analytic_source_for, check_real_cell_source
from perception.capture import read_capture, write_capture
from planning.trajectory_file import write_trajectory
from robots import load_cell
from robots.cell_config import DEFAULT_CELL_FILE
from sim_cell.sim_cell import SimCell
from tests.cell.robotiq_loopback import LoopbackRobotiq
from tests.cell.scripted_plan import bar_candidates, bar_object, scripted_plan
from tests.cell.test_ur_rtde_arm import FakeControl, FakeReceive
from tests.perception.synthetic import perturbation


@pytest.fixture()
def real_cell(tmp_path, monkeypatch):
    cell = load_cell()
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    sim = sim_bimanual_cell(world, camera_noise=False)
    sim.connect()
    write_capture(tmp_path / "capture", sim.capture())

    controls: dict[str, FakeControl] = {}

    def control(host: str, frequency: float) -> FakeControl:
        side = "left" if host.endswith(".101") else "right"
        controls[side] = FakeControl(cell.q_home[:6] if side == "left" else cell.q_home[6:])
        return controls[side]

    def receive(host: str, frequency: float) -> FakeReceive:
        side = "left" if host.endswith(".101") else "right"
        return FakeReceive(controls[side])

    # The RTDE receive interface is opened first: make its fake from a control fake.
    def receive_first(host: str, frequency: float, timeout: float) -> FakeReceive:
        control(host, frequency)
        return receive(host, frequency)

    monkeypatch.setattr(ur_rtde_arm, "_rtde_receive", receive_first)
    monkeypatch.setattr(
        ur_rtde_arm,
        "_rtde_control",
        lambda host, frequency, timeout: controls["left" if host.endswith(".101") else "right"],
    )
    monkeypatch.setattr(grasp_sources, "ModelGraspSource", lambda checkpoint=None, **kw: bar_candidates)
    monkeypatch.setattr(pick_lift, "default_planner", lambda options=None: scripted_plan)
    servers = [LoopbackRobotiq(object_count=int(round(255 * (1 - 0.06 / 0.14))), lifetime=600.0) for _ in range(2)]
    for server in servers:
        server.__enter__()

    text = resources.files("robots.data").joinpath(DEFAULT_CELL_FILE).read_text()
    text += f"""
[hardware.arms.left]
kind = "ur_rtde"
host = "192.168.1.101"
[hardware.arms.right]
kind = "ur_rtde"
host = "192.168.1.102"
[hardware.grippers.left]
kind = "robotiq_socket"
host = "127.0.0.1"
port = {servers[0].port}
poll_period = 0.002
[hardware.grippers.right]
kind = "robotiq_socket"
host = "127.0.0.1"
port = {servers[1].port}
poll_period = 0.002
[hardware.cameras.kinect_left]
kind = "recorded"
folder = "{tmp_path / "capture"}"
[hardware.cameras.kinect_right]
kind = "recorded"
folder = "{tmp_path / "capture"}"
"""
    config = tmp_path / "cell.toml"
    config.write_text(text)
    yield config, controls, servers
    for server in servers:
        server.__exit__(None, None, None)


def test_run_without_execute_plans_and_previews_but_moves_nothing(real_cell, tmp_path, capsys):
    config, controls, servers = real_cell
    preview = tmp_path / "preview.html"
    code = main(["run", "--config", str(config), "--preview", str(preview), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["outcome"] == "planned" and not report["executed"]
    assert preview.is_file() and preview.stat().st_size > 100_000
    assert all(control.servo == [] for control in controls.values())  # no arm was commanded
    assert all(not any(line.startswith("SET POS") for line in s.received) for s in servers)  # nor a gripper


def test_run_with_execute_streams_to_both_arms_and_grips(real_cell, tmp_path, capsys):
    config, controls, servers = real_cell
    code = main(["run", "--config", str(config), "--execute", "--yes", "--allow-recorded-camera",
                 "--preview", str(tmp_path / "p.html"), "--json"])  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report["failure_reason"]
    assert report["success"] and report["object_lift"] is None  # nothing measures the rise on a real cell
    assert report["grip_widths"]["left"] == pytest.approx(0.06, abs=0.002)
    for control in controls.values():
        assert len(control.servo) > 1000 and "servoStop 10.0" in control.calls
    cell = load_cell()
    np.testing.assert_allclose(controls["left"].q, cell.q_home[:6], atol=1e-6)  # back home
    for server in servers:
        assert "SET POS 255 SPE 81 FOR 155 GTO 1" in server.received  # close: 0.1 m/s, 80 N (the plan's force)


def test_run_needs_a_hardware_table(tmp_path, capsys):
    config = tmp_path / "bare.toml"
    config.write_text(resources.files("robots.data").joinpath(DEFAULT_CELL_FILE).read_text())
    assert main(["run", "--config", str(config)]) == 2
    assert "[hardware]" in capsys.readouterr().err


def test_run_refuses_the_simulation_only_oracle_before_connecting(tmp_path, capsys):
    config = tmp_path / "bare.toml"
    config.write_text(resources.files("robots.data").joinpath(DEFAULT_CELL_FILE).read_text())
    assert main(["run", "--config", str(config), "--grasp-source", "oracle"]) == 2
    err = capsys.readouterr().err
    assert "simulation only" in err and "'analytic'" in err and "[hardware]" not in err


def test_run_with_the_analytic_source_builds_the_cloud_only_source(monkeypatch):
    assert check_real_cell_source("analytic") == "analytic"
    source = analytic_source_for(load_cell().config)
    assert isinstance(source, AnalyticGraspSource) and source.uses_normals
    assert not any(hasattr(source, name) for name in ("mesh_world", "com_world"))


def _streams(controls) -> dict[str, list[list[float]]]:
    return {side: [servo[0] for servo in control.servo] for side, control in controls.items()}


def test_a_saved_trajectory_replays_to_the_same_joint_samples(real_cell, tmp_path, capsys):
    config, controls, _servers = real_cell
    assert main(["run", "--config", str(config), "--execute", "--yes", "--allow-recorded-camera",
                 "--preview", str(tmp_path / "p.html"), "--json"]) == 0  # fmt: skip
    planned = _streams(controls)  # the scripted planner's plan, streamed
    capsys.readouterr()
    cell = load_cell()
    plan = scripted_plan(cell, bar_candidates(), None, cell.q_home)
    path = write_trajectory(tmp_path / "plan.json", plan, cell)
    code = main(["run", "--config", str(config), "--trajectory", str(path), "--execute", "--yes", "--allow-recorded-camera",
                 "--preview", str(tmp_path / "q.html"), "--json"])  # fmt: skip
    captured = capsys.readouterr()
    assert captured.out, captured.err
    report = json.loads(captured.out)
    assert code == 0, report["failure_reason"]
    assert report["trajectory"] == {"file": str(path), "planned_for": cell.config.source, "same_cell": True}
    assert [s["name"] for s in report["stages"]][3:6] == ["predict", "plan", "validate"]
    replayed = _streams(controls)
    for side in ("left", "right"):
        assert len(replayed[side]) == len(planned[side]) > 1000
        assert replayed[side] == planned[side], side  # sample for sample


def test_a_saved_trajectory_is_validated_sample_by_sample_before_anything_moves(real_cell, tmp_path, capsys):
    config, controls, _servers = real_cell
    cell = load_cell()
    plan = scripted_plan(cell, bar_candidates(), None, cell.q_home)
    q = plan.q.copy()
    q[len(q) // 3 :, 1] -= 0.6  # a third of the way in, the left shoulder jumps 0.6 rad (and into the table)
    path = write_trajectory(tmp_path / "plan.csv", dataclasses.replace(plan, q=q), cell)
    code = main(["run", "--config", str(config), "--trajectory", str(path), "--execute", "--yes", "--allow-recorded-camera",
                 "--preview", str(tmp_path / "p.html"), "--json"])  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and (report["failure_stage"], report["fault"]) == ("validate", "plan_invalid")
    assert "left_shoulder_lift_joint" in report["failure_reason"]
    assert len(controls["left"].servo) == len(controls["right"].servo)  # only the homing move, if any
    assert all(np.allclose(servo[0], cell.q_home[:6]) for servo in controls["left"].servo)


def _drifted_capture(tmp_path, config) -> None:
    """Rewrite the recorded capture with kinect_right's extrinsic 2 cm / 2 deg off its truth."""

    frames = read_capture(tmp_path / "capture")
    T_error = perturbation(0.02, np.deg2rad(2.0), np.random.default_rng(3))
    frames[1] = replace(frames[1], T_world_camera=T_error @ frames[1].T_world_camera)
    write_capture(tmp_path / "capture", frames)


def test_run_on_a_drifted_calibration_moves_nothing(real_cell, tmp_path, capsys):
    config, controls, servers = real_cell
    _drifted_capture(tmp_path, config)
    code = main(["run", "--config", str(config), "--execute", "--yes", "--allow-recorded-camera",
                 "--preview", str(tmp_path / "p.html"), "--json"])  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and report["fault"] == "calibration_drift" and report["safe_state"] == "nothing moved"
    assert "cell calibrate" in report["failure_reason"] and report["calibration_check"]["calibration_drift"]
    assert all(control.servo == [] for control in controls.values())  # no arm was commanded, not even home
    assert all(not any(line.startswith("SET POS") for line in s.received) for s in servers)


def test_run_plans_nothing_on_a_drifted_calibration_without_execute(real_cell, tmp_path, capsys):
    config, controls, _ = real_cell
    _drifted_capture(tmp_path, config)
    code = main(["run", "--config", str(config), "--preview", str(tmp_path / "p.html"), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and report["fault"] == "calibration_drift" and report["failure_stage"] == "perceive"
    assert all(control.servo == [] for control in controls.values())


def test_accept_drift_goes_on(real_cell, tmp_path, capsys):
    config, _controls, _ = real_cell
    _drifted_capture(tmp_path, config)
    code = main(["run", "--config", str(config), "--accept-drift", "--preview", str(tmp_path / "p.html"), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["outcome"] == "planned"
    assert any("calibration drift accepted" in e for e in report["events"])
