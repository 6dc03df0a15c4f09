"""Bimanual Pair Matcher (BiGraspFormer, Sec. III): the ground-truth builder for bimanual pairs.

Given K single grasps on an object whose mesh and centre of mass are known:

1. find each grasp's two contacts by casting rays from the inner face of each pad along
   the closing axis to the mesh (a grasp whose fingers would not both touch the object,
   or whose pads start inside it, is invalid);
2. drop grasps whose gripper collides with the object (FCL, at the grasp width);
3. score every pair i < j with the DA2 metrics (`grasping.quality`);
4. drop pairs whose grasp centres are closer than `min_distance` and pairs whose
   grippers overlap (vectorised separating-axis test on the pairs near enough to touch);
5. keep for each anchor the best-scoring partner.

Everything happens in the frame of the mesh (the object frame). For K = 512 this runs in
well under a second on one core (see benchmarks/bench_annotation.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import trimesh

from grasping.errors import GraspingError
from grasping.grasp_set import GraspSet
from grasping.gripper_collision import ObjectCollisionModel, _box_table, grippers_collide
from grasping.quality import DEFAULT_FRICTION, bimanual_quality
from robots import robotiq_2f140 as gripper

DEFAULT_MIN_DISTANCE = 0.15  # [m] between grasp centres: room for two wrists side by side


class GraspContacts(NamedTuple):
    """Contacts of K grasps: points (K, 2, 3) [m] under the left and right pad, outward
    normals (K, 2, 3), and valid (K,) where both pads reach the surface from outside."""

    points: np.ndarray
    normals: np.ndarray
    valid: np.ndarray


class PairScores(NamedTuple):
    """Scored candidate pairs (M,) each: anchor index i < partner index j into the grasps,
    the three DA2 metrics and the combined quality, all in [0, 1]."""

    i: np.ndarray
    j: np.ndarray
    force_closure: np.ndarray
    dexterity: np.ndarray
    torque: np.ndarray
    quality: np.ndarray


class PairMatch(NamedTuple):
    """Best partner of each of K anchors.

    partner: (K,) index of the best collision-free partner, -1 where there is none.
    quality, fc, dex, torque: (K,) the pair's scores (0 where invalid).
    valid: (K,) bool, the anchor has a partner.
    """

    partner: np.ndarray
    quality: np.ndarray
    valid: np.ndarray
    fc: np.ndarray
    dex: np.ndarray
    torque: np.ndarray


def find_contacts(model: ObjectCollisionModel, grasps: GraspSet, tolerance: float = 0.002) -> GraspContacts:
    """Cast a ray from each pad's inner face along the closing axis to the mesh.

    The left pad (at -width/2 along x from the grasp centre) looks along +x, the right one
    along -x; each may travel until the fingers meet. A grasp is valid when both rays hit
    a surface facing them (entering the object) and the two contacts do not cross.

    Args:
        tolerance: [m] the rays start this far behind the pad faces, so that a contact
            exactly at the pad (width = object thickness) is still found.
    """
    K = len(grasps)
    if K == 0:
        return GraspContacts(np.zeros((0, 2, 3)), np.zeros((0, 2, 3)), np.zeros(0, bool))
    centre, x, half = grasps.centers, grasps.closings, 0.5 * grasps.widths[:, None]
    origins = np.concatenate([centre - (half + tolerance) * x, centre + (half + tolerance) * x])
    directions = np.concatenate([x, -x])
    t_hit, normals = model.cast_rays(origins, directions)
    t_left, t_right = t_hit[:K], t_hit[K:]
    reach = grasps.widths + 2 * tolerance
    entering = np.einsum("ij,ij->i", normals, directions) < 0
    valid = np.isfinite(t_left) & np.isfinite(t_right) & (t_left + t_right <= reach) & entering[:K] & entering[K:]
    points = (origins + np.where(np.isfinite(t_hit), t_hit, 0.0)[:, None] * directions).reshape(2, K, 3)
    return GraspContacts(np.swapaxes(points, 0, 1), np.swapaxes(normals.reshape(2, K, 3), 0, 1), valid)


def _gripper_radius() -> float:
    """Radius [m] of a sphere about the grasp centre holding the gripper at full opening."""
    _, centres, halves = _box_table()
    offset = np.abs(centres[-1] - np.array([0.0, 0.0, gripper.GRASP_DEPTH])) + halves[-1]  # farthest corners
    return float(np.linalg.norm(offset, axis=1).max())


class BimanualPairMatcher:
    """Scores and pairs single grasps on one object (mesh frame throughout).

    Args:
        mesh: the object's watertight mesh.
        com: (3,) centre of mass [m].
        friction: Coulomb coefficient mu of the pads.
        min_distance: [m] pairs with grasp centres closer than this are dropped.
        gravity: direction of gravity in the mesh frame (the object's pose on the table).
        collision_margin: [m] clearance added to gripper boxes in the gripper-gripper test.
        check_object_collision: drop grasps whose gripper collides with the object.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh | ObjectCollisionModel,
        com: np.ndarray,
        friction: float = DEFAULT_FRICTION,
        min_distance: float = DEFAULT_MIN_DISTANCE,
        gravity: np.ndarray = (0.0, 0.0, -1.0),
        collision_margin: float = 0.0,
        check_object_collision: bool = True,
    ) -> None:
        self.model = mesh if isinstance(mesh, ObjectCollisionModel) else ObjectCollisionModel(mesh)
        self.com = np.asarray(com, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(self.com)):
            raise GraspingError(f"centre of mass must be finite, got {self.com.tolist()}")
        if friction <= 0 or min_distance < 0 or collision_margin < 0:
            raise GraspingError(
                f"need friction > 0, min_distance >= 0, collision_margin >= 0; got {friction}, {min_distance}, {collision_margin}"
            )
        self.friction = float(friction)
        self.min_distance = float(min_distance)
        self.gravity = np.asarray(gravity, dtype=np.float64).reshape(3)
        self.collision_margin = float(collision_margin)
        self.check_object_collision = check_object_collision
        # One torque length for the whole object, so that its pairs compare on one scale.
        self.torque_scale = float(np.linalg.norm(self.model.mesh.vertices - self.com, axis=1).max())
        self._reach = 2 * (_gripper_radius() + collision_margin)

    def grasp_validity(
        self, grasps: GraspSet, contacts: GraspContacts | None = None
    ) -> tuple[GraspContacts, np.ndarray]:
        """Contacts of every grasp and (K,) whether it can take part in a pair."""
        contacts = find_contacts(self.model, grasps) if contacts is None else contacts
        valid = contacts.valid.copy()
        if self.check_object_collision and valid.any():
            idx = np.flatnonzero(valid)
            valid[idx] = ~self.model.gripper_collides(grasps.poses[idx], grasps.widths[idx])
        return contacts, valid

    def score_pairs(self, grasps: GraspSet, contacts: GraspContacts | None = None) -> PairScores:
        """Every admissible pair i < j (valid grasps, far enough apart, grippers apart), scored."""
        contacts, valid = self.grasp_validity(grasps, contacts)
        idx = np.flatnonzero(valid)
        ii, jj = np.triu_indices(len(idx), k=1)
        i, j = idx[ii], idx[jj]
        centres = grasps.centers
        distance = np.linalg.norm(centres[i] - centres[j], axis=1)
        keep = distance >= self.min_distance
        i, j, distance = i[keep], j[keep], distance[keep]
        near = np.flatnonzero(distance < self._reach)
        if len(near):
            hit = grippers_collide(
                grasps.poses[i[near]],
                grasps.widths[i[near]],
                grasps.poses[j[near]],
                grasps.widths[j[near]],
                margin=self.collision_margin,
            )
            keep = np.ones(len(i), bool)
            keep[near[hit]] = False
            i, j = i[keep], j[keep]
        pts = np.concatenate([contacts.points[i], contacts.points[j]], axis=1)  # (M, 4, 3)
        nrm = np.concatenate([contacts.normals[i], contacts.normals[j]], axis=1)
        if len(i) == 0:
            empty = np.zeros(0)
            return PairScores(i, j, empty, empty, empty, empty)
        q = bimanual_quality(pts, nrm, self.com, self.friction, self.gravity, self.torque_scale)
        return PairScores(i, j, q.force_closure, q.dexterity, q.torque, q.quality)

    def match(self, grasps: GraspSet, contacts: GraspContacts | None = None) -> PairMatch:
        """For each anchor grasp its best collision-free partner (see `PairMatch`)."""
        K = len(grasps)
        scores = self.score_pairs(grasps, contacts)
        table = np.full((K, K), -np.inf)
        table[scores.i, scores.j] = scores.quality
        table[scores.j, scores.i] = scores.quality
        partner = np.argmax(table, axis=1) if K else np.zeros(0, np.int64)
        best = table[np.arange(K), partner] if K else np.zeros(0)
        valid = np.isfinite(best)
        partner = np.where(valid, partner, -1)
        # Look the components up through a pair index table.
        pair_index = np.full((K, K), -1, np.int64)
        pair_index[scores.i, scores.j] = np.arange(len(scores.i))
        pair_index[scores.j, scores.i] = np.arange(len(scores.i))
        k = pair_index[np.arange(K), np.maximum(partner, 0)] if K else np.zeros(0, np.int64)

        def pick(values: np.ndarray) -> np.ndarray:
            return np.where(valid, values[np.maximum(k, 0)] if len(values) else 0.0, 0.0)

        return PairMatch(
            partner=partner,
            quality=np.where(valid, best, 0.0),
            valid=valid,
            fc=pick(scores.force_closure),
            dex=pick(scores.dexterity),
            torque=pick(scores.torque),
        )
