"""The outcome ranker: its features read the cloud around each gripper, its file is plain
arrays tied to the weights it was trained on, and the predictor orders its best pairs by it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from grasping.errors import CheckpointError, GraspingError
from grasping.model import build_model
from grasping.outcome_ranker import (
    GRASP_FEATURES,
    PAIR_FEATURES,
    RERANK_TOP,
    OutcomeRanker,
    companion_ranker,
    grasp_features,
    load_ranker,
    pair_features,
    ranker_path,
    weights_fingerprint,
)
from grasping.predictor import GraspPredictor
from grasping.train.outcome_ranker import load_outcomes, top_success, train
from spatial import pose, yaw_rotation
from tests.grasping.synthetic_board import SIZE, board_object, top_edge_grasps
from tests.grasping.test_anchored_predictor import LOOSE, TINY


@pytest.fixture(scope="module")
def board() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The board's cloud and two of its top-edge grasps (world frame), as one pair."""
    obj = board_object(0, yaw=0.0)
    poses, widths = top_edge_grasps(2)
    return obj.cloud, (obj.T_world_object @ poses)[None], widths[None]


def feature(name: str, values: np.ndarray) -> np.ndarray:
    return values[..., GRASP_FEATURES.index(name)]


def test_a_point_behind_a_finger_s_back_shows_on_that_side_only(board):
    cloud, poses, widths = board
    T, w = poses[0, 0], widths[0, 0]
    clean = grasp_features(cloud, T[None], [w])[0]
    behind = T[:3, :3] @ [w / 2 + 0.012 + 0.01, 0.0, 0.03] + T[:3, 3]  # 1 cm behind the right finger's back
    marked = grasp_features(np.vstack([cloud, behind]), T[None], [w])[0]
    assert feature("back_near_max", marked) > feature("back_near_max", clean)
    assert feature("back_near_min", marked) == feature("back_near_min", clean)
    assert feature("between", clean) > 0  # the board's 4 cm edge between the pads, 2 cm from each at 8 cm
    assert feature("pad_min", clean) == 0
    snug = grasp_features(cloud, T[None], [0.05])[0]
    assert feature("pad_min", snug) > 0 and feature("offset", snug) < 0.2


def test_pair_features_ignore_the_pair_s_order_and_a_turned_moved_cloud(board):
    cloud, poses, widths = board
    a = pair_features(cloud, poses, widths, np.array([0.7]))
    b = pair_features(cloud, poses[:, ::-1], widths[:, ::-1], np.array([0.7]))
    T = pose(yaw_rotation(0.9), [0.3, -0.2, 0.1])
    c = pair_features(cloud @ T[:3, :3].T + T[:3, 3], T @ poses, widths, np.array([0.7]))
    assert a.shape == (1, len(PAIR_FEATURES))
    np.testing.assert_allclose(a, b)
    np.testing.assert_allclose(a, c, atol=1e-4)
    length, breadth, height = a[0, -3:]
    assert length == pytest.approx(SIZE[0], abs=0.03) and breadth == pytest.approx(SIZE[1], abs=0.01)
    assert height == pytest.approx(SIZE[2], abs=0.02)


def _width_ranker(sha: str = "") -> OutcomeRanker:
    """A one-layer ranker whose chance grows with the pair's wider grasp."""
    W = np.zeros((len(PAIR_FEATURES), 1))
    W[PAIR_FEATURES.index("width_hi"), 0] = 50.0
    return OutcomeRanker(((W, np.array([-4.0])),), np.zeros(len(PAIR_FEATURES)), np.ones(len(PAIR_FEATURES)), sha)


def test_the_ranker_file_is_plain_arrays_tied_to_its_weights(tmp_path, board):
    checkpoint = tmp_path / "net.pt"
    checkpoint.write_bytes(b"some weights")
    ranker = _width_ranker(weights_fingerprint(checkpoint))
    ranker.save(ranker_path(checkpoint))
    assert ranker_path(checkpoint).name == "net.ranker.npz"
    features = pair_features(*board, np.array([0.5]))
    loaded = companion_ranker(checkpoint)
    assert loaded is not None
    np.testing.assert_allclose(loaded.probability(features), ranker.probability(features))
    checkpoint.write_bytes(b"retrained weights")
    with pytest.warns(UserWarning, match="other weights"):
        assert companion_ranker(checkpoint) is None
    (tmp_path / "other.pt").write_bytes(b"x")
    assert companion_ranker(tmp_path / "other.pt") is None  # none beside it
    bad = tmp_path / "bad.ranker.npz"
    np.savez(bad, features=np.array([{"a": 1}], dtype=object))
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_ranker(bad)  # an object array would need pickle: refused


def test_the_predictor_orders_its_best_pairs_by_the_ranker_and_keeps_the_rest():
    cloud = board_object(0).cloud
    torch.manual_seed(0)
    plain = GraspPredictor(build_model(TINY), selection=LOOSE, width_margin=0.0)
    ranked = GraspPredictor(plain.model, selection=LOOSE, width_margin=0.0, ranker=_width_ranker())
    a, b = plain.predict_candidates(cloud), ranked.predict_candidates(cloud)
    assert len(a) == len(b) > 3
    head = min(RERANK_TOP, len(a))
    wider = b.widths[:head].max(axis=1)
    assert np.all(np.diff(wider) <= 1e-9) and np.all(np.diff(b.quality) <= 1e-12)
    key = lambda c: sorted(map(tuple, np.round(c.poses[:head].reshape(head, -1), 6)))  # noqa: E731
    assert key(a) == key(b)  # the same pairs, reordered
    np.testing.assert_allclose(a.poses[head:], b.poses[head:])


def test_training_learns_which_pairs_lift():
    rng = np.random.default_rng(0)
    n_groups, per_group = 60, 20
    X = rng.normal(size=(n_groups * per_group, len(PAIR_FEATURES))).astype(np.float32)
    lifted = (X[:, 3] + 0.3 * rng.normal(size=len(X)) > 0.5).astype(np.float32)  # one feature decides
    group = np.repeat(np.arange(n_groups), per_group)
    rank = np.tile(np.arange(per_group), n_groups)
    untried = np.full(len(X), np.nan, np.float32)
    data = {"features": X, "success": lifted, "normal": lifted, "disturbance": untried, "rank": rank, "group": group}
    data["object"] = group
    ranker, _ = train(data, val_share=0.25, epochs=30, hidden=16, seed=0)
    by_ranker = top_success(ranker.probability(X), lifted, group)
    by_rank = top_success(-rank.astype(float), lifted, group)
    assert by_ranker > by_rank + 30


def _outcome_file(path, condition: str, success: list[bool], labels=("board:1",)) -> None:
    obj = board_object(0)
    poses, widths = top_edge_grasps(2 * len(success))
    world = (obj.T_world_object @ poses).reshape(len(success), 2, 4, 4)
    np.savez(
        path,
        poses=world.astype(np.float32),
        widths=widths.reshape(-1, 2).astype(np.float32),
        ranking=np.linspace(0.9, 0.5, len(success)).astype(np.float32),
        success=np.array(success),
        rank=np.arange(len(success)),
        row=np.zeros(len(success), int),
        object=np.zeros(len(success), int),
        reason=np.array(["success" if s else "slipped" for s in success]),
        labels=np.array(labels),
        points=obj.cloud[None].astype(np.float32),
        condition=np.array(condition),
    )


def test_outcomes_of_one_pair_under_both_conditions_are_joined(tmp_path):
    _outcome_file(tmp_path / "n.npz", "normal", [True, True, False])
    _outcome_file(tmp_path / "d.npz", "disturbance", [True, False, False])
    data = load_outcomes([tmp_path / "n.npz", tmp_path / "d.npz"], disturbance_weight=0.25)
    np.testing.assert_allclose(data["success"], [1.0, 0.75, 0.0])
    np.testing.assert_allclose(data["disturbance"], [1.0, 0.0, 0.0])
    assert data["features"].shape == (3, len(PAIR_FEATURES)) and len(np.unique(data["group"])) == 1
    with pytest.raises(GraspingError, match="does not exist"):
        load_outcomes([tmp_path / "missing.npz"])
    with pytest.raises(GraspingError, match="disturbance weight"):
        load_outcomes([tmp_path / "n.npz"], disturbance_weight=1.5)
