"""Robotiq 2F-140 adaptive gripper, modelled as a parallel-jaw gripper.

Numbers from Robotiq's 2F-140 specifications: 0-140 mm stroke, 10-125 N grip force,
30-250 mm/s closing speed, 1.025 kg. The body and finger dimensions are rounded from the
manual's drawings; the fingers are modelled as parallel pads (the real linkage keeps
the pads parallel during the stroke).

Grasp frame (ARCHITECTURE.md; ACRONYM / Contact-GraspNet): z is the approach direction
(palm toward the object), x the closing direction (finger to finger), the origin at the
gripper base where the fingers start. The frame is rigidly offset from the arm's tool
flange along the flange's z axis (`T_FLANGE_GRASP`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.errors import GripperWidthError

MAX_OPENING = 0.140  # [m], full stroke
MIN_OPENING = 0.0  # [m]
GRIP_FORCE_RANGE = (10.0, 125.0)  # [N]
SPEED_RANGE = (0.030, 0.250)  # [m/s]
MASS = 1.025  # [kg]

# Geometry [m], in the grasp frame.
FLANGE_TO_BASE = 0.175  # tool flange to the grasp-frame origin (coupling + body + knuckles)
FINGER_LENGTH = 0.065  # base to fingertip along z
PAD_LENGTH = 0.050  # z extent of the contact pad, ending at the fingertip
PAD_WIDTH = 0.027  # y extent of a finger/pad
FINGER_THICKNESS = 0.012  # x thickness of a finger behind its pad
BODY_SIZE = (0.100, 0.070, 0.130)  # x, y, z of the palm housing, between flange and base
COUPLING_RADIUS = 0.0375
COUPLING_LENGTH = 0.015
# Where on the fingers an object is held: the middle of the pad [m along z].
GRASP_DEPTH = FINGER_LENGTH - PAD_LENGTH / 2

T_FLANGE_GRASP = np.array(
    [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, FLANGE_TO_BASE],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
"""Pose of the grasp frame in the tool flange (`tool0`) frame."""

T_FLANGE_TCP = T_FLANGE_GRASP @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, GRASP_DEPTH], [0, 0, 0, 1.0]])
"""Pose of the TCP (between the pad centres) in the tool flange frame."""


def check_width(width: float) -> float:
    """Return `width` [m] as a float, or raise `GripperWidthError` if outside the stroke."""
    width = float(width)
    if not np.isfinite(width) or width < MIN_OPENING - 1e-9 or width > MAX_OPENING + 1e-9:
        raise GripperWidthError(f"2F-140 opening {width!r} m is outside its stroke [{MIN_OPENING}, {MAX_OPENING}] m")
    return min(max(width, MIN_OPENING), MAX_OPENING)


@dataclass(frozen=True)
class Box:
    """An oriented box: half extents [m] and its pose in the grasp frame."""

    name: str
    half_extents: np.ndarray  # (3,)
    T_grasp_box: np.ndarray  # (4, 4)


def _translation(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def finger_boxes(width: float) -> list[Box]:
    """The two fingers at opening `width` [m]: boxes whose inner faces are `width` apart."""
    width = check_width(width)
    half = np.array([FINGER_THICKNESS / 2, PAD_WIDTH / 2, FINGER_LENGTH / 2])
    x = width / 2 + FINGER_THICKNESS / 2
    z = FINGER_LENGTH / 2
    return [
        Box("left_finger", half, _translation(-x, 0.0, z)),
        Box("right_finger", half, _translation(x, 0.0, z)),
    ]


def knuckle_boxes(width: float) -> list[Box]:
    """The linkages between the palm and each finger, spanning whatever the opening leaves."""
    width = check_width(width)
    depth = 0.030  # z extent of the linkage just below the finger base
    palm_half_x = BODY_SIZE[0] / 2
    outer = width / 2 + FINGER_THICKNESS
    inner = min(palm_half_x, width / 2)
    x_min, x_max = min(inner, outer), max(palm_half_x, outer)
    half = np.array([(x_max - x_min) / 2, PAD_WIDTH / 2, depth / 2])
    cx = (x_min + x_max) / 2
    return [
        Box("left_knuckle", half, _translation(-cx, 0.0, -depth / 2)),
        Box("right_knuckle", half, _translation(cx, 0.0, -depth / 2)),
    ]


def body_box() -> Box:
    """The palm housing between the coupling and the finger base."""
    half = np.array(BODY_SIZE) / 2
    z_top = -0.030  # the knuckles occupy [-0.03, 0]
    return Box("body", half, _translation(0.0, 0.0, z_top - half[2]))


def collision_boxes(width: float) -> list[Box]:
    """Every collision box of the gripper at opening `width` [m], in the grasp frame."""
    return [body_box(), *knuckle_boxes(width), *finger_boxes(width)]


def closing_region(width: float) -> Box:
    """The volume swept between the pads when closing from `width` [m] (grasp frame)."""
    width = check_width(width)
    half = np.array([width / 2, PAD_WIDTH / 2, PAD_LENGTH / 2])
    return Box("closing_region", half, _translation(0.0, 0.0, FINGER_LENGTH - PAD_LENGTH / 2))


def control_points(width: float | np.ndarray = MAX_OPENING) -> np.ndarray:
    """Control points of the gripper in the grasp frame (Contact-GraspNet's idea).

    Five points, (5, 3): the base origin, the left and right finger bases, the left and
    right fingertips, with the fingers at the grasp's own opening so that the distance
    between two grasps' points also measures their width difference. A batch of widths
    (B,) gives (B, 5, 3).

    Args:
        width: opening [m]; scalar or (B,).
    """
    w = np.asarray(width, dtype=np.float64)
    half = w / 2
    zeros = np.zeros_like(half)
    pts = np.stack(
        [
            np.stack([zeros, zeros, zeros], -1),
            np.stack([-half, zeros, zeros], -1),
            np.stack([half, zeros, zeros], -1),
            np.stack([-half, zeros, zeros + FINGER_LENGTH], -1),
            np.stack([half, zeros, zeros + FINGER_LENGTH], -1),
        ],
        axis=-2,
    )
    return pts


SYMMETRIC_PERMUTATION = np.array([0, 2, 1, 4, 3])
"""Index order of `control_points` for the same grasp rotated 180 deg about its z axis."""
