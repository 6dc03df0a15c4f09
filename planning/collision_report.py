"""What a collision check answers, and which contacts a check lets pass.

Names: arm shapes are `<arm>_<link>` (`left_forearm`), gripper boxes
`<arm>_gripper_<box>` (`right_gripper_left_finger`); groups `<arm>_arm`, `<arm>_gripper`,
`<arm>_fingers` (finger and knuckle boxes); the environment is `table` and `object`.
An allowed-collision set is a set of (name-or-group, name-or-group) pairs, e.g.
`FINGERS_ON_OBJECT` lets both hands' fingers touch the object during the grasp.
"""

from __future__ import annotations

from typing import NamedTuple

from planning.pick_lift_plan import ARMS

AllowedCollisions = frozenset[tuple[str, str]]
NOTHING_ALLOWED: AllowedCollisions = frozenset()
FINGERS_ON_OBJECT: AllowedCollisions = frozenset({("left_fingers", "object"), ("right_fingers", "object")})
HANDS_ON_OBJECT: AllowedCollisions = frozenset({("left_gripper", "object"), ("right_gripper", "object")})


class CollisionReport(NamedTuple):
    """Result of one check: whether anything collides and which named pairs do."""

    collides: bool
    pairs: tuple[tuple[str, str], ...]

    def reason(self) -> str:
        """A short human reading of the first colliding pair ("" when free)."""
        if not self.collides:
            return ""
        a, b = self.pairs[0]
        if "_gripper" in a and "_gripper" in b and a.split("_")[0] != b.split("_")[0]:
            return f"grippers collide with each other ({a} / {b})"
        if a.split("_")[0] != b.split("_")[0] and a.split("_")[0] in ARMS and b.split("_")[0] in ARMS:
            return f"arms collide with each other ({a} / {b})"
        if a.split("_")[0] == b.split("_")[0] and a.split("_")[0] in ARMS:
            return f"self-collision ({a} / {b})"
        return f"{a} collides with {b}"
