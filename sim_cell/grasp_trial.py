"""Bimanual grasp trials in MuJoCo with two free-floating 2F-140 grippers.

A trial (the paper's protocol, with the gripper we deploy):

1. The object floats at the origin of the world (= object frame) with gravity off. Both
   grippers (`sim_cell.floating_gripper`) are placed at the pair's poses, opened to the
   grasp width plus `open_margin` (default 0: the width a grasp carries already includes
   its approach clearance). A pair whose gripper starts inside the object or inside
   the other gripper fails at once (MuJoCo contacts at the open width, deeper than
   `penetration_tolerance`).
2. Both grippers close together, each finger's force clipped to `grip_force`. A gripper
   whose two pads do not both touch the object then fails the trial ("closing on nothing").
3. Gravity comes on; after `settle_time` both grippers lift together by `lift_height` at
   `lift_speed`, then hold still for `hold_time`. In the "disturbance" condition a cube of
   `disturbance_mass` is released `disturbance_height` above the object's top, over its
   centre, when gravity comes on, so it lands during the lift.
4. Success: at every check (every `check_interval`) through lift and hold, all four pads
   touch the object, and the object's pose in the grippers' frame has moved less than
   `max_slip` [m] and `max_rotation` [rad] since the end of closing.

Everything is deterministic: the same model, pair and parameters give the same result.
`run_trials` runs many trials in worker processes; each worker compiles a model once per
(object, condition, parameters) and reuses it for all of that object's pairs.
"""

from __future__ import annotations

import hashlib
import multiprocessing
from dataclasses import asdict, dataclass
from typing import Callable, Iterable, Literal, Protocol, Sequence

import numpy as np

from grasping.grasp import BimanualGrasp
from robots import robotiq_2f140 as gripper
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

# Failure reasons, in the order a trial can meet them.
OK = "success"
PENETRATION_OBJECT = "gripper_in_object"
PENETRATION_GRIPPERS = "grippers_collide"
NO_CONTACT = "no_contact_after_close"
LOST_CONTACT = "lost_contact"
SLIPPED = "slipped"
UNSTABLE = "simulation_unstable"
REASONS: tuple[str, ...] = (OK, PENETRATION_OBJECT, PENETRATION_GRIPPERS, NO_CONTACT, LOST_CONTACT, SLIPPED, UNSTABLE)


class TrialObject(Protocol):
    """What a trial needs of an object (`sim_cell.objects.SimObject` provides it).

    `mjcf_body(name, T_world_object, free)` returns a MuJoCo `<body>` with a free joint and
    its collision geoms (primitives, or convex pieces of an imported mesh) with mass from
    the object's density; `mjcf_assets(name)`, when present, gives the mesh assets its
    convex pieces need; `mesh.bounds` (2, 3) [m] in the object frame places the
    disturbance cube.
    """

    name: str

    def mjcf_body(self, name: str, T_world_object: np.ndarray, free: bool = True) -> str: ...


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
    close_time: float = 0.3  # [s] gravity off while the fingers close
    settle_time: float = 0.1  # [s] gravity on, grippers still, before the lift
    lift_height: float = 0.2  # [m]
    lift_speed: float = 0.1  # [m/s]
    hold_time: float = 1.0  # [s] held still at the top
    check_interval: float = 0.1  # [s] contact / slip checks through lift and hold
    max_slip: float = 0.03  # [m] object origin displacement in the gripper frame
    max_rotation: float = 0.3  # [rad] object rotation in the gripper frame
    penetration_tolerance: float = 0.002  # [m] deeper initial contact = gripper inside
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
                     "penetration_tolerance", "torsional_friction", "disturbance_height"):  # fmt: skip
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

    @property
    def duration(self) -> float:
        """Simulated time of a trial that runs to the end [s]."""
        return self.close_time + self.settle_time + self.lift_time + self.hold_time


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial.

    success: all pads kept contact and the object stayed in hand through lift and hold.
    reason: one of `REASONS` ("success" when it succeeded).
    slip: largest object displacement in the gripper frame seen [m].
    rotation: largest object rotation in the gripper frame seen [rad].
    object_lift: object origin height gained by the end [m].
    sim_time: simulated time until the trial ended [s] (short when rejected early).
    """

    success: bool
    reason: str
    slip: float = 0.0
    rotation: float = 0.0
    object_lift: float = 0.0
    sim_time: float = 0.0


def _check_condition(condition: str) -> None:
    if condition not in CONDITIONS:
        raise TrialError(f"trial condition {condition!r} is unknown. Allowed conditions: {list(CONDITIONS)}")


def _object_bounds(obj: TrialObject) -> np.ndarray:
    mesh = getattr(obj, "mesh", None)
    if mesh is None:
        raise TrialError(f"object {getattr(obj, 'name', obj)!r} has no mesh to place the disturbance cube over")
    return np.asarray(mesh.bounds, dtype=np.float64)


def trial_model_xml(obj: TrialObject, condition: Condition, params: TrialParams = TrialParams()) -> str:
    """The MJCF of a trial scene: object at the origin, two grippers, and the cube if disturbed.

    The grippers are written at the identity pose; `run_trial` moves them per pair.
    """
    _check_condition(condition)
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
    object_xml = obj.mjcf_body("object", np.eye(4), free=True)
    assets = obj.mjcf_assets("object") if hasattr(obj, "mjcf_assets") else ""
    if condition == "disturbance":
        bounds = _object_bounds(obj)
        centre = (bounds[0] + bounds[1]) / 2
        half = params.disturbance_size / 2
        z = bounds[1, 2] + params.disturbance_height + half
        bodies.append(
            f'<body name="disturbance" pos="{centre[0]:.6g} {centre[1]:.6g} {z:.6g}"><freejoint/>'
            f'<geom type="box" size="{half:.6g} {half:.6g} {half:.6g}" mass="{params.disturbance_mass:.6g}" '
            f'rgba="0.8 0.2 0.2 1"/></body>'
        )
    return (
        f'<mujoco model="grasp_trial">'
        f'<option timestep="{params.timestep:.6g}" gravity="0 0 0" integrator="implicitfast" cone="elliptic" '
        f'impratio="10"/>'
        f"<asset>{assets}</asset>"
        f"<worldbody>{object_xml}{''.join(bodies)}</worldbody>"
        f"<equality>{''.join(equalities)}</equality>"
        f"<contact>{''.join(excludes)}</contact>"
        f"<actuator>{''.join(actuators)}</actuator>"
        f"</mujoco>"
    )


def _pose_to_pos_quat(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import mujoco

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).reshape(-1))
    return T[:3, 3].copy(), quat


class TrialSimulator:
    """A compiled trial scene that runs any number of pairs on the same object.

    Args:
        xml: `trial_model_xml(...)` of the object and condition.
        params: the parameters the XML was built with.
    """

    def __init__(self, xml: str, params: TrialParams) -> None:
        import mujoco

        self._mj = mujoco
        self.params = params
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
        self._geom_owner = np.full(m.ngeom, -1, dtype=np.int64)  # 0/1 gripper, 2 object, -1 other
        self._geom_owner[object_geoms] = 2
        self._pads = np.zeros((2, 2), dtype=np.int64)
        self._palm_ids = np.zeros(2, dtype=np.int64)
        self._mocap_ids = np.zeros(2, dtype=np.int64)
        self._free_qpos = np.zeros(2, dtype=np.int64)
        self._finger_qpos = np.zeros((2, 2), dtype=np.int64)
        self._finger_dof = np.zeros((2, 2), dtype=np.int64)
        self._actuators = np.zeros((2, 2), dtype=np.int64)
        for g, prefix in enumerate(PREFIXES):
            names = GripperNames(prefix)
            palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, names.palm)
            self._palm_ids[g] = palm
            self._geom_owner[roots[m.geom_bodyid] == palm] = g
            self._mocap_ids[g] = m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, names.mocap)]
            self._free_qpos[g] = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, names.free_joint)]
            for f in range(2):
                joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, names.finger_joints[f])
                self._finger_qpos[g, f] = m.jnt_qposadr[joint]
                self._finger_dof[g, f] = m.jnt_dofadr[joint]
                self._pads[g, f] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, names.pads[f])
                self._actuators[g, f] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, names.actuators[f])
        self._object_qpos = m.jnt_qposadr[m.body_jntadr[self._object_body]]

    # -- state -----------------------------------------------------------------------

    def _reset(self, T_object_grasps: np.ndarray, open_half: np.ndarray) -> None:
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        m.opt.gravity[:] = 0.0
        for g in range(2):
            pos, quat = _pose_to_pos_quat(T_object_grasps[g])
            d.mocap_pos[self._mocap_ids[g]] = pos
            d.mocap_quat[self._mocap_ids[g]] = quat
            q = self._free_qpos[g]
            d.qpos[q : q + 3] = pos
            d.qpos[q + 3 : q + 7] = quat
            d.qpos[self._finger_qpos[g]] = open_half[g]
            d.ctrl[self._actuators[g]] = open_half[g]
        mj.mj_forward(m, d)

    def _contacts(self) -> tuple[np.ndarray, float, float]:
        """Pad contacts (2, 2) bool, deepest gripper-object and gripper-gripper penetration [m]."""
        d = self.data
        pad_touch = np.zeros((2, 2), dtype=bool)
        deepest_object = 0.0
        deepest_grippers = 0.0
        n = d.ncon
        if n == 0:
            return pad_touch, deepest_object, deepest_grippers
        geom = d.contact.geom[:n]
        dist = d.contact.dist[:n]
        owner = self._geom_owner[geom]  # (n, 2)
        with_object = (owner == 2).any(axis=1)
        grip = np.where(owner[:, 0] == 2, owner[:, 1], owner[:, 0])
        object_contacts = with_object & (grip >= 0) & (grip <= 1)
        if object_contacts.any():
            deepest_object = float(max(0.0, -dist[object_contacts].min()))
            touching = geom[object_contacts].ravel()
            pad_touch = np.isin(self._pads, touching)
        between = (owner[:, 0] >= 0) & (owner[:, 0] <= 1) & (owner[:, 1] >= 0) & (owner[:, 1] <= 1)
        between &= owner[:, 0] != owner[:, 1]
        if between.any():
            deepest_grippers = float(max(0.0, -dist[between].min()))
        return pad_touch, deepest_object, deepest_grippers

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
        """Advance `duration` [s], moving the mocaps at `mocap_velocity` (3,) [m/s]; False if unstable."""
        mj, m, d = self._mj, self.model, self.data
        n = max(1, int(round(duration / m.opt.timestep)))
        if mocap_velocity is None:
            mj.mj_step(m, d, nstep=n)
        else:
            dz = mocap_velocity * m.opt.timestep
            for _ in range(n):
                d.mocap_pos[self._mocap_ids] += dz
                mj.mj_step(m, d)
        return bool(np.all(np.isfinite(d.qpos)))

    # -- one trial -------------------------------------------------------------------

    def run(self, T_object_grasps: np.ndarray, widths: np.ndarray) -> TrialResult:
        """Run one trial.

        Args:
            T_object_grasps: (2, 4, 4) the pair's grasp poses in the object frame.
            widths: (2,) the grasps' opening widths [m].
        """
        p = self.params
        open_half = np.minimum(np.asarray(widths, dtype=np.float64) + p.open_margin, 2 * HALF_STROKE) / 2
        self._reset(T_object_grasps, open_half)
        _, into_object, into_grippers = self._contacts()
        if into_object > p.penetration_tolerance:
            return TrialResult(False, PENETRATION_OBJECT)
        if into_grippers > p.penetration_tolerance:
            return TrialResult(False, PENETRATION_GRIPPERS)

        self.data.ctrl[self._actuators.ravel()] = 0.0  # close both grippers together
        t = p.close_time
        if not self._step_for(p.close_time):
            return TrialResult(False, UNSTABLE, sim_time=t)
        pads, _, _ = self._contacts()
        if not pads.all():
            return TrialResult(False, NO_CONTACT, sim_time=t)

        z0 = float(self.data.xpos[self._object_body, 2])
        T_ref = self._object_in_gripper()
        self.model.opt.gravity[:] = (0.0, 0.0, -GRAVITY)
        if p.settle_time > 0:
            t += p.settle_time
            if not self._step_for(p.settle_time):
                return TrialResult(False, UNSTABLE, sim_time=t)

        worst_slip, worst_rotation = 0.0, 0.0
        velocity = np.array([0.0, 0.0, p.lift_speed])
        phases = ((p.lift_time, velocity), (p.hold_time, None))
        for duration, v in phases:
            remaining = duration
            while remaining > 1e-9:
                dt = min(p.check_interval, remaining)
                remaining -= dt
                t += dt
                if not self._step_for(dt, v):
                    return TrialResult(False, UNSTABLE, worst_slip, worst_rotation, sim_time=t)
                slip, rotation = _pose_change(T_ref, self._object_in_gripper())
                worst_slip, worst_rotation = max(worst_slip, slip), max(worst_rotation, rotation)
                lift = float(self.data.xpos[self._object_body, 2]) - z0
                pads, _, _ = self._contacts()
                if not pads.all():
                    return TrialResult(False, LOST_CONTACT, worst_slip, worst_rotation, lift, t)
                if slip > p.max_slip or rotation > p.max_rotation:
                    return TrialResult(False, SLIPPED, worst_slip, worst_rotation, lift, t)
        lift = float(self.data.xpos[self._object_body, 2]) - z0
        return TrialResult(True, OK, worst_slip, worst_rotation, lift, t)


def _pose_change(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Translation [m] and rotation angle [rad] between two poses."""
    translation = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
    R = T_a[:3, :3].T @ T_b[:3, :3]
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    return translation, angle


def pair_arrays(pair: BimanualGrasp) -> tuple[np.ndarray, np.ndarray]:
    """(2, 4, 4) poses and (2,) widths of a bimanual grasp."""
    return np.stack([pair.first.pose, pair.second.pose]), np.array([pair.first.width, pair.second.width])


def run_trial(
    obj: TrialObject, pair: BimanualGrasp, condition: Condition = "normal", params: TrialParams = TrialParams()
) -> TrialResult:
    """Run one trial of `pair` (grasp poses in the object frame) on `obj` under `condition`."""
    if not isinstance(pair, BimanualGrasp):
        raise TrialError(f"run_trial needs a BimanualGrasp, got {type(pair).__name__}")
    simulator = TrialSimulator(trial_model_xml(obj, condition, params), params)
    return simulator.run(*pair_arrays(pair))


# -- parallel trials ----------------------------------------------------------------------

_WORKER_CACHE: dict[str, TrialSimulator] = {}


def _worker_run(task: tuple[str, str, dict, np.ndarray, np.ndarray]) -> list[TrialResult]:
    key, xml, params_dict, poses, widths = task
    simulator = _WORKER_CACHE.get(key)
    if simulator is None:
        if len(_WORKER_CACHE) > 8:
            _WORKER_CACHE.clear()
        simulator = TrialSimulator(xml, TrialParams(**params_dict))
        _WORKER_CACHE[key] = simulator
    return [simulator.run(poses[i], widths[i]) for i in range(len(poses))]


def _pairs_to_arrays(pairs: Sequence[BimanualGrasp]) -> tuple[np.ndarray, np.ndarray]:
    if len(pairs) == 0:
        return np.zeros((0, 2, 4, 4)), np.zeros((0, 2))
    for i, pair in enumerate(pairs):
        if not isinstance(pair, BimanualGrasp):
            raise TrialError(f"pairs[{i}] is a {type(pair).__name__}, not a BimanualGrasp")
    arrays = [pair_arrays(p) for p in pairs]
    return np.stack([a[0] for a in arrays]), np.stack([a[1] for a in arrays])


class TrialRunner:
    """A pool of worker processes for trials, kept alive across objects.

    Use as a context manager. `workers=1` runs in this process (no pool).
    """

    def __init__(self, workers: int = 2, chunk: int = 4) -> None:
        if int(workers) < 1:
            raise TrialError(f"workers = {workers!r}; need at least 1")
        if int(chunk) < 1:
            raise TrialError(f"chunk = {chunk!r}; need at least 1")
        self.workers = int(workers)
        self.chunk = int(chunk)
        self._pool = None

    def __enter__(self) -> "TrialRunner":
        if self.workers > 1:
            # fork: no re-import of the caller's main module (scripts need no __main__
            # guard); start the pool before loading torch models in this process.
            methods = multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
            self._pool = context.Pool(self.workers)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

    def run(
        self,
        obj: TrialObject,
        pairs: Sequence[BimanualGrasp],
        condition: Condition = "normal",
        params: TrialParams = TrialParams(),
        progress: Callable[[int], None] | None = None,
    ) -> list[TrialResult]:
        """Trials of `pairs` (object frame) on `obj`, in the order of `pairs`.

        progress: optional callable(n_done_now) called as chunks finish.
        """
        poses, widths = _pairs_to_arrays(pairs)
        if len(poses) == 0:
            return []
        xml = trial_model_xml(obj, condition, params)
        params_dict = asdict(params)
        key = hashlib.sha1((xml + repr(sorted(params_dict.items()))).encode()).hexdigest()
        tasks = [
            (key, xml, params_dict, poses[i : i + self.chunk], widths[i : i + self.chunk])
            for i in range(0, len(poses), self.chunk)
        ]
        results: list[TrialResult] = []
        chunks: Iterable[list[TrialResult]]
        if self._pool is None:
            chunks = (_worker_run(task) for task in tasks)
        else:
            chunks = self._pool.imap(_worker_run, tasks)
        for chunk in chunks:
            results.extend(chunk)
            if progress is not None:
                progress(len(chunk))
        return results


def run_trials(
    obj: TrialObject,
    pairs: Sequence[BimanualGrasp],
    condition: Condition = "normal",
    params: TrialParams = TrialParams(),
    workers: int = 2,
) -> list[TrialResult]:
    """Run a trial per pair (poses in the object frame), in `workers` processes, in order."""
    _check_condition(condition)
    with TrialRunner(workers) as runner:
        return runner.run(obj, pairs, condition, params)
