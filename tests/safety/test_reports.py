"""Defect 10: reports that mislead.

- A grasp that closed on nothing, released, and a second attempt that finds no object
  any more: the report must say all of that, not "nothing else moved".
- `cell grasp --device foo`: the device is unknown (and which are known), not "the
  checkpoint cannot be read".
"""

from __future__ import annotations

import numpy as np
import pytest

from cell.backends.sim import sim_bimanual_cell
from cell.cli import main
from cell.dry_run import fault_injector
from cell.errors import RoutineError
from cell.pick_lift import PickLiftOptions, PickLiftRoutine
from cell.torch_device import available_devices, check_device
from grasping.candidates import GraspCandidates
from robots import load_cell
from sim_cell.sim_cell import SimCell
from tests.cell.scripted_plan import bar_candidates, bar_object, scripted_plan


def test_a_retry_after_a_grasp_on_nothing_reports_what_really_happened():
    cell = load_cell()
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    routine = PickLiftRoutine(hardware, cell, bar_candidates, PickLiftOptions(attempts=2),
                              planner=scripted_plan, validate=lambda *a, **k: None, lift_probe=world.object_lift,
                              on_stage=fault_injector(world, "gripper_empty"))  # fmt: skip
    with hardware:
        report = routine.run()
    # the second attempt no longer finds the bar (the fault moved it off the table) ...
    assert (report.failure_stage, report.fault, report.attempts) == ("perceive", "perception_failed", 2)
    # ... but the cell did move: it grasped, closed on nothing, released and went home
    assert "nothing" not in report.safe_state and report.safe_state == "arms at home, grippers open"
    (first,) = report.earlier_attempts
    assert (first.attempt, first.failure_stage, first.fault, first.safe_state) == (1, "grasp_check", "gripper_empty",
                                                                                   "released and home")  # fmt: skip
    summary = report.summary()
    assert "on attempt 2 of 2" in summary and "attempt 1 failed at grasp_check (gripper_empty)" in summary
    assert report.to_dict()["earlier_attempts"][0]["fault"] == "gripper_empty"


def test_a_plan_only_run_still_says_nothing_moved():
    cell = load_cell()
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    with hardware:
        report = PickLiftRoutine(hardware, cell, lambda p: GraspCandidates.empty(), PickLiftOptions(execute=False),
                                 planner=scripted_plan).run()  # fmt: skip
    assert (report.failure_stage, report.fault, report.safe_state) == ("predict", "no_grasps", "nothing moved")


def test_an_unknown_device_is_named_as_such(tmp_path, capsys):
    cloud = tmp_path / "cloud.xyz"
    np.savetxt(cloud, np.random.default_rng(0).uniform(-0.2, 0.2, (200, 3)))
    code = main(["grasp", "--cloud", str(cloud), "--device", "foo"])
    err = capsys.readouterr().err
    assert code == 2
    assert "--device 'foo'" in err and "'cpu'" in err and "checkpoint" not in err


@pytest.mark.parametrize("device", ["cuda:7", "cuda:99"])
def test_a_missing_gpu_is_named_as_such(device):
    if device in available_devices():
        pytest.skip(f"{device} exists here")
    with pytest.raises(RoutineError, match="not available on this machine"):
        check_device(device)
    assert check_device("cpu") == "cpu"
