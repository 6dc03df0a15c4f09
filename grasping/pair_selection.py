"""Choosing ranked bimanual pairs among single-grasp proposals, vectorised.

The anchored network scores every proposal (graspability) and every pair of proposals
(predicted DA2 quality). A pair is admissible when its grasp centres are at least
`min_distance` apart (room for two wrists, as the Bimanual Pair Matcher requires), when
the two grippers do not overlap, and, if the caller says which arm can take which grasp
(`arm_ok`), when one arm can take each grasp. Admissible pairs are ranked by
quality x score_i x score_j (the pair is only as good as its two grasps) and taken best
first, each proposal in at most `max_pairs_per_grasp` pairs, so that the ranking is not
one good grasp paired with everything.

Where an outcome ranker orders the best pairs (`grasping.predictor`), those whose grasp
line passes far from the cloud's centroid go after the others (`balance_offsets`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from grasping.cloud_sampler import FingerClearance
from grasping.gripper_collision import grippers_collide
from grasping.pair_matcher import DEFAULT_MIN_DISTANCE
from robots import robotiq_2f140 as gripper

# [m] opened per side beyond a predicted width (the labels' own 5 mm besides): the cloud's
# noise and bias, and the far side of a wall, which the cameras do not see (the finger there
# started inside the object in a third of the crates' and totes' top grasps at 5 mm).
# Measured, `cell eval --objects 36 --seed 7|8` (tuning objects, not the test set): top-1%
# 58 / 58 % at 5 mm, 72 at 7.5, 76 / 68 at 10, 69 at 12.5, 59 at 15.
DEFAULT_WIDTH_MARGIN = 0.01
# [m] behind a finger's back and beside it (`FingerClearance`: why, and what was measured).
# On the tuning objects (the cell's top-1%, seeds 7 and 8): 68.1 % without, 70.0 % with
# 2 cm / 5 mm (1.5 cm / 5 mm 70.0, 2 cm / 0 70.3, 3 cm / 1 cm 70.6).
DEFAULT_FINGER_CLEARANCE = FingerClearance(outward=0.02, sideways=0.005)
# [m] from the cloud's centroid to a pair's grasp line, beyond which the object hangs off
# the line (`PairSelection.max_balance_offset`: why, and what was measured).
DEFAULT_MAX_BALANCE_OFFSET = 0.08


@dataclass(frozen=True)
class PairSelection:
    """How pairs are chosen (module docstring).

    max_grasps: proposals considered, best scores first (pairs grow as its square).
    min_score: proposals with a lower graspability probability are not considered.
    max_pairs_per_grasp: how many ranked pairs one proposal may take part in.
    min_distance: [m] between the two grasp centres.
    cloud_margin: [m] a proposal whose gripper boxes, grown by this, hold an observed point
        at its predicted width is not considered: it would start inside the object (the
        commonest failure of raw proposals in physics: on 12 test objects, dropping them
        raised the top-16 pairs' success from 50 % to 62 %). None: no such check.
    finger_clearance: with the cloud check, the free space each finger needs behind its
        back and beside it (`grasping.cloud_sampler.FingerClearance`, which says why and
        what was measured).
    turns, turn_below_pairs: when the proposals as predicted give fewer than
        `turn_below_pairs` admissible pairs, those that fail the cloud check or the
        caller's arm filter are tried turned about their closing axis in steps of a full
        turn / `turns` (1: never): a barrel's rim grasp from above that no arm reaches
        is reachable tilted toward the side. Measured on tuning objects with the cell's
        filter (`cell eval --methods bigraspformer_cell --objects 36 --seed 7|8`, top-1%,
        mean of the two) and their dry runs (seeds 0-2, of 54 lifted, with the planner's
        lower lifts; 46 with neither), with 8 turns: below 1 pair 65.0 % / 48, below 16
        67.8 %, below 64 68.3 % / 48, always 69.2 % / 46 (turned grasps ranked first that
        then fail planning). Finer turns find a smaller tilt an arm can take, nearer the
        grasp the network proposed (the nearest turn that passes is kept): top-1 % on 216
        objects (seeds 7, 8, 40-43) and on 144 others (seeds 44-47), 8 turns 79.6 / 78.8 %,
        16 turns 80.7 / 81.5 %, 32 turns 81.1 / 81.8 %; on a barrel that turns, the grasp
        source takes 182 ms with 16 and 243 ms with 32, against 125 ms with 8. With 16
        turns, on those 360 objects: below 64 pairs 81.1 %, below 512 81.8 %, below 512
        with `MAX_TURNED` 128 (not 64) 82.1 %, tuning and held-out dry runs 50 / 54 each in
        all three (the cell asks for every pair: below 512 is "unless pairs abound").
    copy_below_pairs: when, after the turns, fewer admissible pairs remain than this, every
        turn of each chosen usable proposal that passes the same checks is added as a grasp
        of its own (a copy: the proposal's contacts, score and pair features, another
        approach), and pairs of copies are ranked with the rest. The per-grasp cap counts a
        copy as its proposal, and all the pairs are kept. Where few pairs pass (closed
        cabinets, barrels, suitcases), the outcome ranker and the planner then have more
        than one arm pose to try for the same contacts. Measured with the eleventh
        session's outcome ranker (`grasping/checkpoints/TRAINING.md`): on the 360 objects
        above, 82.7 % without copies, 84.3 % with them below 64 pairs; the tuning and
        held-out dry runs 50 / 54 and 50 / 54 without, 51 / 54 and 50 / 54 with them
        (without keeping every pair, 52 / 54 and 49 / 54: a cabinet's 8 pairs left after
        the cap had no IK). 0: never.
    max_balance_offset: [m] among the pairs the outcome ranker orders, those whose grasp
        line passes farther than this from the cloud's centroid (`balance_offsets`) go
        after the others, each group in the ranker's order: the object hangs off the line
        between the two grasps and turns in them. On the imported open crate, the cell's
        top 60 pairs that slipped had the centroid 126 mm off their line (median), those
        that lifted 31 mm. With 8 cm (`grasping/checkpoints/TRAINING.md`, eighteenth
        session): the cell's top-1 % on the 360 validation objects 84.6 -> 84.8 (slipped
        64 -> 58 of 1,800 trials), on the imported meshes 54 -> 56 (the crate 60 -> 80),
        on the test set unchanged. None: the ranker's order alone.
    """

    max_grasps: int = 128
    min_score: float = 0.05
    max_pairs_per_grasp: int = 8
    min_distance: float = DEFAULT_MIN_DISTANCE
    cloud_margin: float | None = 0.0
    finger_clearance: FingerClearance = DEFAULT_FINGER_CLEARANCE
    turns: int = 16
    turn_below_pairs: int = 512
    copy_below_pairs: int = 64
    max_balance_offset: float | None = DEFAULT_MAX_BALANCE_OFFSET


class ChosenPairs(NamedTuple):
    """Rows i, j (M,) into the proposals, best first, and their ranking score (M,)."""

    i: np.ndarray
    j: np.ndarray
    score: np.ndarray


def candidate_grasps(score: np.ndarray, usable: np.ndarray, selection: PairSelection) -> np.ndarray:
    """Indices of the proposals worth pairing: usable, above `min_score`, the best
    `max_grasps` by score, in descending score order."""
    index = np.flatnonzero(usable & (score >= selection.min_score))
    index = index[np.argsort(-score[index], kind="stable")]
    return index[: selection.max_grasps]


def admissible_pairs(
    poses: np.ndarray, widths: np.ndarray, centres: np.ndarray, i: np.ndarray, j: np.ndarray,
    arm_ok: np.ndarray | None, min_distance: float,
) -> np.ndarray:  # fmt: skip
    """(P,) bool for pairs (i, j) of grasps (poses (K, 4, 4), widths (K,), centres (K, 3))."""
    ok = np.linalg.norm(centres[i] - centres[j], axis=1) >= min_distance
    if arm_ok is not None:  # (K, 2): grasp k can be taken by arm 0 / arm 1
        ok &= (arm_ok[i, 0] & arm_ok[j, 1]) | (arm_ok[i, 1] & arm_ok[j, 0])
    near = np.flatnonzero(ok)
    if len(near):
        ok[near] = ~grippers_collide(poses[i[near]], widths[i[near]], poses[j[near]], widths[j[near]])
    return ok


def rank_pairs(
    i: np.ndarray, j: np.ndarray, score: np.ndarray, n_pairs: int, max_per_grasp: int, fill: bool = True
) -> np.ndarray:
    """Positions into (i, j, score) of up to `n_pairs` pairs, best score first, keeping a
    pair only while each of its grasps has appeared in fewer than `max_per_grasp` better
    pairs (counting every better pair, kept or not: a vectorised stand-in for the greedy
    count, slightly stricter). The cap spreads the best ranks over many grasps; when it
    leaves fewer than `n_pairs` and `fill`, the pairs it held back follow, best score
    first, so the caller still gets the ranks it asked for."""
    order = np.argsort(-score, kind="stable")
    if max_per_grasp <= 0 or len(order) == 0:
        return order[:n_pairs]
    P = len(order)
    grasp = np.concatenate([i[order], j[order]])
    rank = np.concatenate([np.arange(P), np.arange(P)])
    by_grasp = np.lexsort((rank, grasp))
    sorted_grasp = grasp[by_grasp]
    first = np.searchsorted(sorted_grasp, sorted_grasp, side="left")
    seen = np.empty(2 * P, np.int64)
    seen[by_grasp] = np.arange(2 * P) - first  # better pairs this grasp is in
    keep = (seen[:P] < max_per_grasp) & (seen[P:] < max_per_grasp)
    if not fill:
        return order[keep][:n_pairs]
    return np.concatenate([order[keep], order[~keep]])[:n_pairs]


def balance_offsets(poses: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """(M,) [m] how far from `centre` (3,) the line through each pair's two pad centres
    passes, in the horizontal plane (z is up): poses (M, 2, 4, 4). Both pads at one spot:
    the distance to it."""
    pads = poses[:, :, :3, 3] + gripper.GRASP_DEPTH * poses[:, :, :3, 2]  # (M, 2, 3)
    first, along = pads[:, 0, :2], pads[:, 1, :2] - pads[:, 0, :2]
    offset = np.asarray(centre, dtype=np.float64)[:2] - first
    length = np.linalg.norm(along, axis=1)
    across = np.abs(along[:, 0] * offset[:, 1] - along[:, 1] * offset[:, 0]) / np.maximum(length, 1e-9)
    return np.where(length > 1e-9, across, np.linalg.norm(offset, axis=1))
