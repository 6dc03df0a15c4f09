"""The value types a pick-lift plan is made of: segments, gripper commands, the plan."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from grasping.grasp import BimanualGrasp, Grasp
from planning.rejection import Rejection

SEGMENT_NAMES: tuple[str, ...] = (
    "approach_transit",
    "approach",
    "close",
    "lift",
    "hold",
    "set_down",
    "open",
    "retreat",
    "home",
)
ARMS: tuple[str, ...] = ("left", "right")


@dataclass(frozen=True)
class Segment:
    """One named phase of the plan, from t0 to t1 [s] on the plan's clock."""

    name: str
    t0: float
    t1: float


@dataclass(frozen=True)
class GripperCommand:
    """Move one gripper at time t [s]: "open" or "close" to `width` [m] with `force` [N]."""

    t: float
    arm: str
    action: str
    width: float
    force: float


@dataclass(frozen=True)
class PickLiftPlan:
    """A timed pick-lift trajectory of both arms.

    t: (T,) [s] on a fixed-rate grid from 0; q: (T, 12) [rad], left joints then right;
    qd: (T, 12) [rad/s]; qdd: (T, 12) [rad/s^2]. `segments` covers [0, t[-1]] in the
    order of `SEGMENT_NAMES`. `pair_index` is the pair's row in the candidates the
    planner was given, `origin` its index in the grasp source's own output (None: not
    known). `assignment` maps each arm to the grasp of `pair` it takes ("first" or
    "second"). `widths` (T, 2) is each gripper's commanded opening [m] over time (what
    the collision checks assumed). `rejected` holds why better-ranked pairs failed;
    `timings` the planner's time per stage [s].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    segments: tuple[Segment, ...]
    gripper_commands: tuple[GripperCommand, ...]
    pair: BimanualGrasp
    pair_index: int
    assignment: dict[str, str]
    widths: np.ndarray
    rejected: tuple[Rejection, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)
    origin: int | None = None

    @property
    def duration(self) -> float:
        """[s]"""
        return float(self.t[-1])

    def segment(self, name: str) -> Segment:
        for seg in self.segments:
            if seg.name == name:
                return seg
        raise KeyError(f"segment {name!r} does not exist. Available segments: {[s.name for s in self.segments]}")

    def grasp_for(self, arm: str) -> Grasp:
        """The `Grasp` the given arm executes."""
        return getattr(self.pair, self.assignment[arm])

    def sample(self, t: float) -> np.ndarray:
        """q (12,) at time t [s], linearly interpolated between samples."""
        return np.array([np.interp(t, self.t, self.q[:, j]) for j in range(self.q.shape[1])])
