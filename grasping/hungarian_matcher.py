"""Bipartite matching of predicted grasps to ground truth (DETR's Hungarian matcher).

Costs are geometric only, as the paper prescribes:

- single grasps: the symmetry-aware control-point distance [m] (`L_single`);
- bimanual grasps: the sum of the two grasps' control-point distances, taking the
  better of the two orders of the ground-truth pair (a pair (a, b) is the pair (b, a)),
  with the quality left out.

The assignment minimises the summed cost (scipy's `linear_sum_assignment`); with more
predictions than targets every target gets one prediction, with fewer every prediction
gets one target.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from grasping.model.grasp_geometry import pairwise_control_point_distance

Match = tuple[torch.Tensor, torch.Tensor]
"""(prediction indices (L,), target indices (L,)) long tensors, sorted by prediction."""


def single_cost(pred_cp: torch.Tensor, target_cp: torch.Tensor) -> torch.Tensor:
    """Cost of assigning each prediction to each target.

    Args:
        pred_cp: (K, 5, 3) predicted control points [m].
        target_cp: (G, 5, 3).
    Returns:
        (K, G) symmetry-aware control-point distances [m].
    """
    return pairwise_control_point_distance(pred_cp, target_cp)


def pair_cost_and_order(pred_cp: torch.Tensor, target_cp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Cost of assigning each predicted pair to each target pair, and the better order.

    Args:
        pred_cp: (M, 2, 5, 3) predicted pairs [m].
        target_cp: (P, 2, 5, 3) target pairs.
    Returns:
        cost (M, P) [m] = min over the two orders of d(p1, t_a) + d(p2, t_b), and
        swapped (M, P) bool, True where (p1, p2) matches (t2, t1) better.
    """
    d11 = pairwise_control_point_distance(pred_cp[:, 0], target_cp[:, 0])
    d22 = pairwise_control_point_distance(pred_cp[:, 1], target_cp[:, 1])
    d12 = pairwise_control_point_distance(pred_cp[:, 0], target_cp[:, 1])
    d21 = pairwise_control_point_distance(pred_cp[:, 1], target_cp[:, 0])
    straight, crossed = d11 + d22, d12 + d21
    return torch.minimum(straight, crossed), crossed < straight


def optimal_assignment(cost: torch.Tensor) -> Match:
    if cost.numel() == 0:
        empty = torch.zeros(0, dtype=torch.long)
        return empty, empty
    rows, cols = linear_sum_assignment(cost.detach().cpu().numpy().astype(np.float64))
    return torch.as_tensor(rows, dtype=torch.long), torch.as_tensor(cols, dtype=torch.long)


class HungarianMatcher:
    """Optimal one-to-one assignment between predictions and targets, per sample.

    `match_singles(pred_cp (B, K, 5, 3), targets: list of (G_b, 5, 3)) -> list[Match]`
    `match_pairs(pred_cp (B, M, 2, 5, 3), targets: list of (P_b, 2, 5, 3)) -> list[Match]`

    Each `Match` is (prediction indices, target indices), both (min(K, G_b),) long; an
    empty target set gives empty indices. Matching runs without gradients.
    """

    @torch.no_grad()
    def match_singles(self, pred_cp: torch.Tensor, targets: list[torch.Tensor]) -> list[Match]:
        return [optimal_assignment(single_cost(pred_cp[b], t)) for b, t in enumerate(targets)]

    @torch.no_grad()
    def match_pairs(self, pred_cp: torch.Tensor, targets: list[torch.Tensor]) -> list[Match]:
        return [optimal_assignment(pair_cost_and_order(pred_cp[b], t)[0]) for b, t in enumerate(targets)]
