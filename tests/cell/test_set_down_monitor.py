"""The set-down monitor: the table taking the weight (force), or pushing the arms off their path."""

from __future__ import annotations

import pytest

from cell.errors import RoutineError
from cell.gripper_steps import RELEASE_POLLS, SetDownMonitor
from cell.pick_lift_options import PickLiftOptions

EMPTY = 3.0  # [N] the sensors' reading with empty grippers: an offset, not a load


class FakeCell:
    """What the monitor reads: grips, the tools' summed vertical force, the following error."""

    def __init__(self, forces: list[float | None], following_error: float | None = 0.0) -> None:
        self.forces = list(forces)  # one reading per poll; the last one repeats
        self.error = following_error
        self.held = {"left": True, "right": True}

    def holding(self) -> dict[str, bool]:
        return dict(self.held)

    def vertical_tool_force(self) -> float | None:
        return self.forces.pop(0) if len(self.forces) > 1 else self.forces[0]

    def following_error(self) -> float | None:
        return self.error


def _polls(monitor: SetDownMonitor, n: int) -> list[str | None]:
    return [monitor() for _ in range(n)]


def test_the_weight_leaving_the_arms_stops_them_after_several_polls():
    held = EMPTY - 30.0  # 30 N carried pulls the tools down
    cell = FakeCell([held, held, EMPTY - 10.0])  # then the table takes two thirds of it
    monitor = SetDownMonitor(cell, 0.08, empty_force=EMPTY)  # type: ignore[arg-type]
    reasons = _polls(monitor, 2 + RELEASE_POLLS)
    assert reasons[:-1] == [None] * (1 + RELEASE_POLLS) and "fell from 30.0 N to 10.0 N" in reasons[-1]
    assert monitor.met_resistance


def test_one_light_reading_is_noise_not_the_table():
    held, light = EMPTY - 30.0, EMPTY - 5.0
    cell = FakeCell([held, light, held, light, held] * 4)
    monitor = SetDownMonitor(cell, 0.08, empty_force=EMPTY)  # type: ignore[arg-type]
    assert _polls(monitor, 20) == [None] * 20 and not monitor.met_resistance


@pytest.mark.parametrize(
    "forces, empty", [([EMPTY - 12.0, EMPTY], EMPTY), ([None], EMPTY), ([EMPTY - 30.0, EMPTY], None)],
    ids=["too light to tell", "no sensor", "never zeroed"],
)  # fmt: skip
def test_without_a_trusted_weight_only_the_following_error_stops_the_arms(forces, empty):
    cell = FakeCell(forces, following_error=0.02)
    monitor = SetDownMonitor(cell, 0.08, empty_force=empty, min_held_weight=20.0)  # type: ignore[arg-type]
    assert _polls(monitor, 10) == [None] * 10
    cell.error = 0.1
    assert "pushed 0.100 rad off their path" in monitor() and monitor.met_resistance


def test_a_gripper_letting_go_is_reported_before_the_weight():
    cell = FakeCell([EMPTY - 30.0, EMPTY])
    monitor = SetDownMonitor(cell, 0.08, empty_force=EMPTY)  # type: ignore[arg-type]
    monitor()
    cell.held["left"] = False
    assert "left gripper lost the object" in monitor() and not monitor.met_resistance


@pytest.mark.parametrize("field, value", [("set_down_release_fraction", 1.0), ("set_down_release_fraction", 0.0),
                                          ("set_down_min_held_weight", -1.0)])  # fmt: skip
def test_bad_set_down_thresholds_are_refused(field, value):
    with pytest.raises(RoutineError, match=field):
        PickLiftOptions(**{field: value})
