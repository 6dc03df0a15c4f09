"""Dense grasp labels: for every observed point, the grasps anchored on it (Contact-GraspNet style).

The network anchors each single grasp on an observed point: the point is where one pad
(the grasp's "left" finger, at -x) touches the object. Labelling an observed point p of
an object whose mesh is known (object frame throughout):

1. the contact c1 is p's closest point on the mesh (p is noisy; c1 is the truth), with
   the outward face normal n1 there; points farther than `max_surface_distance` from the
   mesh (flying pixels, the table) get no grasp;
2. rays from c1 into the object, along -n1 and along `ray_tilts` directions tilted by up
   to half the friction cone, find the exit point c2 (normal n2); the ray whose contact
   line lies best inside both friction cones is kept, if it lies inside both at all and
   the opening fits the stroke;
3. `rotations` approach directions about the closing axis x = (c2 - c1) / |c2 - c1|,
   evenly spaced from the reference perpendicular of `grasping.sampler` (the same pose
   construction as the antipodal sampler, so a label is an ordinary antipodal grasp),
   are tested for the gripper's collision with the object.

A label is then (c1, c2, n1, n2, width, valid rotations): every valid rotation k is the
grasp `grasp_poses_from_contacts(c1, c2, 2 pi k / rotations)` at `width`. Grasps whose
gripper would go into the table are the caller's to remove (it knows the object's pose),
through the `valid` mask.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import open3d as o3d

from grasping.gripper_collision import ObjectCollisionModel
from grasping.quality import bimanual_quality
from grasping.sampler import DEFAULT_CLEARANCE, DEFAULT_FRICTION, MIN_CONTACT_DISTANCE, grasp_poses_from_contacts
from robots import robotiq_2f140 as gripper

DEFAULT_ROTATIONS = 8
MAX_SURFACE_DISTANCE = 0.01  # [m] observed point to the mesh; farther is not the object's surface


class DenseLabels(NamedTuple):
    """Grasps anchored on N observed points (object frame).

    contact: (N, 3) [m] the anchor contact c1 (the point's closest mesh point).
    partner: (N, 3) [m] the other pad's contact c2.
    normals: (N, 2, 3) outward normals at c1 and c2.
    width: (N,) [m] opening: contact distance + 2 clearance, within the stroke.
    valid: (N, R) bool, rotation k of the grasp is antipodal and collision-free.
    surface_distance: (N,) [m] from the observed point to c1.
    """

    contact: np.ndarray
    partner: np.ndarray
    normals: np.ndarray
    width: np.ndarray
    valid: np.ndarray
    surface_distance: np.ndarray

    @property
    def n_points(self) -> int:
        return len(self.contact)

    @property
    def rotations(self) -> int:
        return self.valid.shape[1]

    @property
    def graspable(self) -> np.ndarray:
        """(N,) bool: the point anchors at least one valid grasp."""
        return self.valid.any(axis=1)

    def grasp_poses(self, index: np.ndarray | None = None) -> np.ndarray:
        """T_object_grasp (n, R, 4, 4) of every rotation of points `index` (all: None)."""
        index = np.arange(self.n_points) if index is None else np.asarray(index)
        return label_poses(self.contact[index], self.partner[index], self.rotations)


def rotation_angles(rotations: int) -> np.ndarray:
    """The approach angles [rad] (R,) of the labelled rotations about the closing axis."""
    return 2.0 * np.pi * np.arange(rotations) / rotations


def label_poses(contact: np.ndarray, partner: np.ndarray, rotations: int) -> np.ndarray:
    """T_object_grasp (N, R, 4, 4) of the R rotations of grasps from contacts (N, 3) x2."""
    N = len(contact)
    angles = np.tile(rotation_angles(rotations), N)
    # A point without a partner (partner == contact) gets an arbitrary closing axis.
    degenerate = np.linalg.norm(partner - contact, axis=1) < 1e-9
    partner = np.where(degenerate[:, None], contact + [1e-3, 0.0, 0.0], partner)
    poses = grasp_poses_from_contacts(np.repeat(contact, rotations, 0), np.repeat(partner, rotations, 0), angles)
    return poses.reshape(N, rotations, 4, 4)


def _closest_surface(model: ObjectCollisionModel, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest mesh points (N, 3), their outward face normals (N, 3) and distances (N,) [m]."""
    result = model._scene.compute_closest_points(o3d.core.Tensor(np.asarray(points, np.float32)))
    closest = result["points"].numpy().astype(np.float64)
    normals = model._face_normals[result["primitive_ids"].numpy().astype(np.int64)]
    return closest, normals, np.linalg.norm(closest - points, axis=1)


def _tilted_directions(inward: np.ndarray, tilt: float, n_tilts: int) -> np.ndarray:
    """(N, 1 + n_tilts, 3): each inward direction and `n_tilts` copies tilted by `tilt` [rad]."""
    helper = np.where(np.abs(inward[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(inward, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(inward, u)
    phi = 2.0 * np.pi * np.arange(n_tilts) / max(n_tilts, 1)
    side = np.cos(phi)[None, :, None] * u[:, None] + np.sin(phi)[None, :, None] * v[:, None]
    tilted = np.cos(tilt) * inward[:, None] + np.sin(tilt) * side
    return np.concatenate([inward[:, None], tilted], axis=1)


def antipodal_partners(
    model: ObjectCollisionModel,
    contact: np.ndarray,
    normal: np.ndarray,
    friction: float = DEFAULT_FRICTION,
    clearance: float = DEFAULT_CLEARANCE,
    n_tilts: int = 6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The best antipodal partner of each contact (N, 3) with outward normal (N, 3).

    Returns:
        partner (N, 3) [m], its outward normal (N, 3), and found (N,) bool (the contact
        line lies inside both friction cones and the opening fits the stroke).
    """
    N = len(contact)
    half_angle = np.arctan(friction)
    directions = _tilted_directions(-normal, 0.5 * half_angle, n_tilts)  # (N, D, 3)
    D = directions.shape[1]
    origins = np.repeat(contact, D, 0) + 1e-5 * directions.reshape(-1, 3)
    t_hit, n_hit = model.cast_rays(origins, directions.reshape(-1, 3))
    t_hit, n_hit = t_hit.reshape(N, D), n_hit.reshape(N, D, 3)
    ends = origins.reshape(N, D, 3) + np.where(np.isfinite(t_hit), t_hit, 0.0)[..., None] * directions
    line = ends - contact[:, None]
    length = np.linalg.norm(line, axis=2)
    line = line / np.maximum(length, 1e-12)[..., None]
    cos_in = np.einsum("ndj,nj->nd", line, -normal)  # the anchor pad pushes along +line
    cos_out = np.einsum("ndj,ndj->nd", line, n_hit)  # the partner pad along -line
    fits = np.isfinite(t_hit) & (length > MIN_CONTACT_DISTANCE) & (length <= gripper.MAX_OPENING - 2 * clearance)
    cos_limit = np.cos(half_angle)
    ok = fits & (cos_in >= cos_limit) & (cos_out >= cos_limit)
    margin = np.where(ok, np.minimum(cos_in, cos_out), -np.inf)
    best = margin.argmax(axis=1)
    rows = np.arange(N)
    return ends[rows, best], n_hit[rows, best], ok[rows, best]


def label_points(
    model: ObjectCollisionModel,
    points: np.ndarray,
    rotations: int = DEFAULT_ROTATIONS,
    friction: float = DEFAULT_FRICTION,
    clearance: float = DEFAULT_CLEARANCE,
    max_surface_distance: float = MAX_SURFACE_DISTANCE,
) -> DenseLabels:
    """Dense labels of observed points (N, 3) in the object frame (see module doc)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    N = len(points)
    contact, normal, distance = _closest_surface(model, points)
    partner, partner_normal, found = antipodal_partners(model, contact, normal, friction, clearance)
    found &= distance <= max_surface_distance
    width = np.minimum(np.linalg.norm(partner - contact, axis=1) + 2 * clearance, gripper.MAX_OPENING)
    valid = np.zeros((N, rotations), bool)
    idx = np.flatnonzero(found)
    if len(idx):
        poses = label_poses(contact[idx], partner[idx], rotations).reshape(-1, 4, 4)
        free = ~model.gripper_collides(poses, np.repeat(width[idx], rotations))
        valid[idx] = free.reshape(len(idx), rotations)
    partner = np.where(found[:, None], partner, contact)
    partner_normal = np.where(found[:, None], partner_normal, -normal)
    return DenseLabels(contact, partner, np.stack([normal, partner_normal], axis=1), width, valid, distance)


class LabelPairs(NamedTuple):
    """Scored pairs of labelled points: indices i, j (P,) into the labels and the DA2
    metrics of the pair of their grasps (P,) each, in [0, 1]."""

    i: np.ndarray
    j: np.ndarray
    force_closure: np.ndarray
    dexterity: np.ndarray
    torque: np.ndarray
    quality: np.ndarray


class PairOutcomes(NamedTuple):
    """Simulated lifts of some label pairs (`sim_cell.physics_labels`).

    pair: (P,) indices into the object's `LabelPairs`; rotation: (P, 2) which labelled
    rotation each of the two grasps took; success: (P,) bool, the pair lifted the object;
    width_margin: [m] per side the grasps were opened beyond their labelled width (None:
    not recorded, as in files labelled before it was, with 5 mm).
    """

    pair: np.ndarray
    rotation: np.ndarray
    success: np.ndarray
    width_margin: float | None = None


def sample_label_pairs(
    labels: DenseLabels,
    com: np.ndarray,
    gravity: np.ndarray,
    torque_scale: float,
    n_partners: int,
    rng: np.random.Generator,
    min_distance: float = 0.15,
    friction: float = DEFAULT_FRICTION,
) -> LabelPairs:
    """Up to `n_partners` random partners for every graspable point, scored with DA2.

    Partners are graspable points whose grasp centre (the contacts' midpoint) lies at
    least `min_distance` [m] from the anchor's, as the Bimanual Pair Matcher requires;
    each unordered pair appears at most once.
    """
    anchors = np.flatnonzero(labels.graspable)
    empty = np.zeros(0)
    if len(anchors) < 2 or n_partners < 1:
        return LabelPairs(np.zeros(0, np.int64), np.zeros(0, np.int64), empty, empty, empty, empty)
    centres = 0.5 * (labels.contact[anchors] + labels.partner[anchors])
    far = np.linalg.norm(centres[:, None] - centres[None], axis=2) >= min_distance  # (A, A)
    # n_partners random far partners per anchor: the smallest random keys among the far ones
    keys = np.where(far, rng.random(far.shape), np.inf)
    k = min(n_partners, len(anchors) - 1)
    picks = np.argpartition(keys, k - 1, axis=1)[:, :k]
    rows = np.repeat(np.arange(len(anchors)), k)
    cols = picks.reshape(-1)
    keep = np.isfinite(keys[rows, cols])
    a, b = np.minimum(rows[keep], cols[keep]), np.maximum(rows[keep], cols[keep])
    a, b = np.unique(np.stack([a, b], 1), axis=0).T if len(a) else (a, b)
    i, j = anchors[a], anchors[b]
    contacts = np.stack([labels.contact[i], labels.partner[i], labels.contact[j], labels.partner[j]], axis=1)
    normals = np.concatenate([labels.normals[i], labels.normals[j]], axis=1)
    if len(i) == 0:
        return LabelPairs(i, j, empty, empty, empty, empty)
    q = bimanual_quality(contacts, normals, com, friction, gravity, torque_scale)
    return LabelPairs(i, j, q.force_closure, q.dexterity, q.torque, q.quality)
