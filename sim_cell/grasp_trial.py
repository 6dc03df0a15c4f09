"""Bimanual grasp trials in MuJoCo: the object on the cell's table, two free-floating 2F-140s.

A trial (the paper's protocol, with the gripper we deploy and the table the cell has):

1. The object rests on the table top (the cell's table slab, top face at z = 0) at its
   table pose `T_world_object`, the pose its observed cloud was rendered at; gravity is
   off. Both grippers (`sim_cell.floating_gripper`) are placed at the pair's world poses,
   opened to the grasp width plus `open_margin` (default 0: the width a grasp carries
   already includes its approach clearance). A pair fails at once when a gripper starts
   inside the table (`gripper_in_table`: a contact with it deeper than `table_tolerance`;
   the table is rigid and the arm would stop), inside the object (`gripper_in_object`)
   or inside the other gripper (`grippers_collide`): MuJoCo contacts at the open width
   deeper than `penetration_tolerance`.
2. Both grippers close together, each finger's force clipped to `grip_force`, for
   `close_time`. Where the pads have not all touched by then, the fingers close on until
   they do and press `PRESS_TIME` more, for at most the time a whole opening's travel
   takes at `closing_speed` (`TrialParams.closing_time`): a real 2F-140 closes until its
   fingers stop, and the cell's routine waits for it. A gripper
   pushed into the table while closing (deeper than `table_tolerance` at any check: the
   fingers close symmetrically, so only the object's reaction can do it) fails
   (`gripper_in_table`); one whose two pads do not both touch the object fails
   ("closing on nothing").
3. Gravity comes on; after `settle_time` both grippers lift together by `lift_height` at
   `lift_speed`, then hold still for `hold_time`. In the "disturbance" condition a cube of
   `disturbance_mass` is released when gravity comes on, `disturbance_height` above the
   object's top, over a point of its top surface (`sim_cell.disturbance`: the best
   supported point near the middle that the pair's grippers do not shield), so it lands
   during the lift; whether it touched the object is reported (`cube_hit`).
4. Success: at every check (every `check_interval`) through lift and hold, all four pads
   touch the object, and the object's pose in the grippers' frame has moved less than
   `max_slip` [m] and `max_rotation` [rad] since the end of closing; and at the end the
   object is off the table (no contact with it, raised by at least half the lift), so the
   table never carries what the grippers should.

Everything is deterministic: the same model, pair and parameters give the same result.
`TrialRunner` runs many trials in worker processes; each worker compiles a model once per
(object, pose, condition, parameters) and reuses it for all of that object's pairs.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Literal, NamedTuple, Protocol

import numpy as np

from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp
from robots import robotiq_2f140 as gripper
from robots.cell_config import CellConfig, load_cell_config
from robots.collision_shapes import table_box
from sim_cell.disturbance import clear_of_grippers, cube_aim_points
from sim_cell.errors import TrialError
from sim_cell.floating_gripper import (
    HALF_STROKE,
    GripperNames,
    floating_gripper_xml,
    gripper_actuators_xml,
    gripper_exclusions_xml,
)

Condition = Literal["normal", "disturbance"]
CONDITIONS: tuple[str, ...] = ("normal", "disturbance")
GRAVITY = 9.81  # [m/s^2]
PREFIXES = ("g0_", "g1_")
MIN_LIFT_FRACTION = 0.5  # the object must rise by at least this share of the lift height
TABLE_FRICTION = 0.5  # table top against the object and the grippers

# Failure reasons, in the order a trial can meet them.
OK = "success"
PENETRATION_TABLE = "gripper_in_table"
PENETRATION_OBJECT = "gripper_in_object"
PENETRATION_GRIPPERS = "grippers_collide"
NO_CONTACT = "no_contact_after_close"
LOST_CONTACT = "lost_contact"
SLIPPED = "slipped"
NOT_LIFTED = "not_lifted"
UNSTABLE = "simulation_unstable"
REASONS: tuple[str, ...] = (
    OK, PENETRATION_TABLE, PENETRATION_OBJECT, PENETRATION_GRIPPERS, NO_CONTACT, LOST_CONTACT, SLIPPED, NOT_LIFTED,
    UNSTABLE,
)  # fmt: skip

# Who owns a geom in the trial scene.
_GRIPPERS, _OBJECT, _TABLE, _CUBE, _OTHER = (0, 1), 2, 3, 4, -1


class TrialObject(Protocol):
    """What a trial needs of an object (`sim_cell.objects.SimObject` provides it).

    `mjcf_body(name, T_world_object, free)` returns a MuJoCo `<body>` with a free joint and
    its collision geoms (primitives, or convex pieces of an imported mesh) with mass from
    the object's density; `mjcf_assets(name)`, when present, gives the mesh assets its
    convex pieces need; `mesh` (trimesh, object frame) aims the disturbance cube.
    """

    @property
    def name(self) -> str: ...

    def mjcf_body(self, name: str, T_world_object: np.ndarray, free: bool = True) -> str: ...


# [s] fingers that touch after `close_time` press this long before the lift: the grip force
# builds once they stop (the damped fingers reach `closing_speed` within a millisecond).
PRESS_TIME = 0.1


@dataclass(frozen=True)
class TrialParams:
    """Trial parameters and their defaults (units in the names' comments).

    Friction is the pad/palm/object sliding coefficient (MuJoCo takes the larger of two
    geoms' values; the object's geoms are set to it too). The object's mass comes from
    its density, through `mjcf_body`.
    """

    timestep: float = 0.002  # [s]
    friction: float = 1.0  # sliding friction coefficient, pads and object
    torsional_friction: float = 0.01  # [m], MuJoCo torsional coefficient of the pads
    pad_condim: int = 4  # 4: sliding + torsional friction; 6: also rolling
    grip_force: float = 60.0  # [N] per finger, within the 2F-140's 10-125 N
    closing_speed: float = 0.1  # [m/s] per finger (damping = grip_force / closing_speed)
    open_margin: float = 0.0  # [m] opened beyond the grasp width (which carries the approach clearance)
    close_time: float = 0.3  # [s] gravity off while the fingers close (longer if they have not touched)
    settle_time: float = 0.1  # [s] gravity on, grippers still, before the lift
    lift_height: float = 0.2  # [m]
    lift_speed: float = 0.1  # [m/s]
    hold_time: float = 1.0  # [s] held still at the top
    check_interval: float = 0.1  # [s] contact / slip checks through lift and hold
    max_slip: float = 0.03  # [m] object origin displacement in the gripper frame
    max_rotation: float = 0.3  # [rad] object rotation in the gripper frame
    penetration_tolerance: float = 0.002  # [m] deeper initial contact = gripper inside
    table_tolerance: float = 0.001  # [m] deeper gripper-table contact = gripper in the table
    disturbance_mass: float = 1.0  # [kg] the dropped cube
    disturbance_size: float = 0.1  # [m] cube edge
    disturbance_height: float = 0.6  # [m] above the object's top, cube bottom face

    def __post_init__(self) -> None:
        positive = (
            "timestep", "grip_force", "closing_speed", "close_time", "lift_speed", "check_interval",
            "max_slip", "max_rotation", "disturbance_mass", "disturbance_size",
        )  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise TrialError(f"TrialParams.{name} = {value!r} must be a positive finite number")
        for name in ("settle_time", "lift_height", "hold_time", "friction", "open_margin",
                     "penetration_tolerance", "table_tolerance", "torsional_friction", "disturbance_height"):  # fmt: skip
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise TrialError(f"TrialParams.{name} = {value!r} must be a non-negative finite number")
        lo, hi = gripper.GRIP_FORCE_RANGE
        if not lo <= self.grip_force <= hi:
            raise TrialError(f"TrialParams.grip_force = {self.grip_force} N is outside the 2F-140's [{lo}, {hi}] N")
        if self.pad_condim not in (3, 4, 6):
            raise TrialError(f"TrialParams.pad_condim = {self.pad_condim!r}; allowed: 3, 4, 6")
        if self.timestep > 0.01:
            raise TrialError(f"TrialParams.timestep = {self.timestep} s is too coarse for contact; use <= 0.01 s")

    @property
    def lift_time(self) -> float:
        """Duration of the lift [s]."""
        return self.lift_height / self.lift_speed

    def closing_time(self, open_widths: np.ndarray) -> float:
        """[s] the longest the grippers close from these opening widths (m, per gripper):
        `close_time`, or the time the wider-open fingers take to travel their whole half
        opening at `closing_speed` and then press (`PRESS_TIME`), whichever is longer.
        Fingers stopped early by a fixed time would close on nothing around a thin wall."""
        travel = float(np.max(open_widths)) / 2
        return max(self.close_time, travel / self.closing_speed + PRESS_TIME)

    @property
    def duration(self) -> float:
        """Simulated time of a trial that runs to the end, its pads touching within `close_time` [s]."""
        return self.close_time + self.settle_time + self.lift_time + self.hold_time


LABEL_PARAMS = TrialParams(timestep=0.004, lift_height=0.1, lift_speed=0.2, hold_time=0.5)
"""The shortened protocol (4 ms step, 10 cm lift at 0.2 m/s, 0.5 s hold; 1.4 s simulated instead
of 3.4 s) that `cell eval` runs (its `EVAL_PARAMS`) and the dataset's physics labels use
(`sim_cell.physics_labels`), so that a label and a benchmark trial are the same experiment.
`benchmarks/bench_trials.py` measures its speed and agreement with `TrialParams()`."""


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial.

    success: all pads kept contact, the object stayed in hand through lift and hold, and
        it ended off the table.
    reason: one of `REASONS` ("success" when it succeeded).
    slip: largest object displacement in the gripper frame seen [m].
    rotation: largest object rotation in the gripper frame seen [rad].
    object_lift: object origin height gained by the end [m].
    sim_time: simulated time until the trial ended [s] (short when rejected early).
    cube_hit: in the "disturbance" condition, whether the cube touched the object; None
        when there is no cube, or the trial ended before the cube could have landed.
    """

    success: bool
    reason: str
    slip: float = 0.0
    rotation: float = 0.0
    object_lift: float = 0.0
    sim_time: float = 0.0
    cube_hit: bool | None = None


def _check_condition(condition: str) -> None:
    if condition not in CONDITIONS:
        raise TrialError(f"trial condition {condition!r} is unknown. Allowed conditions: {list(CONDITIONS)}")


def _check_pose(T_world_object: np.ndarray) -> np.ndarray:
    T = np.asarray(T_world_object, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise TrialError(f"T_world_object must be a finite (4, 4) pose, got shape {T.shape}")
    return T


def _object_mesh_world(obj: TrialObject, T_world_object: np.ndarray) -> object:
    mesh = getattr(obj, "mesh", None)
    if mesh is None:
        raise TrialError(f"object {getattr(obj, 'name', obj)!r} has no mesh to aim the disturbance cube at")
    return mesh.copy().apply_transform(T_world_object)


class CubeDrop(NamedTuple):
    """Where the disturbance cube can start: over one of `aims` (K, 3) [m] world (preferred first,
    `sim_cell.disturbance.cube_aim_points`), its centre at `start_z` [m]; `half` [m] its half edge."""

    aims: np.ndarray
    start_z: float
    half: float

    def start(self, k: int = 0) -> np.ndarray:
        """(3,) [m] the cube's centre at release over aim `k`."""
        return np.array([self.aims[k, 0], self.aims[k, 1], self.start_z])

    def fall_time(self, k: int = 0) -> float:
        """[s] how long the cube falls onto aim `k` (the object at rest)."""
        return float(np.sqrt(2.0 * max(self.start_z - self.half - self.aims[k, 2], 0.0) / GRAVITY))

    def aim_for(self, T_world_grasps: np.ndarray, widths: np.ndarray) -> int:
        """The first aim whose column the grippers leave free (0 if none does)."""
        free = np.flatnonzero(clear_of_grippers(self.aims, T_world_grasps, widths, 2 * self.half))
        return int(free[0]) if len(free) else 0


def cube_drop(obj: TrialObject, T_world_object: np.ndarray, params: TrialParams) -> CubeDrop:
    """The cube's starts: over the top surface's aim points, its bottom `disturbance_height` above the object's top."""
    mesh = _object_mesh_world(obj, T_world_object)
    aims = cube_aim_points(mesh, params.disturbance_size)
    half = params.disturbance_size / 2
    return CubeDrop(aims, float(mesh.bounds[1, 2]) + params.disturbance_height + half, half)


def _table_xml(cell_config: CellConfig | None) -> str:
    half, T_world_table = table_box(cell_config if cell_config is not None else load_cell_config())
    p = T_world_table[:3, 3]
    return (
        f'<geom name="table" type="box" size="{half[0]:.6g} {half[1]:.6g} {half[2]:.6g}" '
        f'pos="{p[0]:.6g} {p[1]:.6g} {p[2]:.6g}" friction="{TABLE_FRICTION} 0.005 0.0001" rgba="0.6 0.6 0.6 1"/>'
    )


def trial_model_xml(
    obj: TrialObject,
    T_world_object: np.ndarray,
    condition: Condition,
    params: TrialParams = TrialParams(),
    cell_config: CellConfig | None = None,
    cube: CubeDrop | None = None,
) -> str:
    """The MJCF of a trial scene: the table top, the object on it at `T_world_object`, two
    grippers, and the cube if disturbed.

    cell_config: the cell whose table it is (None: the shipped default cell). cube: where
    the cube starts (None: `cube_drop`). The grippers are written at the identity pose;
    `TrialSimulator.run` moves them per pair.
    """
    _check_condition(condition)
    T_world_object = _check_pose(T_world_object)
    damping = params.grip_force / params.closing_speed
    bodies, equalities, actuators, excludes = [], [], [], []
    for prefix in PREFIXES:
        body, weld = floating_gripper_xml(
            prefix, np.eye(4), params.friction, params.torsional_friction, params.pad_condim, damping
        )
        bodies.append(body)
        equalities.append(weld)
        actuators.append(gripper_actuators_xml(prefix, params.grip_force))
        excludes.append(gripper_exclusions_xml(prefix))
    object_xml = obj.mjcf_body("object", T_world_object, free=True)
    assets = obj.mjcf_assets("object") if hasattr(obj, "mjcf_assets") else ""
    if condition == "disturbance":
        p = (cube_drop(obj, T_world_object, params) if cube is None else cube).start()
        half = params.disturbance_size / 2
        bodies.append(
            f'<body name="disturbance" pos="{p[0]:.6g} {p[1]:.6g} {p[2]:.6g}"><freejoint/>'
            f'<geom name="disturbance" type="box" size="{half:.6g} {half:.6g} {half:.6g}" '
            f'mass="{params.disturbance_mass:.6g}" rgba="0.8 0.2 0.2 1"/></body>'
        )
    return (
        f'<mujoco model="grasp_trial">'
        f'<option timestep="{params.timestep:.6g}" gravity="0 0 0" integrator="implicitfast" cone="elliptic" '
        f'impratio="10"/>'
        f"<asset>{assets}</asset>"
        f"<worldbody>{_table_xml(cell_config)}{object_xml}{''.join(bodies)}</worldbody>"
        f"<equality>{''.join(equalities)}</equality>"
        f"<contact>{''.join(excludes)}</contact>"
        f"<actuator>{''.join(actuators)}</actuator>"
        f"</mujoco>"
    )


def _pose_to_pos_quat(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import mujoco  # MuJoCo loads on first use: importing this module stays cheap, MUJOCO_GL can be set first

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).reshape(-1))
    return T[:3, 3].copy(), quat


class Contacts(NamedTuple):
    """What touches what at one instant.

    pads (2, 2) bool: which pads touch the object. into_object, into_grippers, into_table:
    deepest gripper-object, gripper-gripper and gripper-table penetration [m] (0 if none).
    object_on_table, cube_on_object: whether those touch.
    """

    pads: np.ndarray
    into_object: float
    into_grippers: float
    into_table: float
    object_on_table: bool
    cube_on_object: bool


class StartPenetration(NamedTuple):
    """A gripper geom that starts deeper than `penetration_tolerance` inside the object.

    gripper: 0 or 1 (the pair's first or second grasp). geom: its name in
    `sim_cell.floating_gripper` without the gripper's prefix ("housing", "pad_l", "link_r",
    ...). depth: its deepest contact with the object [m]. T_world_box (4, 4), half_extents
    (3,) [m]: the geom's box, where it was placed.
    """

    gripper: int
    geom: str
    depth: float
    T_world_box: np.ndarray
    half_extents: np.ndarray


class TrialSimulator:
    """A compiled trial scene that runs any number of pairs on the same object at the same pose.

    Args:
        xml: `trial_model_xml(...)` of the object, its pose and the condition.
        params: the parameters the XML was built with.
        cube: where the cube can start (`cube_drop`), for a scene with one: each trial drops
            it over the first aim its grippers leave free; trials that end before it can have
            landed report `cube_hit` None.
    """

    def __init__(self, xml: str, params: TrialParams, cube: CubeDrop | None = None) -> None:
        import mujoco

        self._mj = mujoco
        self.params = params
        self.cube = cube
        self._fall_time = 0.0
        self._released = params.close_time  # [s] when gravity comes on: the end of a trial's closing
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._object_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        if self._object_body < 0:
            raise TrialError("the object's mjcf_body must be named 'object'")
        roots = m.body_rootid
        object_geoms = np.flatnonzero(roots[m.geom_bodyid] == self._object_body)
        if object_geoms.size == 0:
            raise TrialError("the object's MJCF body has no collision geoms")
        m.geom_friction[object_geoms, 0] = params.friction
        self._geom_owner = np.full(m.ngeom, _OTHER, dtype=np.int64)
        self._geom_owner[object_geoms] = _OBJECT
        for name, owner in (("table", _TABLE), ("disturbance", _CUBE)):
            geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
            if geom >= 0:
                self._geom_owner[geom] = owner
        self.has_cube = bool(np.any(self._geom_owner == _CUBE))
        if self.has_cube and cube is None:
            raise TrialError("a trial scene with the disturbance cube needs its CubeDrop")
        cube_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "disturbance")
        self._cube_qpos = int(m.jnt_qposadr[m.body_jntadr[cube_body]]) if cube_body >= 0 else -1
        self._pads = np.zeros((2, 2), dtype=np.int64)
        self._palm_ids = np.zeros(2, dtype=np.int64)
        self._mocap_ids = np.zeros(2, dtype=np.int64)
        self._free_qpos = np.zeros(2, dtype=np.int64)
        self._finger_qpos = np.zeros((2, 2), dtype=np.int64)
        self._actuators = np.zeros((2, 2), dtype=np.int64)
        for g, prefix in enumerate(PREFIXES):
            names = GripperNames(prefix)
            palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, names.palm)
            self._palm_ids[g] = palm
            self._geom_owner[roots[m.geom_bodyid] == palm] = _GRIPPERS[g]
            self._mocap_ids[g] = m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, names.mocap)]
            self._free_qpos[g] = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, names.free_joint)]
            for f in range(2):
                joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, names.finger_joints[f])
                self._finger_qpos[g, f] = m.jnt_qposadr[joint]
                self._pads[g, f] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, names.pads[f])
                self._actuators[g, f] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, names.actuators[f])
        self._cube_seen = False

    # -- state -----------------------------------------------------------------------

    def _reset(self, T_world_grasps: np.ndarray, open_half: np.ndarray) -> None:
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        m.opt.gravity[:] = 0.0
        if self.has_cube:  # over the first aim these grippers leave free
            k = self.cube.aim_for(T_world_grasps, 2 * open_half)
            d.qpos[self._cube_qpos : self._cube_qpos + 3] = self.cube.start(k)
            d.qpos[self._cube_qpos + 3 : self._cube_qpos + 7] = (1.0, 0.0, 0.0, 0.0)
            self._fall_time = self.cube.fall_time(k)
        for g in range(2):
            pos, quat = _pose_to_pos_quat(T_world_grasps[g])
            d.mocap_pos[self._mocap_ids[g]] = pos
            d.mocap_quat[self._mocap_ids[g]] = quat
            q = self._free_qpos[g]
            d.qpos[q : q + 3] = pos
            d.qpos[q + 3 : q + 7] = quat
            d.qpos[self._finger_qpos[g]] = open_half[g]
            d.ctrl[self._actuators[g]] = open_half[g]
        mj.mj_forward(m, d)
        self._cube_seen = False

    def _contacts(self) -> Contacts:
        """The contacts of the current state (see `Contacts`)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return Contacts(np.zeros((2, 2), dtype=bool), 0.0, 0.0, 0.0, False, False)
        geom = d.contact.geom[:n]
        depth = -d.contact.dist[:n]
        owner = self._geom_owner[geom]  # (n, 2)
        is_gripper = (owner >= 0) & (owner <= 1)

        def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return (a[:, 0] & b[:, 1]) | (a[:, 1] & b[:, 0])

        def deepest(mask: np.ndarray) -> float:
            return float(max(0.0, depth[mask].max())) if mask.any() else 0.0

        is_object, is_table, is_cube = owner == _OBJECT, owner == _TABLE, owner == _CUBE
        gripper_object = between(is_gripper, is_object)
        gripper_gripper = is_gripper.all(axis=1) & (owner[:, 0] != owner[:, 1])
        pads = np.isin(self._pads, geom[gripper_object].ravel()) if gripper_object.any() else np.zeros((2, 2), bool)
        return Contacts(
            pads,
            deepest(gripper_object),
            deepest(gripper_gripper),
            deepest(between(is_gripper, is_table)),
            bool(between(is_object, is_table).any()),
            bool(between(is_cube, is_object).any()),
        )

    def _object_in_gripper(self) -> np.ndarray:
        """Object pose in gripper 0's palm frame, (4, 4)."""
        d = self.data
        T_world_palm = np.eye(4)
        T_world_palm[:3, :3] = d.xmat[self._palm_ids[0]].reshape(3, 3)
        T_world_palm[:3, 3] = d.xpos[self._palm_ids[0]]
        T_world_object = np.eye(4)
        T_world_object[:3, :3] = d.xmat[self._object_body].reshape(3, 3)
        T_world_object[:3, 3] = d.xpos[self._object_body]
        return np.linalg.solve(T_world_palm, T_world_object)

    def _step_for(self, duration: float, mocap_velocity: np.ndarray | None = None) -> bool:
        """Advance `duration` [s], moving the mocaps at `mocap_velocity` (3,) [m/s]; False if unstable.

        With the cube in the scene, every step looks for it touching the object (a hit
        can be brief).
        """
        mj, m, d = self._mj, self.model, self.data
        n = max(1, int(round(duration / m.opt.timestep)))
        if mocap_velocity is None and not self.has_cube:
            mj.mj_step(m, d, nstep=n)
        else:
            dz = None if mocap_velocity is None else mocap_velocity * m.opt.timestep
            for _ in range(n):
                if dz is not None:
                    d.mocap_pos[self._mocap_ids] += dz
                mj.mj_step(m, d)
                if self.has_cube and not self._cube_seen:
                    self._cube_seen = self._contacts().cube_on_object
        return bool(np.all(np.isfinite(d.qpos)))

    def _cube_hit(self, t: float) -> bool | None:
        """Whether the cube touched the object, None if there is no cube or it cannot have landed by `t`."""
        if not self.has_cube:
            return None
        released = self._released
        if self._cube_seen:
            return True
        return None if t < released + self._fall_time + self.params.check_interval else False

    def drop_cube(self) -> bool:
        """Drop the cube on the object resting on the table, grippers parked far away: whether it hits.

        The aim check of the disturbance condition, without a grasp in the way.
        """
        if not self.has_cube:
            raise TrialError("this trial scene has no disturbance cube (condition 'normal')")
        parked = np.tile(np.eye(4), (2, 1, 1))
        parked[:, :3, 3] = [[10.0, 10.0, 5.0], [-10.0, -10.0, 5.0]]
        self._reset(parked, np.full(2, HALF_STROKE))
        self.model.opt.gravity[:] = (0.0, 0.0, -GRAVITY)
        self._step_for(self._fall_time + 0.2)
        return self._cube_seen

    def _close(self, open_half: np.ndarray) -> tuple[float, str | None]:
        """Close both grippers together, gravity off, checking the table as the fingers
        travel: (the time it took [s], the failure or None). They close for `close_time`;
        where the pads have not all touched by then they close on, as a real gripper does
        until it touches, and press `PRESS_TIME` once they all touch, for at most the time
        a whole opening's travel takes (`TrialParams.closing_time`)."""
        p = self.params
        self.data.ctrl[self._actuators.ravel()] = 0.0
        longest = p.closing_time(2 * open_half)
        t, end, extended = 0.0, p.close_time, False
        while t < end - 1e-9:
            dt = min(p.check_interval / 4, end - t)
            t += dt
            if not self._step_for(dt):
                return t, UNSTABLE
            contacts = self._contacts()
            if contacts.into_table > p.table_tolerance:
                return t, PENETRATION_TABLE
            touching = bool(contacts.pads.all())
            if extended and touching:
                end = min(end, t + PRESS_TIME)
            elif not extended and not touching and t >= end - 1e-9 and longest > end:
                end, extended = longest, True
        self._released = t
        if not self._contacts().pads.all():
            return t, NO_CONTACT
        return t, None

    # -- one trial -------------------------------------------------------------------

    def _open_half(self, widths: np.ndarray) -> np.ndarray:
        """(2,) [m] half of each gripper's opening for grasps of `widths` (plus `open_margin`, within the stroke)."""
        return np.minimum(np.asarray(widths, dtype=np.float64) + self.params.open_margin, 2 * HALF_STROKE) / 2

    def start_penetrations(self, T_world_grasps: np.ndarray, widths: np.ndarray) -> list[StartPenetration]:
        """The gripper geoms that start inside the object when the pair (poses (2, 4, 4) in the
        world frame, widths (2,) [m]) is placed and opened as `run` places and opens it
        (nothing is simulated): what a `gripper_in_object` failure met, deepest first."""
        self._reset(np.asarray(T_world_grasps, dtype=np.float64), self._open_half(widths))
        d, n = self.data, self.data.ncon
        geom, depth = d.contact.geom[:n], -d.contact.dist[:n]
        owner = self._geom_owner[geom]  # (n, 2)
        deepest: dict[int, float] = {}
        for side in range(2):
            with_object = (owner[:, 1 - side] == _OBJECT) & np.isin(owner[:, side], _GRIPPERS)
            for g, k in zip(geom[with_object, side], depth[with_object]):
                if k > self.params.penetration_tolerance:
                    deepest[int(g)] = max(deepest.get(int(g), 0.0), float(k))
        found = [self._start_penetration(g, k) for g, k in deepest.items()]
        return sorted(found, key=lambda hit: -hit.depth)

    def _start_penetration(self, geom: int, depth: float) -> StartPenetration:
        d, m = self.data, self.model
        name = self._mj.mj_id2name(m, self._mj.mjtObj.mjOBJ_GEOM, geom) or ""
        which = int(self._geom_owner[geom])  # the gripper's owner code is its index
        T = np.eye(4)
        T[:3, :3] = d.geom_xmat[geom].reshape(3, 3)
        T[:3, 3] = d.geom_xpos[geom]
        return StartPenetration(which, name.removeprefix(PREFIXES[which]), depth, T, m.geom_size[geom].copy())

    def run(self, T_world_grasps: np.ndarray, widths: np.ndarray) -> TrialResult:
        """Run one trial.

        Args:
            T_world_grasps: (2, 4, 4) the pair's grasp poses in the world frame.
            widths: (2,) the grasps' opening widths [m].
        """
        p = self.params
        open_half = self._open_half(widths)
        self._reset(np.asarray(T_world_grasps, dtype=np.float64), open_half)
        start = self._contacts()
        if start.into_table > p.table_tolerance:
            return TrialResult(False, PENETRATION_TABLE)
        if start.into_object > p.penetration_tolerance:
            return TrialResult(False, PENETRATION_OBJECT)
        if start.into_grippers > p.penetration_tolerance:
            return TrialResult(False, PENETRATION_GRIPPERS)

        t, failed = self._close(open_half)
        if failed is not None:
            return TrialResult(False, failed, sim_time=t)

        z0 = float(self.data.xpos[self._object_body, 2])
        T_ref = self._object_in_gripper()
        self.model.opt.gravity[:] = (0.0, 0.0, -GRAVITY)
        if p.settle_time > 0:
            t += p.settle_time
            if not self._step_for(p.settle_time):
                return TrialResult(False, UNSTABLE, sim_time=t, cube_hit=self._cube_hit(t))

        worst_slip, worst_rotation, lift = 0.0, 0.0, 0.0
        velocity = np.array([0.0, 0.0, p.lift_speed])
        phases = ((p.lift_time, velocity), (p.hold_time, None))
        for duration, v in phases:
            remaining = duration
            while remaining > 1e-9:
                dt = min(p.check_interval, remaining)
                remaining -= dt
                t += dt
                if not self._step_for(dt, v):
                    return TrialResult(
                        False, UNSTABLE, worst_slip, worst_rotation, sim_time=t, cube_hit=self._cube_hit(t)
                    )
                slip, rotation = _pose_change(T_ref, self._object_in_gripper())
                worst_slip, worst_rotation = max(worst_slip, slip), max(worst_rotation, rotation)
                lift = float(self.data.xpos[self._object_body, 2]) - z0
                failed = None
                if not self._contacts().pads.all():
                    failed = LOST_CONTACT
                elif slip > p.max_slip or rotation > p.max_rotation:
                    failed = SLIPPED
                if failed is not None:
                    return TrialResult(False, failed, worst_slip, worst_rotation, lift, t, self._cube_hit(t))
        end = self._contacts()
        if end.object_on_table or lift < MIN_LIFT_FRACTION * p.lift_height:
            return TrialResult(False, NOT_LIFTED, worst_slip, worst_rotation, lift, t, self._cube_hit(t))
        return TrialResult(True, OK, worst_slip, worst_rotation, lift, t, self._cube_hit(t))


def _pose_change(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Translation [m] and rotation angle [rad] between two poses."""
    translation = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
    R = T_a[:3, :3].T @ T_b[:3, :3]
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    return translation, angle


def as_candidates(pairs: GraspCandidates | BimanualGrasp | Sequence[BimanualGrasp]) -> GraspCandidates:
    """`pairs` as `GraspCandidates` (a single `BimanualGrasp` or a list of them converted)."""
    if isinstance(pairs, GraspCandidates):
        return pairs
    if isinstance(pairs, BimanualGrasp):
        return GraspCandidates.from_pairs([pairs])
    pairs = list(pairs)
    for i, pair in enumerate(pairs):
        if not isinstance(pair, BimanualGrasp):
            raise TrialError(f"pairs[{i}] is a {type(pair).__name__}, not a BimanualGrasp")
    return GraspCandidates.from_pairs(pairs)


def _scene(
    obj: TrialObject,
    T_world_object: np.ndarray,
    condition: Condition,
    params: TrialParams,
    cell_config: CellConfig | None,
) -> tuple[str, float]:
    """The trial scene's XML and where its cube can start (None without a cube)."""
    _check_condition(condition)
    cube = cube_drop(obj, _check_pose(T_world_object), params) if condition == "disturbance" else None
    return trial_model_xml(obj, T_world_object, condition, params, cell_config, cube), cube


def cube_hits_object(
    obj: TrialObject,
    T_world_object: np.ndarray,
    params: TrialParams = TrialParams(),
    cell_config: CellConfig | None = None,
) -> bool:
    """Whether the disturbance cube, dropped with no gripper in the way, lands on `obj` at `T_world_object`."""
    xml, cube = _scene(obj, T_world_object, "disturbance", params, cell_config)
    return TrialSimulator(xml, params, cube).drop_cube()


def run_trial(
    obj: TrialObject,
    T_world_object: np.ndarray,
    pair: BimanualGrasp | GraspCandidates,
    condition: Condition = "normal",
    params: TrialParams = TrialParams(),
    cell_config: CellConfig | None = None,
) -> TrialResult:
    """Run one trial of `pair` (grasp poses in the world frame) on `obj` resting at `T_world_object`."""
    candidates = as_candidates(pair)
    if len(candidates) != 1:
        raise TrialError(f"run_trial runs one pair, got {len(candidates)}; use TrialRunner for several")
    xml, cube = _scene(obj, T_world_object, condition, params, cell_config)
    return TrialSimulator(xml, params, cube).run(candidates.poses[0], candidates.widths[0])


# -- parallel trials ----------------------------------------------------------------------

_WORKER_CACHE: dict[str, TrialSimulator] = {}


_Task = tuple[str, str, CubeDrop | None, dict, np.ndarray, np.ndarray]  # key, xml, cube, params, poses, widths


def _worker_run(task: _Task) -> tuple[list[TrialResult], int, float]:
    """One chunk's results, and the worker's process id and CPU time so far [s]."""
    key, xml, cube, params_dict, poses, widths = task
    simulator = _WORKER_CACHE.get(key)
    if simulator is None:
        if len(_WORKER_CACHE) > 8:
            _WORKER_CACHE.clear()
        simulator = TrialSimulator(xml, TrialParams(**params_dict), cube)
        _WORKER_CACHE[key] = simulator
    results = [simulator.run(poses[i], widths[i]) for i in range(len(poses))]
    return results, os.getpid(), time.process_time()


class TrialRunner:
    """A pool of worker processes for trials, kept alive across objects.

    Use as a context manager. `workers=1` runs in this process (no pool).
    `worker_cpu_seconds`: CPU time the pool's workers have spent so far [s] (0 without a
    pool; the kernel's count of reaped children misses pool workers, so they report it).
    """

    def __init__(self, workers: int = 2, chunk: int = 4) -> None:
        if int(workers) < 1:
            raise TrialError(f"workers = {workers!r}; need at least 1")
        if int(chunk) < 1:
            raise TrialError(f"chunk = {chunk!r}; need at least 1")
        self.workers = int(workers)
        self.chunk = int(chunk)
        self._pool = None
        self._worker_cpu: dict[int, float] = {}

    def __enter__(self) -> TrialRunner:
        if self.workers > 1:
            # fork: no re-import of the caller's main module (scripts need no __main__
            # guard); start the pool before loading torch models in this process.
            methods = multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
            self._pool = context.Pool(self.workers)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def worker_cpu_seconds(self) -> float:
        return float(sum(self._worker_cpu.values()))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

    def run(
        self,
        obj: TrialObject,
        T_world_object: np.ndarray,
        pairs: GraspCandidates | Sequence[BimanualGrasp],
        condition: Condition = "normal",
        params: TrialParams = TrialParams(),
        progress: Callable[[int], None] | None = None,
        cell_config: CellConfig | None = None,
    ) -> list[TrialResult]:
        """Trials of `pairs` (world frame) on `obj` resting at `T_world_object`, in the order of `pairs`.

        progress: optional callable(n_done_now) called as chunks finish.
        """
        candidates = as_candidates(pairs)
        if len(candidates) == 0:
            return []
        xml, cube = _scene(obj, T_world_object, condition, params, cell_config)
        params_dict = asdict(params)
        key = hashlib.sha1((xml + repr(sorted(params_dict.items()))).encode()).hexdigest()
        poses, widths = candidates.poses, candidates.widths
        tasks = [
            (key, xml, cube, params_dict, poses[i : i + self.chunk], widths[i : i + self.chunk])
            for i in range(0, len(poses), self.chunk)
        ]
        results: list[TrialResult] = []
        chunks: Iterable[tuple[list[TrialResult], int, float]]
        if self._pool is None:
            chunks = (_worker_run(task) for task in tasks)
        else:
            chunks = self._pool.imap(_worker_run, tasks)
        for chunk, pid, cpu in chunks:
            results.extend(chunk)
            if self._pool is not None:
                self._worker_cpu[pid] = max(self._worker_cpu.get(pid, 0.0), cpu)
            if progress is not None:
                progress(len(chunk))
        return results


def run_trials(
    obj: TrialObject,
    T_world_object: np.ndarray,
    pairs: GraspCandidates | Sequence[BimanualGrasp],
    condition: Condition = "normal",
    params: TrialParams = TrialParams(),
    workers: int = 2,
) -> list[TrialResult]:
    """Run a trial per pair (world frame) on `obj` at `T_world_object`, in `workers` processes, in order."""
    _check_condition(condition)
    with TrialRunner(workers) as runner:
        return runner.run(obj, T_world_object, pairs, condition, params)
