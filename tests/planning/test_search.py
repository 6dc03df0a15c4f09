"""The first-feasible-pair search and the full pick-lift plan on a box scene."""

from dataclasses import replace

import numpy as np
import pytest

from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp, Grasp
from planning import (
    NoFeasiblePairError,
    PlannerOptions,
    PlanningError,
    PlanStage,
    PlanValidationError,
    RejectionCode,
    plan_pick_lift,
    validate_plan,
)
from planning.example_scenes import BOX_CENTER, BOX_HALF, box_cloud, grasp_pose, side_pair
from planning.pick_lift_plan import SEGMENT_NAMES
from planning.search import lift_heights
from robots import ur5e


def test_box_plan_is_complete_validated_and_within_limits(cell, box_plan, box_points, q_home):
    plan = box_plan
    assert [s.name for s in plan.segments] == list(SEGMENT_NAMES)
    assert plan.q.shape == (len(plan.t), 12) and plan.qd.shape == plan.q.shape
    assert np.allclose(np.diff(plan.t), 1 / 125.0)
    assert np.allclose(plan.q[0], q_home) and np.allclose(plan.q[-1], q_home)
    assert np.all(np.abs(plan.qd) <= np.tile(ur5e.QD_MAX, 2) + 1e-9)
    assert np.all(np.abs(plan.qdd) <= np.tile(ur5e.QDD_MAX, 2) + 1e-9)
    assert np.all(np.abs(np.diff(plan.qdd, axis=0)) * 125.0 <= np.tile(ur5e.QDDD_MAX, 2) * (1 + 1e-6))  # jerk
    assert np.all((plan.q >= np.tile(ur5e.Q_MIN, 2)) & (plan.q <= np.tile(ur5e.Q_MAX, 2)))
    # The natural assignment: the left arm (+y) takes the +y grasp.
    assert plan.assignment == {"left": "first", "right": "second"}
    assert [c.action for c in plan.gripper_commands] == ["open", "open", "close", "close", "open", "open"]
    assert np.isclose(plan.gripper_commands[2].t, plan.segment("close").t0)
    assert plan.timings["total"] > 0 and "first_feasible_pair" in plan.timings
    validate_plan(cell, plan, box_points)  # raises if anything is off


def test_grasps_are_reached_exactly_at_the_end_of_the_approach(cell, box_plan):
    k = int(np.argmin(np.abs(box_plan.t - box_plan.segment("approach").t1)))
    T_left, T_right = cell.grasp_poses(box_plan.q[k])
    pair = box_plan.pair
    for T, grasp in ((T_left, pair.first), (T_right, pair.second)):
        assert np.allclose(T[:3, 3], grasp.pose[:3, 3], atol=1e-6)
        assert np.allclose(T[:3, 2], grasp.approach, atol=1e-6)  # same approach (maybe flipped about it)


def test_tcps_keep_their_relative_pose_during_the_lift(cell, box_plan):
    plan = box_plan
    t0, t1 = plan.segment("lift").t0, plan.segment("set_down").t1
    idx = np.flatnonzero((plan.t >= t0) & (plan.t <= t1))
    rel = []
    heights = []
    for k in idx:
        T_l, T_r = cell.grasp_poses(plan.q[k])
        rel.append(np.linalg.inv(T_l) @ T_r)
        heights.append(T_l[2, 3])
    rel = np.array(rel)
    assert np.max(np.linalg.norm(rel[:, :3, 3] - rel[0, :3, 3], axis=1)) < 1e-3
    assert np.max(np.abs(rel[:, :3, :3] - rel[0, :3, :3])) < 1e-3
    assert np.max(heights) - heights[0] == pytest.approx(PlannerOptions().lift_height, abs=1e-3)


def test_a_lift_the_arms_cannot_follow_stops_lower_but_not_below_the_minimum(cell, box_points, q_home):
    pair = GraspCandidates.from_pairs([side_pair()])
    options = PlannerOptions(lift_height=0.9, min_lift_height=0.15, plan_home=False)  # 0.9 m is out of reach
    plan = plan_pick_lift(cell, pair, box_points, q_home, options)
    lift = plan.segment("lift")
    z = [cell.grasp_poses(plan.q[int(np.argmin(np.abs(plan.t - t)))])[0][2, 3] for t in (lift.t0, lift.t1)]
    rise = z[1] - z[0]
    assert 0.15 - 1e-6 <= rise < 0.9 and np.min(np.abs(np.array(lift_heights(options)) - rise)) < 1e-4
    validate_plan(cell, plan, box_points)
    with pytest.raises(NoFeasiblePairError, match="lift infeasible"):
        plan_pick_lift(cell, pair, box_points, q_home, PlannerOptions(lift_height=0.9, min_lift_height=0.9))
    with pytest.raises(PlanningError, match="min_lift_height"):
        PlannerOptions(min_lift_height=0.2)


def test_a_lift_out_of_reach_straight_up_leans_towards_the_arms_and_sets_down_where_it_started(cell, q_home):
    centre = BOX_CENTER + [0.2, 0.0, 0.0]  # 0.75 m in front of the bases: 0.5 m straight up is out of reach
    points = box_cloud(centre, BOX_HALF, 3000, np.random.default_rng(0))
    pair = GraspCandidates.from_pairs([side_pair(centre)])
    upright = PlannerOptions(lift_height=0.5, min_lift_height=0.5, lift_tilts=(0.0,), plan_home=False)
    with pytest.raises(NoFeasiblePairError, match="lift infeasible"):
        plan_pick_lift(cell, pair, points, q_home, upright)
    plan = plan_pick_lift(cell, pair, points, q_home, replace(upright, lift_tilts=(0.0, 0.5236)))
    lift, set_down = plan.segment("lift"), plan.segment("set_down")
    start, top, end = (cell.grasp_poses(plan.sample(t))[0][:3, 3] for t in (lift.t0, lift.t1, set_down.t1))
    assert top[2] - start[2] == pytest.approx(0.5, abs=1e-3)
    assert start[0] - top[0] == pytest.approx(0.5 * np.tan(0.5236), abs=0.02)  # towards the bases (-x)
    assert np.allclose(end, start, atol=1e-3)
    validate_plan(cell, plan, points)
    with pytest.raises(PlanningError, match="lift_tilts"):
        PlannerOptions(lift_tilts=())


def test_pair_putting_the_grippers_into_each_other_is_rejected_with_that_reason(cell, box_points, q_home):
    top = BOX_CENTER + [0.0, 0.0, BOX_HALF[2]]
    a = Grasp(grasp_pose(top + [0.0, 0.02, 0.0], [0, 0, -1], [1, 0, 0]), 0.13)
    b = Grasp(grasp_pose(top - [0.0, 0.02, 0.0], [0, 0, -1], [1, 0, 0]), 0.13)
    with pytest.raises(NoFeasiblePairError) as info:
        plan_pick_lift(cell, GraspCandidates.from_pairs([BimanualGrasp(a, b, 0.9)]), box_points, q_home)
    rejections = info.value.rejections
    assert sorted(r.assignment for r in rejections) == [0, 1]  # both assignments tried
    assert {(r.pair, r.stage, r.code) for r in rejections} == {
        (0, PlanStage.DEPLOYABILITY, RejectionCode.GRIPPERS_OVERLAP)
    }, [str(r) for r in rejections]


def test_a_plan_failing_its_final_validation_turns_its_pair_down_and_the_search_goes_on(
    cell, box_points, q_home, monkeypatch
):
    import planning.search as search

    checked = []

    def fails_first(cell_, plan, *args, **kwargs):
        checked.append(plan.origin)
        if len(checked) == 1:  # as a transit OMPL found can, once timed
            raise PlanValidationError("at t = 1.250 s (segment approach_transit): ...", RejectionCode.OBJECT_COLLISION)
        validate_plan(cell_, plan, *args, **kwargs)

    monkeypatch.setattr(search, "validate_plan", fails_first)
    pair = side_pair()
    plan = plan_pick_lift(cell, GraspCandidates.from_pairs([pair, pair]), box_points, q_home,
                          PlannerOptions(plan_home=False))  # fmt: skip
    assert len(checked) == 2 and plan.pair_index in (0, 1)
    first = plan.rejected[0]
    assert (first.pair, first.stage, first.code) == (0, PlanStage.VALIDATION, RejectionCode.OBJECT_COLLISION)

    def never_valid(*args, **kwargs):
        raise PlanValidationError("joint 3 of the left arm exceeds its velocity limit")

    monkeypatch.setattr(search, "validate_plan", never_valid)
    with pytest.raises(NoFeasiblePairError, match="validation / invalid_plan") as info:
        plan_pick_lift(cell, GraspCandidates.from_pairs([pair]), box_points, q_home, PlannerOptions(plan_home=False))
    assert (PlanStage.VALIDATION, RejectionCode.INVALID_PLAN) in {(r.stage, r.code) for r in info.value.rejections}


def test_cheap_rejections_and_the_first_feasible_pair_wins(cell, box_points, q_home):
    good = side_pair()
    below = Grasp(grasp_pose(BOX_CENTER + [0.0, 0.0, -0.05], [0, 0, 1], [1, 0, 0]), 0.1)
    far = Grasp(grasp_pose([0.6, 0.7, 0.3], [1, 0, 0], [0, 1, 0]), 0.1)
    source_order = [good, BimanualGrasp(below, good.second, 0.99), BimanualGrasp(good.first, far, 0.95)]
    candidates = GraspCandidates.from_pairs(source_order)[np.array([1, 2, 0])]  # ranked: below, far, good
    plan = plan_pick_lift(cell, candidates, box_points, q_home, PlannerOptions(plan_home=False))
    assert plan.pair_index == 2 and plan.origin == 0  # the row planned, and its index in the source's output
    assert plan.segments[-1].name == "retreat"
    codes = {(r.pair, r.code) for r in plan.rejected}
    assert (0, RejectionCode.APPROACH_FROM_BELOW) in codes
    assert (1, RejectionCode.OUT_OF_REACH) in codes or (1, RejectionCode.NO_IK) in codes
    assert all(r.stage is PlanStage.DEPLOYABILITY for r in plan.rejected if r.code == RejectionCode.APPROACH_FROM_BELOW)
    assert "approaches from below" in str(plan.rejected[0])


def test_bad_input_raises_planning_errors(cell, box_points, q_home):
    pair = GraspCandidates.from_pairs([side_pair()])
    with pytest.raises(PlanningError, match="empty"):
        plan_pick_lift(cell, GraspCandidates.empty(), box_points, q_home)
    with pytest.raises(PlanningError, match="GraspCandidates.from_pairs"):
        plan_pick_lift(cell, [side_pair()], box_points, q_home)
    with pytest.raises(PlanningError, match=r"\(12,\)"):
        plan_pick_lift(cell, pair, box_points, q_home[:6])
    with pytest.raises(PlanningError, match="planner"):
        PlannerOptions(planner="AStar")
    with pytest.raises(PlanningError, match="NaN"):
        plan_pick_lift(cell, pair, np.vstack([box_points, [np.nan, 0.0, 0.0]]), q_home)
    with pytest.raises(PlanningError, match="empty"):
        plan_pick_lift(cell, pair, np.zeros((0, 3)), q_home)
    with pytest.raises(PlanningError, match="at least 64"):
        plan_pick_lift(cell, pair, box_points[:10], q_home)


def test_time_budget_stops_the_search_with_that_reason(cell, box_points, q_home):
    with pytest.raises(NoFeasiblePairError) as info:
        plan_pick_lift(
            cell, GraspCandidates.from_pairs([side_pair()]), box_points, q_home, PlannerOptions(time_budget=1e-9)
        )
    last = info.value.rejections[-1]
    assert (last.stage, last.code, last.assignment) == (PlanStage.SEARCH, RejectionCode.OUT_OF_TIME, None)
    assert "time budget" in last.detail


def test_mink_lift_keeps_the_relative_pose_too(cell, box_points, q_home):
    plan = plan_pick_lift(
        cell,
        GraspCandidates.from_pairs([side_pair()]),
        box_points,
        q_home,
        PlannerOptions(cartesian_solver="mink", plan_home=False),
    )
    idx = np.flatnonzero((plan.t >= plan.segment("lift").t0) & (plan.t <= plan.segment("lift").t1))
    rel = np.array([np.linalg.inv(a) @ b for a, b in (cell.grasp_poses(plan.q[k]) for k in idx)])
    assert np.max(np.linalg.norm(rel[:, :3, 3] - rel[0, :3, 3], axis=1)) < 1e-3


def test_an_approach_without_a_solution_is_solved_once_per_ik_option_and_a_repeated_grasp_not_again(
    cell, box_points, q_home
):
    from planning.errors import CartesianError
    from planning.search import PickLiftSearch

    search = PickLiftSearch(cell, box_points)
    solved, solve_arm = [], search.cartesian.solve_arm

    def right_approach_breaks(arm, targets, q0):
        solved.append((arm, q0.tobytes()))
        if arm == 1:
            raise CartesianError(f"right arm: joint jump at knot 1 (test, from {len(solved)})")
        return solve_arm(arm, targets, q0)

    search.cartesian.solve_arm = right_approach_breaks
    pair = side_pair()
    outcome = search.screen_assignment(0, pair, 0, q_home)
    assert outcome.code == RejectionCode.LINE_INFEASIBLE and outcome.stage == PlanStage.APPROACH
    right = [s for s in solved if s[0] == 1]
    n_right_options = len(search.arm_options(1, pair.second, q_home[6:]))
    assert len(right) == len(set(right)) <= n_right_options  # each option once, not once per left option
    assert len(search.arm_options(0, pair.first, q_home[:6])) * n_right_options > len(right)  # fewer than the combos
    assert "(test, from" in outcome.detail and outcome.detail == search.screen_assignment(1, pair, 0, q_home).detail
    assert len([s for s in solved if s[0] == 1]) == len(right)  # the same grasps again: nothing solved again
