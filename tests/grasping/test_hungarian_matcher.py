"""The Hungarian matcher gives the optimal assignment (checked by brute force)."""

from __future__ import annotations

import itertools

import numpy as np
import torch

from grasping.grasp import poses_to_control_points
from grasping.hungarian_matcher import HungarianMatcher, optimal_assignment, pair_cost_and_order, single_cost
from robots import robotiq_2f140 as gripper


def _random_cp(n: int, rng: np.random.Generator) -> torch.Tensor:
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q *= np.sign(np.linalg.det(q))[:, None, None]
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = q
    T[:, :3, 3] = rng.uniform(-0.5, 0.5, (n, 3))
    return torch.as_tensor(poses_to_control_points(T, rng.uniform(0.02, 0.14, n)))


def _brute_force(cost: np.ndarray) -> float:
    """Minimum total cost over all injective assignments of the smaller side."""
    n_rows, n_cols = cost.shape
    if n_rows >= n_cols:
        return min(
            sum(cost[r, c] for c, r in enumerate(rows)) for rows in itertools.permutations(range(n_rows), n_cols)
        )
    return min(sum(cost[r, c] for r, c in enumerate(cols)) for cols in itertools.permutations(range(n_cols), n_rows))


def test_hand_made_case_is_solved_optimally():
    # Greedy (cheapest entry first) takes (0, 0) = 1 and must then pay 10; the optimum
    # crosses over for 2 + 2.
    rows, cols = optimal_assignment(torch.tensor([[1.0, 2.0], [2.0, 10.0]]))
    assert sorted(zip(rows.tolist(), cols.tolist())) == [(0, 1), (1, 0)]


def test_hand_made_grasps_are_matched_to_the_nearest_overall():
    # Three targets 10 cm apart on a line, predictions at 0.06, 0.12 and 0.30 m; with
    # only two predictions the target at 0.2 m is left unmatched.
    def cp_at(xs):
        T = np.tile(np.eye(4), (len(xs), 1, 1))
        T[:, 0, 3] = xs
        return torch.as_tensor(poses_to_control_points(T, np.full(len(xs), 0.08)))

    target, pred = cp_at([0.0, 0.1, 0.2]), cp_at([0.06, 0.12, 0.30])
    ((rows, cols),) = HungarianMatcher().match_singles(pred[None], [target])
    assert dict(zip(rows.tolist(), cols.tolist())) == {0: 0, 1: 1, 2: 2}
    ((rows, cols),) = HungarianMatcher().match_singles(pred[None, :2], [target])
    assert dict(zip(rows.tolist(), cols.tolist())) == {0: 0, 1: 1}


def test_singles_match_equals_brute_force():
    rng = np.random.default_rng(0)
    matcher = HungarianMatcher()
    for K, G in [(5, 3), (4, 4), (3, 5)]:
        pred, target = _random_cp(K, rng), _random_cp(G, rng)
        ((rows, cols),) = matcher.match_singles(pred[None], [target])
        cost = single_cost(pred, target).numpy()
        assert len(rows) == min(K, G) and len(set(rows.tolist())) == len(rows) and len(set(cols.tolist())) == len(cols)
        assert np.isclose(cost[rows, cols].sum(), _brute_force(cost))


def test_a_perturbed_copy_is_matched_to_its_original():
    rng = np.random.default_rng(1)
    target = _random_cp(6, rng)
    perm = torch.as_tensor(rng.permutation(6))
    pred = target[perm] + 0.001 * torch.randn(6, 5, 3, dtype=target.dtype)
    ((rows, cols),) = HungarianMatcher().match_singles(pred[None], [target])
    assert torch.equal(cols, perm[rows])


def test_single_cost_ignores_the_finger_swap():
    rng = np.random.default_rng(2)
    cp = _random_cp(3, rng)
    swapped = cp[:, torch.as_tensor(gripper.SYMMETRIC_PERMUTATION)]
    assert torch.allclose(torch.diagonal(single_cost(cp, swapped)), torch.zeros(3, dtype=cp.dtype), atol=1e-12)


def test_pair_cost_is_symmetric_in_the_order_of_the_two_grasps():
    rng = np.random.default_rng(3)
    pred = _random_cp(8, rng).reshape(4, 2, 5, 3)
    target = _random_cp(6, rng).reshape(3, 2, 5, 3)
    cost, swapped = pair_cost_and_order(pred, target)
    cost_flipped, swapped_flipped = pair_cost_and_order(pred, target.flip(1))
    assert torch.allclose(cost, cost_flipped)
    assert torch.equal(swapped, ~swapped_flipped | (cost == 0))
    # and it is the sum of the two grasps' distances in the better order
    d = lambda a, b: single_cost(a[None], b[None])[0, 0]  # noqa: E731
    i, j = 2, 1
    straight = d(pred[i, 0], target[j, 0]) + d(pred[i, 1], target[j, 1])
    crossed = d(pred[i, 0], target[j, 1]) + d(pred[i, 1], target[j, 0])
    assert torch.isclose(cost[i, j], torch.minimum(straight, crossed))


def test_pairs_match_equals_brute_force():
    rng = np.random.default_rng(4)
    matcher = HungarianMatcher()
    for M, P in [(5, 4), (4, 4), (3, 5)]:
        pred = _random_cp(2 * M, rng).reshape(M, 2, 5, 3)
        target = _random_cp(2 * P, rng).reshape(P, 2, 5, 3)
        ((rows, cols),) = matcher.match_pairs(pred[None], [target])
        cost = pair_cost_and_order(pred, target)[0].numpy()
        assert np.isclose(cost[rows, cols].sum(), _brute_force(cost))


def test_empty_targets_give_empty_matches():
    rng = np.random.default_rng(5)
    pred = _random_cp(4, rng)
    ((rows, cols),) = HungarianMatcher().match_singles(pred[None], [pred[:0]])
    assert rows.numel() == 0 and cols.numel() == 0
    ((rows, cols),) = HungarianMatcher().match_pairs(pred.reshape(1, 2, 2, 5, 3), [pred[:0].reshape(0, 2, 5, 3)])
    assert rows.numel() == 0
