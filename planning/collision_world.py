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

Names and allowed-collision sets: `planning.collision_report`. The pieces: the shapes as
FCL objects (`planning.fcl_shapes`), the object's voxels (`planning.voxels`), segment
distances (`planning.segment_geometry`), the broad phase's arrays (`planning.collision_layout`).

The broad phase is numpy over all shapes (and, batched, over many configurations) at
once: every shape is bounded by a capsule (exact for the link capsules), pairs by sphere
then segment distance (capsule-capsule pairs are decided right there), shapes against
the table by their lowest point, shapes against the object by a KD-tree of the voxel
centres. Only what survives goes to FCL's narrow phase (the voxel tree for the object:
its per-pair Python callback made it the hot spot before the KD-tree filter). A free
configuration costs ~35 us in a batch, ~0.3 ms alone (unloaded machine, 2 cores).
"""

from __future__ import annotations

import fcl
import numpy as np
from scipy.spatial import cKDTree

from planning.collision_layout import CollisionLayout
from planning.collision_report import (
    FINGERS_ON_OBJECT,
    HANDS_ON_OBJECT,
    NOTHING_ALLOWED,
    AllowedCollisions,
    CollisionReport,
)
from planning.errors import PlanningError
from planning.fcl_shapes import FclShape, always_touching_pairs, fcl_collide, make_fcl_shape, set_fcl_pose
from planning.pick_lift_plan import ARMS
from planning.segment_geometry import segment_distances, segments_clear_of
from planning.voxels import voxelize
from robots import collision_shapes as cs
from robots import robotiq_2f140 as gripper
from robots.arm_kinematics import ur5e_kinematics
from robots.cell_config import CellConfig

# The world's API takes and returns these; importers may name them from here.
__all__ = [
    "FINGERS_ON_OBJECT",
    "HANDS_ON_OBJECT",
    "NOTHING_ALLOWED",
    "AllowedCollisions",
    "CollisionReport",
    "CollisionWorld",
    "voxelize",
]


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
        self._links = {arm: [make_fcl_shape(arm, s, False) for s in cs.arm_collision_shapes()] for arm in ARMS}
        self._gripper_cache: dict[tuple[str, int], list[FclShape]] = {}
        self._layouts: dict[tuple, CollisionLayout] = {}
        half, T_table = cs.table_box(config)
        self._table = fcl.CollisionObject(fcl.Box(*(2 * half)), fcl.Transform(T_table[:3, :3], T_table[:3, 3]))
        self._table_half, self._table_T = half, T_table
        always = always_touching_pairs()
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
    def _gripper(self, arm: str, width: float) -> list[FclShape]:
        key = (arm, int(round(gripper.check_width(width) * 1e4)))
        shapes = self._gripper_cache.get(key)
        if shapes is None:
            shapes = [make_fcl_shape(arm, s, True) for s in cs.gripper_collision_shapes(key[1] / 1e4)]
            self._gripper_cache[key] = shapes
        return shapes

    def shapes(self, widths: np.ndarray) -> dict[str, list[FclShape]]:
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
    def _layout(self, widths: np.ndarray, allow: AllowedCollisions, arms: tuple[str, ...] = ARMS) -> CollisionLayout:
        key = (int(round(widths[0] * 1e4)), int(round(widths[1] * 1e4)), allow, arms)
        layout = self._layouts.get(key)
        if layout is None:
            shapes = {arm: (s if arm in arms else []) for arm, s in self.shapes(widths).items()}
            layout = CollisionLayout.build(shapes, self._self_skip, allow)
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
            d = segment_distances(p0[bb, L.ii[pp]], p1[bb, L.ii[pp]], p0[bb, L.jj[pp]], p1[bb, L.jj[pp]])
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
                clear = segments_clear_of(
                    self._object_tree, p0[bb, ss] - shift, p1[bb, ss] - shift, L.radius[ss] + self._voxel_half_diagonal
                )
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
            hits = self._narrow(
                L,
                T[b],
                p0[b],
                p1[b],
                table_cand[b],
                pair_cand[b],
                obj_cand[b],
                None if off is None else off[b, 0],
                first_only,
            )
            reports.append(CollisionReport(bool(hits), tuple(hits)) if hits else free)
            if hits and stop_at_collision:
                break
        return reports

    def _narrow(
        self,
        L: CollisionLayout,
        T: np.ndarray,
        p0: np.ndarray,
        p1: np.ndarray,
        table_cand: np.ndarray,
        pair_cand: np.ndarray,
        obj_cand: np.ndarray,
        offset: np.ndarray | None,
        first_only: bool,
    ) -> list[tuple[str, str]]:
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
                set_fcl_pose(L.objs[i], T[i])
                set_fcl_pose(L.objs[j], T[j])
                if not fcl_collide(L.objs[i], L.objs[j]):
                    continue
            hits.append((L.names[i], L.names[j]))
            if first_only:
                return hits
        for i in np.flatnonzero(obj_cand):
            T_shift = T[i].copy()
            if offset is not None:
                T_shift[:3, 3] -= offset
            set_fcl_pose(L.objs[i], T_shift)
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
        set_fcl_pose(obj, cs.segment_pose(p0, p1))
        return fcl_collide(obj, self._table)

    def is_free(
        self,
        q12: np.ndarray,
        widths: np.ndarray,
        allow: AllowedCollisions = NOTHING_ALLOWED,
        object_offset: np.ndarray | None = None,
    ) -> bool:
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

    def _batched(
        self, Q, widths, allow, object_offsets, first_only: bool, stop: bool, arms: tuple[str, ...] = ARMS
    ) -> list[CollisionReport]:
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
            part = self._check_many(
                Q[start:end], W[start], allow, None if O is None else O[start:end], first_only, stop, arms
            )
            reports.extend(part)
            if stop and part and part[-1].collides:
                break
        return reports
