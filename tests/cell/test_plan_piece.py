"""A piece of a plan validated on its own: a piece that carries the object carries it from the grasp."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from cell.plan_piece import blend_into, configuration_at, grasp_configuration, plan_piece, plan_time_of
from planning import PlanValidationError, validate_plan
from planning.validation import check_limits
from tests.cell.scripted_plan import LIFT, bar_candidates, bar_pair, scripted_plan


@pytest.fixture(scope="module")
def cell():
    return robots.load_cell()


@pytest.fixture(scope="module")
def bar_plan(cell):
    return scripted_plan(cell, bar_candidates(), None, cell.q_home)


def _bar_with_overhangs() -> np.ndarray:
    """The bar's top as seen, plus a small overhang beside each palm a LIFT above its grasp
    (a stool's seat over the leg it is held by): where the palms are during the hold if
    the object stayed on the table; carried up with it, always clear of them."""
    rng = np.random.default_rng(0)
    bar = np.column_stack([rng.uniform(-0.03, 0.03, 600), rng.uniform(-0.3, 0.3, 600), np.full(600, 0.06)])
    overhangs = []
    for grasp in (bar_pair().first, bar_pair().second):
        centre = grasp.pose[:3, :3] @ np.array([0.06, 0.0, -0.10]) + grasp.pose[:3, 3] + [0.0, 0.0, LIFT]
        overhangs.append(centre + rng.uniform(-0.008, 0.008, (100, 3)))
    return np.vstack([bar, *overhangs])


def test_a_hold_that_starts_where_the_arms_sagged_carries_the_object(cell, bar_plan) -> None:
    points = _bar_with_overhangs()
    hold = plan_piece(bar_plan, ("hold",))
    sagged = blend_into(hold, np.full(12, 0.003), 1.0)  # holding the weight, the arms sag a little
    grasp = grasp_configuration(bar_plan)
    validate_plan(cell, sagged, points, carry_from=grasp)  # the overhangs went up with the bar
    validate_plan(cell, plan_piece(bar_plan, ("set_down",)), points, carry_from=grasp)
    with pytest.raises(PlanValidationError, match="palm|gripper_body"):
        validate_plan(cell, sagged, points, carry_from=hold.q[0])  # the object left where it was seen
    with pytest.raises(PlanValidationError, match="carry_from"):
        validate_plan(cell, sagged, points)  # a piece cannot say where the object was grasped


@pytest.mark.parametrize("offset,settle_time", [(0.003, 1.0), (0.05, 1.0), (0.01, 0.2), (0.05, 0.3)])
def test_a_blend_stays_within_the_joint_limits_jerk_included(bar_plan, offset, settle_time) -> None:
    # A set-down starting off its planned start, blended in quickly (a piece shorter than
    # the settle time blends over its own length): slowed down until velocity,
    # acceleration and jerk are within the UR5e's limits (a fast fade breaks the jerk first).
    set_down = plan_piece(bar_plan, ("set_down",))
    blended = blend_into(set_down, np.full(12, offset) * np.sign(np.arange(12) % 2 - 0.5), settle_time)
    check_limits(blended)
    assert blended.t[-1] >= set_down.t[-1]


def test_a_time_along_a_stretched_blend_maps_back_to_where_the_plan_drove_the_arms(bar_plan) -> None:
    # An abort inside a blended set-down: the plan time it is mapped to must be the plan's
    # point the arms were sent to, or a grip lost high up reads as one lost near the table.
    t0, t1 = bar_plan.segment("set_down").t0, bar_plan.segment("set_down").t1
    set_down = plan_piece(bar_plan, ("set_down",))
    settle_time = 0.2
    blended = blend_into(set_down, np.full(12, 0.05) * np.sign(np.arange(12) % 2 - 0.5), settle_time)
    stretch = blended.t[-1] / set_down.t[-1]
    assert stretch > 1.5  # slowed down enough that ignoring it would misplace the abort
    for fraction in (0.4, 0.6, 0.9):
        t_sent = fraction * blended.t[-1]  # past the fade: the offset is gone
        assert t_sent > settle_time * stretch
        sent_q = np.array([np.interp(t_sent, blended.t, blended.q[:, j]) for j in range(12)])
        t_plan = plan_time_of(blended, t_sent, t0, set_down.t[-1])
        assert t0 < t_plan < t1
        np.testing.assert_allclose(configuration_at(bar_plan, t_plan), sent_q, atol=1e-3)
    assert plan_time_of(set_down, 0.5, t0, set_down.t[-1]) == pytest.approx(t0 + 0.5)  # unblended: the same clock
