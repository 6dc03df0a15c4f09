"""The pick-lift routine in the simulated cell: a full lift, and each injected fault caught.

The plan comes from a scripted planner (tests/cell/scripted_plan.py) and the pair from
a fixed grasp source, so these tests check the routine and the simulated devices, not
the planner's or the network's choices; perception is the real registration.
"""

from __future__ import annotations

import numpy as np
import pytest

from cell.backends.sim import sim_bimanual_cell
from cell.dry_run import EXPECTED_FAULT, SIM_FAULTS, fault_injector
from cell.errors import RoutineError
from cell.grasp_sources import ModelGraspSource, model_checkpoint_available
from cell.pick_lift import PickLiftOptions, PickLiftRoutine
from cell.stages import Fault, Stage
from planning import PlanStage, RejectionCode
from robots import load_cell
from sim_cell.sim_cell import SimCell
from tests.cell.scripted_plan import LIFT, bar_candidates, bar_object, bar_pair, scripted_plan


@pytest.fixture(scope="module")
def cell():
    return load_cell()


def _run(cell, fault=None, options=PickLiftOptions()):
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    routine = PickLiftRoutine(
        hardware,
        cell,
        bar_candidates,
        options=options,
        planner=scripted_plan,
        validate=lambda *args, **kwargs: None,
        lift_probe=world.object_lift,
        on_stage=fault_injector(world, fault),
    )
    hardware.connect()  # left connected so the tests can read the devices afterwards
    return routine.run(), world, hardware


def test_full_pick_lift_succeeds_by_physics(cell):
    report, world, hardware = _run(cell)
    assert report.success and report.outcome == "lifted" and report.fault is None
    assert report.object_lift == pytest.approx(LIFT, abs=0.015)
    assert report.planned_lift == pytest.approx(LIFT, abs=1e-6)
    assert all(w == pytest.approx(0.06, abs=0.003) for w in report.grip_widths.values())
    assert [s.name for s in report.stages][-1] == "home_return" and all(s.ok for s in report.stages)
    assert abs(world.object_lift()) < 0.01  # set back down
    np.testing.assert_allclose(hardware.joint_positions(), cell.q_home, atol=5e-3)
    assert not any(hardware.holding().values())
    d = report.to_dict()
    assert d["success"] and set(d["stage_timings"]) == {s.name for s in report.stages}


def test_plan_only_moves_nothing(cell):
    report, _world, hardware = _run(cell, options=PickLiftOptions(execute=False))
    assert report.outcome == "planned" and not report.success
    assert report.artifacts.plan is not None and report.artifacts.cloud is not None
    np.testing.assert_allclose(hardware.joint_positions(), cell.q_home, atol=1e-3)
    assert "approach" not in report.stage_timings and "home" not in report.stage_timings


@pytest.mark.parametrize("fault", SIM_FAULTS)
def test_each_injected_fault_is_caught(cell, fault):
    report, world, hardware = _run(cell, fault)
    stage, kind = EXPECTED_FAULT[fault]
    assert not report.success and report.outcome == "failed"
    assert (report.failure_stage, report.fault) == (stage, kind), report.summary()
    assert isinstance(report.fault, Fault) and isinstance(report.failure_stage, Stage)
    assert report.stages[-1].name == stage and not report.stages[-1].ok
    world.advance(0.5)
    q_a = hardware.joint_positions()
    world.advance(0.5)
    assert np.max(np.abs(hardware.joint_positions() - q_a)) < 1e-3  # left at rest
    if fault == "gripper_empty":
        assert report.safe_state == "released and home"
        np.testing.assert_allclose(hardware.joint_positions(), cell.q_home, atol=5e-3)
        assert min(hardware.grippers[s].width for s in ("left", "right")) > 0.13
    elif fault == "object_slip":
        assert "grippers open" in report.safe_state
        assert world.object_lift() < LIFT / 2  # it did fall out
    elif fault == "arm_stop":
        assert hardware.faults() == {"left": "protective stop"}
        assert "protective stop" in report.safe_state
    elif fault == "camera_empty":
        assert "valid depth" in report.failure_reason
        np.testing.assert_allclose(hardware.joint_positions(), cell.q_home, atol=1e-3)


def test_a_blocked_homing_move_moves_nothing(cell):
    q_start = cell.q_home.copy()
    q_start[1], q_start[2] = -0.3, 1.6  # left forearm and wrist down in the table
    world = SimCell(cell, bar_object(), np.eye(4), q_start=q_start)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    hardware.connect()
    report = PickLiftRoutine(hardware, cell, bar_candidates, planner=scripted_plan).run()
    assert (report.failure_stage, report.fault, report.safe_state) == ("home", "home_blocked", "nothing moved")
    assert "table" in report.failure_reason
    np.testing.assert_allclose(hardware.joint_positions(), q_start, atol=1e-9)


def test_the_network_as_grasp_source_runs_the_routine(cell, tmp_path):
    """The shipped BiGraspFormer through `ModelGraspSource`: ranked pairs in the world frame
    reach the planner; whatever it decides, the report is a clean outcome."""
    if not model_checkpoint_available():
        pytest.skip("no shipped checkpoint")
    source = ModelGraspSource()  # the network's own grasps (an untrained one's all start inside the bar)
    seen = {}

    def planner(cell_model, candidates, points, q_start):
        seen["candidates"], seen["points"] = candidates, points
        return scripted_plan(cell_model, bar_candidates(), points, q_start)

    world = SimCell(cell, bar_object(), np.eye(4))
    hardware = sim_bimanual_cell(world, camera_noise=False)
    hardware.connect()
    report = PickLiftRoutine(hardware, cell, source, planner=planner, validate=lambda *a, **k: None,
                             options=PickLiftOptions(execute=False)).run()  # fmt: skip
    assert report.outcome == "planned", report.summary()
    candidates = seen["candidates"]
    qualities = candidates.quality
    assert len(qualities) == report.n_pairs > 10 and np.all(np.diff(qualities) <= 0)
    assert candidates.source == "bigraspformer" and candidates.origin.tolist() == list(range(len(candidates)))
    centre = seen["points"].mean(axis=0)
    # the poses come back in the world frame, around the cloud (not around the origin of a normalised frame)
    distances = np.linalg.norm(candidates.poses[:, 0, :3, 3] - centre, axis=1)
    assert np.median(distances) < 1.0


def test_a_second_attempt_follows_a_grasp_on_nothing(cell):
    report, _world, _hardware = _run(cell, "gripper_empty", PickLiftOptions(attempts=2))
    assert report.attempts == 2
    assert any(e.startswith("attempt 1: grasp_check / gripper_empty") for e in report.events)
    assert [s.name for s in report.stages].count("capture") == 2
    # the object now lies on the floor, outside the workspace: the second attempt sees nothing to grasp
    assert report.failure_stage == "perceive" and report.fault == "perception_failed"
    with pytest.raises(Exception, match="attempts"):
        PickLiftOptions(attempts=0)


def _run_with_slip_in_set_down(cell, when_lift_below: float):
    """The bar leaves the pads during the set-down once it is `when_lift_below` [m] above the table."""
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    aside = np.eye(4)
    aside[0, 3] = 0.15  # on the table, beside the grippers

    def on_stage(stage: str) -> None:
        if stage == "set_down":
            world.call_when(lambda w: w.object_lift() < when_lift_below, lambda w: w.move_object(aside))

    routine = PickLiftRoutine(hardware, cell, bar_candidates, planner=scripted_plan,
                              validate=lambda *a, **k: None, lift_probe=world.object_lift, on_stage=on_stage)  # fmt: skip
    hardware.connect()
    return routine.run(), world, hardware


def test_a_grip_lost_just_above_the_table_is_the_table_taking_the_object(cell):
    report, _world, hardware = _run_with_slip_in_set_down(cell, when_lift_below=0.005)
    assert report.success, report.summary()
    assert any("the table holds it" in e for e in report.events)
    np.testing.assert_allclose(hardware.joint_positions(), cell.q_home, atol=5e-3)


def test_a_grip_lost_high_in_the_set_down_is_a_drop(cell):
    report, _world, _hardware = _run_with_slip_in_set_down(cell, when_lift_below=0.09)
    assert (report.failure_stage, report.fault) == ("set_down", "object_slipped")
    assert "grippers open" in report.safe_state


def test_the_planners_rejections_reach_the_report_counted_by_code(cell):
    """A pair no arm reaches, through the real planner: the routine stops with a typed
    fault, the report keeps the typed rejections and counts them by code."""
    far = bar_candidates().transformed(np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1.5], [0, 0, 0, 1.0]]))
    world = SimCell(cell, bar_object(), np.eye(4))
    hardware = sim_bimanual_cell(world, camera_noise=False)
    hardware.connect()
    report = PickLiftRoutine(hardware, cell, lambda points: far, options=PickLiftOptions(execute=False)).run()
    assert (report.failure_stage, report.fault) == (Stage.PLAN, Fault.NO_FEASIBLE_PLAN)
    assert {(r.stage, r.code) for r in report.rejections} == {(PlanStage.DEPLOYABILITY, RejectionCode.OUT_OF_REACH)}
    assert report.to_dict()["rejections"] == {"out_of_reach": 2}  # both assignments
    assert report.to_dict()["fault"] == "no_feasible_plan"


def test_a_grasp_source_must_hand_over_grasp_candidates(cell):
    world = SimCell(cell, bar_object(), np.eye(4))
    hardware = sim_bimanual_cell(world, camera_noise=False)
    hardware.connect()
    routine = PickLiftRoutine(hardware, cell, lambda points: [bar_pair()], planner=scripted_plan,
                              options=PickLiftOptions(execute=False))  # fmt: skip
    with pytest.raises(RoutineError, match="GraspCandidates"):
        routine.run()


def test_arms_pushed_off_their_path_in_the_set_down_are_the_table_taking_the_object(cell):
    """The object meets the table early (it turned in the grasp): the arms, pushed off
    their path, stop there and the set-down ends; the grippers open and the retreat
    starts from where the arms stopped, not from the set-down's end."""
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    measured = hardware.following_error
    pushed = {"at_lift": None}

    def following_error() -> float | None:
        if world.object_lift() < 0.6 * LIFT:  # as if the table pushed back from here on
            pushed["at_lift"] = pushed["at_lift"] or world.object_lift()
            return 0.2
        return measured()

    hardware.following_error = following_error  # type: ignore[method-assign]
    # max_settle well under the 6 cm between where the arms stop and the set-down's end
    routine = PickLiftRoutine(hardware, cell, bar_candidates, planner=scripted_plan, validate=lambda *a, **k: None,
                              lift_probe=world.object_lift, options=PickLiftOptions(max_settle=0.03))  # fmt: skip
    hardware.connect()
    report = routine.run()
    assert report.success, report.summary()
    assert any("pushed 0.200 rad off their path" in e and "the table holds it" in e for e in report.events)
    assert pushed["at_lift"] == pytest.approx(0.6 * LIFT, abs=0.01)
    np.testing.assert_allclose(hardware.joint_positions(), cell.q_home, atol=5e-3)
    assert not any(hardware.holding().values())


def test_the_sim_arm_reports_where_it_is_driven(cell):
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    hardware.connect()
    assert hardware.following_error() == pytest.approx(0.0, abs=1e-3)  # at rest where it is driven
    target = world.q() + 0.05
    for k, side in enumerate(("left", "right")):
        world.data.ctrl[world.arms[side].actuators] = target[6 * k : 6 * k + 6]
    assert hardware.following_error() == pytest.approx(0.05, abs=1e-6)  # driven away, not there yet


def test_the_sim_arms_feel_the_weight_they_carry(cell):
    """The tools' force sensors read nothing with empty grippers and, holding, the object's weight."""
    world = SimCell(cell, bar_object(), np.eye(4))
    world.advance(0.2)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    read = {}

    def on_stage(stage, *args, **kwargs) -> None:
        read[str(stage)] = hardware.vertical_tool_force()

    routine = PickLiftRoutine(hardware, cell, bar_candidates, planner=scripted_plan, validate=lambda *a, **k: None,
                              lift_probe=world.object_lift, on_stage=on_stage)  # fmt: skip
    hardware.connect()
    assert routine.run().success
    weight = bar_object().mass * 9.81
    assert read["approach"] == pytest.approx(0.0, abs=0.2)
    assert read["hold_check"] == pytest.approx(-weight, rel=0.1)  # the arms carry it: it pulls their tools down


def test_the_table_taking_the_weight_ends_the_set_down_where_the_arms_are(cell):
    """With the force sensors trusted for the bar's weight, the set-down ends when the table
    takes the object's weight off the arms; the routine opens, retreats from where the
    arms stopped and goes home."""
    options = PickLiftOptions(set_down_min_held_weight=5.0)  # the bar weighs 10.6 N
    report, world, hardware = _run(cell, options=options)
    assert report.success, report.summary()
    taken = [e for e in report.events if "the table has the object: the arms' load fell from 10." in e]
    assert len(taken) == 1 and "the table holds it" in taken[0]
    assert abs(world.object_lift()) < 0.01
    np.testing.assert_allclose(hardware.joint_positions(), cell.q_home, atol=5e-3)
    assert not any(hardware.holding().values())
