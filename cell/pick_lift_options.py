"""The pick-lift routine's settings (a light module: the command line reads its defaults)."""

from __future__ import annotations

from dataclasses import dataclass

from cell.errors import RoutineError
from robots import robotiq_2f140


@dataclass(frozen=True)
class PickLiftOptions:
    """Routine settings.

    top_k: how many of the best pairs the planner may try.
    grip_force [N]: closing force (2F-140: 10-125 N); None: the plan's (its gripper
        commands), or 60 N without one. grip_speed [m/s]: 0.03-0.25.
    n_points: points of the registered cloud given to the network.
    min_lift_fraction: where the object's rise can be measured (simulation), it must
        rise at least this fraction of the planned lift to count as lifted.
    execute: False plans and validates only; nothing is told to move.
    home_speed_scale: fraction of the joint limits for the initial homing move.
    attempts: how many grasps to try when one closes on nothing (1: no retry).
    """

    top_k: int = 512
    grip_force: float | None = None
    grip_speed: float = 0.1
    n_points: int = 2048
    min_lift_fraction: float = 0.5
    execute: bool = True
    home_speed_scale: float = 0.5
    seed: int = 0
    attempts: int = 1
    retry_exclusion: float = 0.03  # [m] control-point distance under which a pair counts as the failed one
    max_settle: float = 0.3  # [rad] arms up to this far off a lift's or retreat's start blend into it
    settle_time: float = 1.0  # [s] over which that blend happens
    set_down_release_height: float = (
        0.05  # [m] a grip lost this close above the set-down pose is the table taking the object
    )
    set_down_max_following_error: float = 0.08  # [rad] arms pushed this far off their path have set the object down
    set_down_release_fraction: float = 0.5  # the arms carrying less than this of the weight they held: the table has it
    set_down_min_held_weight: float = 20.0  # [N] a lighter load is not told apart from the force sensors' noise
    accept_drift: bool = False  # go on from a capture that reports calibration_drift (default: stop there)

    def __post_init__(self) -> None:
        if not isinstance(self.attempts, int) or self.attempts < 1:
            raise RoutineError(f"attempts must be a whole number >= 1, got {self.attempts!r}")
        lo, hi = robotiq_2f140.GRIP_FORCE_RANGE
        if self.grip_force is not None and not lo <= self.grip_force <= hi:
            raise RoutineError(f"grip_force {self.grip_force} N is outside the 2F-140's range [{lo}, {hi}] N")
        if not self.set_down_max_following_error > 0.0:
            raise RoutineError(f"set_down_max_following_error must be > 0 rad, got {self.set_down_max_following_error}")
        if not 0.0 < self.set_down_release_fraction < 1.0:
            raise RoutineError(f"set_down_release_fraction must be in (0, 1), got {self.set_down_release_fraction}")
        if not self.set_down_min_held_weight > 0.0:
            raise RoutineError(f"set_down_min_held_weight must be > 0 N, got {self.set_down_min_held_weight}")
        if not 0.0 < self.min_lift_fraction <= 1.0:
            raise RoutineError(f"min_lift_fraction must be in (0, 1], got {self.min_lift_fraction}")
