"""A free-floating Robotiq 2F-140 for grasp trials, as MJCF.

The gripper is built from `robots.robotiq_2f140` geometry: the palm housing, and two
parallel fingers (with their knuckle link below the finger base, which moves with the
finger) whose whole inner face is the contact pad, each on its own slide joint. As in
`robotiq_2f140.knuckle_boxes`, the space between the knuckles stays free, and the model
lies within the gripper's collision boxes, so a grasp that they find collision-free starts
free here too. The palm body has a free joint and is held
by a weld constraint to a mocap body, so a trial moves the gripper by moving its mocap
target; gravity compensation keeps the gripper's own weight off the weld.

Body frame of the palm = the grasp frame (ARCHITECTURE.md): z approach, x closing, origin
at the finger base. Each finger joint's position is the distance [m] from the grasp-frame
y-z plane to that finger's inner face, so the opening width is the sum of both joints.

Each finger is driven by a position actuator whose force is clipped to the grip force
(ctrl = target half opening [m]); joint damping limits the closing speed to about
`grip_force / damping`. Integrate with `implicitfast` so that the damping stays stable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots import robotiq_2f140 as gripper
from sim_cell.errors import TrialError

FINGER_MASS = 0.08  # [kg] each
PALM_MASS = gripper.MASS - 2 * FINGER_MASS  # [kg]
KNUCKLE_DEPTH = 0.030  # [m] z extent of the knuckle plate below the finger base
POSITION_GAIN = 4000.0  # [N/m] finger position servo; the force clip dominates when squeezing
HALF_STROKE = gripper.MAX_OPENING / 2  # [m] travel of each finger


@dataclass(frozen=True)
class GripperNames:
    """MuJoCo names of one floating gripper's elements, all carrying `prefix`."""

    prefix: str

    @property
    def palm(self) -> str:
        return f"{self.prefix}palm"

    @property
    def mocap(self) -> str:
        return f"{self.prefix}mocap"

    @property
    def free_joint(self) -> str:
        return f"{self.prefix}free"

    @property
    def fingers(self) -> tuple[str, str]:
        """Finger body names (left = -x side, right = +x side)."""
        return (f"{self.prefix}finger_l", f"{self.prefix}finger_r")

    @property
    def finger_joints(self) -> tuple[str, str]:
        return (f"{self.prefix}finger_l_joint", f"{self.prefix}finger_r_joint")

    @property
    def pads(self) -> tuple[str, str]:
        return (f"{self.prefix}pad_l", f"{self.prefix}pad_r")

    @property
    def actuators(self) -> tuple[str, str]:
        return (f"{self.prefix}finger_l_act", f"{self.prefix}finger_r_act")

    @property
    def weld(self) -> str:
        return f"{self.prefix}weld"


def _vec(values: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _finger_xml(
    names: GripperNames, side: int, friction: tuple[float, float, float], condim: int, damping: float
) -> str:
    """One finger body; `side` -1 for the left (-x) finger, +1 for the right (+x) one."""
    index = 0 if side < 0 else 1
    t = gripper.FINGER_THICKNESS
    half_pad = (t / 2, gripper.PAD_WIDTH / 2, gripper.FINGER_LENGTH / 2)
    half_link = (t / 2, gripper.PAD_WIDTH / 2, KNUCKLE_DEPTH / 2)
    return (
        f'<body name="{names.fingers[index]}" gravcomp="1">'
        f'<joint name="{names.finger_joints[index]}" type="slide" axis="{side} 0 0" '
        f'range="0 {HALF_STROKE:.6g}" limited="true" damping="{damping:.6g}" armature="0.01"/>'
        f'<inertial pos="{side * t / 2:.6g} 0 {gripper.FINGER_LENGTH / 2:.6g}" mass="{FINGER_MASS}" '
        f'diaginertia="3e-5 3e-5 1e-5"/>'
        f'<geom name="{names.pads[index]}" type="box" size="{_vec(half_pad)}" '
        f'pos="{side * t / 2:.6g} 0 {gripper.FINGER_LENGTH / 2:.6g}" friction="{_vec(friction)}" '
        f'condim="{condim}" rgba="0.2 0.2 0.2 1"/>'
        f'<geom name="{names.prefix}link_{"lr"[index]}" type="box" size="{_vec(half_link)}" '
        f'pos="{side * t / 2:.6g} 0 {-KNUCKLE_DEPTH / 2:.6g}" friction="{_vec(friction)}" rgba="0.5 0.5 0.5 1"/>'
        "</body>"
    )


def floating_gripper_xml(
    prefix: str,
    T_world_grasp: np.ndarray,
    friction: float = 1.0,
    torsional_friction: float = 0.01,
    condim: int = 4,
    finger_damping: float = 600.0,
) -> tuple[str, str]:
    """MJCF of one free-floating 2F-140 and its mocap target.

    Args:
        prefix: name prefix of every element (e.g. "g0_").
        T_world_grasp: (4, 4) initial grasp-frame pose in the world.
        friction: sliding friction coefficient of the pads and the palm.
        torsional_friction: MuJoCo torsional friction of the pads [m].
        condim: pad contact dimensionality (4: with torsional friction, 6: also rolling).
        finger_damping: finger joint damping [N s/m]; closing speed ~ grip force / damping.
    Returns:
        (worldbody_xml, equality_xml).
    """
    import mujoco  # MuJoCo loads on first use: importing this module stays cheap, MUJOCO_GL can be set first

    if condim not in (3, 4, 6):
        raise TrialError(f"pad condim {condim!r} is not one of MuJoCo's contact dimensions [3, 4, 6]")
    T = np.asarray(T_world_grasp, dtype=np.float64)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, T[:3, :3].reshape(-1))
    names = GripperNames(prefix)
    pad_friction = (friction, torsional_friction, 1e-4)
    palm_box = gripper.body_box()
    body = (
        f'<body name="{names.mocap}" mocap="true" pos="{_vec(T[:3, 3])}" quat="{_vec(quat)}"/>'
        f'<body name="{names.palm}" pos="{_vec(T[:3, 3])}" quat="{_vec(quat)}" gravcomp="1">'
        f'<freejoint name="{names.free_joint}"/>'
        f'<inertial pos="{_vec(palm_box.T_grasp_box[:3, 3])}" mass="{PALM_MASS:.6g}" diaginertia="2e-3 2e-3 1e-3"/>'
        f'<geom name="{prefix}housing" type="box" size="{_vec(palm_box.half_extents)}" '
        f'pos="{_vec(palm_box.T_grasp_box[:3, 3])}" friction="{_vec(pad_friction)}" rgba="0.1 0.1 0.1 1"/>'
        + _finger_xml(names, -1, pad_friction, condim, finger_damping)
        + _finger_xml(names, +1, pad_friction, condim, finger_damping)
        + "</body>"
    )
    # The 2F-140's linkage moves both fingers together: couple the two slide joints.
    equality = (
        f'<weld name="{names.weld}" body1="{names.mocap}" body2="{names.palm}" '
        f'relpose="0 0 0 1 0 0 0" solref="0.01 1"/>'
        f'<joint name="{prefix}finger_coupling" joint1="{names.finger_joints[0]}" '
        f'joint2="{names.finger_joints[1]}" polycoef="0 1 0 0 0" solref="0.005 1"/>'
    )
    return body, equality


def gripper_actuators_xml(prefix: str, grip_force: float) -> str:
    """The two finger position actuators of gripper `prefix`, force-clipped to `grip_force` [N]."""
    lo, hi = gripper.GRIP_FORCE_RANGE
    if not np.isfinite(grip_force) or not lo <= grip_force <= hi:
        raise TrialError(f"grip force {grip_force!r} N is outside the 2F-140's range [{lo}, {hi}] N")
    names = GripperNames(prefix)
    return "".join(
        f'<position name="{act}" joint="{joint}" kp="{POSITION_GAIN:.6g}" ctrlrange="0 {HALF_STROKE:.6g}" '
        f'forcerange="{-grip_force:.6g} {grip_force:.6g}" forcelimited="true"/>'
        for act, joint in zip(names.actuators, names.finger_joints)
    )


def gripper_exclusions_xml(prefix: str) -> str:
    """Contacts a gripper must not make with itself (the fingers with each other)."""
    names = GripperNames(prefix)
    return f'<exclude body1="{names.fingers[0]}" body2="{names.fingers[1]}"/>'
