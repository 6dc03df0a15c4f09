"""One method's trials on one object scored as the paper does: success per bucket, diversity, reasons."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from cell.errors import EvaluationError
from cell.evaluation.ranks import TOP_DIVERSITY, bucket_size, success_rates
from grasping.candidates import GraspCandidates
from sim_cell.diversity import diversity
from sim_cell.grasp_trial import TrialResult

MISSING_RANK = "missing_rank"
"""The reason counted for a rank the method did not fill (it proposed fewer pairs than asked)."""


class Score(NamedTuple):
    """Success [%] of the top 1/30/50 %, diversity [%] of the top 30/50 %, failure reasons, cube hits."""

    top1: float
    top30: float
    top50: float
    diversity30: float
    diversity50: float
    reasons: dict[str, int]
    cube_hits: int
    cube_drops: int


def score(
    candidates: GraspCandidates,
    n_requested: int,
    ranks: np.ndarray,
    results: Sequence[TrialResult],
    surface_world: np.ndarray,
) -> Score:
    """Score the trials of one method on one object.

    Args:
        candidates: the method's ranked pairs (world frame), at most `n_requested`.
        n_requested: the ranks every method was asked for; buckets are cut from it.
        ranks: (T,) the sampled ranks, sorted; those >= len(candidates) were not tried.
        results: the trials of the ranks < len(candidates), in order.
        surface_world: (S, 3) [m] object surface points for diversity, world frame.
    """
    ranks = np.asarray(ranks, dtype=np.int64)
    filled = ranks < len(candidates)
    if int(filled.sum()) != len(results):
        raise EvaluationError(f"{int(filled.sum())} filled ranks but {len(results)} trial results")
    success = np.zeros(len(ranks), dtype=bool)
    success[filled] = [r.success for r in results]
    top1, top30, top50 = success_rates(n_requested, ranks, success)
    divs = []
    for fraction in TOP_DIVERSITY:
        good = ranks[success & (ranks < bucket_size(n_requested, fraction))]
        divs.append(diversity(surface_world, candidates[good]))
    reasons: dict[str, int] = {}
    for r in results:
        reasons[r.reason] = reasons.get(r.reason, 0) + 1
    missing = int((~filled).sum())
    if missing:
        reasons[MISSING_RANK] = missing
    hits = sum(1 for r in results if r.cube_hit)
    drops = sum(1 for r in results if r.cube_hit is not None)
    return Score(top1, top30, top50, divs[0], divs[1], reasons, hits, drops)
