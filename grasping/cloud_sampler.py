"""Antipodal 2F-140 grasps from an observed object cloud alone (GPG-like: no mesh, no true com).

What the real cell can do with what its cameras see, and what the benchmark's cloud
baselines use:

1. Normals: the caller's, when it has them (the cell's registration estimates them per
   camera, facing the camera that saw each point); else by PCA, the smallest principal
   axis of each point's `k` nearest neighbours, turned towards the camera that saw the
   point (`viewpoints`) or, without that, away from the cloud's centroid. (Guessing the
   camera from positions alone, e.g. "the camera that faces the surface most squarely",
   fails with two cameras on opposite sides: a side wall faces one as squarely as its
   back faces the other.)
2. Contact pairs: for seed points p1 (random), a partner p2 among the cloud points within
   the stroke (less twice the clearance) such that the line p1 -> p2 lies inside both
   friction cones (half-angle atan(mu)) about the inward normals; one partner per seed,
   drawn at random among those that qualify.
3. Around each contact line (the grasp x axis) `rotations` approach directions z evenly
   spaced (random phase); the grasp origin GRASP_DEPTH behind the contact midpoint, width
   = contact distance + 2 clearance (`grasping.sampler.grasp_poses_from_contacts`).
4. Kept: grippers whose collision boxes (palm, knuckles, fingers at the grasp width),
   grown by `box_margin`, hold no cloud point, and that stay `table_clearance` above the
   table top. A cloud is sparse (the cell's 2048 registered points are 2-3 cm apart on a
   1 m object) and noisy, and what no camera saw is missing from it: so the clearance
   between pads and contacts is twice the mesh sampler's and the boxes are grown (both
   measured: with 5 mm and unchanged boxes about half the grasps on a chair or a tote
   started inside the true object; with 10 mm and 5 mm, 2 % on the chair).

Everything is in the cloud's frame (the cell frame: table top at z = `table_z`, z up).
Returns `grasping.sampler.AntipodalGrasps`: grasps, the contact points (cloud points) and
their estimated normals, so that `grasping.baselines.analytic_pairs` can score pairs with
the DA2 quality from the cloud alone; `estimate_com` gives the centre of mass it needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from grasping.cloud import check_object_cloud
from grasping.errors import GraspingError
from grasping.grasp_set import GraspSet
from grasping.gripper_collision import gripper_boxes, lowest_box_z
from grasping.sampler import (
    DEFAULT_FRICTION,
    MIN_CONTACT_DISTANCE,
    AntipodalGrasps,
    grasp_poses_from_contacts,
)
from robots import robotiq_2f140 as gripper

NORMAL_NEIGHBOURS = 16
CLEARANCE = 0.010  # [m] each side between a pad and its contact while approaching (the mesh sampler: 5 mm)
BOX_MARGIN = 0.005  # [m] gripper boxes grown by this for the point test
FINGER_BOXES = [3, 4]  # the left and right fingers in `gripper_boxes`' order
TABLE_CLEARANCE = 0.005  # [m] lowest gripper box corner above the table top
ROTATIONS = 8
MAX_SEEDS = 2048  # seed points per round at most (a cloud with little graspable surface gives up early)


def estimate_normals(
    points: np.ndarray, viewpoints: np.ndarray | None = None, k: int = NORMAL_NEIGHBOURS
) -> np.ndarray:
    """Outward unit normals (N, 3) of a cloud (N, 3) [m] by PCA over `k` nearest neighbours.

    viewpoints: (N, 3) [m] the position of the camera that saw each point: each normal is
    turned towards its camera (a surface a camera sees faces it); None: away from the
    cloud's centroid (wrong on the inside of concave parts).
    """
    points = check_object_cloud(points)
    k = int(min(max(k, 3), len(points)))
    _, neighbours = cKDTree(points).query(points, k=k)
    local = points[neighbours] - points[neighbours].mean(axis=1, keepdims=True)  # (N, k, 3)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", local, local))
    normals = vectors[:, :, 0]  # smallest eigenvalue's axis
    if viewpoints is None:
        outward = points - points.mean(axis=0)
    else:
        viewpoints = np.asarray(viewpoints, dtype=np.float64)
        if viewpoints.shape != points.shape:
            raise GraspingError(
                f"viewpoints must be one camera position per point {points.shape}, got {viewpoints.shape}"
            )
        outward = viewpoints - points
    flip = np.einsum("ij,ij->i", normals, outward) < 0
    return np.where(flip[:, None], -normals, normals)


def estimate_com(points: np.ndarray) -> np.ndarray:
    """(3,) [m] the centre of mass estimated from the cloud alone: the centroid of its points.

    On a registered cloud (spread evenly over the visible surface by farthest-point
    sampling) this is the centroid of the surface the cameras see, which for the thin-
    walled furniture and containers the cell lifts lies close to the com of the material:
    over the procedural families it was 5.5 % of the object's size off on average, against
    7.6 % for the solid convex hull of the cloud and its shadow on the table (which takes a
    stool or a bench for a solid block).
    """
    return check_object_cloud(points).mean(axis=0)


def contact_pairs(
    points: np.ndarray,
    normals: np.ndarray,
    seeds: np.ndarray,
    rng: np.random.Generator,
    friction: float = DEFAULT_FRICTION,
    clearance: float = CLEARANCE,
    tree: cKDTree | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Antipodal partners of the `seeds` (S,) point indices: (i, j) index arrays, one pair per seed at most.

    A partner j of seed i lies within the stroke, and the line i -> j is inside both
    friction cones: -n_i . l >= cos(atan mu) and n_j . l >= cos(atan mu). Among the
    qualifying partners one is drawn at random.
    """
    cos_limit = np.cos(np.arctan(friction))
    max_distance = gripper.MAX_OPENING - 2 * clearance
    tree = cKDTree(points) if tree is None else tree
    near = cKDTree(points[seeds]).sparse_distance_matrix(tree, max_distance, output_type="ndarray")
    k, j, distance = near["i"].astype(np.int64), near["j"].astype(np.int64), near["v"]
    i = seeds[k]
    line = (points[j] - points[i]) / np.maximum(distance, 1e-12)[:, None]
    ok = distance > MIN_CONTACT_DISTANCE
    ok &= np.einsum("pi,pi->p", line, -normals[i]) >= cos_limit
    ok &= np.einsum("pi,pi->p", line, normals[j]) >= cos_limit
    k, i, j = k[ok], i[ok], j[ok]
    shuffled = rng.permutation(len(k))
    _, first = np.unique(k[shuffled], return_index=True)  # a random qualifying partner per seed
    pick = np.sort(shuffled[first])
    return i[pick], j[pick]


@dataclass(frozen=True)
class FingerClearance:
    """[m] free space a finger needs beyond its own box: `outward` behind its back (away
    from the closing region) and `sideways` on both sides along y.

    What no camera saw is missing from a cloud: the strip of a wall in the shadow of a lid's
    lip or of a rim, the inside of a double wall. A finger that fits in such a gap between
    the contact and an observed surface behind it has, more often than not, something unseen
    in its way. Measured on the tuning objects (`cell eval` seeds 7 and 8, the cell's top 16
    pairs, 1,127 trials): fingers with an observed point within 2 cm behind their backs or
    5 mm beside them were 123 of the 250 that started inside the object, and 11 of the 750
    that lifted it.
    """

    outward: float = 0.0
    sideways: float = 0.0

    def grown(self, centres: np.ndarray, halves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gripper boxes (`gripper_boxes`: (G, 5, 3) centres and half extents) with
        the fingers' (the last two) grown by this clearance."""
        if self.outward == 0.0 and self.sideways == 0.0:
            return centres, halves
        centres, halves = centres.copy(), halves.copy()
        fingers = centres[:, FINGER_BOXES]
        fingers[..., 0] += np.sign(fingers[..., 0]) * self.outward / 2
        centres[:, FINGER_BOXES] = fingers
        halves[:, FINGER_BOXES, 0] += self.outward / 2
        halves[:, FINGER_BOXES, 1] += self.sideways
        return centres, halves


def points_in_gripper(
    points: np.ndarray,
    poses: np.ndarray,
    widths: np.ndarray,
    margin: float = BOX_MARGIN,
    tree: cKDTree | None = None,
    finger_clearance: FingerClearance = FingerClearance(),
) -> np.ndarray:
    """(G,) bool: which grippers (poses T_frame_grasp (G, 4, 4), widths (G,) [m]) hold a cloud point.

    A point is inside when it lies in one of the gripper's collision boxes grown by
    `margin` [m] on every side (negative: shrunk), the two fingers' boxes also by
    `finger_clearance` (away from the closing region and sideways, never towards the
    contacts). Each box is tested only against the points within its bounding sphere
    (found with a k-d tree of the cloud).
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    hit = np.zeros(len(poses), dtype=bool)
    if len(poses) == 0:
        return hit
    tree = cKDTree(points) if tree is None else tree
    centres, halves = finger_clearance.grown(*gripper_boxes(widths))  # (G, 5, 3) grasp frame
    halves = np.maximum(halves + margin, 0.0)
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    centres_world = np.einsum("gij,gbj->gbi", R, centres) + t[:, None]
    for box in range(centres.shape[1]):
        radius = float(np.linalg.norm(halves[:, box], axis=1).max())
        near = cKDTree(centres_world[:, box]).sparse_distance_matrix(tree, radius, output_type="ndarray")
        g, n = near["i"].astype(np.int64), near["j"].astype(np.int64)
        local = np.einsum("qi,qij->qj", points[n] - centres_world[g, box], R[g])  # box frame = grasp axes
        inside = np.all(np.abs(local) <= halves[g, box], axis=1)
        hit[g[inside]] = True
    return hit


def sample_cloud_antipodal(
    points: np.ndarray,
    n: int,
    rng: np.random.Generator,
    viewpoints: np.ndarray | None = None,
    table_z: float | None = 0.0,
    friction: float = DEFAULT_FRICTION,
    rotations: int = ROTATIONS,
    clearance: float = CLEARANCE,
    table_clearance: float = TABLE_CLEARANCE,
    box_margin: float = BOX_MARGIN,
    max_rounds: int = 6,
    normals: np.ndarray | None = None,
) -> AntipodalGrasps:
    """Up to `n` antipodal grasps on a cloud (N, 3) [m], free of its points and of the table (module doc).

    Samples in rounds until `n` grasps are found or `max_rounds` have passed; a seeded
    random subset when more were found; fewer (possibly none) for clouds with little
    graspable surface.

    Args:
        viewpoints: (N, 3) each point's camera position, to orient PCA normals (`estimate_normals`).
        table_z: [m] height of the table top under the object; None: no table.
        normals: (N, 3) outward normals when already known (e.g. from registration).
    """
    points = check_object_cloud(points)
    if n < 0 or rotations < 1 or not (np.isfinite(friction) and friction > 0):
        raise GraspingError(
            f"cloud sampler needs n >= 0, rotations >= 1 and friction > 0; got n={n}, rotations={rotations}, "
            f"friction={friction}"
        )
    if normals is None:
        normals = estimate_normals(points, viewpoints)
    else:
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != points.shape:
            raise GraspingError(f"normals must match the cloud's shape {points.shape}, got {normals.shape}")
        normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    tree = cKDTree(points)
    found: list[AntipodalGrasps] = []
    total = 0
    n_seeds = max(64, int(np.ceil(n / rotations)) * 2)
    for _ in range(max_rounds):
        if total >= n:
            break
        seeds = rng.choice(len(points), size=min(n_seeds, len(points)), replace=False)
        i, j = contact_pairs(points, normals, seeds, rng, friction, clearance, tree)
        batch = _grasps_around(points, normals, i, j, rng, rotations, clearance)
        if table_z is not None and len(batch):
            batch = batch.select(
                np.flatnonzero(lowest_box_z(batch.grasps.poses, batch.grasps.widths) >= table_z + table_clearance)
            )
        batch = batch.select(np.flatnonzero(~points_in_gripper(points, batch.grasps.poses, batch.grasps.widths,
                                                                box_margin, tree)))  # fmt: skip
        found.append(batch)
        total += len(batch)
        if len(batch) < n / 4:
            n_seeds = min(2 * n_seeds, MAX_SEEDS, len(points))
    grasps = AntipodalGrasps(
        GraspSet.concatenate([b.grasps for b in found]),
        np.concatenate([b.contacts for b in found]) if found else np.zeros((0, 2, 3)),
        np.concatenate([b.normals for b in found]) if found else np.zeros((0, 2, 3)),
    )
    if len(grasps) > n:
        grasps = grasps.select(np.sort(rng.choice(len(grasps), size=n, replace=False)))
    return grasps


def _grasps_around(
    points: np.ndarray,
    normals: np.ndarray,
    i: np.ndarray,
    j: np.ndarray,
    rng: np.random.Generator,
    rotations: int,
    clearance: float,
) -> AntipodalGrasps:
    """`rotations` grasps about each contact line i -> j (left pad at i), with their contacts and normals."""
    if len(i) == 0:
        return AntipodalGrasps(GraspSet.empty(), np.zeros((0, 2, 3)), np.zeros((0, 2, 3)))
    phase = rng.uniform(0.0, 2 * np.pi, len(i))
    angles = (phase[:, None] + 2 * np.pi * np.arange(rotations) / rotations).reshape(-1)
    left, right = np.repeat(points[i], rotations, 0), np.repeat(points[j], rotations, 0)
    poses = grasp_poses_from_contacts(left, right, angles)
    widths = np.minimum(np.linalg.norm(right - left, axis=1) + 2 * clearance, gripper.MAX_OPENING)
    contacts = np.stack([left, right], axis=1)
    contact_normals = np.stack([np.repeat(normals[i], rotations, 0), np.repeat(normals[j], rotations, 0)], axis=1)
    return AntipodalGrasps(GraspSet(poses, widths), contacts, contact_normals)
