"""Which grasps and pairs the cell can execute at all: one vectorised filter.

The search applies it to every pair before any IK, and every grasp source applies it to
its own output, with the same constants (`PlannerOptions`), so a pair the planner would
turn down at a glance never reaches it. Two levels:

- `grasp_checks(poses, widths, cell, cloud, options)`: N single grasps, per arm (the
  level a network calls on its single-grasp proposals before pairing them);
- `deployable_pairs(candidates, cell, cloud, options)`: M pairs, per assignment of the
  two grasps to the arms, with the gripper-gripper overlap of the pair.

The rules (constants in `PlannerOptions`; its docstring says exactly what is measured):
approach from below (`APPROACH_FROM_BELOW`), gripper below the table top at the grasp or
the pre-grasp (`BELOW_TABLE`), tool flange out of the shoulder's reach (`OUT_OF_REACH`),
too few cloud points between the pads (`CLOSES_ON_AIR`), the palm meeting the object's
voxels at the grasp or on the approach to it (`PALM_IN_OBJECT`), the two grippers
overlapping (`GRIPPERS_OVERLAP`). Where several fail, the first in that order is reported.
"""

from __future__ import annotations

import itertools
from collections.abc import Collection
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from grasping.candidates import GraspCandidates
from grasping.distinct_rows import distinct_rows
from grasping.gripper_collision import gripper_boxes, grippers_collide
from planning import ik
from planning.errors import PlanningError
from planning.inputs import cell_config_of
from planning.pick_lift_plan import ARMS
from planning.planner_options import PlannerOptions
from planning.rejection import PlanStage, Rejection, RejectionCode
from planning.voxels import voxelize
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.cell_config import CellConfig
from robots.cell_model import CellModel

GRASP_RULES: tuple[RejectionCode, ...] = (
    RejectionCode.APPROACH_FROM_BELOW,
    RejectionCode.BELOW_TABLE,
    RejectionCode.OUT_OF_REACH,
    RejectionCode.CLOSES_ON_AIR,
    RejectionCode.PALM_IN_OBJECT,
)
"""The per-grasp rules, in the order they are reported."""
PAIR_RULES: tuple[RejectionCode, ...] = GRASP_RULES + (RejectionCode.GRIPPERS_OVERLAP,)
"""Every rule; the pair rule last."""


class GraspChecks(NamedTuple):
    """The filter on N single grasps: what was measured, and the verdict per arm.

    approach_z: (N,) world z component of each approach axis.
    lowest_z: (N,) [m] lowest gripper box corner above the table top, over the grasp and
        the pre-grasp.
    reach: (N, 2) [m] tool flange to each arm's shoulder (left, right).
    points_between: (N,) cloud points in each closing region (-1: not counted).
    palm_hits: (N,) whether the palm meets the object's voxels (False: not checked).
    codes: (N, 2) int8 `RejectionCode` of the first failing rule per arm (`OK` = 0).
    """

    approach_z: np.ndarray
    lowest_z: np.ndarray
    reach: np.ndarray
    points_between: np.ndarray
    palm_hits: np.ndarray
    codes: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """(N, 2) bool: the grasp passes every rule for that arm."""
        return self.codes == RejectionCode.OK


class PairChecks(NamedTuple):
    """The filter on M pairs.

    ok: (M,) bool: some assignment of the pair passes every rule.
    assignment: (M,) int8 the assignment to try first: which grasp (0 or 1) the left arm
        takes; a passing one where there is one, else the natural one (each arm takes
        the grasp nearer its shoulder).
    codes: (M,) int8 `RejectionCode` of `assignment` (`OK` where `ok`).
    assignment_codes: (M, 2) int8 code of each assignment (column a: left takes grasp a).
    grasps: the `GraspChecks` of the 2M grasps (row 2 m + g is grasp g of pair m).
    """

    ok: np.ndarray
    assignment: np.ndarray
    codes: np.ndarray
    assignment_codes: np.ndarray
    grasps: GraspChecks


def shoulder_positions(cell: CellModel | CellConfig) -> np.ndarray:
    """(2, 3) [m] world positions of the arms' shoulder joints (base + the first DH offset), left then right."""
    config = cell_config_of(cell)
    shoulder_in_base = np.array([0.0, 0.0, ur5e.DH_D[0], 1.0])
    return np.stack([(config.arm(a).T_world_base @ shoulder_in_base)[:3] for a in ARMS])


FLIP_Z = np.diag([-1.0, -1.0, 1.0, 1.0])  # a half turn about the grasp's approach axis: the same 2F-140 grasp
# (grasps x points) per chunk of `points_between_fingers`: 1.5 MiB of float32 coordinates at most
REGION_CHUNK_POINTS = 1 << 17


def turns_and_pregrasps(poses: np.ndarray, pregrasp_offset: float) -> tuple[np.ndarray, np.ndarray]:
    """(turns, pre-grasps), each (N, 2, 4, 4), of grasps (N, 4, 4): each grasp as given and
    turned half a turn about its approach (the same 2F-140 grasp), and each of those backed
    off `pregrasp_offset` [m] along its approach: the poses the planner's IK must reach."""
    turns = np.stack([poses, poses @ FLIP_Z], axis=1)
    pres = turns.copy()
    pres[..., :3, 3] -= pregrasp_offset * turns[..., :3, 2]
    return turns, pres


def ik_reachable(
    poses: np.ndarray, cell: CellModel | CellConfig, options: PlannerOptions = PlannerOptions()
) -> np.ndarray:
    """(N, 2) bool: whether each arm (left, right) has an IK branch within its joint limits
    that reaches both grasp `poses` (N, 4, 4) T_world_grasp and its pre-grasp, for the grasp
    as given or turned half a turn about its approach: the search's first IK test
    (`planning.search`), for all grasps and both arms in one batch of closed-form solves
    (unverified: exact away from wrist singularities, which the planner re-solves).
    Collisions and the straight approach between the two are the planner's to check.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    n = len(poses)
    if n == 0:
        return np.zeros((0, 2), dtype=bool)
    turns, pres = turns_and_pregrasps(poses, options.pregrasp_offset)
    targets = np.stack([turns, pres], axis=2).reshape(-1, 4, 4)  # (N * 2 turns * 2 [grasp, pre])
    config = cell_config_of(cell)
    reachable = np.zeros((n, 2), dtype=bool)
    for a, name in enumerate(ARMS):
        T_base_world = np.linalg.inv(config.arm(name).T_world_base)
        valid = ik.solve_batch(T_base_world @ targets @ ik.T_GRASP_FLANGE, verify=False).valid.reshape(n, 2, 2, -1)
        reachable[:, a] = np.any(valid[:, :, 0] & valid[:, :, 1], axis=(1, 2))  # one branch for grasp and pre-grasp
    return reachable


def opening(widths: np.ndarray, options: PlannerOptions) -> np.ndarray:
    """Openings [m] held while approaching grasps of `widths` [m]: plus `open_margin`, within the stroke."""
    return np.minimum(np.asarray(widths, dtype=np.float64) + options.open_margin, gripper.MAX_OPENING)


def lowest_corner_z(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """(N,) world z [m] of the lowest corner of each gripper's collision boxes at (N, 4, 4), (N,)."""
    centres, halves = gripper_boxes(widths)  # (N, 5, 3) in each grasp frame
    up = poses[:, 2, :3]  # (N, 3) world z axis in the grasp frame
    z = np.einsum("nj,nbj->nb", up, centres) - np.einsum("nj,nbj->nb", np.abs(up), halves)
    return z.min(axis=1) + poses[:, 2, 3]


def _near_pairs(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (centre, point) pair within the centre's radius (a KD-tree query): (K,) index
    into `centres` (N, 3) and (K,) index into `points` (P, 3), grouped by centre."""
    near = cKDTree(points).query_ball_point(centres, radii)  # (N,) lists of point indices
    lengths = np.fromiter(map(len, near), dtype=np.int64, count=len(centres))
    point = np.fromiter(itertools.chain.from_iterable(near), dtype=np.int64, count=int(lengths.sum()))
    return np.repeat(np.arange(len(centres)), lengths), point


def points_between_fingers(poses: np.ndarray, widths: np.ndarray, cloud: np.ndarray, margin: float) -> np.ndarray:
    """(N,) how many cloud points (P, 3) lie in each grasp's closing region, grown by `margin` [m].

    The region is `robotiq_2f140.closing_region(width)`: the pads' extent in y and z,
    the opening in x. Every point is taken into every region's frame by one matrix
    product per chunk of grasps, in float32: a region's ball holds a good part of a big
    object's cloud, and gathering those points one region at a time (a KD-tree query)
    cost 40 ms for 200 grasps on a long board, against 9-15 ms so.
    """
    region = gripper.closing_region(gripper.MAX_OPENING)
    n = len(poses)
    half = np.empty((n, 3))
    half[:, 0] = np.clip(widths, gripper.MIN_OPENING, gripper.MAX_OPENING) / 2
    half[:, 1:] = region.half_extents[1:]
    half = (half + margin).astype(np.float32)
    R = poses[:, :3, :3].astype(np.float32)
    centres = (poses[:, :3, :3] @ region.T_grasp_box[:3, 3] + poses[:, :3, 3]).astype(np.float32)  # (N, 3) world
    points = np.asarray(cloud, dtype=np.float32)
    counts = np.zeros(n, dtype=np.int64)
    step = max(1, REGION_CHUNK_POINTS // max(len(points), 1))
    for start in range(0, n, step):
        chunk = slice(start, start + step)
        rotated = np.einsum("pj,gja->gpa", points, R[chunk], optimize=True)  # (G, P, 3)
        local = rotated - np.einsum("gj,gja->ga", centres[chunk], R[chunk])[:, None]  # in the regions' frames
        counts[chunk] = np.count_nonzero(np.all(np.abs(local) <= half[chunk, None], axis=2), axis=1)
    return counts


def palm_meets_voxels(
    poses: np.ndarray, widths: np.ndarray, voxels: np.ndarray, voxel_size: float, sweep: float
) -> np.ndarray:
    """(N,) whether each gripper's palm box, swept back along its approach axis by `sweep`
    [m] (the approach from the pre-grasp), overlaps one of the object's voxel boxes
    (centres (V, 3) [m, world], axis-aligned, side `voxel_size`), as the planner's
    collision world holds the object; the fingers and knuckles may touch it.

    Separating-axis test on the palm's three axes and the world's three (not the nine
    edge-edge axes: an overlap it reports may be a near miss, never the reverse). Only
    voxels within the two boxes' half diagonals (a KD-tree query) are tested, all grasps at once.
    """
    n = len(poses)
    if n == 0 or len(voxels) == 0:
        return np.zeros(n, dtype=bool)
    centres, halves = gripper_boxes(widths)
    half = halves[:, 0].copy()  # (N, 3) the palm, in its grasp frame
    half[:, 2] += sweep / 2.0
    local = centres[:, 0].copy()
    local[:, 2] -= sweep / 2.0
    R = poses[:, :3, :3]
    centre = np.einsum("nij,nj->ni", R, local) + poses[:, :3, 3]  # (N, 3) world
    voxel_half = voxel_size / 2.0
    radius = np.linalg.norm(half, axis=1) + voxel_half * np.sqrt(3.0)
    grasp, voxel = _near_pairs(voxels, centre, radius)
    d = voxels[voxel] - centre[grasp]  # (K, 3) world
    absR = np.abs(R[grasp])  # (K, 3, 3)
    on_palm_axes = np.abs(np.einsum("kj,kja->ka", d, R[grasp])) <= half[grasp] + voxel_half * absR.sum(axis=1)
    on_world_axes = np.abs(d) <= voxel_half + np.einsum("kja,ka->kj", absR, half[grasp])
    overlap = np.all(on_palm_axes, axis=1) & np.all(on_world_axes, axis=1)
    return np.bincount(grasp[overlap], minlength=n) > 0


def grasp_checks(
    poses: np.ndarray,
    widths: np.ndarray,
    cell: CellModel | CellConfig,
    cloud: np.ndarray | None,
    options: PlannerOptions = PlannerOptions(),
    rules: Collection[RejectionCode] = GRASP_RULES,
) -> GraspChecks:
    """The per-grasp rules on N grasps, for each arm.

    Args:
        poses: (N, 4, 4) T_world_grasp.
        widths: (N,) grasp openings [m].
        cell: the `CellModel` (or `CellConfig`): the shoulders.
        cloud: (P, 3) object cloud [m, world] for the finger and palm rules (None: rules off).
        options: the constants.
        rules: which of `GRASP_RULES` to apply (default all).
    Returns:
        `GraspChecks`; `.codes` (N, 2) int8, `.ok` (N, 2) bool.
    """
    poses = np.asarray(poses, dtype=np.float64)
    widths = np.asarray(widths, dtype=np.float64).reshape(-1)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or widths.shape != (len(poses),):
        raise PlanningError(f"grasp_checks needs poses (N, 4, 4) and widths (N,), got {poses.shape} and {widths.shape}")
    n = len(poses)
    approach = poses[:, :3, 2]
    pre = poses.copy()
    pre[:, :3, 3] -= options.pregrasp_offset * approach
    lowest = np.minimum(lowest_corner_z(poses, widths), lowest_corner_z(pre, opening(widths, options)))
    flange = poses[:, :3, 3] - gripper.FLANGE_TO_BASE * approach
    reach = np.linalg.norm(flange[:, None] - shoulder_positions(cell)[None], axis=2)  # (N, 2)
    count_points = RejectionCode.CLOSES_ON_AIR in rules and cloud is not None and options.min_points_between_fingers > 0
    points = np.full(n, -1, dtype=np.int64)
    if count_points and n:
        points = points_between_fingers(
            poses, widths, np.asarray(cloud, dtype=np.float64), options.finger_region_margin
        )
    check_palm = RejectionCode.PALM_IN_OBJECT in rules and cloud is not None
    palm = np.zeros(n, dtype=bool)
    if check_palm and n:
        voxels = voxelize(np.asarray(cloud, dtype=np.float64), options.voxel_size)
        palm = palm_meets_voxels(poses, widths, voxels, options.voxel_size, options.pregrasp_offset)
    failing = {
        RejectionCode.APPROACH_FROM_BELOW: np.repeat((approach[:, 2] > options.max_approach_z)[:, None], 2, axis=1),
        RejectionCode.BELOW_TABLE: np.repeat((lowest < options.table_clearance)[:, None], 2, axis=1),
        RejectionCode.OUT_OF_REACH: reach > options.shoulder_reach,
        RejectionCode.CLOSES_ON_AIR: np.repeat(
            (count_points & (points < options.min_points_between_fingers))[:, None], 2, axis=1
        ),
        RejectionCode.PALM_IN_OBJECT: np.repeat(palm[:, None], 2, axis=1),
    }
    codes = np.zeros((n, 2), dtype=np.int8)
    for code in reversed(GRASP_RULES):  # the first rule in the order wins
        if code in rules:
            codes[failing[code]] = code
    return GraspChecks(approach[:, 2].copy(), lowest, reach, points, palm, codes)


def deployable_pairs(
    candidates: GraspCandidates,
    cell: CellModel | CellConfig,
    cloud: np.ndarray | None,
    options: PlannerOptions = PlannerOptions(),
    rules: Collection[RejectionCode] = PAIR_RULES,
) -> PairChecks:
    """The rules on M pairs, for both assignments of their grasps to the arms.

    Args:
        candidates: M pairs, world frame.
        cell, cloud, options: as `grasp_checks`.
        rules: which of `PAIR_RULES` to apply (default all).
    Returns:
        `PairChecks`: `.ok` (M,), `.assignment` (M,), `.codes` (M,) and per assignment.
    """
    if not isinstance(candidates, GraspCandidates):
        raise PlanningError(f"deployable_pairs needs grasping.GraspCandidates, got {type(candidates).__name__}")
    M = len(candidates)
    g = _checks_of_distinct_grasps(candidates, cell, cloud, options, [r for r in rules if r in GRASP_RULES])
    codes = g.codes.reshape(M, 2, 2)  # (pair, grasp, arm)
    reach = g.reach.reshape(M, 2, 2)
    by_assignment = np.zeros((M, 2), dtype=np.int8)
    for a in (0, 1):  # left takes grasp a, right takes grasp 1 - a
        left, right = codes[:, a, 0], codes[:, 1 - a, 1]
        # the first rule in the order either arm fails (codes follow the order)
        by_assignment[:, a] = np.where((left == 0) | ((right != 0) & (right < left)), right, left)
    if RejectionCode.GRIPPERS_OVERLAP in rules:
        open_pairs = np.flatnonzero((by_assignment == RejectionCode.OK).any(axis=1))
        p, w = candidates.poses[open_pairs], candidates.widths[open_pairs]
        overlap = grippers_collide(p[:, 0], w[:, 0], p[:, 1], w[:, 1])
        hit = open_pairs[overlap]
        by_assignment[hit] = np.where(by_assignment[hit] == RejectionCode.OK, RejectionCode.GRIPPERS_OVERLAP,
                                      by_assignment[hit])  # fmt: skip
    # Natural assignment: each arm takes the grasp nearer its shoulder (in sum).
    natural = (reach[:, 1, 0] + reach[:, 0, 1] < reach[:, 0, 0] + reach[:, 1, 1]).astype(np.int8)
    rows = np.arange(M)
    natural_ok = by_assignment[rows, natural] == RejectionCode.OK
    other_ok = by_assignment[rows, 1 - natural] == RejectionCode.OK
    assignment = np.where(~natural_ok & other_ok, 1 - natural, natural).astype(np.int8)
    chosen = by_assignment[rows, assignment]
    return PairChecks(chosen == RejectionCode.OK, assignment, chosen, by_assignment, g)


def _checks_of_distinct_grasps(
    candidates: GraspCandidates, cell: CellModel | CellConfig, cloud: np.ndarray | None,
    options: PlannerOptions, rules: Collection[RejectionCode],
) -> GraspChecks:  # fmt: skip
    """`grasp_checks` of the 2M grasps of M pairs, each distinct grasp (pose and width)
    checked once: a ranking repeats its grasps in several pairs (a fifth of them distinct)."""
    poses, widths = candidates.poses.reshape(-1, 4, 4), candidates.widths.reshape(-1)
    first, again = distinct_rows(np.concatenate([poses.reshape(-1, 16), widths[:, None]], axis=1))
    checks = grasp_checks(poses[first], widths[first], cell, cloud, options, rules)
    return GraspChecks(*(field[again] for field in checks))


def select_deployable(
    candidates: GraspCandidates,
    cell: CellModel | CellConfig,
    cloud: np.ndarray | None,
    options: PlannerOptions = PlannerOptions(),
    rules: Collection[RejectionCode] = PAIR_RULES,
) -> GraspCandidates:
    """The rows of `candidates` some assignment of which passes `rules` (order and `origin` kept)."""
    if len(candidates) == 0:
        return candidates
    return candidates[deployable_pairs(candidates, cell, cloud, options, rules).ok]


def rejection(checks: PairChecks, pair: int, assignment: int, options: PlannerOptions) -> Rejection:
    """The `Rejection` of row `pair` with `assignment` (which must fail), with its measurements in the detail."""
    code = RejectionCode(int(checks.assignment_codes[pair, assignment]))
    if code == RejectionCode.GRIPPERS_OVERLAP:
        return Rejection(pair, assignment, PlanStage.DEPLOYABILITY, code, "the two grippers overlap at their grasps")
    g = checks.grasps
    arm = 0 if g.codes[2 * pair + assignment, 0] == code else 1
    side = assignment if arm == 0 else 1 - assignment
    k = 2 * pair + side
    who = f"{ARMS[arm]} arm's grasp {side}"
    o = options
    detail = {
        RejectionCode.APPROACH_FROM_BELOW: f"{who} approaches from below (approach z = {g.approach_z[k]:.2f} > {o.max_approach_z})",
        RejectionCode.BELOW_TABLE: f"{who}: the gripper reaches z = {g.lowest_z[k]:.3f} m, "
        f"under the table top + {o.table_clearance} m",
        RejectionCode.OUT_OF_REACH: f"{who}: the tool flange is {g.reach[k, arm]:.2f} m from the shoulder "
        f"(> {o.shoulder_reach} m)",
        RejectionCode.CLOSES_ON_AIR: f"{who} closes on air ({g.points_between[k]} cloud points between the pads, "
        f"fewer than {o.min_points_between_fingers})",
        RejectionCode.PALM_IN_OBJECT: f"{who}: the palm meets the object's {o.voxel_size} m voxels at the grasp "
        f"or on the {o.pregrasp_offset} m approach to it",
    }[code]
    return Rejection(pair, assignment, PlanStage.DEPLOYABILITY, code, detail)
