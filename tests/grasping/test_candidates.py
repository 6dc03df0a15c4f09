"""GraspCandidates: the array value every grasp source hands the planner."""

import numpy as np
import pytest

from grasping.candidates import GraspCandidates
from grasping.errors import InvalidGraspError
from grasping.grasp import BimanualGrasp, Grasp


def _pose(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def _candidates(n: int = 4) -> GraspCandidates:
    poses = np.stack([np.stack([_pose(i), _pose(-i)]) for i in range(n)])
    widths = np.full((n, 2), 0.05)
    return GraspCandidates(poses, widths, np.linspace(0.1, 0.9, n), "test")


def test_pairs_round_trip_through_bimanual_grasps():
    candidates = _candidates()
    back = GraspCandidates.from_pairs(candidates.to_pairs(), "test")
    np.testing.assert_allclose(back.poses, candidates.poses)
    np.testing.assert_allclose(back.widths, candidates.widths)
    np.testing.assert_allclose(back.quality, candidates.quality)


def test_selection_keeps_the_origin_of_each_row():
    ranked = _candidates().ranked()
    assert ranked.origin.tolist() == [3, 2, 1, 0]
    chosen = ranked[np.array([False, True, False, True])]
    assert chosen.origin.tolist() == [2, 0]
    assert chosen.pair(0).quality == pytest.approx(ranked.quality[1])


def test_transformed_moves_every_pose():
    T = _pose(1.0)
    moved = _candidates().transformed(T)
    np.testing.assert_allclose(moved.poses[:, :, 0, 3], _candidates().poses[:, :, 0, 3] + 1.0)


def test_concatenate_and_empty():
    both = GraspCandidates.concatenate([_candidates(2), GraspCandidates.empty(), _candidates(3)])
    assert len(both) == 5 and both.origin.tolist() == [0, 1, 0, 1, 2]
    assert len(GraspCandidates.concatenate([])) == 0


def test_bad_values_are_refused_with_their_reason():
    good = _candidates(2)
    with pytest.raises(InvalidGraspError, match="qualities"):
        GraspCandidates(good.poses, good.widths, np.zeros(3))
    with pytest.raises(InvalidGraspError, match="stroke"):
        GraspCandidates(good.poses, np.full((2, 2), 0.5), good.quality)
    with pytest.raises(InvalidGraspError, match="NaN"):
        GraspCandidates(good.poses, good.widths, np.array([0.1, np.nan]))
    with pytest.raises(InvalidGraspError, match=r"\(M, 2, 4, 4\)"):
        GraspCandidates(np.zeros((2, 4, 4)), good.widths, good.quality)


def test_one_pair_matches_its_bimanual_grasp():
    pair = BimanualGrasp(Grasp(_pose(0.3), 0.04), Grasp(_pose(-0.3), 0.06), 0.7)
    c = GraspCandidates.from_pairs([pair])
    assert c.grasps(1).widths.tolist() == [0.06]
    with pytest.raises(InvalidGraspError):
        c.grasps(2)


def test_pair_distance_ignores_the_order_of_a_pairs_grasps():
    candidates = _candidates(3)
    swapped = GraspCandidates(candidates.poses[:, ::-1], candidates.widths[:, ::-1], candidates.quality)
    d = candidates.pair_distance(swapped)
    assert d.shape == (3, 3)
    np.testing.assert_allclose(np.diag(d), 0.0, atol=1e-12)
    # pair i has grasps at x = +-i: pair 1 is 1 m from pair 0 and pair 2 (its farther grasp decides)
    assert d[0, 1] == pytest.approx(1.0) and d[1, 2] == pytest.approx(1.0) and d[0, 2] == pytest.approx(2.0)
