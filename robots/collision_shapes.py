"""Collision geometry of one UR5e with its 2F-140, and of the table.

One table of constants (`LINK_CAPSULES`) sizes the arm's links; the URDF, the MJCF and the
FCL objects are all built from it, so the planner checks exactly what the simulator
simulates. Each capsule is a segment (two end points in a DH frame of the arm) swept by a
radius, sized from the UR5e's published link dimensions (shoulder/elbow joints ~0.06 m
radius, upper-arm tube ~0.054 m over 0.425 m, forearm ~0.04 m over 0.392 m, wrists
~0.045 m) so that it encloses the real link.

Frames: `LINK_CAPSULES` are sized in the arm's DH frames (frame i, 1..6, moves with
joint i; frame 6 is `tool0`), where the link dimensions read best: in frame 2 the upper
arm runs along +x from the elbow (origin) to the shoulder (x = 0.425), 0.138 m along the
joint axis (the UR5e shoulder offset); in frame 3 the forearm runs along +x from the
wrist-1 axis (origin) to the elbow (x = 0.392), ~0.007 m along the axis (shoulder offset
minus the 0.131 m elbow offset). An `ArmShape` sits in the frame of the body it moves
with: `base_link`, link i (the URDF / Pinocchio frame of the link joint i turns,
`robots.arm_kinematics`; DH frame i is that frame times the DH offset F_{i-1},
`T_link_dh`) or the grasp frame.

Shape sizes: a capsule's `size` is (radius, length) [m] (length of its cylindrical part,
along the shape's z axis, centred on its origin; FCL's convention); a box's `size` is its
half extents (3,) [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import fcl
import numpy as np

from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.errors import RobotsError

Frame = str | int  # "base", a link / DH frame index 1..6, or "grasp"


class CapsuleSpec(NamedTuple):
    """A capsule as a segment p0-p1 [m] in a frame of the arm, swept by `radius` [m]."""

    name: str
    frame: Frame
    p0: tuple[float, float, float]
    p1: tuple[float, float, float]
    radius: float


# The base capsule stops 0.01 m above the mounting plane so that the base, which stands on
# the table, does not touch it (contact at distance 0 would read as a collision).
LINK_CAPSULES: tuple[CapsuleSpec, ...] = (
    CapsuleSpec("base", "base", (0.0, 0.0, 0.085), (0.0, 0.0, 0.095), 0.075),
    # Joint-2 housing (shoulder motor plus the upper arm's round end) along the joint-2 axis.
    CapsuleSpec("shoulder", 1, (0.0, 0.0, -0.05), (0.0, 0.0, 0.14), 0.060),
    CapsuleSpec("upper_arm", 2, (0.0, 0.0, 0.138), (0.425, 0.0, 0.138), 0.054),
    # Elbow housing along the joint-3 axis, from the forearm plane to the upper-arm plane.
    CapsuleSpec("elbow", 3, (0.3922, 0.0, -0.03), (0.3922, 0.0, 0.14), 0.055),
    CapsuleSpec("forearm", 3, (0.0, 0.0, 0.007), (0.3922, 0.0, 0.007), 0.040),
    # Wrist 1 housing along its axis (frame 4's y), from the forearm plane to the wrist-2 axis.
    CapsuleSpec("wrist_1", 4, (0.0, -0.135, 0.0), (0.0, 0.0, 0.0), 0.045),
    # Wrist 2 housing along its axis (frame 5's y), from the wrist-1 axis to the wrist-3 axis.
    CapsuleSpec("wrist_2", 5, (0.0, 0.0997, 0.0), (0.0, 0.0, 0.0), 0.045),
    # Wrist 3 housing along the flange axis, ending just behind the flange.
    CapsuleSpec("wrist_3", 6, (0.0, 0.0, -0.0996), (0.0, 0.0, -0.02), 0.045),
)

COUPLING_NAME = "coupling"


@dataclass(frozen=True, eq=False)
class ArmShape:
    """One collision shape rigidly attached to a frame of the arm.

    `frame` is "base" (`base_link`), a link index 1..6 (the link joint i moves,
    `ArmKinematics.chain_poses(q)[frame - 1]`) or "grasp" (the gripper's grasp frame).
    `size`: capsule (radius, length) [m]; box half extents (3,) [m]. `T_frame_shape`: the
    shape's pose in that frame (4, 4); a capsule's axis is the shape's z.
    """

    name: str
    frame: Frame
    kind: str  # "capsule" | "box"
    size: np.ndarray
    T_frame_shape: np.ndarray


def segment_pose(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Pose (4, 4) whose origin is the midpoint of p0-p1 and whose z axis points p0 -> p1."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    axis = p1 - p0
    length = np.linalg.norm(axis)
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, (p0 + p1) / 2
    return T


def T_link_dh(i: int) -> np.ndarray:
    """DH frame i (1..6) in the frame of link i (4, 4): the fixed DH offset F_{i-1}."""
    if i not in range(1, ur5e.N_JOINTS + 1):
        raise RobotsError(f"DH frame {i!r} is not one of 1..{ur5e.N_JOINTS}")
    return ur5e.DH.offset(i - 1)


def _capsule_shape(spec: CapsuleSpec) -> ArmShape:
    length = float(np.linalg.norm(np.subtract(spec.p1, spec.p0)))
    T_frame_capsule = segment_pose(np.array(spec.p0), np.array(spec.p1))
    if isinstance(spec.frame, int):  # sized in DH frame i, attached to link i
        T_frame_capsule = T_link_dh(spec.frame) @ T_frame_capsule
    return ArmShape(
        name=spec.name,
        frame=spec.frame,
        kind="capsule",
        size=np.array([spec.radius, length]),
        T_frame_shape=T_frame_capsule,
    )


def arm_collision_shapes() -> list[ArmShape]:
    """The UR5e's link capsules (no gripper), in the order of `LINK_CAPSULES`."""
    return [_capsule_shape(spec) for spec in LINK_CAPSULES]


def coupling_box() -> gripper.Box:
    """The flange coupling between `tool0` and the palm housing, in the grasp frame."""
    half = np.array([gripper.COUPLING_RADIUS, gripper.COUPLING_RADIUS, gripper.COUPLING_LENGTH / 2])
    T = np.eye(4)
    T[2, 3] = -gripper.FLANGE_TO_BASE + gripper.COUPLING_LENGTH / 2
    return gripper.Box(COUPLING_NAME, half, T)


def gripper_boxes(width: float) -> list[gripper.Box]:
    """Every box of the 2F-140 at opening `width` [m] (coupling included), grasp frame.

    Raises `GripperWidthError` for a width outside 0-0.14 m.
    """
    return [coupling_box(), *gripper.collision_boxes(width)]


def gripper_collision_shapes(width: float) -> list[ArmShape]:
    """The gripper's boxes at opening `width` [m] as `ArmShape`s in the "grasp" frame."""
    return [
        ArmShape(name=box.name, frame="grasp", kind="box", size=box.half_extents.copy(), T_frame_shape=box.T_grasp_box)
        for box in gripper_boxes(width)
    ]


def to_fcl_geometry(shape: ArmShape):
    """The `fcl.CollisionGeometry` of a shape (centred on the shape's own frame)."""
    if shape.kind == "capsule":
        return fcl.Capsule(float(shape.size[0]), float(shape.size[1]))
    if shape.kind == "box":
        full = 2.0 * np.asarray(shape.size, dtype=np.float64)
        return fcl.Box(float(full[0]), float(full[1]), float(full[2]))
    raise RobotsError(f"shape kind {shape.kind!r} is not one of ['capsule', 'box']")


def to_fcl_object(shape: ArmShape, T_world_shape: np.ndarray):
    """An `fcl.CollisionObject` of `shape` placed at T_world_shape (4, 4)."""
    T = np.asarray(T_world_shape, dtype=np.float64)
    return fcl.CollisionObject(to_fcl_geometry(shape), fcl.Transform(T[:3, :3], T[:3, 3]))


def table_box(config) -> tuple[np.ndarray, np.ndarray]:
    """The table top slab: half extents (3,) [m] and T_world_box (4, 4); top face at z = 0.

    Args:
        config: a `robots.cell_config.CellConfig`.
    """
    table = config.table
    half = np.array([table.size[0] / 2, table.size[1] / 2, table.thickness / 2])
    T = np.eye(4)
    T[2, 3] = -table.thickness / 2
    return half, T
