"""The simulated cell: MuJoCo physics of the table, both UR5e arms, both 2F-140 grippers
and one free object, with the hooks tests use to inject faults.

The world comes from `robots.CellModel.mjcf` (arms with joint position servos at the
UR5e limits, grippers whose two slide fingers are driven by one force-limited actuator
with ctrl = opening width) plus the object's `<body>` from the object library.

- Arms follow timed joint trajectories: every physics step the servo targets are the
  trajectory interpolated at the simulation time (plus the velocity feed-forward of
  `robots.mjcf.servo_ctrl`), as the UR controller does with the streamed servoJ points.
  The arm bodies carry `gravcomp` (the controller compensates the arm's own weight), so
  the servos only fight what is held.
- A gripper holds something when both of its fingers have touched the object within
  the last `contact_debounce` and it has not closed fully.
- `track` records arms, gripper openings and the object pose every `record_period` of
  simulated time (the dry-run preview animates it).
- Fault hooks: a protective stop of an arm at a time, a teleport of the object (the
  gripper then closes on nothing), a friction change (the object slips), blank cameras,
  and `call_when(predicate, action)` for anything else; all checked every step.

Time only advances in `step`/`advance`/`run_until`: planning and perception take no
simulated time.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from robots import robotiq_2f140, ur5e
from robots.mjcf import servo_ctrl
from robots.urdf import GRIPPER_LINK
from sim_cell.errors import SimCellError

SIDES = ("left", "right")
_OBJECT_ROLE = 4  # in `SimCell._geom_role`; fingers are 0..3


class SimCellModelError(SimCellError):
    """The cell MJCF lacks a joint, actuator or body the simulated cell needs."""


@dataclass(frozen=True)
class SimCellOptions:
    """Simulation settings.

    timestep [s]: physics step (500 Hz, the UR servo rate).
    velocity_feedforward: command q_ref + (kv/kp) qd_ref so the position servos track a
        moving reference without lag (`robots.mjcf.servo_ctrl`), as servoJ's lookahead does.
    closed_width [m]: a gripper closed to less than this holds nothing.
    record_period [s]: the state (arms, grippers, object) is appended to `track` this often.
    contact_debounce [s]: a pad that chatters on the object (contacts come and go between
        steps while it is squeezed) still holds it if it touched within this time, as the
        2F-140's object detection (the fingers stalled on something) does not flicker.
    object_friction: sliding friction of the object's geoms (the pads have priority in
        their contacts, so their friction is what counts: see `set_object_friction`).
    """

    timestep: float = 0.002
    velocity_feedforward: bool = True
    closed_width: float = 0.004
    object_friction: float = 1.0
    record_period: float = 0.1  # [s] how often `track` samples the state (0: never)
    contact_debounce: float = 0.05  # [s] pads that touched the object this recently still hold it


@dataclass
class _ArmMotion:
    t0: float  # simulation time the trajectory started [s]
    t: np.ndarray  # (T,) [s]
    q: np.ndarray  # (T, 6) [rad]
    qd: np.ndarray  # (T, 6) [rad/s], finite differences of q
    status: str = "running"  # "running", "completed", "protective_stop", "stopped"
    t_end: float = 0.0


@dataclass
class _Trigger:
    predicate: Callable[[SimCell], bool]
    action: Callable[[SimCell], None]
    once: bool = True


@dataclass(frozen=True)
class TrackSample:
    """The simulated state at one time: t [s], q (12,) [rad], widths (2,) [m], T_world_object (4, 4) or None."""

    t: float
    q: np.ndarray
    widths: np.ndarray
    T_world_object: np.ndarray | None


@dataclass(frozen=True)
class ArmIndices:
    """Where one arm lives in the MuJoCo model."""

    qpos: np.ndarray  # (6,) qpos addresses
    dof: np.ndarray  # (6,) dof addresses
    actuators: np.ndarray  # (6,) actuator ids
    gripper_actuator: int
    finger_geoms: tuple[np.ndarray, np.ndarray]  # geom ids of the two fingers
    finger_qpos: np.ndarray  # (2,) qpos addresses of the finger slides
    tool_body: int  # the gripper's body on the flange (its subtree: the whole tool)
    base_body: int  # the arm's base link


def insert_assets(xml: str, assets: str) -> str:
    """Insert `<asset>` children (e.g. an imported object's meshes) into a MuJoCo model."""
    if not assets:
        return xml
    if re.search(r"<asset\s*>", xml):
        return re.sub(r"<asset\s*>", lambda m: m.group(0) + assets, xml, count=1)
    return re.sub(r"<worldbody\s*>", lambda m: f"<asset>{assets}</asset>" + m.group(0), xml, count=1)


class SimCell:
    """A MuJoCo cell with one object.

    Args:
        cell: a `robots.CellModel` (its `mjcf()` builds the world).
        obj: a `sim_cell.objects.SimObject` or None for an empty table.
        T_world_object: the object's pose (4, 4); required with `obj`.
        q_start: (12,) [rad] initial arm joints (default: both arms at home).
    """

    OBJECT_BODY = "object"

    def __init__(
        self,
        cell,
        obj=None,
        T_world_object: np.ndarray | None = None,
        options: SimCellOptions = SimCellOptions(),
        q_start: np.ndarray | None = None,
    ) -> None:
        import mujoco  # MuJoCo loads on first use: importing this module stays cheap, MUJOCO_GL can be set first

        self.cell = cell
        self.obj = obj
        self.options = options
        extra, assets = "", ""
        if obj is not None:
            if T_world_object is None:
                raise SimCellError("an object needs its pose T_world_object (4, 4)")
            self.T_world_object_initial = np.asarray(T_world_object, dtype=np.float64)
            extra = obj.mjcf_body(self.OBJECT_BODY, self.T_world_object_initial, free=True)
            assets = obj.mjcf_assets(self.OBJECT_BODY) if hasattr(obj, "mjcf_assets") else ""
        xml = insert_assets(cell.mjcf(extra), assets)
        try:
            self.model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as error:
            raise SimCellModelError(f"the cell MJCF does not compile: {error}") from None
        self.model.opt.timestep = options.timestep
        self.data = mujoco.MjData(self.model)
        self._mujoco = mujoco
        self.arms = {side: self._arm_indices(side) for side in SIDES}
        self._object_geoms = np.zeros(0, dtype=int)
        self._object_qpos = -1
        if obj is not None:
            body = self._id(mujoco.mjtObj.mjOBJ_BODY, self.OBJECT_BODY)
            self._object_body = body
            self._object_geoms = np.flatnonzero(self.model.geom_bodyid == body)
            joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, f"{self.OBJECT_BODY}_free")
            self._object_qpos = int(self.model.jnt_qposadr[joint])
            self.model.geom_friction[self._object_geoms, 0] = options.object_friction
        self._geom_role = np.full(self.model.ngeom, -1, dtype=int)
        for k, side in enumerate(SIDES):
            for f, geoms in enumerate(self.arms[side].finger_geoms):
                self._geom_role[geoms] = 2 * k + f
        self._geom_role[self._object_geoms] = _OBJECT_ROLE
        self._gripper_ramp: dict[str, tuple[float, float]] = dict.fromkeys(SIDES, (robotiq_2f140.MAX_OPENING, 0.1))
        self._motions: dict[str, _ArmMotion | None] = dict.fromkeys(SIDES)
        self._protective: dict[str, bool] = dict.fromkeys(SIDES, False)
        self._scheduled_stops: dict[str, float | None] = dict.fromkeys(SIDES)
        self._triggers: list[_Trigger] = []
        self.blank_cameras = False
        self.events: list[tuple[float, str]] = []  # (time [s], what happened) for reports
        self.track: list[TrackSample] = []
        self._last_grip: dict[str, float] = dict.fromkeys(SIDES, -np.inf)
        self._next_record = 0.0
        self.reset(q_start)

    # ---------------------------------------------------------------- model lookup
    def _id(self, kind, name: str) -> int:
        i = self._mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise SimCellModelError(f"the cell MJCF has no {kind.name[6:].lower()} named {name!r}")
        return int(i)

    def _subtree_geoms(self, body: int) -> np.ndarray:
        bodies = {body}
        for b in range(self.model.nbody):  # bodies are ordered parent before child
            if int(self.model.body_parentid[b]) in bodies and b != 0:
                bodies.add(b)
        return np.flatnonzero(np.isin(self.model.geom_bodyid, list(bodies)))

    def _arm_indices(self, side: str) -> ArmIndices:
        mj = self._mujoco
        joints = [self._id(mj.mjtObj.mjOBJ_JOINT, f"{side}_{name}") for name in ur5e.JOINT_NAMES]
        actuators = []
        for name in ur5e.JOINT_NAMES:
            act = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_ACTUATOR, f"{side}_{name}")
            if act < 0:  # an actuator named after its joint is the contract; accept any on the joint
                joint = self._id(mj.mjtObj.mjOBJ_JOINT, f"{side}_{name}")
                matches = np.flatnonzero(self.model.actuator_trnid[:, 0] == joint)
                if matches.size == 0:
                    raise SimCellModelError(f"the cell MJCF has no actuator for joint {side}_{name}")
                act = int(matches[0])
            actuators.append(act)
        fingers = [self._id(mj.mjtObj.mjOBJ_JOINT, f"{side}_finger_{f}") for f in ("l", "r")]
        finger_geoms = tuple(self._subtree_geoms(int(self.model.jnt_bodyid[j])) for j in fingers)
        return ArmIndices(
            qpos=self.model.jnt_qposadr[joints].astype(int),
            dof=self.model.jnt_dofadr[joints].astype(int),
            actuators=np.array(actuators, dtype=int),
            gripper_actuator=self._id(mj.mjtObj.mjOBJ_ACTUATOR, f"{side}_gripper"),
            finger_geoms=finger_geoms,  # type: ignore[arg-type]
            finger_qpos=self.model.jnt_qposadr[fingers].astype(int),
            tool_body=self._id(mj.mjtObj.mjOBJ_BODY, f"{side}_{GRIPPER_LINK}"),
            base_body=self._id(mj.mjtObj.mjOBJ_BODY, f"{side}_base_link"),
        )

    # ---------------------------------------------------------------- state
    def reset(self, q_start: np.ndarray | None = None) -> None:
        """Arms at `q_start` (12,) (home by default) and at rest, grippers open, object at its pose."""
        mj = self._mujoco
        mj.mj_resetData(self.model, self.data)
        q = self.cell.q_home if q_start is None else np.asarray(q_start, dtype=np.float64)
        for k, side in enumerate(SIDES):
            idx = self.arms[side]
            self.data.qpos[idx.qpos] = q[6 * k : 6 * k + 6]
            self.data.ctrl[idx.actuators] = q[6 * k : 6 * k + 6]
            self.data.ctrl[idx.gripper_actuator] = robotiq_2f140.MAX_OPENING
            self._set_finger_qpos(side, robotiq_2f140.MAX_OPENING)
        mj.mj_forward(self.model, self.data)

    def _set_finger_qpos(self, side: str, width: float) -> None:
        """Put the fingers at `width` directly (at reset, so nothing starts moving).

        Each finger slide is its distance from the grasp axis (0 .. 0.07 m), so each is
        half the opening.
        """
        self.data.qpos[self.arms[side].finger_qpos] = width / 2.0

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    def arm_q(self, side: str) -> np.ndarray:
        """Measured joints (6,) [rad]."""
        return self.data.qpos[self.arms[side].qpos].copy()

    def arm_q_target(self, side: str) -> np.ndarray:
        """The joint servos' targets (6,) [rad]: where the arm is being driven now."""
        return self.data.ctrl[self.arms[side].actuators].copy()

    def arm_tool_force(self, side: str) -> np.ndarray:
        """(3,) [N] the external force on the arm's tool (the gripper and what it touches), in the
        arm's base frame, the tool's own weight compensated: what a UR's flange force sensor
        reports with the gripper as its payload (RTDE `actual_TCP_force`, force part)."""
        mj, indices = self._mujoco, self.arms[side]
        mj.mj_rnePostConstraint(self.model, self.data)  # fills cfrc_int from the last step's forces
        from_flange = self.data.cfrc_int[indices.tool_body, 3:]  # world frame
        weight = self.model.body_subtreemass[indices.tool_body] * self.model.opt.gravity
        R_world_base = self.data.xmat[indices.base_body].reshape(3, 3)
        return R_world_base.T @ (-from_flange - weight)

    def arm_qd(self, side: str) -> np.ndarray:
        """Measured joint velocities (6,) [rad/s]."""
        return self.data.qvel[self.arms[side].dof].copy()

    def q(self) -> np.ndarray:
        """Both arms (12,) [rad], left then right."""
        return np.concatenate([self.arm_q(s) for s in SIDES])

    def gripper_width(self, side: str) -> float:
        """Opening between the fingers [m] (the gripper actuator's transmission length)."""
        return float(self.data.actuator_length[self.arms[side].gripper_actuator])

    def gripper_target(self, side: str) -> float:
        return float(self.data.ctrl[self.arms[side].gripper_actuator])

    def finger_speed(self, side: str) -> float:
        """How fast the opening changes [m/s]."""
        return float(abs(self.data.actuator_velocity[self.arms[side].gripper_actuator]))

    def _touching_fingers(self) -> np.ndarray:
        """(4,) bool: which finger (left_l, left_r, right_l, right_r) touches the object now."""
        n = self.data.ncon
        touched = np.zeros(4, dtype=bool)
        if n == 0 or self._object_geoms.size == 0:
            return touched
        r1 = self._geom_role[self.data.contact.geom1[:n]]
        r2 = self._geom_role[self.data.contact.geom2[:n]]
        # role: -1 other, 0..3 a finger, 4 the object
        fingers = np.concatenate([r1[r2 == _OBJECT_ROLE], r2[r1 == _OBJECT_ROLE]])
        touched[fingers[fingers >= 0]] = True
        return touched

    def finger_contacts(self, side: str) -> tuple[bool, bool]:
        """Whether each finger (l, r) of `side` touches the object now."""
        touched = self._touching_fingers()
        k = 2 * SIDES.index(side)
        return bool(touched[k]), bool(touched[k + 1])

    def holding(self, side: str) -> bool:
        """Both fingers on the object (within `contact_debounce`) and the gripper not fully closed."""
        left, right = self.finger_contacts(side)
        if left and right:
            self._last_grip[side] = self.time
        recent = self.time - self._last_grip[side] <= self.options.contact_debounce
        return recent and self.gripper_width(side) > self.options.closed_width

    def object_pose(self) -> np.ndarray:
        """T_world_object (4, 4) now."""
        if self.obj is None:
            raise SimCellError("this simulated cell has no object")
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self._object_body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self._object_body]
        return T

    def object_lift(self) -> float:
        """How far the object frame has risen above where it started [m]."""
        return float(self.object_pose()[2, 3] - self.T_world_object_initial[2, 3])

    def scene_meshes(self) -> list:
        """World-frame meshes the cameras see: the table, the floor and the object where it is now."""
        from sim_cell.kinect import table_mesh  # open3d loads with the first camera view

        meshes = table_mesh(self.cell.config)
        if self.obj is not None:
            meshes.append(self.obj.mesh_in_world(self.object_pose()))
        return meshes

    # ---------------------------------------------------------------- commands
    def start_trajectory(self, side: str, t: np.ndarray, q: np.ndarray) -> None:
        """Follow (T,) [s] (from now), (T, 6) [rad] with the joint servos."""
        if self._protective[side]:
            raise SimCellError(f"{side} arm is in a protective stop")
        t, q = np.asarray(t, float), np.asarray(q, float)
        qd = np.gradient(q, t, axis=0) if t.size > 1 else np.zeros_like(q)
        qd[-1] = 0.0
        self._motions[side] = _ArmMotion(self.time, t, q, qd)

    def motion_status(self, side: str) -> tuple[str, float]:
        """("idle"|"running"|"completed"|"protective_stop"|"stopped", t_end [s into the motion])."""
        motion = self._motions[side]
        if motion is None:
            return "idle", 0.0
        return motion.status, motion.t_end

    def stop_arm(self, side: str, reason: str = "stopped") -> None:
        """Hold the arm where it is now (servo targets = measured joints)."""
        idx = self.arms[side]
        self.data.ctrl[idx.actuators] = self.data.qpos[idx.qpos]
        motion = self._motions[side]
        if motion is not None and motion.status == "running":
            motion.status, motion.t_end = reason, self.time - motion.t0

    def is_protective_stopped(self, side: str) -> bool:
        return self._protective[side]

    def clear_protective_stop(self, side: str) -> None:
        self._protective[side] = False

    def command_gripper(self, side: str, width: float, force: float, speed: float = 0.1) -> None:
        """Drive the fingers to `width` [m] at `speed` [m/s] with at most `force` [N].

        The servo target ramps toward `width` at `speed` (the 2F-140's speed setting); the
        force limit is the actuator's force range, so fingers that meet the object stop
        and press with that force.
        """
        idx = self.arms[side]
        width = float(np.clip(width, robotiq_2f140.MIN_OPENING, robotiq_2f140.MAX_OPENING))
        force = float(np.clip(force, *robotiq_2f140.GRIP_FORCE_RANGE))
        speed = float(np.clip(speed, *robotiq_2f140.SPEED_RANGE))
        self._gripper_ramp[side] = (width, speed)
        self.data.ctrl[idx.gripper_actuator] = self.gripper_width(side)
        self.model.actuator_forcerange[idx.gripper_actuator] = (-force, force)
        self.model.actuator_forcelimited[idx.gripper_actuator] = 1

    def gripper_ramp_done(self, side: str) -> bool:
        """Whether the gripper's servo target has reached the commanded width."""
        return abs(self.gripper_target(side) - self._gripper_ramp[side][0]) < 1e-9

    # ---------------------------------------------------------------- fault hooks
    def schedule_protective_stop(self, side: str, at_time: float) -> None:
        """Trip a protective stop of arm `side` at simulation time `at_time` [s]."""
        self._scheduled_stops[side] = float(at_time)

    def call_when(
        self, predicate: Callable[[SimCell], bool], action: Callable[[SimCell], None], once: bool = True
    ) -> None:
        """Run `action(self)` at the first step where `predicate(self)` holds."""
        self._triggers.append(_Trigger(predicate, action, once))

    def move_object(self, T_world_object: np.ndarray) -> None:
        """Teleport the object (at rest) to a new pose, e.g. away from the grippers."""
        T = np.asarray(T_world_object, dtype=np.float64)

        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        self.data.qpos[self._object_qpos : self._object_qpos + 7] = [*T[:3, 3], w, x, y, z]
        dof = int(self.model.jnt_dofadr[self.model.body_jntadr[self._object_body]])
        self.data.qvel[dof : dof + 6] = 0.0
        self._mujoco.mj_forward(self.model, self.data)
        self.events.append((self.time, "object moved"))

    def set_object_friction(self, friction: float) -> None:
        """Set the sliding friction of the object and of every finger pad (both count in a contact)."""
        geoms = [self._object_geoms, *(g for s in SIDES for g in self.arms[s].finger_geoms)]
        for g in geoms:
            self.model.geom_friction[g, 0] = friction
        self.events.append((self.time, f"friction set to {friction}"))

    # ---------------------------------------------------------------- stepping
    def _apply_servo_targets(self) -> None:
        dt = self.options.timestep
        for side in SIDES:
            goal, speed = self._gripper_ramp[side]
            act = self.arms[side].gripper_actuator
            current = float(self.data.ctrl[act])
            step = speed * dt
            self.data.ctrl[act] = current + min(max(goal - current, -step), step)
        for side in SIDES:
            motion = self._motions[side]
            if motion is None or motion.status != "running":
                continue
            s = self.time - motion.t0
            idx = self.arms[side]
            if s >= motion.t[-1]:
                self.data.ctrl[idx.actuators] = motion.q[-1]
                motion.status, motion.t_end = "completed", float(motion.t[-1])
            else:
                k = int(np.searchsorted(motion.t, s, side="right")) - 1
                a = (s - motion.t[k]) / (motion.t[k + 1] - motion.t[k])
                q_ref = (1 - a) * motion.q[k] + a * motion.q[k + 1]
                if self.options.velocity_feedforward:
                    qd_ref = (1 - a) * motion.qd[k] + a * motion.qd[k + 1]
                    q_ref = servo_ctrl(q_ref, qd_ref)
                self.data.ctrl[idx.actuators] = q_ref

    def _check_faults(self) -> None:
        for side in SIDES:
            at = self._scheduled_stops[side]
            if at is not None and self.time >= at:
                self._scheduled_stops[side] = None
                self._protective[side] = True
                self.stop_arm(side, "protective_stop")
                self.events.append((self.time, f"{side} arm protective stop"))
        for trigger in list(self._triggers):
            if trigger.predicate(self):
                trigger.action(self)
                if trigger.once:
                    self._triggers.remove(trigger)

    def _record(self) -> None:
        period = self.options.record_period
        if period <= 0 or self.time + 1e-12 < self._next_record:
            return
        self._next_record = self.time + period
        widths = np.array([self.gripper_width(s) for s in SIDES])
        T = self.object_pose() if self.obj is not None else None
        self.track.append(TrackSample(self.time, self.q(), widths, T))

    def step(self, n: int = 1) -> None:
        """Advance `n` physics steps."""
        mj = self._mujoco
        for _ in range(n):
            self._record()
            self._check_faults()
            self._apply_servo_targets()
            mj.mj_step(self.model, self.data)
            touched = self._touching_fingers()
            for k, side in enumerate(SIDES):
                if touched[2 * k] and touched[2 * k + 1]:
                    self._last_grip[side] = self.time
            if not np.all(np.isfinite(self.data.qpos)):
                raise SimCellError(f"the simulation became unstable at t = {self.time:.3f} s")

    def advance(self, duration: float) -> None:
        """Advance by `duration` [s] of simulated time."""
        self.step(max(int(round(duration / self.options.timestep)), 0))

    def run_until(self, done: Callable[[SimCell], bool], timeout: float) -> bool:
        """Step until `done(self)` or `timeout` [s] of simulated time; returns whether it was done."""
        deadline = self.time + timeout
        while self.time < deadline:
            if done(self):
                return True
            self.step()
        return done(self)
