"""Collision checks of 2F-140 grippers against an object mesh and against each other.

The gripper is its collision boxes (`robots.robotiq_2f140.collision_boxes(width)`: palm,
two knuckles, two fingers, in the grasp frame). Against the object:

- FCL (box vs the mesh's triangle BVH) finds every box whose volume meets the surface;
- a box lying wholly inside a solid object meets no triangle, so the box centres are also
  tested for being inside the (watertight) mesh with Open3D's ray-parity occupancy;
- and a mesh lying wholly inside a box is caught by testing one mesh vertex against it.

Together these are exact for a closed mesh. Gripper against gripper is box against box:
a separating-axis test vectorised over many pairs (`grippers_collide`), FCL for a check of
one pair (`grippers_collide_fcl`).
"""

from __future__ import annotations

import fcl
import numpy as np
import open3d as o3d
import trimesh

from grasping.errors import InvalidGraspError, MeshError
from robots import robotiq_2f140 as gripper

N_BOXES = 5


def check_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Raise `MeshError` unless `mesh` is a non-empty, finite, watertight triangle mesh."""
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshError(f"expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        raise MeshError(f"mesh is empty ({len(mesh.vertices)} vertices, {len(mesh.faces)} faces)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError("mesh vertices contain NaN or infinite values")
    if not mesh.is_watertight:
        raise MeshError("mesh is not watertight; grasp analysis needs a closed surface (repair or fill holes first)")
    if mesh.volume <= 1e-9:
        raise MeshError(f"mesh encloses no volume ({mesh.volume:.3g} m^3): degenerate or inside out")
    return mesh


def gripper_boxes(widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Collision boxes of grippers at openings `widths` (N,) [m], in each grasp frame.

    Returns:
        centres (N, 5, 3) [m] and half extents (N, 5, 3) [m]; every box is axis-aligned in
        its grasp frame (order: body, left knuckle, right knuckle, left finger, right finger).
    """
    widths = np.clip(np.asarray(widths, dtype=np.float64).reshape(-1), gripper.MIN_OPENING, gripper.MAX_OPENING)
    grid, grid_centres, grid_halves = _box_table()
    # The box geometry is piecewise linear in the width with its kinks on whole
    # millimetres, so interpolating the 1 mm table is exact (tested against the model).
    position = np.interp(widths, grid, np.arange(len(grid), dtype=np.float64))
    lo = np.minimum(position.astype(np.int64), len(grid) - 2)
    frac = (position - lo)[:, None, None]
    centres = grid_centres[lo] * (1 - frac) + grid_centres[lo + 1] * frac
    halves = grid_halves[lo] * (1 - frac) + grid_halves[lo + 1] * frac
    return centres, halves


_BOX_TABLE: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _box_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    global _BOX_TABLE
    if _BOX_TABLE is None:
        n = int(round((gripper.MAX_OPENING - gripper.MIN_OPENING) / 0.001)) + 1
        grid = np.linspace(gripper.MIN_OPENING, gripper.MAX_OPENING, n)
        boxes = [gripper.collision_boxes(float(w)) for w in grid]
        centres = np.array([[b.T_grasp_box[:3, 3] for b in bs] for bs in boxes])
        halves = np.array([[b.half_extents for b in bs] for bs in boxes])
        _BOX_TABLE = (grid, centres, halves)
    return _BOX_TABLE


def lowest_box_z(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """(N,) [m] the lowest z any collision box of each gripper reaches (poses T_frame_grasp (N, 4, 4)).

    Against a horizontal plane (the table top) a gripper is free when this is above it.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    centres, halves = gripper_boxes(widths)  # grasp frame, (N, 5, 3)
    up = poses[:, 2, :3]  # the frame's z axis in grasp coordinates, (N, 3)
    z = np.einsum("nj,nbj->nb", up, centres) + poses[:, None, 2, 3]
    reach = np.einsum("nj,nbj->nb", np.abs(up), halves)
    return (z - reach).min(axis=1)


def _box_world(poses: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    centres, halves = gripper_boxes(widths)  # (N, 5, 3)
    world = np.einsum("nij,nbj->nbi", poses[:, :3, :3], centres) + poses[:, None, :3, 3]
    return world, halves


class ObjectCollisionModel:
    """One object's collision model: FCL BVH + Open3D raycasting scene of its mesh.

    All inputs and outputs are in the mesh's frame (the object frame).
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        self.mesh = check_mesh(mesh)
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        bvh = fcl.BVHModel()
        bvh.beginModel(len(vertices), len(faces))
        bvh.addSubModel(vertices, faces)
        bvh.endModel()
        self._fcl_object = fcl.CollisionObject(bvh, fcl.Transform())
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32))
        )
        self._face_normals = np.asarray(mesh.face_normals, dtype=np.float64)
        self._box_cache: dict[tuple[float, float, float], fcl.Box] = {}

    # ---- ray and point queries -------------------------------------------------------

    def cast_rays(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First surface hit of rays (N, 3) origins along unit (N, 3) directions.

        Returns:
            t_hit (N,) [m] (inf where nothing is hit) and the outward face normals (N, 3)
            at the hits (zero where nothing is hit).
        """
        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        result = self._scene.cast_rays(o3d.core.Tensor(rays))
        t_hit = result["t_hit"].numpy().astype(np.float64)
        ids = result["primitive_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t_hit)
        normals = np.zeros((len(rays), 3))
        normals[hit] = self._face_normals[ids[hit]]
        return t_hit, normals

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which points (N, 3) [m] lie inside the mesh."""
        if len(points) == 0:
            return np.zeros(0, bool)
        occupancy = self._scene.compute_occupancy(o3d.core.Tensor(np.asarray(points, np.float32)))
        return occupancy.numpy().astype(bool)

    # ---- gripper against object ------------------------------------------------------

    def _fcl_box(self, half: np.ndarray) -> fcl.Box:
        key = tuple(np.round(2 * half, 6))
        if key not in self._box_cache:
            self._box_cache[key] = fcl.Box(*key)
        return self._box_cache[key]

    def gripper_collides(self, poses: np.ndarray, widths: np.ndarray, boxes: slice = slice(None)) -> np.ndarray:
        """(N,) bool: which grippers at T_object_grasp (N, 4, 4), widths (N,) [m] touch the object.

        Args:
            boxes: which of the 5 boxes to test (default all; `slice(3, 5)` = fingers only).
        """
        poses = np.asarray(poses, dtype=np.float64)
        widths = np.asarray(widths, dtype=np.float64).reshape(-1)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(widths) != len(poses):
            raise InvalidGraspError(f"expected poses (N, 4, 4) and widths (N,), got {poses.shape} and {widths.shape}")
        if len(poses) == 0:
            return np.zeros(0, bool)
        centres, halves = _box_world(poses, widths)
        centres, halves = centres[:, boxes], halves[:, boxes]
        n, b = centres.shape[:2]
        inside = self.contains(centres.reshape(-1, 3)).reshape(n, b).any(axis=1)
        # A mesh wholly inside one box: test one of its vertices against every box.
        vertex = self.mesh.vertices[0]
        local = np.einsum("nji,nbj->nbi", poses[:, :3, :3], vertex - centres)
        engulfed = np.all(np.abs(local) <= halves, axis=2).any(axis=1)
        collides = inside | engulfed
        request = fcl.CollisionRequest()
        for i in np.flatnonzero(~collides):
            R = poses[i, :3, :3]
            for k in range(b):
                box = fcl.CollisionObject(self._fcl_box(halves[i, k]), fcl.Transform(R, centres[i, k]))
                if fcl.collide(self._fcl_object, box, request, fcl.CollisionResult()) > 0:
                    collides[i] = True
                    break
        return collides


# ---- gripper against gripper ---------------------------------------------------------


def grippers_collide(
    poses_a: np.ndarray, widths_a: np.ndarray, poses_b: np.ndarray, widths_b: np.ndarray, margin: float = 0.0
) -> np.ndarray:
    """(P,) bool: whether gripper a[p] and gripper b[p] overlap (separating-axis test).

    First each gripper's bounding box (all its boxes, in its grasp frame) against the
    other's; for the pairs those do not separate, every box of one gripper against every
    box of the other (5 x 5), over the 15 candidate axes of each box pair. The boxes of
    one gripper share its rotation, so the relative rotation is computed once per pair.

    Args:
        poses_a, poses_b: (P, 4, 4) T_frame_grasp, in one common frame.
        widths_a, widths_b: (P,) openings [m].
        margin: [m] added to every half extent (a clearance to keep).
    """
    poses_a = np.asarray(poses_a, np.float64)
    poses_b = np.asarray(poses_b, np.float64)
    widths_a = np.asarray(widths_a, np.float64).reshape(-1)
    widths_b = np.asarray(widths_b, np.float64).reshape(-1)
    if len(poses_a) == 0:
        return np.zeros(0, bool)
    ca, ha = gripper_boxes(widths_a)  # (P, 5, 3) grasp frame
    cb, hb = gripper_boxes(widths_b)
    ha, hb = ha + margin, hb + margin
    hull = _overlap(poses_a, *_bounding_box(ca, ha), poses_b, *_bounding_box(cb, hb))[:, 0, 0]
    collide = np.zeros(len(poses_a), bool)
    near = np.flatnonzero(hull)
    if len(near):
        boxes = _overlap(poses_a[near], ca[near], ha[near], poses_b[near], cb[near], hb[near])
        collide[near] = boxes.any(axis=(1, 2))
    return collide


def _bounding_box(centres: np.ndarray, halves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One axis-aligned box (N, 1, 3) around the boxes (N, B, 3) of each gripper."""
    lo = (centres - halves).min(axis=1, keepdims=True)
    hi = (centres + halves).max(axis=1, keepdims=True)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def _overlap(
    poses_a: np.ndarray, ca: np.ndarray, ha: np.ndarray, poses_b: np.ndarray, cb: np.ndarray, hb: np.ndarray
) -> np.ndarray:
    """(P, Na, Nb) bool: box k of a[p] overlaps box l of b[p] (boxes in their grasp frames)."""
    Ra = poses_a[:, :3, :3]
    Rb = poses_b[:, :3, :3]
    R = np.swapaxes(Ra, 1, 2) @ Rb  # (P, 3, 3): b's axes in a's frame
    absR = np.abs(R) + 1e-9
    # box centres in a's frame
    ca_a = ca
    cb_a = (cb @ np.swapaxes(R, 1, 2)) + ((poses_b[:, :3, 3] - poses_a[:, :3, 3])[:, None, :] @ Ra)
    n_a, n_b = ca.shape[1], cb.shape[1]
    t = cb_a[:, None, :, :] - ca_a[:, :, None, :]  # (P, Na, Nb, 3)
    A = ha[:, :, None, :]  # (P, Na, 1, 3)
    B = hb[:, None, :, :]  # (P, 1, Nb, 3)
    # a's axes: b's half extents projected on them
    rb = (hb @ np.swapaxes(absR, 1, 2))[:, None, :, :]
    separated = np.any(np.abs(t) > A + rb, axis=-1)
    # b's axes
    ra = (ha @ absR)[:, :, None, :]
    tb = (t.reshape(len(R), n_a * n_b, 3) @ R).reshape(t.shape)
    separated |= np.any(np.abs(tb) > ra + B, axis=-1)
    # cross axes a_i x b_j, only for the box pairs the face axes did not separate
    p_idx, a_idx, b_idx = np.nonzero(~separated)
    tt = t[p_idx, a_idx, b_idx]  # (Q, 3)
    Rq, absRq = R[p_idx], absR[p_idx]  # (Q, 3, 3)
    Aq, Bq = ha[p_idx, a_idx], hb[p_idx, b_idx]  # (Q, 3)
    cross_separated = np.zeros(len(p_idx), bool)
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            lhs = np.abs(tt[:, i2] * Rq[:, i1, j] - tt[:, i1] * Rq[:, i2, j])
            rhs = (
                Aq[:, i1] * absRq[:, i2, j]
                + Aq[:, i2] * absRq[:, i1, j]
                + Bq[:, j1] * absRq[:, i, j2]
                + Bq[:, j2] * absRq[:, i, j1]
            )
            cross_separated |= lhs > rhs
    separated[p_idx, a_idx, b_idx] = cross_separated
    return ~separated


def grippers_collide_fcl(pose_a: np.ndarray, width_a: float, pose_b: np.ndarray, width_b: float) -> bool:
    """Exact check of one gripper pair with FCL (poses T_frame_grasp, widths [m])."""

    def objects(pose: np.ndarray, width: float) -> list[fcl.CollisionObject]:
        out = []
        for box in gripper.collision_boxes(width):
            T = pose @ box.T_grasp_box
            out.append(fcl.CollisionObject(fcl.Box(*(2 * box.half_extents)), fcl.Transform(T[:3, :3], T[:3, 3])))
        return out

    request = fcl.CollisionRequest()
    for oa in objects(np.asarray(pose_a, float), width_a):
        for ob in objects(np.asarray(pose_b, float), width_b):
            if fcl.collide(oa, ob, request, fcl.CollisionResult()) > 0:
                return True
    return False
