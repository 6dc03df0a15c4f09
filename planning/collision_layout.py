"""The broad phase's static arrays: every shape bounded by a capsule, and the shape pairs to check."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import fcl
import numpy as np

from planning.collision_report import AllowedCollisions
from planning.fcl_shapes import FclShape
from planning.pick_lift_plan import ARMS


@dataclass
class CollisionLayout:
    """Static arrays for one pair of gripper openings and one allowed-collision set.

    Every shape is bounded by a capsule (a segment seg0-seg1 in its own frame and a
    radius): exactly itself for a capsule; for a box, its longest axis and the half
    diagonal of the other two.
    """

    names: list[str]
    objs: list[fcl.CollisionObject]
    arm: np.ndarray  # (S,) 0 left, 1 right
    frame: np.ndarray  # (S,) 0..7
    T_frame_shape: np.ndarray  # (S, 4, 4)
    seg0: np.ndarray  # (S, 3)
    seg1: np.ndarray  # (S, 3)
    radius: np.ndarray  # (S,)
    bound: np.ndarray  # (S,) bounding sphere about the segment midpoint
    box: np.ndarray  # (S,) bool
    corners: np.ndarray  # (S, 8, 3) box corners in the shape frame (zeros for capsules)
    ii: np.ndarray  # (P,) candidate pairs
    jj: np.ndarray
    table_check: np.ndarray  # (S,) bool
    object_check: np.ndarray  # (S,) bool
    bound2: np.ndarray = field(init=False)  # (P,) squared sum of the pair's bounding-sphere radii
    rsum: np.ndarray = field(init=False)  # (P,) sum of the pair's capsule radii

    def __post_init__(self) -> None:
        self.bound2 = (self.bound[self.ii] + self.bound[self.jj]) ** 2
        self.rsum = self.radius[self.ii] + self.radius[self.jj]

    @staticmethod
    def build(shapes: dict[str, list[FclShape]], self_skip: frozenset, allow: AllowedCollisions) -> CollisionLayout:
        flat = [(a, s) for a, arm in enumerate(ARMS) for s in shapes[arm]]
        S = len(flat)
        seg0, seg1, radius, box, corners = (
            np.zeros((S, 3)),
            np.zeros((S, 3)),
            np.zeros(S),
            np.zeros(S, bool),
            np.zeros((S, 8, 3)),
        )
        for k, (_, s) in enumerate(flat):
            geom = s.geometry
            if isinstance(geom, fcl.Capsule):
                seg0[k], seg1[k], radius[k] = (0, 0, -geom.lz / 2), (0, 0, geom.lz / 2), geom.radius
            else:
                half = np.asarray(geom.side, float) / 2
                axis = int(np.argmax(half))
                others = [i for i in range(3) if i != axis]
                seg0[k, axis], seg1[k, axis] = -half[axis], half[axis]
                radius[k] = float(np.linalg.norm(half[others]))
                box[k] = True
                signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
                corners[k] = signs * half

        def is_allowed(a: FclShape, b_groups: Iterable[str]) -> bool:
            return any((ga, gb) in allow or (gb, ga) in allow for ga in a.groups for gb in b_groups)

        ii, jj = [], []
        for i in range(S):
            for j in range(i + 1, S):
                (ai, si), (aj, sj) = flat[i], flat[j]
                if ai == aj:
                    if abs(si.frame - sj.frame) < 2:
                        continue
                    prefix = ARMS[ai] + "_"
                    key = (
                        si.name.removeprefix(prefix).removeprefix("gripper_"),
                        sj.name.removeprefix(prefix).removeprefix("gripper_"),
                    )
                    if key in self_skip:
                        continue
                if is_allowed(si, sj.groups):
                    continue
                ii.append(i)
                jj.append(j)

        # Gripper-gripper pairs first, then arm-arm, then self: with first_only the report
        # names the most telling contact.
        def priority(k: int) -> int:
            (ai, si), (aj, sj) = flat[ii[k]], flat[jj[k]]
            if ai != aj:
                return 0 if (si.frame == 7 and sj.frame == 7) else 1
            return 2

        order = sorted(range(len(ii)), key=priority)
        ii, jj = [ii[k] for k in order], [jj[k] for k in order]
        return CollisionLayout(
            names=[s.name for _, s in flat],
            objs=[s.obj for _, s in flat],
            arm=np.array([a for a, _ in flat]),
            frame=np.array([s.frame for _, s in flat]),
            T_frame_shape=np.stack([s.T_frame_shape for _, s in flat]),
            seg0=seg0,
            seg1=seg1,
            radius=radius,
            bound=radius + np.linalg.norm(seg1 - seg0, axis=1) / 2,
            box=box,
            corners=corners,
            ii=np.array(ii, dtype=np.int64),
            jj=np.array(jj, dtype=np.int64),
            table_check=np.array([s.frame != 0 and not is_allowed(s, ("table",)) for _, s in flat]),
            object_check=np.array([not is_allowed(s, ("object",)) for _, s in flat]),
        )
