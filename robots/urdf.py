"""URDF of the UR5e + 2F-140 and of the whole dual-arm cell, built from the DH constants.

Each standard DH step Rot_z(q_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i) is split into the
revolute joint i about its z axis and a fixed offset F_i = Trans_z(d_i) Trans_x(a_i)
Rot_x(alpha_i), which becomes the origin of the next joint (F_6 is the origin of the fixed
joint to `tool0`). So link i's frame is DH frame i-1 turned by q_i, DH frame i is
link i's frame times F_i, and `tool0` is exactly the DH chain's end. Pinocchio's model of
this URDF is the arm's kinematics (`robots.arm_kinematics`).

Link names follow Universal Robots' description (`base_link`, `shoulder_link`, ...,
`wrist_3_link`, `tool0`); the gripper adds `gripper_link` (its housing, at the flange),
`grasp` (`robotiq_2f140.T_FLANGE_GRASP`) and `tcp` (`T_FLANGE_TCP`). Collision geometry is
`collision_shapes.LINK_CAPSULES`; URDF has no capsule, so each capsule is a cylinder and
two spheres. Inertias are solid cylinders of each link's mass around its main capsule.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from robots import collision_shapes, ur5e
from robots import robotiq_2f140 as gripper
from robots.cell_config import CellConfig

GRIPPER_LINK = "gripper_link"
ARM_COLOR = (0.7, 0.7, 0.72, 1.0)
JOINT_COLOR = (0.25, 0.45, 0.75, 1.0)
GRIPPER_COLOR = (0.15, 0.15, 0.15, 1.0)
TABLE_COLOR = (0.6, 0.45, 0.3, 1.0)


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw [rad] of a rotation matrix, R = Rz(yaw) Ry(pitch) Rx(roll) (URDF)."""
    R = np.asarray(R, dtype=np.float64)
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything in roll
        return np.array([np.arctan2(-R[1, 2], R[1, 1]), pitch, 0.0])
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def shape_frame_to_link(frame: collision_shapes.Frame) -> tuple[str, np.ndarray]:
    """The link a capsule's frame (`CapsuleSpec.frame`) belongs to and the frame's pose in it."""
    if frame == "base":
        return "base_link", np.eye(4)
    if frame == "grasp":
        return GRIPPER_LINK, gripper.T_FLANGE_GRASP
    return ur5e.LINK_NAMES[int(frame) - 1], collision_shapes.T_link_dh(int(frame))


def _fmt(values: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(repr(float(v)) for v in values)


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(T[:3, 3]), rpy=_fmt(matrix_to_rpy(T[:3, :3])))


def _material(parent: ET.Element, name: str, rgba: tuple[float, ...]) -> None:
    material = ET.SubElement(parent, "material", name=name)
    ET.SubElement(material, "color", rgba=_fmt(rgba))


def _cylinder_inertia(mass: float, radius: float, length: float) -> np.ndarray:
    """Inertia (3, 3) [kg m^2] of a solid cylinder about its centre, axis along z."""
    transverse = mass * (3 * radius**2 + length**2) / 12
    return np.diag([transverse, transverse, mass * radius**2 / 2])


def _box_inertia(mass: float, size: tuple[float, float, float]) -> np.ndarray:
    x, y, z = size
    return np.diag([y * y + z * z, x * x + z * z, x * x + y * y]) * mass / 12


def link_inertia(i: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass (3,) and inertia about it (3, 3), in link i's (1..6) frame.

    The inertia is that of a solid cylinder of the link's mass around the link's longest
    capsule (its body), at the published centre of mass.
    """
    specs = [s for s in collision_shapes.LINK_CAPSULES if s.frame == i]
    spec = max(specs, key=lambda s: np.linalg.norm(np.subtract(s.p1, s.p0)))
    T_dh_capsule = collision_shapes.segment_pose(np.array(spec.p0), np.array(spec.p1))
    length = float(np.linalg.norm(np.subtract(spec.p1, spec.p0))) + spec.radius
    mass = float(ur5e.LINK_MASSES[i - 1])
    T_link_capsule = collision_shapes.T_link_dh(i) @ T_dh_capsule
    R = T_link_capsule[:3, :3]
    inertia = R @ _cylinder_inertia(mass, spec.radius, length) @ R.T
    com = (collision_shapes.T_link_dh(i) @ np.append(ur5e.LINK_COMS[i - 1], 1.0))[:3]
    return mass, com, inertia


def gripper_inertia() -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], com (3,) and inertia (3, 3) of the 2F-140 in `tool0`: its palm housing."""
    body = gripper.body_box()
    com = (gripper.T_FLANGE_GRASP @ body.T_grasp_box)[:3, 3]
    return gripper.MASS, com, _box_inertia(gripper.MASS, tuple(2 * body.half_extents))


def _inertial(link: ET.Element, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(mass)))
    I = inertia
    ET.SubElement(
        inertial,
        "inertia",
        ixx=repr(float(I[0, 0])), ixy=repr(float(I[0, 1])), ixz=repr(float(I[0, 2])),
        iyy=repr(float(I[1, 1])), iyz=repr(float(I[1, 2])), izz=repr(float(I[2, 2])),
    )  # fmt: skip


def _geometry(parent: ET.Element, tag: str, name: str, T: np.ndarray, kind: str, **attrs: str) -> None:
    element = ET.SubElement(parent, tag, name=name)
    _origin(element, T)
    geometry = ET.SubElement(element, "geometry")
    ET.SubElement(geometry, kind, attrs)


def _add_capsule(link: ET.Element, prefix: str, spec: collision_shapes.CapsuleSpec, T_link_frame: np.ndarray) -> None:
    """A capsule as one cylinder and two end spheres (collision) and a cylinder (visual)."""
    p0, p1 = np.array(spec.p0), np.array(spec.p1)
    T_cyl = T_link_frame @ collision_shapes.segment_pose(p0, p1)
    length = float(np.linalg.norm(p1 - p0))
    r = repr(spec.radius)
    name = f"{prefix}{spec.name}"
    _geometry(link, "visual", name, T_cyl, "cylinder", radius=r, length=repr(max(length, 1e-3)))
    _material(link[-1], "ur_joint" if length < 0.2 else "ur_link", JOINT_COLOR if length < 0.2 else ARM_COLOR)
    if length > 1e-9:
        _geometry(link, "collision", f"{name}_cylinder", T_cyl, "cylinder", radius=r, length=repr(length))
    for end, p in (("0", p0), ("1", p1)):
        T_end = T_link_frame @ np.block([[np.eye(3), p[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
        _geometry(link, "collision", f"{name}_end{end}", T_end, "sphere", radius=r)


def _add_box(
    link: ET.Element, name: str, T: np.ndarray, half: np.ndarray, rgba: tuple[float, ...], material: str
) -> None:
    size = _fmt(2 * np.asarray(half))
    _geometry(link, "visual", name, T, "box", size=size)
    _material(link[-1], material, rgba)
    _geometry(link, "collision", name, T, "box", size=size)


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, T: np.ndarray) -> ET.Element:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    _origin(joint, T)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    return joint


def add_arm(
    robot: ET.Element,
    prefix: str,
    parent: str | None = None,
    T_parent_base: np.ndarray | None = None,
    dh: ur5e.DHParameters = ur5e.DH,
) -> None:
    """Append one UR5e with its 2F-140 (links and joints named `prefix` + ...) to `robot`.

    Args:
        robot: the `<robot>` element.
        prefix: name prefix, e.g. "left_".
        parent: link to mount the base on (fixed joint `prefix + "base_joint"`); None
            makes `base_link` a root.
        T_parent_base: the base pose in `parent` (4, 4).
        dh: the DH table the joint origins come from. Another UR's table (a UR5, a UR10)
            changes the kinematics only, not the UR5e's link shapes and inertias: it is
            how a test checks this builder against other descriptions of those arms.
    """
    p = prefix
    base = ET.SubElement(robot, "link", name=f"{p}base_link")
    _inertial(base, 4.0, np.array([0.0, 0.0, 0.05]), _cylinder_inertia(4.0, 0.075, 0.1))
    shapes_by_link: dict[str, list[tuple[collision_shapes.CapsuleSpec, np.ndarray]]] = {}
    for spec in collision_shapes.LINK_CAPSULES:
        link_name, T_link_frame = shape_frame_to_link(spec.frame)
        shapes_by_link.setdefault(link_name, []).append((spec, T_link_frame))
    for spec, T_link_frame in shapes_by_link.get("base_link", []):
        _add_capsule(base, p, spec, T_link_frame)
    if parent is not None:
        _joint(robot, f"{p}base_joint", "fixed", parent, f"{p}base_link", np.asarray(T_parent_base, float))

    previous = f"{p}base_link"
    for i in range(ur5e.N_JOINTS):
        link_name = ur5e.LINK_NAMES[i]
        link = ET.SubElement(robot, "link", name=f"{p}{link_name}")
        _inertial(link, *link_inertia(i + 1))
        for spec, T_link_frame in shapes_by_link.get(link_name, []):
            _add_capsule(link, p, spec, T_link_frame)
        T_joint = np.eye(4) if i == 0 else dh.offset(i - 1)
        joint = _joint(robot, f"{p}{ur5e.JOINT_NAMES[i]}", "revolute", previous, f"{p}{link_name}", T_joint)
        ET.SubElement(joint, "axis", xyz="0 0 1")
        ET.SubElement(
            joint,
            "limit",
            lower=repr(float(ur5e.Q_MIN[i])),
            upper=repr(float(ur5e.Q_MAX[i])),
            velocity=repr(float(ur5e.QD_MAX[i])),
            effort=repr(float(ur5e.TAU_MAX[i])),
        )
        previous = f"{p}{link_name}"

    ET.SubElement(robot, "link", name=f"{p}tool0")
    _joint(robot, f"{p}flange_joint", "fixed", previous, f"{p}tool0", dh.offset(ur5e.N_JOINTS - 1))

    hand = ET.SubElement(robot, "link", name=f"{p}{GRIPPER_LINK}")
    _inertial(hand, *gripper_inertia())
    for box in collision_shapes.gripper_boxes(gripper.MAX_OPENING):
        _add_box(
            hand, f"{p}{box.name}", gripper.T_FLANGE_GRASP @ box.T_grasp_box, box.half_extents, GRIPPER_COLOR, "gripper"
        )
    _joint(robot, f"{p}gripper_joint", "fixed", f"{p}tool0", f"{p}{GRIPPER_LINK}", np.eye(4))
    for frame, T in (("grasp", gripper.T_FLANGE_GRASP), ("tcp", gripper.T_FLANGE_TCP)):
        ET.SubElement(robot, "link", name=f"{p}{frame}")
        _joint(robot, f"{p}{frame}_joint", "fixed", f"{p}tool0", f"{p}{frame}", T)


def _to_string(robot: ET.Element) -> str:
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def arm_urdf(prefix: str = "", name: str = "ur5e_2f140", dh: ur5e.DHParameters = ur5e.DH) -> str:
    """URDF (text) of one UR5e with its 2F-140, rooted at `prefix + "base_link"` (`dh`:
    as in `add_arm`)."""
    robot = ET.Element("robot", name=name)
    add_arm(robot, prefix, dh=dh)
    return _to_string(robot)


def cell_urdf(config: CellConfig, name: str = "bigrasp_cell") -> str:
    """URDF (text) of the whole cell: `world`, the `table` slab (top at z = 0) and both arms
    at their `T_world_base`, prefixed `left_` and `right_` (left first, so joints 0-5 of a
    model built from it are the left arm's)."""
    robot = ET.Element("robot", name=name)
    ET.SubElement(robot, "link", name="world")
    table = ET.SubElement(robot, "link", name="table")
    half, T_world_table = collision_shapes.table_box(config)
    _add_box(table, "table", np.eye(4), half, TABLE_COLOR, "table")
    _joint(robot, "table_joint", "fixed", "world", "table", T_world_table)
    for arm in config.arms:
        add_arm(robot, f"{arm.name}_", "world", arm.T_world_base)
    return _to_string(robot)
