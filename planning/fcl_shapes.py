"""The arms' and grippers' shapes as FCL objects, named and grouped for allowed-collision sets
(`planning.collision_report`), and the self pairs that touch by construction."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import fcl
import numpy as np

from robots import collision_shapes as cs
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.placed_shapes import shape_frame_poses

FINGER_BOXES = {"left_finger", "right_finger", "left_knuckle", "right_knuckle"}
FRAME_INDEX = {"base": 0, 1: 1, 2: 2, 3: 3, 4: 4, 5: 5, 6: 6, "grasp": 7}


@dataclass
class FclShape:
    """One shape of an arm or its gripper: its name, groups, frame (0 base, 1..6 links, 7 grasp),
    pose in that frame and its FCL object."""

    name: str
    groups: frozenset[str]
    frame: int  # 0 base, 1..6 links, 7 grasp
    T_frame_shape: np.ndarray
    obj: fcl.CollisionObject
    geometry: fcl.CollisionGeometry


def make_fcl_shape(arm: str, shape: cs.ArmShape, is_gripper: bool) -> FclShape:
    """`shape` of `arm` (its gripper's when `is_gripper`) with its name and groups."""
    geometry = cs.to_fcl_geometry(shape)
    name = f"{arm}_gripper_{shape.name}" if is_gripper else f"{arm}_{shape.name}"
    groups = {name, f"{arm}_gripper" if is_gripper else f"{arm}_arm", arm}
    if is_gripper and shape.name in FINGER_BOXES:
        groups.add(f"{arm}_fingers")
    return FclShape(
        name,
        frozenset(groups),
        FRAME_INDEX[shape.frame],
        np.asarray(shape.T_frame_shape, float),
        fcl.CollisionObject(geometry, fcl.Transform()),
        geometry,
    )


def set_fcl_pose(obj: fcl.CollisionObject, T: np.ndarray) -> None:
    """Place `obj` at the pose T (4, 4)."""
    obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))


def fcl_collide(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    """Whether two placed FCL objects touch."""
    return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


@cache
def always_touching_pairs(n_samples: int = 300, seed: int = 0) -> frozenset[tuple[str, str]]:
    """Self pairs (link names) in contact in >= 90 % of random configurations.

    Such pairs touch by construction of the enclosing capsules (the wrist housings), not
    by a real self-collision, so they are left out like adjacent links.
    """
    rng = np.random.default_rng(seed)
    shapes = cs.arm_collision_shapes() + cs.gripper_collision_shapes(gripper.MAX_OPENING)
    objs = [cs.to_fcl_object(s, np.eye(4)) for s in shapes]
    counts: dict[tuple[str, str], int] = {}
    for _ in range(n_samples):
        q = rng.uniform(ur5e.Q_MIN, ur5e.Q_MAX)
        frames = shape_frame_poses(np.eye(4), q)
        for obj, shape in zip(objs, shapes):
            set_fcl_pose(obj, frames[shape.frame] @ shape.T_frame_shape)
        for i in range(len(shapes)):
            for j in range(i + 1, len(shapes)):
                if abs(FRAME_INDEX[shapes[i].frame] - FRAME_INDEX[shapes[j].frame]) < 2:
                    continue
                if fcl_collide(objs[i], objs[j]):
                    key = (shapes[i].name, shapes[j].name)
                    counts[key] = counts.get(key, 0) + 1
    return frozenset(k for k, c in counts.items() if c >= 0.9 * n_samples)
