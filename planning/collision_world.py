"""The cell as FCL geometry: table, both arms with their grippers, and the object as seen.

Shapes come from `robots.collision_shapes` (the same capsules and boxes the URDF and MJCF
are built from). The object cloud becomes a set of boxes, one per occupied voxel (side
`voxel_size`, centred on the mean of the voxel's points, so a box straddles the seen
surface), held in an `fcl.DynamicAABBTreeCollisionManager`.

What is checked, per configuration of both arms (12 joints) and both gripper openings:
- every arm and gripper shape against the table (an arm's base, which stands on it,
  excepted) and against the object boxes;
- self-collision of each arm between shapes that are neither on adjacent frames nor in
  contact in nearly every configuration (found once by sampling, like MoveIt's
  "always in collision" pairs);
- every shape of one arm against every shape of the other (gripper-gripper included).

Names: arm shapes are `<arm>_<link>` (`left_forearm`), gripper boxes
`<arm>_gripper_<box>` (`right_gripper_left_finger`); groups `<arm>_arm`, `<arm>_gripper`,
`<arm>_fingers` (finger and knuckle boxes); the environment is `table` and `object`.
An allowed-collision set is a set of (name-or-group, name-or-group) pairs, e.g.
`FINGERS_ON_OBJECT` lets both hands' fingers touch the object during the grasp.

The broad phase is numpy over all shapes (and, batched, over many configurations) at
once: every shape is bounded by a capsule (exact for the link capsules), pairs by sphere
then segment distance (capsule-capsule pairs are decided right there), shapes against
the table by their lowest point, shapes against the object by a KD-tree of the voxel
centres. Only what survives goes to FCL's narrow phase (the voxel tree for the object:
its per-pair Python callback made it the hot spot before the KD-tree filter). A free
configuration costs ~35 us in a batch, ~0.3 ms alone (unloaded machine, 2 cores).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cache
from typing import NamedTuple

import fcl
import numpy as np
from scipy.spatial import cKDTree

from planning.errors import PlanningError
from robots import collision_shapes as cs
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.arm_kinematics import ur5e_kinematics
from robots.cell_config import CellConfig
from robots.placed_shapes import arm_shape_poses

ARMS = ("left", "right")
_FINGER_BOXES = {"left_finger", "right_finger", "left_knuckle", "right_knuckle"}
_FRAME_INDEX = {"base": 0, 1: 1, 2: 2, 3: 3, 4: 4, 5: 5, 6: 6, "grasp": 7}

AllowedCollisions = frozenset[tuple[str, str]]
NOTHING_ALLOWED: AllowedCollisions = frozenset()
FINGERS_ON_OBJECT: AllowedCollisions = frozenset({("left_fingers", "object"), ("right_fingers", "object")})
HANDS_ON_OBJECT: AllowedCollisions = frozenset({("left_gripper", "object"), ("right_gripper", "object")})


class CollisionReport(NamedTuple):
    """Result of one check: whether anything collides and which named pairs do."""

    collides: bool
    pairs: tuple[tuple[str, str], ...]

    def reason(self) -> str:
        """A short human reading of the first colliding pair ("" when free)."""
        if not self.collides:
            return ""
        a, b = self.pairs[0]
        if "_gripper" in a and "_gripper" in b and a.split("_")[0] != b.split("_")[0]:
            return f"grippers collide with each other ({a} / {b})"
        if a.split("_")[0] != b.split("_")[0] and a.split("_")[0] in ARMS and b.split("_")[0] in ARMS:
            return f"arms collide with each other ({a} / {b})"
        if a.split("_")[0] == b.split("_")[0] and a.split("_")[0] in ARMS:
            return f"self-collision ({a} / {b})"
        return f"{a} collides with {b}"


@dataclass
class _Shape:
    name: str
    groups: frozenset[str]
    frame: int  # 0 base, 1..6 links, 7 grasp
    T_frame_shape: np.ndarray
    obj: fcl.CollisionObject
    geometry: fcl.CollisionGeometry


def _make_shape(arm: str, shape: cs.ArmShape, is_gripper: bool) -> _Shape:
    geometry = cs.to_fcl_geometry(shape)
    name = f"{arm}_gripper_{shape.name}" if is_gripper else f"{arm}_{shape.name}"
    groups = {name, f"{arm}_gripper" if is_gripper else f"{arm}_arm", arm}
    if is_gripper and shape.name in _FINGER_BOXES:
        groups.add(f"{arm}_fingers")
    return _Shape(name, frozenset(groups), _FRAME_INDEX[shape.frame], np.asarray(shape.T_frame_shape, float),
                  fcl.CollisionObject(geometry, fcl.Transform()), geometry)


def _set_pose(obj: fcl.CollisionObject, T: np.ndarray) -> None:
    obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))


def _collide(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


def voxelize(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Centres (M, 3) [m] of the occupied voxels of a cloud (N, 3): the mean of each voxel's points."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise PlanningError(f"an object cloud has shape (N, 3), got {points.shape}")
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) == 0:
        return np.zeros((0, 3))
    keys = np.floor(points / voxel_size).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    centres = np.zeros((len(counts), 3))
    np.add.at(centres, inverse, points)
    return centres / counts[:, None]


@cache
def _always_touching_pairs(n_samples: int = 300, seed: int = 0) -> frozenset[tuple[str, str]]:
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
        placed = arm_shape_poses(np.eye(4), q, gripper.MAX_OPENING)
        for obj, (_, T) in zip(objs, placed):
            _set_pose(obj, T)
        for i in range(len(shapes)):
            for j in range(i + 1, len(shapes)):
                if abs(_FRAME_INDEX[shapes[i].frame] - _FRAME_INDEX[shapes[j].frame]) < 2:
                    continue
                if _collide(objs[i], objs[j]):
                    key = (shapes[i].name, shapes[j].name)
                    counts[key] = counts.get(key, 0) + 1
    return frozenset(k for k, c in counts.items() if c >= 0.9 * n_samples)


def _segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Distances (P,) between segments a0-a1 and b0-b1 (each (P, 3)), by clamped closest points.

    Ericson, "Real-Time Collision Detection", 5.1.9, vectorised (degenerate segments too).
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a = (d1 * d1).sum(1)
    e = (d2 * d2).sum(1)
    f = (d2 * r).sum(1)
    c = (d1 * r).sum(1)
    b = (d1 * d2).sum(1)
    eps = 1e-12
    a_safe, e_safe = np.maximum(a, eps), np.maximum(e, eps)
    denom = a * e - b * b
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.maximum(denom, eps), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_safe
    # t outside [0, 1]: clamp it and take the s closest to that end of the second segment.
    s = np.where(t < 0.0, np.clip(-c / a_safe, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a_safe, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments (points).
    point_b = e <= eps
    s = np.where(point_b, np.clip(-c / a_safe, 0.0, 1.0), s)
    t = np.where(point_b, 0.0, t)
    point_a = a <= eps
    s = np.where(point_a, 0.0, s)
    t = np.where(point_a, np.where(point_b, 0.0, np.clip(f / e_safe, 0.0, 1.0)), t)
    diff = r + d1 * s[:, None] - d2 * t[:, None]
    return np.sqrt((diff * diff).sum(1))


def _segments_clear_of(tree, p0: np.ndarray, p1: np.ndarray, clearance: np.ndarray, spacing: float = 0.02) -> np.ndarray:
    """Which segments p0-p1 ((P, 3) each) are farther than clearance (P,) [m] from every tree point.

    The segments are sampled every `spacing` [m] and the samples' nearest points looked up
    in the KD-tree at once; a segment is clear when each sample is farther than its
    clearance plus half the spacing (conservative: True is always right).
    """
    length = np.linalg.norm(p1 - p0, axis=1)
    n = np.maximum(2, np.ceil(length / spacing).astype(int) + 1)
    owner = np.repeat(np.arange(len(p0)), n)
    first = np.cumsum(n) - n
    t = (np.arange(len(owner)) - first[owner]) / (n - 1)[owner]
    samples = p0[owner] + t[:, None] * (p1 - p0)[owner]
    dist, _ = tree.query(samples, k=1)
    nearest = np.full(len(p0), np.inf)
    np.minimum.at(nearest, owner, dist)
    return nearest > clearance + spacing / 2


@dataclass
class _Layout:
    """Static arrays for one pair of gripper openings and one allowed-collision set.

    Every shape is bounded by a capsule (a segment seg0-seg1 in its own frame and a
    radius): exactly itself for a capsule; for a box, its longest axis and the half
    diagonal of the other two.
    """

    names: list[str]
    objs: list[fcl.CollisionObject]
    arm: np.ndarray  # (S,) 0 left, 1 right
    frame: np.ndarray  # (S,) 0..7
    T_frame_shape: np.ndarray  # (S, 4, 4)
    seg0: np.ndarray  # (S, 3)
    seg1: np.ndarray  # (S, 3)
    radius: np.ndarray  # (S,)
    bound: np.ndarray  # (S,) bounding sphere about the segment midpoint
    box: np.ndarray  # (S,) bool
    corners: np.ndarray  # (S, 8, 3) box corners in the shape frame (zeros for capsules)
    ii: np.ndarray  # (P,) candidate pairs
    jj: np.ndarray
    table_check: np.ndarray  # (S,) bool
    object_check: np.ndarray  # (S,) bool
    bound2: np.ndarray = field(init=False)  # (P,) squared sum of the pair's bounding-sphere radii
    rsum: np.ndarray = field(init=False)  # (P,) sum of the pair's capsule radii

    def __post_init__(self) -> None:
        self.bound2 = (self.bound[self.ii] + self.bound[self.jj]) ** 2
        self.rsum = self.radius[self.ii] + self.radius[self.jj]

    @staticmethod
    def build(shapes: dict[str, list[_Shape]], self_skip: frozenset, allow: AllowedCollisions) -> _Layout:
        flat = [(a, s) for a, arm in enumerate(ARMS) for s in shapes[arm]]
        S = len(flat)
        seg0, seg1, radius, box, corners = np.zeros((S, 3)), np.zeros((S, 3)), np.zeros(S), np.zeros(S, bool), np.zeros((S, 8, 3))
        for k, (_, s) in enumerate(flat):
            geom = s.geometry
            if isinstance(geom, fcl.Capsule):
                seg0[k], seg1[k], radius[k] = (0, 0, -geom.lz / 2), (0, 0, geom.lz / 2), geom.radius
            else:
                half = np.asarray(geom.side, float) / 2
                axis = int(np.argmax(half))
                others = [i for i in range(3) if i != axis]
                seg0[k, axis], seg1[k, axis] = -half[axis], half[axis]
                radius[k] = float(np.linalg.norm(half[others]))
                box[k] = True
                signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
                corners[k] = signs * half

        def is_allowed(a: _Shape, b_groups: Iterable[str]) -> bool:
            return any((ga, gb) in allow or (gb, ga) in allow for ga in a.groups for gb in b_groups)

        ii, jj = [], []
        for i in range(S):
            for j in range(i + 1, S):
                (ai, si), (aj, sj) = flat[i], flat[j]
                if ai == aj:
                    if abs(si.frame - sj.frame) < 2:
                        continue
                    prefix = ARMS[ai] + "_"
                    key = (si.name.removeprefix(prefix).removeprefix("gripper_"),
                           sj.name.removeprefix(prefix).removeprefix("gripper_"))
                    if key in self_skip:
                        continue
                if is_allowed(si, sj.groups):
                    continue
                ii.append(i)
                jj.append(j)
        # Gripper-gripper pairs first, then arm-arm, then self: with first_only the report
        # names the most telling contact.
        def priority(k: int) -> int:
            (ai, si), (aj, sj) = flat[ii[k]], flat[jj[k]]
            if ai != aj:
                return 0 if (si.frame == 7 and sj.frame == 7) else 1
            return 2

        order = sorted(range(len(ii)), key=priority)
        ii, jj = [ii[k] for k in order], [jj[k] for k in order]
        return _Layout(
            names=[s.name for _, s in flat],
            objs=[s.obj for _, s in flat],
            arm=np.array([a for a, _ in flat]),
            frame=np.array([s.frame for _, s in flat]),
            T_frame_shape=np.stack([s.T_frame_shape for _, s in flat]),
            seg0=seg0, seg1=seg1, radius=radius,
            bound=radius + np.linalg.norm(seg1 - seg0, axis=1) / 2,
            box=box, corners=corners,
            ii=np.array(ii, dtype=np.int64), jj=np.array(jj, dtype=np.int64),
            table_check=np.array([s.frame != 0 and not is_allowed(s, ("table",)) for _, s in flat]),
            object_check=np.array([not is_allowed(s, ("object",)) for _, s in flat]),
        )


class CollisionWorld:
    """FCL model of the cell and one object cloud, checked for a 12-joint configuration.

    Args:
        config: the cell layout (table, arm bases).
        object_points: (N, 3) object cloud in the world frame [m], or None for no object.
        voxel_size: side of the object's boxes [m].
    """

    def __init__(self, config: CellConfig, object_points: np.ndarray | None = None, voxel_size: float = 0.025):
        if not voxel_size > 0:
            raise PlanningError(f"voxel_size must be > 0 m, got {voxel_size!r}")
        self.config = config
        self.voxel_size = float(voxel_size)
        self.T_world_base = {arm: np.asarray(config.arm(arm).T_world_base, float) for arm in ARMS}
        self._links = {arm: [_make_shape(arm, s, False) for s in cs.arm_collision_shapes()] for arm in ARMS}
        self._gripper_cache: dict[tuple[str, int], list[_Shape]] = {}
        self._layouts: dict[tuple, _Layout] = {}
        half, T_table = cs.table_box(config)
        self._table = fcl.CollisionObject(fcl.Box(*(2 * half)), fcl.Transform(T_table[:3, :3], T_table[:3, 3]))
        self._table_half, self._table_T = half, T_table
        always = _always_touching_pairs()
        self._self_skip = always | {(b, a) for a, b in always}
        self.set_object(object_points)

    # -- the object ---------------------------------------------------------------------
    def set_object(self, object_points: np.ndarray | None) -> None:
        """Replace the object by the voxel boxes of a new cloud (N, 3) [m] (None: none)."""
        centres = np.zeros((0, 3)) if object_points is None else voxelize(object_points, self.voxel_size)
        self.object_centres = centres
        self._object_manager = fcl.DynamicAABBTreeCollisionManager()
        side = self.voxel_size
        boxes = [fcl.CollisionObject(fcl.Box(side, side, side), fcl.Transform(np.eye(3), c)) for c in centres]
        if boxes:
            self._object_manager.registerObjects(boxes)
        self._object_manager.setup()
        self._object_boxes = boxes
        self._voxel_half_diagonal = np.sqrt(3.0) * side / 2
        self._object_tree = cKDTree(centres) if len(centres) else None
        if len(centres):
            self._object_min = centres.min(0) - side
            self._object_max = centres.max(0) + side
        else:
            self._object_min = self._object_max = None

    # -- shapes --------------------------------------------------------------------------
    def _gripper(self, arm: str, width: float) -> list[_Shape]:
        key = (arm, int(round(gripper.check_width(width) * 1e4)))
        shapes = self._gripper_cache.get(key)
        if shapes is None:
            shapes = [_make_shape(arm, s, True) for s in cs.gripper_collision_shapes(key[1] / 1e4)]
            self._gripper_cache[key] = shapes
        return shapes

    def shapes(self, widths: np.ndarray) -> dict[str, list[_Shape]]:
        """Each arm's shapes (links, then gripper boxes at its opening)."""
        return {arm: self._links[arm] + self._gripper(arm, widths[i]) for i, arm in enumerate(ARMS)}

    def frame_poses(self, q12: np.ndarray) -> dict[str, np.ndarray]:
        """World poses (8, 4, 4) per arm of frames base, links 1..6, grasp for q12 (12,)."""
        q = np.asarray(q12, float).reshape(2, 6)
        chain = ur5e_kinematics().chain_poses_batch(q)  # (2, 7, 4, 4): links 1..6, tool0
        out = {}
        for i, arm in enumerate(ARMS):
            Tb = self.T_world_base[arm]
            frames = np.empty((8, 4, 4))
            frames[0] = Tb
            frames[1:7] = Tb @ chain[i, :6]
            frames[7] = Tb @ chain[i, 6] @ gripper.T_FLANGE_GRASP
            out[arm] = frames
        return out

    def tcp_positions(self, Q: np.ndarray) -> np.ndarray:
        """World TCP positions (B, 2, 3) [m] (between the pads) for configurations (B, 12)."""
        Q = np.asarray(Q, float).reshape(-1, 2, 6)
        T = ur5e_kinematics().tool_poses_batch(Q)  # (B, 2, 4, 4) in each base
        out = np.empty(Q.shape[:2] + (3,))
        for i, arm in enumerate(ARMS):
            out[:, i] = (self.T_world_base[arm] @ T[:, i] @ gripper.T_FLANGE_TCP)[:, :3, 3]
        return out

    # -- checks --------------------------------------------------------------------------
    def _layout(self, widths: np.ndarray, allow: AllowedCollisions, arms: tuple[str, ...] = ARMS) -> _Layout:
        key = (int(round(widths[0] * 1e4)), int(round(widths[1] * 1e4)), allow, arms)
        layout = self._layouts.get(key)
        if layout is None:
            shapes = {arm: (s if arm in arms else []) for arm, s in self.shapes(widths).items()}
            layout = _Layout.build(shapes, self._self_skip, allow)
            self._layouts[key] = layout
        return layout

    def check(
        self,
        q12: np.ndarray,
        widths: np.ndarray,
        allow: AllowedCollisions = NOTHING_ALLOWED,
        object_offset: np.ndarray | None = None,
        first_only: bool = False,
    ) -> CollisionReport:
        """Check one configuration of both arms.

        Args:
            q12: (12,) joint angles [rad], left then right.
            widths: (2,) gripper openings [m], left then right.
            allow: pairs of names/groups allowed to touch.
            object_offset: (3,) translation [m] of the object from where it was seen (the
                object is in the hands during the lift).
            first_only: stop at the first colliding pair.
        """
        q12 = np.asarray(q12, float)
        if q12.shape != (12,) or not np.all(np.isfinite(q12)):
            raise PlanningError(f"a configuration of both arms is a finite (12,) vector, got shape {q12.shape}")
        offsets = None if object_offset is None else np.asarray(object_offset, float).reshape(1, 3)
        return self._check_many(q12[None], widths, allow, offsets, first_only, stop_at_collision=False)[0]

    def _check_many(
        self,
        Q: np.ndarray,
        widths: np.ndarray,
        allow: AllowedCollisions,
        offsets: np.ndarray | None,
        first_only: bool,
        stop_at_collision: bool,
        arms: tuple[str, ...] = ARMS,
    ) -> list[CollisionReport]:
        """Vectorised broad phase over B configurations (B, 12) at one pair of openings.

        With `stop_at_collision` the list ends at the first colliding configuration.
        """
        widths = np.asarray(widths, float).reshape(2)
        L = self._layout(widths, allow, arms)
        B = len(Q)
        chain = ur5e_kinematics().chain_poses_batch(Q.reshape(B, 2, 6))  # (B, 2, 7, 4, 4): links 1..6, tool0
        frames = np.empty((B, 2, 8, 4, 4))
        bases = np.stack([self.T_world_base[arm] for arm in ARMS])  # (2, 4, 4)
        frames[:, :, 0] = bases
        frames[:, :, 1:8] = bases[None, :, None] @ chain
        frames[:, :, 7] = frames[:, :, 7] @ gripper.T_FLANGE_GRASP
        T = frames[:, L.arm, L.frame] @ L.T_frame_shape  # (B, S, 4, 4)
        R, t = T[..., :3, :3], T[..., :3, 3]
        p0 = (R @ L.seg0[:, :, None])[..., 0] + t
        p1 = (R @ L.seg1[:, :, None])[..., 0] + t

        # Table: the lowest point of each shape (exact for capsules and boxes) below the top.
        low = np.minimum(p0[..., 2], p1[..., 2]) - L.radius  # exact for capsules, a bound for boxes
        near_top = low < 0.0
        if near_top[:, L.box].any():
            z = np.einsum("bsj,skj->bsk", R[:, L.box, 2, :], L.corners[L.box]) + t[:, L.box, 2:3]
            low[:, L.box] = z.min(axis=-1)
        mid = (p0 + p1) / 2
        inside = np.all(np.abs(mid[..., :2] - self._table_T[:2, 3]) <= self._table_half[:2] + L.bound[:, None], axis=-1)
        table_cand = (low < 0.0) & inside & L.table_check  # (B, S)

        # Shape pairs: segment distances bound every pair (exact for two capsules).
        # Bounding spheres first, so only nearby pairs pay for the segment distance.
        mid_gap = mid[:, L.ii] - mid[:, L.jj]
        sphere = np.einsum("bpi,bpi->bp", mid_gap, mid_gap) < L.bound2
        pair_cand = np.zeros_like(sphere)
        bb, pp = np.nonzero(sphere)
        if len(bb):
            d = _segment_distance(p0[bb, L.ii[pp]], p1[bb, L.ii[pp]], p0[bb, L.jj[pp]], p1[bb, L.jj[pp]])
            pair_cand[bb, pp] = d < L.rsum[pp]

        # Object: shapes whose bound meets the object's box.
        if self._object_min is not None:
            off = np.zeros((B, 1, 3)) if offsets is None else np.broadcast_to(offsets, (B, 3))[:, None]
            lo = np.minimum(p0, p1) - L.radius[:, None] - off
            hi = np.maximum(p0, p1) + L.radius[:, None] - off
            obj_cand = np.all((hi >= self._object_min) & (lo <= self._object_max), axis=-1) & L.object_check
            bb, ss = np.nonzero(obj_cand)
            if len(bb):
                # Exact capsule-bound to voxel-centre distances drop the shapes that are
                # near the object's box but clear of every voxel (most of them).
                shift = off[bb, 0]
                clear = _segments_clear_of(self._object_tree, p0[bb, ss] - shift, p1[bb, ss] - shift,
                                           L.radius[ss] + self._voxel_half_diagonal)
                obj_cand[bb[clear], ss[clear]] = False
        else:
            off = None
            obj_cand = np.zeros((B, len(L.names)), bool)

        reports: list[CollisionReport] = []
        free = CollisionReport(False, ())
        any_cand = table_cand.any(1) | pair_cand.any(1) | obj_cand.any(1)
        for b in range(B):
            if not any_cand[b]:
                reports.append(free)
                continue
            hits = self._narrow(L, T[b], p0[b], p1[b], table_cand[b], pair_cand[b], obj_cand[b],
                                None if off is None else off[b, 0], first_only)
            reports.append(CollisionReport(bool(hits), tuple(hits)) if hits else free)
            if hits and stop_at_collision:
                break
        return reports

    def _narrow(self, L: _Layout, T: np.ndarray, p0: np.ndarray, p1: np.ndarray, table_cand: np.ndarray,
                pair_cand: np.ndarray, obj_cand: np.ndarray, offset: np.ndarray | None,
                first_only: bool) -> list[tuple[str, str]]:
        """FCL narrow phase of one configuration on the broad phase's candidates."""
        hits: list[tuple[str, str]] = []
        for i in np.flatnonzero(table_cand):
            if L.box[i] or self._capsule_hits_table(p0[i], p1[i], L.radius[i]):
                hits.append((L.names[i], "table"))
                if first_only:
                    return hits
        for k in np.flatnonzero(pair_cand):
            i, j = L.ii[k], L.jj[k]
            if L.box[i] or L.box[j]:
                _set_pose(L.objs[i], T[i])
                _set_pose(L.objs[j], T[j])
                if not _collide(L.objs[i], L.objs[j]):
                    continue
            hits.append((L.names[i], L.names[j]))
            if first_only:
                return hits
        for i in np.flatnonzero(obj_cand):
            T_shift = T[i].copy()
            if offset is not None:
                T_shift[:3, 3] -= offset
            _set_pose(L.objs[i], T_shift)
            data = fcl.CollisionData()
            self._object_manager.collide(L.objs[i], data, fcl.defaultCollisionCallback)
            if data.result.is_collision:
                hits.append((L.names[i], "object"))
                if first_only:
                    return hits
        return hits

    def _capsule_hits_table(self, p0: np.ndarray, p1: np.ndarray, radius: float) -> bool:
        """Capsule against the table slab, by FCL (only for capsules already near the top)."""
        obj = fcl.CollisionObject(fcl.Capsule(radius, float(np.linalg.norm(p1 - p0))), fcl.Transform())
        _set_pose(obj, cs.segment_pose(p0, p1))
        return _collide(obj, self._table)

    def is_free(self, q12: np.ndarray, widths: np.ndarray, allow: AllowedCollisions = NOTHING_ALLOWED,
                object_offset: np.ndarray | None = None) -> bool:
        """True when nothing collides (stops at the first collision)."""
        return not self.check(q12, widths, allow, object_offset, first_only=True).collides

    def check_batch(
        self,
        Q: np.ndarray,
        widths: np.ndarray,
        allow: AllowedCollisions = NOTHING_ALLOWED,
        object_offsets: np.ndarray | None = None,
        first_only: bool = True,
        arms: tuple[str, ...] = ARMS,
    ) -> list[CollisionReport]:
        """Check configurations Q (B, 12) at openings (2,) or (B, 2), object offsets (B, 3).

        `arms` limits the check to the shapes of those arms (("left",): the left arm and
        gripper against the table, the object and itself; the right arm is ignored).
        """
        return self._batched(Q, widths, allow, object_offsets, first_only, stop=False, arms=arms)

    def first_collision(
        self,
        Q: np.ndarray,
        widths: np.ndarray,
        allow: AllowedCollisions = NOTHING_ALLOWED,
        object_offsets: np.ndarray | None = None,
        exact_order: bool = True,
    ) -> tuple[int, CollisionReport] | None:
        """Index and report of a colliding configuration of Q (B, 12), or None when all are free.

        With `exact_order` it is the first colliding one. Without, Q is checked coarse to
        fine (every 8th configuration first, in chunks) so a blocked path is rejected
        after a fraction of the work; the index is then of some colliding configuration.
        """
        Q = np.asarray(Q, float).reshape(-1, 12)
        if exact_order or len(Q) <= 64:
            reports = self._batched(Q, widths, allow, object_offsets, True, stop=True)
            for k, report in enumerate(reports):
                if report.collides:
                    return k, report
            return None
        B = len(Q)
        W = np.broadcast_to(np.asarray(widths, float), (B, 2))
        O = None if object_offsets is None else np.broadcast_to(np.asarray(object_offsets, float), (B, 3))
        coarse = np.arange(0, B, 8)
        order = np.concatenate([coarse, np.setdiff1d(np.arange(B), coarse)])
        for start in range(0, B, 256):
            idx = order[start : start + 256]
            reports = self._batched(Q[idx], W[idx], allow, None if O is None else O[idx], True, stop=True)
            for k, report in enumerate(reports):
                if report.collides:
                    return int(idx[k]), report
        return None

    def _batched(self, Q, widths, allow, object_offsets, first_only: bool, stop: bool,
                 arms: tuple[str, ...] = ARMS) -> list[CollisionReport]:
        Q = np.asarray(Q, float).reshape(-1, 12)
        if not np.all(np.isfinite(Q)):
            raise PlanningError("configurations to check hold non-finite joint values")
        W = np.broadcast_to(np.asarray(widths, float), (len(Q), 2))
        O = None if object_offsets is None else np.broadcast_to(np.asarray(object_offsets, float), (len(Q), 3))
        reports: list[CollisionReport] = []
        # Runs of equal openings share one layout.
        change = np.flatnonzero(np.any(W[1:] != W[:-1], axis=1)) + 1
        bounds = [0, *change.tolist(), len(Q)]
        for start, end in zip(bounds[:-1], bounds[1:]):
            part = self._check_many(Q[start:end], W[start], allow, None if O is None else O[start:end], first_only, stop,
                                    arms)
            reports.extend(part)
            if stop and part and part[-1].collides:
                break
        return reports
