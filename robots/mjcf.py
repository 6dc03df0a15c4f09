"""MJCF (MuJoCo XML) of the dual-arm cell, built from the same constants as the URDF.

Bodies follow the URDF's links exactly (`ur5e.DH.offset` as each joint's body pose, hinge
about z), so MuJoCo body poses equal Pinocchio's frames; the capsules are
`collision_shapes.LINK_CAPSULES` (`fromto` in each body's frame).

Control (what a simulated cell sends):
- one `position` actuator per arm joint, named like the joint (`left_shoulder_pan_joint`),
  ctrl = joint angle [rad] in the joint limits, force limited to the UR5e joint torques
  (150 / 28 N m). Gains `ARM_KP` [N m/rad], `ARM_KV` [N m s/rad]: about critically damped
  for the fully stretched arm (big joints, ~3.7 kg m^2 with armature) and stable at
  `TIMESTEP` for the smallest inertia (the 0.1 kg m^2 armature). The servo lags a moving
  reference by kv/kp [s] (0.06 s for the big joints); send ctrl = q_ref + (kv/kp) qd_ref
  (`servo_ctrl`) to remove that lag. Arm and gripper bodies have `gravcomp="1"`: the
  UR controller compensates the weight of the arm and its configured payload (the
  gripper), so the servos only fight what is held and the dynamics.
- one `position` actuator `{arm}_gripper` on the tendon `{arm}_gripper_width` (the sum
  of the two finger slides = the opening [m]), ctrl = opening width [m] in 0-0.14, force
  limited to +-125 N (the 2F-140's maximum grip force). To grip with force F in [10, 125]
  N command ctrl = 0 and set the force limit with `set_grip_force(model, arm, F)`; kp is
  high enough (`GRIPPER_KP`) that the limit is reached once the pads are stopped more
  than F/kp (1.25 mm at 125 N) from the command. The servo itself closes as fast as
  the force allows; to close at the 2F-140's commanded speed (30-250 mm/s) ramp ctrl at
  that speed (the servo follows a ramp within kv/kp = 4 ms, about critically damped).
- the fingers' slides `{arm}_finger_l` / `{arm}_finger_r` (each finger's distance from the
  grasp axis, [m], 0-0.07) are tied equal by a joint equality constraint.

Contact filtering: arm and gripper-housing geoms have contype 2 / conaffinity 1, so they
collide with the table and with objects (contype 1, MuJoCo's default) but not with the
other arm (the planner keeps the arms apart). Finger and pad geoms are contype 1 /
conaffinity 1. Pads have friction 1.0 and condim 4 (torsional friction, so an object
held by two arms does not spin about the pad normal).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from robots import collision_shapes, ur5e
from robots import robotiq_2f140 as gripper
from robots.cell_config import CellConfig
from robots.errors import GripperForceError, RobotsError
from robots.urdf import GRIPPER_LINK, gripper_inertia, link_inertia, shape_frame_to_link

TIMESTEP = 0.002  # [s]
ARM_KP = np.array([5000.0, 5000.0, 5000.0, 1500.0, 1500.0, 1500.0])  # [N m / rad]
ARM_KV = np.array([300.0, 300.0, 300.0, 40.0, 40.0, 40.0])  # [N m s / rad]
JOINT_ARMATURE = 0.1  # [kg m^2], reflected rotor inertia of the harmonic drives
JOINT_DAMPING = 0.5  # [N m s / rad], joint friction
GRIPPER_KP = 1.0e5  # [N / m]
GRIPPER_KV = 400.0  # [N s / m], ~critical for the 0.6 kg seen through the tendon
FINGER_MASS = 0.1  # [kg], each
FINGER_ARMATURE = 0.2  # [kg], the linkage and motor seen at each finger
FINGER_DAMPING = 5.0  # [N s / m]
PAD_THICKNESS = 0.004  # [m], x extent of the rubber pad on the finger's inner face
PAD_FRICTION = (1.0, 0.01, 0.0001)  # sliding, torsional [m], rolling [m]
# Stiffer than MuJoCo's default contact (time constant 0.02 s) so 125 N sinks the pads
# ~1 mm instead of ~2 mm; 0.004 s is the smallest time constant stable at 2 ms steps.
PAD_SOLREF = "0.004 1"
PAD_SOLIMP = "0.95 0.99 0.001"
TABLE_LEG_SIZE = 0.05  # [m]

ARM_RGBA = "0.7 0.7 0.72 1"
JOINT_RGBA = "0.25 0.45 0.75 1"
GRIPPER_RGBA = "0.15 0.15 0.15 1"
PAD_RGBA = "0.35 0.2 0.2 1"
TABLE_RGBA = "0.6 0.45 0.3 1"


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (MuJoCo's order)."""
    R = np.asarray(R, dtype=np.float64)
    trace = np.trace(R)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    return np.array(q) / np.linalg.norm(q)


def _element(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    """`ET.SubElement` with the attributes in the order given (`class` is a keyword: pass `**{"class": ...}`)."""
    return ET.SubElement(parent, tag, attrs)


def _pose_attrs(T: np.ndarray) -> dict[str, str]:
    return {"pos": _fmt(T[:3, 3]), "quat": _fmt(matrix_to_quat(T[:3, :3]))}


def _inertial(body: ET.Element, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
    I = inertia
    _element(
        body,
        "inertial",
        pos=_fmt(com),
        mass=repr(float(mass)),
        fullinertia=_fmt([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]),
    )


def _capsule_geoms(body: ET.Element, prefix: str, link_name: str) -> None:
    for spec in collision_shapes.LINK_CAPSULES:
        owner, T_link_frame = shape_frame_to_link(spec.frame)
        if owner != link_name:
            continue
        p0 = (T_link_frame @ np.append(spec.p0, 1.0))[:3]
        p1 = (T_link_frame @ np.append(spec.p1, 1.0))[:3]
        if np.linalg.norm(p1 - p0) < 1e-9:
            raise RobotsError(f"capsule {spec.name!r} has zero length; MuJoCo needs a segment")
        short = np.linalg.norm(p1 - p0) < 0.2
        _element(
            body,
            "geom",
            name=f"{prefix}{spec.name}",
            type="capsule",
            fromto=_fmt(np.concatenate([p0, p1])),
            size=repr(spec.radius),
            rgba=JOINT_RGBA if short else ARM_RGBA,
            **{"class": "arm"},
        )


def _box_geom(body: ET.Element, name: str, T: np.ndarray, half: np.ndarray, rgba: str, cls: str) -> None:
    _element(body, "geom", name=name, type="box", size=_fmt(half), rgba=rgba, **_pose_attrs(T), **{"class": cls})


def _finger(parent: ET.Element, p: str, side: str) -> None:
    """One finger in the grasp frame; its slide moves it away from the grasp axis."""
    sign = -1.0 if side == "l" else 1.0
    finger = _element(parent, "body", name=f"{p}finger_{side}", gravcomp="1")
    half_back = (gripper.FINGER_THICKNESS - PAD_THICKNESS) / 2
    back_x = sign * (PAD_THICKNESS + half_back)
    _element(
        finger,
        "inertial",
        pos=_fmt([back_x, 0.0, gripper.FINGER_LENGTH / 2]),
        mass=repr(FINGER_MASS),
        diaginertia=_fmt([4e-5, 4e-5, 1e-5]),
    )
    _element(
        finger,
        "joint",
        name=f"{p}finger_{side}",
        type="slide",
        axis=_fmt([sign, 0.0, 0.0]),
        range=_fmt([0.0, gripper.MAX_OPENING / 2]),
        armature=repr(FINGER_ARMATURE),
        damping=repr(FINGER_DAMPING),
    )
    T = np.eye(4)
    T[:3, 3] = (back_x, 0.0, gripper.FINGER_LENGTH / 2)
    half = np.array([half_back, gripper.PAD_WIDTH / 2, gripper.FINGER_LENGTH / 2])
    _box_geom(finger, f"{p}finger_{side}", T, half, GRIPPER_RGBA, "finger")
    T[:3, 3] = (sign * PAD_THICKNESS / 2, 0.0, gripper.FINGER_LENGTH - gripper.PAD_LENGTH / 2)
    half = np.array([PAD_THICKNESS / 2, gripper.PAD_WIDTH / 2, gripper.PAD_LENGTH / 2])
    _box_geom(finger, f"{p}pad_{side}", T, half, PAD_RGBA, "pad")


def _gripper(parent: ET.Element, p: str) -> None:
    hand = _element(parent, "body", name=f"{p}{GRIPPER_LINK}", gravcomp="1")
    mass, com, inertia = gripper_inertia()
    _inertial(hand, mass - 2 * FINGER_MASS, com, inertia * (mass - 2 * FINGER_MASS) / mass)
    # The linkages (knuckles) are fixed to the palm at full opening: their motion is not
    # simulated, only the parallel fingers'.
    boxes = [collision_shapes.coupling_box(), gripper.body_box(), *gripper.knuckle_boxes(gripper.MAX_OPENING)]
    for box in boxes:
        T = gripper.T_FLANGE_GRASP @ box.T_grasp_box
        _box_geom(hand, f"{p}{box.name}", T, box.half_extents, GRIPPER_RGBA, "arm")
    for frame, T in (("grasp", gripper.T_FLANGE_GRASP), ("tcp", gripper.T_FLANGE_TCP)):
        _element(hand, "site", name=f"{p}{frame}", size="0.01", rgba="1 0.2 0.2 0.6", **_pose_attrs(T))
    base = _element(hand, "body", name=f"{p}gripper_base", **_pose_attrs(gripper.T_FLANGE_GRASP))
    _finger(base, p, "l")
    _finger(base, p, "r")


def _arm(worldbody: ET.Element, prefix: str, T_world_base: np.ndarray) -> None:
    p = prefix
    body = _element(worldbody, "body", name=f"{p}base_link", **_pose_attrs(np.asarray(T_world_base, float)))
    _element(body, "inertial", pos="0 0 0.05", mass="4.0", diaginertia="0.0089 0.0089 0.0113")
    _capsule_geoms(body, p, "base_link")
    for i in range(ur5e.N_JOINTS):
        link_name = ur5e.LINK_NAMES[i]
        T_joint = np.eye(4) if i == 0 else ur5e.DH.offset(i - 1)
        body = _element(body, "body", name=f"{p}{link_name}", gravcomp="1", **_pose_attrs(T_joint))
        _inertial(body, *link_inertia(i + 1))
        _element(
            body,
            "joint",
            name=f"{p}{ur5e.JOINT_NAMES[i]}",
            type="hinge",
            axis="0 0 1",
            range=_fmt([ur5e.Q_MIN[i], ur5e.Q_MAX[i]]),
            **{"class": "arm"},
        )
        _capsule_geoms(body, p, link_name)
    T_link_tool0 = ur5e.DH.offset(ur5e.N_JOINTS - 1)
    _element(body, "site", name=f"{p}tool0", size="0.005", **_pose_attrs(T_link_tool0))
    flange = _element(body, "body", name=f"{p}tool0", **_pose_attrs(T_link_tool0))
    _gripper(flange, p)


def _defaults(root: ET.Element) -> None:
    default = _element(root, "default")
    arm = _element(default, "default", **{"class": "arm"})
    _element(arm, "joint", armature=repr(JOINT_ARMATURE), damping=repr(JOINT_DAMPING))
    _element(arm, "geom", contype="2", conaffinity="1", condim="3", group="0")
    finger = _element(default, "default", **{"class": "finger"})
    _element(finger, "geom", contype="1", conaffinity="1", condim="3")
    pad = _element(default, "default", **{"class": "pad"})
    _element(
        pad, "geom", contype="1", conaffinity="1", condim="4", friction=_fmt(PAD_FRICTION), priority="1",
        solref=PAD_SOLREF, solimp=PAD_SOLIMP,
    )  # fmt: skip


def _world(worldbody: ET.Element, config: CellConfig) -> None:
    table = config.table
    _element(worldbody, "light", name="top", pos="0 0 3", dir="0 0 -1", directional="true", diffuse="0.7 0.7 0.7")
    _element(worldbody, "light", name="side", pos="1.5 1.5 2", dir="-1 -1 -1", diffuse="0.3 0.3 0.3")
    floor_pos = _fmt([0, 0, -table.height])
    _element(worldbody, "geom", name="floor", type="plane", pos=floor_pos, size="4 4 0.1", material="floor")
    half, T_world_table = collision_shapes.table_box(config)
    table_pose = _pose_attrs(T_world_table)
    _element(worldbody, "geom", name="table", type="box", size=_fmt(half), rgba=TABLE_RGBA, **table_pose)
    leg_height = table.height - table.thickness
    for k, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        pos = [sx * (half[0] - TABLE_LEG_SIZE), sy * (half[1] - TABLE_LEG_SIZE), -table.thickness - leg_height / 2]
        _element(
            worldbody,
            "geom",
            name=f"table_leg_{k}",
            type="box",
            size=_fmt([TABLE_LEG_SIZE / 2, TABLE_LEG_SIZE / 2, leg_height / 2]),
            pos=_fmt(pos),
            rgba=TABLE_RGBA,
        )


def _contact_excludes(root: ET.Element, prefixes: list[str]) -> None:
    """The fingers slide along the palm's linkages; keep those grazing contacts out."""
    contact = _element(root, "contact")
    for p in prefixes:
        for side in ("l", "r"):
            _element(contact, "exclude", body1=f"{p}{GRIPPER_LINK}", body2=f"{p}finger_{side}")


def _actuators(root: ET.Element, prefixes: list[str]) -> None:
    tendon = _element(root, "tendon")
    equality = _element(root, "equality")
    actuator = _element(root, "actuator")
    for p in prefixes:
        for i, joint in enumerate(ur5e.JOINT_NAMES):
            _element(
                actuator,
                "position",
                name=f"{p}{joint}",
                joint=f"{p}{joint}",
                kp=repr(float(ARM_KP[i])),
                kv=repr(float(ARM_KV[i])),
                ctrlrange=_fmt([ur5e.Q_MIN[i], ur5e.Q_MAX[i]]),
                forcerange=_fmt([-ur5e.TAU_MAX[i], ur5e.TAU_MAX[i]]),
            )
        width = _element(tendon, "fixed", name=f"{p}gripper_width")
        _element(width, "joint", joint=f"{p}finger_l", coef="1")
        _element(width, "joint", joint=f"{p}finger_r", coef="1")
        _element(
            equality,
            "joint",
            name=f"{p}fingers_equal",
            joint1=f"{p}finger_l",
            joint2=f"{p}finger_r",
            polycoef="0 1 0 0 0",
        )
        force = gripper.GRIP_FORCE_RANGE[1]
        _element(
            actuator,
            "position",
            name=f"{p}gripper",
            tendon=f"{p}gripper_width",
            kp=repr(GRIPPER_KP),
            kv=repr(GRIPPER_KV),
            ctrlrange=_fmt([gripper.MIN_OPENING, gripper.MAX_OPENING]),
            forcerange=_fmt([-force, force]),
        )


def cell_mjcf(config: CellConfig, extra_worldbody_xml: str = "") -> str:
    """MuJoCo XML (text) of the cell `config`; `extra_worldbody_xml` (e.g. object bodies)
    is inserted at the end of `<worldbody>`."""
    root = ET.Element("mujoco", model="bigrasp_cell")
    _element(root, "compiler", angle="radian", autolimits="true")
    _element(root, "option", timestep=repr(TIMESTEP), integrator="implicitfast", cone="elliptic", impratio="10")
    visual = _element(root, "visual")
    _element(visual, "global", offwidth="1280", offheight="1024")
    asset = _element(root, "asset")
    _element(
        asset, "texture", name="floor", type="2d", builtin="checker",
        rgb1="0.3 0.32 0.35", rgb2="0.22 0.24 0.27", width="256", height="256",
    )  # fmt: skip
    _element(asset, "material", name="floor", texture="floor", texrepeat="8 8")
    _defaults(root)
    worldbody = _element(root, "worldbody")
    _world(worldbody, config)
    prefixes = []
    for arm in config.arms:
        _arm(worldbody, f"{arm.name}_", arm.T_world_base)
        prefixes.append(f"{arm.name}_")
    marker = "<!--EXTRA_WORLDBODY-->"
    worldbody.append(ET.Comment("EXTRA_WORLDBODY"))
    _contact_excludes(root, prefixes)
    _actuators(root, prefixes)
    ET.indent(root)
    text = ET.tostring(root, encoding="unicode")
    return text.replace(marker, extra_worldbody_xml) + "\n"


def servo_ctrl(q_ref: np.ndarray, qd_ref: np.ndarray) -> np.ndarray:
    """Arm position ctrl [rad] (..., 6) that tracks q_ref with velocity qd_ref [rad/s]
    without the servo's kv/kp lag: q_ref + (kv/kp) qd_ref."""
    return np.asarray(q_ref) + (ARM_KV / ARM_KP) * np.asarray(qd_ref)


def set_grip_force(model, arm: str, force: float) -> None:
    """Limit the `{arm}_gripper` actuator of a compiled `mujoco.MjModel` to `force` [N]."""
    lo, hi = gripper.GRIP_FORCE_RANGE
    if not np.isfinite(force) or not lo <= force <= hi:
        raise GripperForceError(f"2F-140 grip force {force!r} N is outside its range [{lo}, {hi}] N")
    import mujoco  # MuJoCo loads on first use: importing this module stays cheap, MUJOCO_GL can be set first

    actuator_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{arm}_gripper")
    if actuator_id < 0:
        raise RobotsError(f"actuator {arm}_gripper does not exist in this model")
    model.actuator_forcerange[actuator_id] = (-force, force)
