"""Antipodal grasp sampling for the Robotiq 2F-140 on a watertight mesh.

1. Sample surface points p1 (area-weighted) with their outward normals n1.
2. Cast a ray from p1 into the object, along -n1 tilted by a random angle within half the
   friction cone, to the first exit point p2 (outward normal n2).
3. Keep the pair if both contacts see the contact line inside their friction cone
   (half-angle atan(mu); mu = 0.5 by default, rubber pads on wood/plastic/cardboard), and
   the contact distance plus the approach clearance on both sides fits the stroke.
4. Around the contact line (the grasp x axis) try `rotations` evenly spaced approach
   directions z (random phase); the grasp origin sits GRASP_DEPTH behind the contact
   midpoint along z, so the object is held at the middle of the pads.
5. Keep the candidates whose gripper (palm, knuckles, fingers at the grasp width) is free
   of the object (`ObjectCollisionModel.gripper_collides`).

Everything is in the mesh's frame. The grasp width is the opening the gripper approaches
with: contact distance + 2 * clearance, at most the 2F-140 stroke.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import trimesh

from grasping.errors import GraspingError
from grasping.grasp_set import GraspSet
from grasping.gripper_collision import ObjectCollisionModel
from robots import robotiq_2f140 as gripper

DEFAULT_FRICTION = 0.5
DEFAULT_CLEARANCE = 0.005  # [m] each side between a pad and its contact while approaching
MIN_CONTACT_DISTANCE = 0.002  # [m] thinner than this is a sliver, not graspable


class AntipodalGrasps(NamedTuple):
    """Sampled grasps with their contacts, all in the mesh frame.

    grasps: N grasps (T_object_grasp, width [m]).
    contacts: (N, 2, 3) [m] contact points under the left (-x) and right (+x) finger.
    normals: (N, 2, 3) outward surface normals at the contacts.
    """

    grasps: GraspSet
    contacts: np.ndarray
    normals: np.ndarray

    def __len__(self) -> int:
        return len(self.grasps)

    def select(self, index: np.ndarray) -> AntipodalGrasps:
        return AntipodalGrasps(self.grasps[index], self.contacts[index], self.normals[index])


def sample_surface(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted random surface points (n, 3) [m] and their outward face normals (n, 3)."""
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    faces = rng.choice(len(areas), size=n, p=areas / areas.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    tri = mesh.triangles[faces]  # (n, 3, 3)
    points = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])
    return points, np.asarray(mesh.face_normals, dtype=np.float64)[faces]


def _perpendicular(x: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each unit row of x (N, 3)."""
    helper = np.where(np.abs(x[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(x, helper)
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _tilt_within(directions: np.ndarray, max_angle: float, rng: np.random.Generator) -> np.ndarray:
    """Tilt unit directions (N, 3) by a random angle in [0, max_angle] about a random axis."""
    u = _perpendicular(directions)
    w = np.cross(directions, u)
    phi = rng.uniform(0.0, 2 * np.pi, len(directions))
    angle = max_angle * np.sqrt(rng.random(len(directions)))  # uniform over the cap's area
    side = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w
    return np.cos(angle)[:, None] * directions + np.sin(angle)[:, None] * side


def grasp_poses_from_contacts(p_left: np.ndarray, p_right: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """T_object_grasp (N, 4, 4) holding the contact midpoint at GRASP_DEPTH between the pads.

    x points from the left contact to the right one; z is the reference perpendicular of x
    turned by `angles` (N,) [rad] about x.
    """
    x = p_right - p_left
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    u = _perpendicular(x)
    v = np.cross(x, u)
    z = np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v
    y = np.cross(z, x)
    centre = 0.5 * (p_left + p_right)
    T = np.tile(np.eye(4), (len(x), 1, 1))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, y, z
    T[:, :3, 3] = centre - gripper.GRASP_DEPTH * z
    return T


def antipodal_contact_pairs(
    model: ObjectCollisionModel,
    n_points: int,
    rng: np.random.Generator,
    friction: float = DEFAULT_FRICTION,
    clearance: float = DEFAULT_CLEARANCE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Antipodal contact pairs from `n_points` surface samples.

    Returns:
        p_left (M, 3), p_right (M, 3) [m], n_left (M, 3), n_right (M, 3) outward normals;
        M <= n_points pairs inside the friction cone whose width fits the stroke.
    """
    half_angle = np.arctan(friction)
    points, normals = sample_surface(model.mesh, n_points, rng)
    directions = _tilt_within(-normals, 0.5 * half_angle, rng)
    origins = points + 1e-5 * directions  # step off the surface so the ray leaves p1
    t_hit, n_hit = model.cast_rays(origins, directions)
    distance = t_hit + 1e-5
    max_distance = gripper.MAX_OPENING - 2 * clearance
    ok = np.isfinite(t_hit) & (distance > MIN_CONTACT_DISTANCE) & (distance <= max_distance)
    p1, n1, p2, n2 = points[ok], normals[ok], origins[ok] + t_hit[ok, None] * directions[ok], n_hit[ok]
    line = p2 - p1
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    cos_limit = np.cos(half_angle)
    in_cone = (np.einsum("ij,ij->i", line, -n1) >= cos_limit) & (np.einsum("ij,ij->i", line, n2) >= cos_limit)
    return p1[in_cone], p2[in_cone], n1[in_cone], n2[in_cone]


def sample_antipodal(
    mesh: trimesh.Trimesh | ObjectCollisionModel,
    n: int,
    rng: np.random.Generator,
    friction: float = DEFAULT_FRICTION,
    rotations: int = 4,
    clearance: float = DEFAULT_CLEARANCE,
    max_rounds: int = 8,
) -> AntipodalGrasps:
    """Up to `n` collision-free antipodal grasps with their contacts (mesh frame).

    Samples in rounds until `n` grasps are found or `max_rounds` rounds have passed; the
    result is a seeded random subset when more were found. Fewer than `n` (possibly none)
    come back for objects with little graspable surface.

    Args:
        mesh: watertight mesh, or its prepared `ObjectCollisionModel`.
        n: grasps wanted.
        rng: random generator (the same state gives the same grasps).
        friction: Coulomb friction coefficient mu of the pads on the object.
        rotations: approach directions tried per contact pair, evenly spaced about x.
        clearance: [m] opening margin on each side (width = contact distance + 2 clearance).
    """
    if n < 0 or rotations < 1 or friction <= 0 or not np.isfinite(friction):
        raise GraspingError(
            f"sampler needs n >= 0, rotations >= 1 and friction > 0; got n={n}, rotations={rotations}, friction={friction}"
        )
    model = mesh if isinstance(mesh, ObjectCollisionModel) else ObjectCollisionModel(mesh)
    found: list[AntipodalGrasps] = []
    total = 0
    n_points = max(64, int(np.ceil(n / rotations)) * 2)
    for _ in range(max_rounds):
        if total >= n:
            break
        p1, p2, n1, n2 = antipodal_contact_pairs(model, n_points, rng, friction, clearance)
        if len(p1) == 0:
            n_points *= 2
            continue
        m = len(p1)
        phase = rng.uniform(0.0, 2 * np.pi, m)
        angles = (phase[:, None] + 2 * np.pi * np.arange(rotations) / rotations).reshape(-1)
        p_left, p_right = np.repeat(p1, rotations, 0), np.repeat(p2, rotations, 0)
        poses = grasp_poses_from_contacts(p_left, p_right, angles)
        widths = np.minimum(np.linalg.norm(p_right - p_left, axis=1) + 2 * clearance, gripper.MAX_OPENING)
        free = ~model.gripper_collides(poses, widths)
        contacts = np.stack([p_left, p_right], axis=1)[free]
        normals = np.stack([np.repeat(n1, rotations, 0), np.repeat(n2, rotations, 0)], axis=1)[free]
        batch = AntipodalGrasps(GraspSet(poses[free], widths[free]), contacts, normals)
        found.append(batch)
        total += len(batch)
        if len(batch) < n / 4:
            n_points *= 2
    if not found:
        return AntipodalGrasps(GraspSet.empty(), np.zeros((0, 2, 3)), np.zeros((0, 2, 3)))
    everything = AntipodalGrasps(
        GraspSet.concatenate([b.grasps for b in found]),
        np.concatenate([b.contacts for b in found]),
        np.concatenate([b.normals for b in found]),
    )
    if len(everything) > n:
        everything = everything.select(np.sort(rng.choice(len(everything), size=n, replace=False)))
    return everything


def sample_antipodal_grasps(
    mesh: trimesh.Trimesh,
    n: int,
    rng: np.random.Generator,
    friction: float = DEFAULT_FRICTION,
    rotations: int = 4,
) -> GraspSet:
    """Up to `n` collision-free antipodal 2F-140 grasps T_object_grasp on `mesh` (see module doc)."""
    return sample_antipodal(mesh, n, rng, friction=friction, rotations=rotations).grasps
