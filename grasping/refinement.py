"""Snap predicted grasps onto the observed cloud before they go to the planner.

The network regresses grasp poses to a few centimetres, while the 2F-140's pads are
27 mm wide and a finger driven into the object stops the robot. So, as deployed
grasping stacks do, each predicted grasp seeds a small local search on the measured
cloud, near its pose:

1. candidates: the seed shifted across its approach axis (a grid in the grasp's x-y
   plane), turned about it by a few angles and its approach tilted a little;
2. per candidate, the points in the slab the pads sweep (pad width in y) are found; the
   candidate slides along its approach axis until the nearest of them sits
   `palm_clearance` in front of the finger base (deep in the pads, clear of the palm),
   re-centres between the fingers and opens to the points' extent plus a clearance; a
   candidate pointing down whose fingertips would then dip into the table backs off
   along its approach by up to `max_table_backoff` (a low rim is held by less pad);
3. a candidate is valid when that extent fits the stroke, enough points lie between the
   pads (the fingers would not close on nothing), no point is left inside a finger or
   the palm, and the fingertips stay above the table;
4. the valid candidate nearest the seed wins (shift plus a cost per radian turned); a
   grasp with none is dropped.

Pairs keep the network's ranking; a pair is dropped when either grasp is, or when the
two refined grasps collapse onto the same spot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasping.cloud import check_object_cloud
from grasping.grasp import BimanualGrasp, Grasp
from robots import robotiq_2f140 as gripper
from spatial import yaw_rotation


@dataclass(frozen=True)
class RefinementParams:
    """Search and tolerances, lengths in [m], angles in [rad]."""

    lateral_range: float = 0.06  # half side of the x-y search grid
    lateral_step: float = 0.03
    depth_range: float = 0.06  # how far back along the approach the snap may pull the gripper
    rotations: tuple[float, ...] = (0.0, -0.35, 0.35, np.pi / 2)  # about the approach axis
    tilts: tuple[float, ...] = (0.0, -0.5, 0.5)  # of the approach axis, about the grasp's y axis
    width_clearance: float = 0.012  # opening beyond the object's extent, per side
    palm_clearance: float = 0.010  # finger base to the object's nearest point
    min_points: int = 4  # cloud points between the pads needed to call it a grasp
    # The cloud is sparse (~1-2 cm between points), so the volumes that must be empty
    # are grown by this much: a surface can pass between samples.
    keep_out_margin: float = 0.012
    table_z: float | None = 0.0  # fingertips stay this high (world z); None: no table
    table_clearance: float = 0.008
    max_table_backoff: float = 0.025  # the pads still reach 30 mm over the object's nearest point
    min_pair_separation: float = 0.15  # refined grasp centres of a pair at least this far apart
    rotation_cost: float = 0.08  # [m/rad]: how much shift one radian of turn is worth


def _rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _candidate_frames(pose: np.ndarray, params: RefinementParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotations (C, 3, 3), origins (C, 3) and turn away from the seed (C,) [rad] of the candidates."""
    steps = np.arange(-params.lateral_range, params.lateral_range + 1e-9, params.lateral_step)
    gx, gy = np.meshgrid(steps, steps, indexing="ij")
    offsets = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)  # (G, 3) grasp frame
    R0, t0 = pose[:3, :3], pose[:3, 3]
    rotations = np.stack([R0 @ _rotation_y(b) @ yaw_rotation(a) for b in params.tilts for a in params.rotations])
    turns = np.array([abs(b) + abs(a) for b in params.tilts for a in params.rotations])
    origins = t0 + offsets @ R0.T  # (G, 3)
    R = np.repeat(rotations[None], len(origins), axis=0).reshape(-1, 3, 3)
    t = np.repeat(origins, len(rotations), axis=0)
    return R, t, np.tile(turns, len(origins))


def _table_backoff(t: np.ndarray, R: np.ndarray, dz: np.ndarray, params: RefinementParams) -> np.ndarray:
    """(C,) how far each candidate backs off along its approach so that its fingertips
    clear the table: only candidates pointing down, at most `max_table_backoff`."""
    tips_z = t[:, 2] + R[:, 2, 2] * (dz + gripper.FINGER_LENGTH)
    lowest = (
        tips_z
        - np.abs(R[:, 2, 0]) * (gripper.MAX_OPENING / 2 + gripper.FINGER_THICKNESS)
        - np.abs(R[:, 2, 1]) * (gripper.PAD_WIDTH / 2)
    )
    deficit = params.table_z + params.table_clearance - lowest
    down = -R[:, 2, 2]
    backoff = np.where((deficit > 0) & (down > 0.5), deficit / np.maximum(down, 1e-6), 0.0)
    return np.minimum(backoff, params.max_table_backoff)


def refine_grasp(grasp: Grasp, points: np.ndarray, params: RefinementParams = RefinementParams()) -> Grasp | None:
    """The valid candidate nearest `grasp` on the cloud `points` (N, 3), or None."""
    # Only points near the seed can end up in or around the gripper.
    radius = 1.5 * params.lateral_range + gripper.FINGER_LENGTH + gripper.BODY_SIZE[2] + 0.05
    points = points[np.linalg.norm(points - grasp.position, axis=1) < radius]
    if len(points) < params.min_points:
        return None
    R, t, turns = _candidate_frames(grasp.pose, params)
    p = np.einsum("nk,ckj->cnj", points, R) - np.einsum("ck,ckj->cj", t, R)[:, None]  # (C, N, 3)
    half_stroke = gripper.MAX_OPENING / 2
    in_slab = np.abs(p[..., 1]) < gripper.PAD_WIDTH / 2 + 0.004
    across = np.abs(p[..., 0]) < half_stroke  # could end up between the fingers
    # Depth: nearest slab point across the opening, then where the pads reach.
    # Points further behind than depth_range stay behind: they end up in the palm check.
    ahead = p[..., 2] > -params.depth_range
    near = np.where(in_slab & across & ahead, p[..., 2], np.inf).min(axis=1)  # (C,)
    near = np.where(np.isfinite(near), near, params.palm_clearance)  # no point: no shift
    dz = near - params.palm_clearance
    if params.table_z is not None:
        dz = dz - _table_backoff(t, R, dz, params)
    z = p[..., 2] - dz[:, None]
    between = in_slab & across & (z < gripper.FINGER_LENGTH)
    count = between.sum(axis=1)
    has_points = count > 0
    x_lo = np.where(has_points, np.where(between, p[..., 0], np.inf).min(axis=1), 0.0)
    x_hi = np.where(has_points, np.where(between, p[..., 0], -np.inf).max(axis=1), 0.0)
    width = x_hi - x_lo + 2 * params.width_clearance
    dx = (x_lo + x_hi) / 2
    ok = (count >= params.min_points) & (width <= gripper.MAX_OPENING)
    if not ok.any():
        return None
    # Nothing may sit where a finger or the palm will be once re-centred and opened.
    x = p[..., 0] - dx[:, None]
    half_w = width[:, None] / 2
    m = params.keep_out_margin
    in_pad_y = np.abs(p[..., 1]) < gripper.PAD_WIDTH / 2 + m
    in_finger = (
        in_pad_y
        & (z > -0.002)
        & (z < gripper.FINGER_LENGTH + m)
        & (np.abs(x) > half_w - 0.002)
        & (np.abs(x) < half_w + gripper.FINGER_THICKNESS + m)
    )
    palm_half_x = np.maximum(gripper.BODY_SIZE[0] / 2, half_w + gripper.FINGER_THICKNESS) + m
    in_palm = (
        (np.abs(x) < palm_half_x)
        & (np.abs(p[..., 1]) < gripper.BODY_SIZE[1] / 2 + m)
        & (z < 0.0)
        & (z > -gripper.BODY_SIZE[2] - 0.03)
    )
    ok &= ~np.any(in_finger | in_palm, axis=1)
    origins = t + np.einsum("cij,cj->ci", R, np.stack([dx, np.zeros_like(dx), dz], axis=1))
    if params.table_z is not None:
        tips = origins + gripper.FINGER_LENGTH * R[:, :, 2]
        lowest = (
            tips[:, 2]
            - np.abs(R[:, 2, 0]) * (width / 2 + gripper.FINGER_THICKNESS)
            - np.abs(R[:, 2, 1]) * (gripper.PAD_WIDTH / 2)
        )
        ok &= lowest > params.table_z + params.table_clearance
    if not ok.any():
        return None
    cost = np.linalg.norm(origins - grasp.position, axis=1) + params.rotation_cost * turns
    best = int(np.argmin(np.where(ok, cost, np.inf)))
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R[best], origins[best]
    return Grasp(pose, float(min(width[best], gripper.MAX_OPENING)))


def check_refinement_cloud(points: np.ndarray) -> np.ndarray:
    """The cloud as float64 (N, 3) (`grasping.cloud`'s rule), or `InvalidCloudError`."""
    return check_object_cloud(points)


def refine_pairs(
    pairs: list[BimanualGrasp],
    points: np.ndarray,
    params: RefinementParams = RefinementParams(),
    max_pairs: int | None = None,
) -> list[BimanualGrasp]:
    """Snap both grasps of every pair onto the cloud (N, 3); pairs keep their order.

    Args:
        pairs: ranked bimanual grasps, best first (world frame, like `points`).
        max_pairs: stop once this many pairs are refined (the planner rarely needs more).
    Raises:
        InvalidCloudError: the cloud is not a finite (N, 3) array with points.
    """
    points = check_refinement_cloud(points)
    out: list[BimanualGrasp] = []
    for pair in pairs:
        first = refine_grasp(pair.first, points, params)
        second = refine_grasp(pair.second, points, params) if first is not None else None
        if first is None or second is None:
            continue
        if np.linalg.norm(first.center - second.center) < params.min_pair_separation:
            continue
        out.append(BimanualGrasp(first, second, pair.quality))
        if max_pairs is not None and len(out) >= max_pairs:
            break
    return out
