"""A retry after a grasp closed on nothing leaves that pair and its near duplicates out."""

from __future__ import annotations

from collections.abc import Sequence

from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp


def exclude_near(candidates: GraspCandidates, failed: Sequence[BimanualGrasp], distance: float) -> GraspCandidates:
    """`candidates` without those within `distance` [m] (control points) of a `failed` pair."""
    if not failed or len(candidates) == 0:
        return candidates
    return candidates[candidates.pair_distance(GraspCandidates.from_pairs(list(failed))).min(axis=1) > distance]
