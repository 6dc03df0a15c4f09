"""Why the planner turned a candidate pair down: typed stages, codes and rejections.

The search (`planning.search`) runs its tests in stages, cheapest first; the first one a
pair (with one assignment of its grasps to the arms) fails rejects it with a
`Rejection(pair, assignment, stage, code, detail)`. Code branches on `stage` and `code`;
`detail` is for people. Reports and benchmarks count by code (`count_by_code`).

`RejectionCode` is an `IntEnum` with `OK = 0`, so the vectorised deployability filter
(`planning.deployability`) hands back plain integer arrays of codes that compare
against the members (`codes == RejectionCode.OUT_OF_REACH`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum, StrEnum


class PlanStage(StrEnum):
    """The search's stages, in the order a pair meets them."""

    DEPLOYABILITY = "deployability"  # the vectorised filter: reach, approach, table, fingers, overlap
    IK = "ik"  # closed-form IK of the grasp and the pre-grasp on one branch
    GRASP = "grasp"  # collision at the grasp (fingers may touch the object)
    PREGRASP = "pregrasp"  # collision at the pre-grasp (nothing may touch)
    APPROACH = "approach"  # the straight approach, pre-grasp to grasp
    LIFT = "lift"  # the coordinated lift with the object in both hands
    TRANSIT = "transit"  # start -> pre-grasp (OMPL and the via routes)
    HOME_TRANSIT = "home_transit"  # pre-grasp -> start
    VALIDATION = "validation"  # the assembled, timed plan's final check (`validate_plan`)
    SEARCH = "search"  # the search itself (its time budget)


class RejectionCode(IntEnum):
    """What was wrong. `OK` (0) marks a pass in the filter's code arrays."""

    OK = 0
    # the deployability filter, in the order it reports them
    APPROACH_FROM_BELOW = 1
    BELOW_TABLE = 2
    OUT_OF_REACH = 3
    CLOSES_ON_AIR = 4
    PALM_IN_OBJECT = 5
    GRIPPERS_OVERLAP = 6
    # the dearer stages
    NO_IK = 7
    NO_COMMON_BRANCH = 8
    TABLE_COLLISION = 9
    OBJECT_COLLISION = 10
    ARMS_COLLIDE = 11
    SELF_COLLISION = 12
    LINE_INFEASIBLE = 13
    NO_PATH = 14
    OUT_OF_TIME = 15
    INVALID_PLAN = 16  # a limit of the timed plan (collisions have their own codes)

    @property
    def label(self) -> str:
        """The code's name as reports and JSON spell it ("out_of_reach")."""
        return self.name.lower()


def collision_code(pairs: tuple[tuple[str, str], ...]) -> RejectionCode:
    """The code of the first of the colliding shape pairs of a `CollisionReport` (`.pairs`, not empty)."""
    a, b = pairs[0]
    arm_a, arm_b = a.split("_")[0], b.split("_")[0]
    if "table" in (a, b):
        return RejectionCode.TABLE_COLLISION
    if "object" in (a, b):
        return RejectionCode.OBJECT_COLLISION
    if arm_a != arm_b:
        both_grippers = "_gripper" in a and "_gripper" in b
        return RejectionCode.GRIPPERS_OVERLAP if both_grippers else RejectionCode.ARMS_COLLIDE
    return RejectionCode.SELF_COLLISION


@dataclass(frozen=True)
class Rejection:
    """One candidate turned down.

    pair: the row of the candidates the planner was given (best first).
    assignment: which grasp of the pair the left arm takes (0 or 1; the right arm takes
        the other), or None when the rejection is about the pair as a whole.
    stage / code: where and what (see `PlanStage`, `RejectionCode`).
    detail: a human reading ("left grasp 1.02 m from the shoulder > 0.95 m").
    """

    pair: int
    assignment: int | None
    stage: PlanStage
    code: RejectionCode
    detail: str = ""

    def __str__(self) -> str:
        who = (
            f"pair {self.pair}" if self.assignment is None else f"pair {self.pair} (left takes grasp {self.assignment})"
        )
        return f"{who}: {self.stage} / {self.code.label}: {self.detail}"

    def to_dict(self) -> dict[str, object]:
        """A JSON-able dict: stage and code by name."""
        return {
            "pair": self.pair,
            "assignment": self.assignment,
            "stage": str(self.stage),
            "code": self.code.label,
            "detail": self.detail,
        }


def count_by_code(rejections: Iterable[Rejection]) -> dict[str, int]:
    """How many rejections each code has, most frequent first ({"out_of_reach": 12, ...})."""
    return dict(Counter(r.code.label for r in rejections).most_common())
