"""Pairing baselines rank hand-made grasp sets the way their rule says."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grasping.baselines import (
    all_pairs,
    analytic_pairs,
    approach_pairs,
    baseline_pairs,
    distance_pairs,
    grasp_contacts,
    random_pairs,
)
from grasping.candidates import GraspCandidates
from grasping.errors import BaselineError, InvalidCloudError
from grasping.grasp_set import GraspSet
from robots import robotiq_2f140 as gripper


def _pose(position: tuple[float, float, float], approach: tuple[float, float, float]) -> np.ndarray:
    z = np.asarray(approach, dtype=np.float64)
    z /= np.linalg.norm(z)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = position
    return T


def grasp_set(specs: list[tuple[tuple[float, float, float], tuple[float, float, float]]]) -> GraspSet:
    return GraspSet(np.stack([_pose(p, a) for p, a in specs]), np.full(len(specs), 0.05))


# Four grasps on a line; 0 and 3 are farthest apart; 0 faces +x, 1 and 3 face -x, 2 faces +y.
LINE = grasp_set(
    [((-0.5, 0, 0), (1, 0, 0)), ((-0.2, 0, 0), (-1, 0, 0)), ((0.1, 0, 0), (0, 1, 0)), ((0.5, 0, 0), (-1, 0, 0))]
)
CLOUD = np.random.default_rng(0).uniform(-0.5, 0.5, (64, 3))


def _index(grasps: GraspSet, pair_grasp) -> int:
    return int(np.flatnonzero(np.all(np.isclose(grasps.poses, pair_grasp.pose), axis=(1, 2)))[0])


def _indices(grasps: GraspSet, pairs) -> list[tuple[int, int]]:
    return [tuple(sorted((_index(grasps, p.first), _index(grasps, p.second)))) for p in pairs.to_pairs()]


def test_distance_pairs_farthest_first() -> None:
    pairs = distance_pairs(LINE, n_pairs=6)
    assert _indices(LINE, pairs)[0] == (0, 3)
    qualities = pairs.quality.tolist()
    assert qualities == sorted(qualities, reverse=True) and qualities[0] == pytest.approx(1.0)
    assert len(set(_indices(LINE, pairs))) == len(pairs) == 6
    assert pairs.source == "distance" and isinstance(pairs, GraspCandidates)


def test_approach_pairs_most_opposed_first_ties_by_distance() -> None:
    order = _indices(LINE, approach_pairs(LINE, n_pairs=6))
    assert order[:2] == [(0, 3), (0, 1)]  # both exactly opposed; (0, 3) is farther apart
    assert order[-1] == (1, 3)  # same approach direction: least opposed


def test_random_pairs_are_seeded_and_distinct() -> None:
    a = _indices(LINE, random_pairs(LINE, np.random.default_rng(3), n_pairs=6))
    b = _indices(LINE, random_pairs(LINE, np.random.default_rng(3), n_pairs=6))
    assert a == b and len(set(a)) == 6


def test_colliding_grippers_are_skipped() -> None:
    twins = grasp_set([((0, 0, 0), (1, 0, 0)), ((0.005, 0, 0), (1, 0, 0)), ((0.6, 0, 0), (-1, 0, 0))])
    kept = _indices(twins, distance_pairs(twins, n_pairs=3))
    assert (0, 1) not in kept and len(kept) == 2
    assert (0, 1) in _indices(twins, distance_pairs(twins, n_pairs=3, collision_free=False))


def test_n_pairs_caps_the_output() -> None:
    assert len(distance_pairs(LINE, n_pairs=2)) == 2


def test_bad_requests_raise() -> None:
    with pytest.raises(BaselineError, match="Available baselines"):
        baseline_pairs("nearest", LINE, CLOUD, np.random.default_rng(0))
    with pytest.raises(BaselineError, match="contacts and normals"):
        baseline_pairs("analytic", LINE, CLOUD, np.random.default_rng(0))
    with pytest.raises(InvalidCloudError):
        baseline_pairs("distance", LINE, np.zeros((3, 3)), np.random.default_rng(0))


def _board_end(x: float, y: float, inward: float) -> np.ndarray:
    """Pinching a 4 cm board (centred at the origin) at its x end, approaching along x."""
    approach = np.array([inward, 0.0, 0.0])
    closing = np.array([0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = np.stack([closing, np.cross(approach, closing), approach], axis=1)
    T[:3, 3] = (x - inward * gripper.GRASP_DEPTH + inward * 0.02, y, 0.0)
    return T


def test_analytic_pairs_prefer_the_pair_around_the_com() -> None:
    board = trimesh.creation.box((0.6, 0.3, 0.04))
    grasps = GraspSet(
        np.stack([_board_end(-0.3, -0.08, 1), _board_end(-0.3, 0.08, 1), _board_end(0.3, 0.0, -1)]),
        np.full(3, 0.05),
    )
    contacts, normals = grasp_contacts(board, grasps)
    assert np.allclose(np.abs(contacts[:, :, 2]), 0.02, atol=1e-4)  # the pads meet the faces at z = -+2 cm
    assert np.allclose(normals[:, 0], [0, 0, -1], atol=1e-6) and np.allclose(normals[:, 1], [0, 0, 1], atol=1e-6)
    pairs = analytic_pairs(grasps, np.zeros(3), contacts, normals, n_pairs=3)
    order = _indices(grasps, pairs)
    assert order[-1] == (0, 1)  # both at one end: the weight's torque is carried by nobody
    assert pairs.quality[0] > pairs.quality[-1]
    dispatched = baseline_pairs(
        "analytic", grasps, CLOUD, np.random.default_rng(0), 3, com=np.zeros(3), contacts=contacts, normals=normals
    )
    assert _indices(grasps, dispatched) == order


def test_take_ranked_keeps_where_each_pair_came_from() -> None:
    i, j = all_pairs(len(LINE))
    pairs = distance_pairs(LINE, n_pairs=6)
    for row, k in enumerate(pairs.origin):
        assert np.allclose(pairs.poses[row], LINE.poses[[i[k], j[k]]])
