"""One model of the whole cell: the layout, its URDF, Pinocchio model, FCL shapes, MJCF.

`load_cell(path)` reads a cell TOML file (the shipped default when None) and builds every
representation from the same constants (`ur5e`, `robotiq_2f140`, `collision_shapes`), so
the planner (Pinocchio + FCL) and the simulator (MuJoCo) see the same cell.

Joint vectors of the cell are (12,): the left arm's six joints, then the right arm's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import fcl
import numpy as np
import pinocchio as pin

from robots import collision_shapes, ur5e
from robots import robotiq_2f140 as gripper
from robots.arm_kinematics import ur5e_kinematics
from robots.cell_config import ARM_NAMES, CellConfig, load_cell_config
from robots.errors import JointVectorError, RobotsError
from robots.joint_limits import JointLimits
from robots.mjcf import cell_mjcf
from robots.placed_shapes import arm_shape_poses
from robots.urdf import cell_urdf

N_CELL_JOINTS = 2 * ur5e.N_JOINTS


class PlacedShape(NamedTuple):
    """A collision shape of the cell at a configuration: `arm` is "left", "right" or
    "table"; `name` is e.g. "left_upper_arm"; `T_world_shape` (4, 4); `fcl_object`."""

    arm: str
    name: str
    shape: collision_shapes.ArmShape | None
    T_world_shape: np.ndarray
    fcl_object: Any


def check_cell_joint_vector(q: np.ndarray) -> np.ndarray:
    """Return q as a finite float64 (12,) array or raise `JointVectorError`."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (N_CELL_JOINTS,):
        raise JointVectorError(f"a cell joint vector has shape (12,) (left arm, then right), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise JointVectorError(f"cell joint vector has non-finite values: {q.tolist()}")
    return q


@dataclass(eq=False)
class CellModel:
    """The dual-arm cell as Pinocchio, FCL and MuJoCo models of one layout.

    Attributes:
        config: the layout it was built from.
        urdf: URDF text of the whole cell (world, table, `left_`/`right_` arms + grippers).
        pinocchio_model / pinocchio_data: nq = 12 (left joints then right); frames
            `{arm}_base_link`, `{arm}_tool0`, `{arm}_grasp`, `{arm}_tcp`, ...
    """

    config: CellConfig
    urdf: str
    pinocchio_model: Any
    pinocchio_data: Any
    _table_object: Any = field(default=None, repr=False)

    # ----------------------------------------------------------------- joints
    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 12 joint names in q order."""
        return tuple(f"{arm}_{joint}" for arm in ARM_NAMES for joint in ur5e.JOINT_NAMES)

    @property
    def q_home(self) -> np.ndarray:
        """Both arms' home configuration (12,) [rad]."""
        return np.concatenate([self.config.arm(arm).home for arm in ARM_NAMES])

    @property
    def limits(self) -> JointLimits:
        """Both arms' joint limits (12 joints, left then right)."""
        return JointLimits.ur5e().tiled(len(ARM_NAMES))

    @property
    def q_min(self) -> np.ndarray:
        return self.limits.q_min

    @property
    def q_max(self) -> np.ndarray:
        return self.limits.q_max

    @staticmethod
    def arm_slice(arm: str) -> slice:
        """Where arm `arm`'s joints sit in a cell joint vector."""
        if arm not in ARM_NAMES:
            raise RobotsError(f"arm {arm!r} does not exist. Available arms: {list(ARM_NAMES)}")
        k = ARM_NAMES.index(arm)
        return slice(ur5e.N_JOINTS * k, ur5e.N_JOINTS * (k + 1))

    # ------------------------------------------------------------- kinematics
    def frame_pose(self, frame: str, q: np.ndarray) -> np.ndarray:
        """T_world_frame (4, 4) of a Pinocchio frame (e.g. "left_tcp") at cell q (12,)."""
        q = check_cell_joint_vector(q)
        model, data = self.pinocchio_model, self.pinocchio_data
        if not model.existFrame(frame):
            names = [f.name for f in model.frames]
            raise RobotsError(f"frame {frame!r} does not exist. Available frames: {names}")
        frame_id = model.getFrameId(frame)
        pin.forwardKinematics(model, data, q)
        return pin.updateFramePlacement(model, data, frame_id).homogeneous.copy()

    def tool_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_left_tool0, T_world_right_tool0), each (4, 4), at cell q (12,).

        Each arm's own kinematics (`robots.arm_kinematics`, one Pinocchio work space per
        thread), so it shares no state with `frame_pose`.
        """
        q = check_cell_joint_vector(q)
        kinematics = ur5e_kinematics()
        left, right = (
            self.config.arm(arm).T_world_base @ kinematics.tool_pose(q[self.arm_slice(arm)]) for arm in ARM_NAMES
        )
        return left, right

    def grasp_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_left_grasp, T_world_right_grasp) (4, 4) at cell q (12,)."""
        left, right = self.tool_poses(q)
        return left @ gripper.T_FLANGE_GRASP, right @ gripper.T_FLANGE_GRASP

    # -------------------------------------------------------------- collision
    @property
    def table_object(self):
        """The table slab as an `fcl.CollisionObject` (top face at z = 0)."""
        if self._table_object is None:
            half, T = collision_shapes.table_box(self.config)
            self._table_object = fcl.CollisionObject(fcl.Box(*(2 * half)), fcl.Transform(T[:3, :3], T[:3, 3]))
        return self._table_object

    def arm_shapes(self, arm: str, q_arm: np.ndarray, width: float = gripper.MAX_OPENING) -> list[PlacedShape]:
        """Every collision shape of one arm + gripper at its joints q_arm (6,) and opening
        `width` [m], placed in the world, with its FCL object."""
        T_world_base = self.config.arm(arm).T_world_base
        return [
            PlacedShape(arm, f"{arm}_{shape.name}", shape, T, collision_shapes.to_fcl_object(shape, T))
            for shape, T in arm_shape_poses(T_world_base, q_arm, width)
        ]

    def collision_objects(
        self, q: np.ndarray, widths: tuple[float, float] = (gripper.MAX_OPENING, gripper.MAX_OPENING)
    ) -> list[PlacedShape]:
        """Every shape of the cell at q (12,) and gripper openings `widths` [m]: left arm,
        right arm, then the table."""
        q = check_cell_joint_vector(q)
        shapes: list[PlacedShape] = []
        for arm, width in zip(ARM_NAMES, widths):
            shapes += self.arm_shapes(arm, q[self.arm_slice(arm)], width)
        _half, T = collision_shapes.table_box(self.config)
        shapes.append(PlacedShape("table", "table", None, T, self.table_object))
        return shapes

    def collisions(
        self,
        q: np.ndarray,
        widths: tuple[float, float] = (gripper.MAX_OPENING, gripper.MAX_OPENING),
        margin: float = 0.0,
    ) -> list[tuple[str, str]]:
        """Pairs of shapes closer than `margin` [m]: arm-arm and arm-table (not within one
        arm, whose neighbouring links touch by construction). Empty when the cell is free."""
        shapes = self.collision_objects(q, widths)
        left = [s for s in shapes if s.arm == "left"]
        right = [s for s in shapes if s.arm == "right"]
        table = [s for s in shapes if s.arm == "table"]
        pairs = [(a, b) for a in left for b in right]
        pairs += [(a, t) for a in left + right for t in table if a.shape is None or a.shape.frame != "base"]
        hits: list[tuple[str, str]] = []
        for a, b in pairs:
            if margin > 0:
                result = fcl.DistanceResult()
                distance = fcl.distance(a.fcl_object, b.fcl_object, fcl.DistanceRequest(), result)
                hit = distance < margin
            else:
                hit = fcl.collide(a.fcl_object, b.fcl_object, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
            if hit:
                hits.append((a.name, b.name))
        return hits

    def geometry_model(self):
        """Pinocchio `GeometryModel` of the URDF's collision geometry (capsules as a
        cylinder and two spheres, gripper boxes at full opening, the table)."""
        return pin.buildGeomFromUrdfString(self.pinocchio_model, self.urdf, pin.COLLISION)

    # ----------------------------------------------------------------- MuJoCo
    def mjcf(self, extra_worldbody_xml: str = "") -> str:
        """MuJoCo XML of the cell; `extra_worldbody_xml` (objects) goes into `<worldbody>`."""
        return cell_mjcf(self.config, extra_worldbody_xml)


def build_cell_model(config: CellConfig) -> CellModel:
    """Build every model of the cell `config`."""
    text = cell_urdf(config)
    model = pin.buildModelFromXML(text)
    expected = CellModel(config, text, None, None).joint_names
    got = tuple(model.names[1:])
    if got != expected:  # the URDF builder and the q convention must agree
        raise RobotsError(f"the cell URDF gave joints {got}, expected {expected}")
    return CellModel(config=config, urdf=text, pinocchio_model=model, pinocchio_data=model.createData())


def load_cell(path: str | Path | None = None) -> CellModel:
    """Load a cell TOML file (the shipped default when `path` is None) into a `CellModel`.

    Raises `CellConfigError` naming the bad field of a broken file.
    """
    return build_cell_model(load_cell_config(path))
