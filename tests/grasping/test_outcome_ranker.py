"""The outcome ranker: its features and patches read the cloud around each gripper, its file
is plain arrays tied to the weights it was trained on, and the predictor orders its best
pairs by it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from grasping.distinct_rows import distinct_rows
from grasping.errors import CheckpointError, GraspingError
from grasping.model import build_model
from grasping.outcome_ranker import (
    GRASP_FEATURES,
    PAIR_FEATURES,
    PATCH_POINTS,
    PATCH_SCALE,
    RERANK_TOP,
    SHADOW_CAP,
    OutcomeRanker,
    companion_ranker,
    finger_shadow,
    grasp_features,
    gripper_patches,
    load_ranker,
    pair_features,
    pair_patches,
    ranker_path,
    weights_fingerprint,
)
from grasping.outcome_ranker import _mlp as numpy_mlp
from grasping.outcome_ranker import _point_mlp as torch_point_mlp
from grasping.pair_selection import balance_offsets
from grasping.predictor import GraspPredictor
from grasping.train.outcome_ranker import (
    POINT_WIDTHS,
    RankerNet,
    load_outcomes,
    selection_score,
    top_success,
    train,
)
from spatial import pose, yaw_rotation
from tests.grasping.synthetic_board import SIZE, board_object, top_edge_grasps
from tests.grasping.test_anchored_predictor import LOOSE, TINY

RANKER_ALONE = replace(LOOSE, max_balance_offset=None)  # the ranker's order, balanced or not


@pytest.fixture(scope="module")
def board() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The board's cloud and two of its top-edge grasps (world frame), as one pair."""
    obj = board_object(0, yaw=0.0)
    poses, widths = top_edge_grasps(2)
    return obj.cloud, (obj.T_world_object @ poses)[None], widths[None]


# Cameras in front of either face of the board (world frame; the board stands along x).
CAMERAS = np.array([[0.0, -1.5, 0.6], [0.0, 1.5, 0.6]])


def feature(name: str, values: np.ndarray) -> np.ndarray:
    return values[..., GRASP_FEATURES.index(name)]


def test_a_point_behind_a_finger_s_back_shows_on_that_side_only(board):
    cloud, poses, widths = board
    T, w = poses[0, 0], widths[0, 0]
    clean = grasp_features(cloud, T[None], [w], CAMERAS)[0]
    behind = T[:3, :3] @ [w / 2 + 0.012 + 0.01, 0.0, 0.03] + T[:3, 3]  # 1 cm behind the right finger's back
    marked = grasp_features(np.vstack([cloud, behind]), T[None], [w], CAMERAS)[0]
    assert feature("back_near_max", marked) > feature("back_near_max", clean)
    assert feature("back_near_min", marked) == feature("back_near_min", clean)
    assert feature("between", clean) > 0  # the board's 4 cm edge between the pads, 2 cm from each at 8 cm
    assert feature("pad_min", clean) == 0
    snug = grasp_features(cloud, T[None], [0.05], CAMERAS)[0]
    assert feature("pad_min", snug) > 0 and feature("offset", snug) < 0.2


def test_pair_features_ignore_the_pair_s_order_and_a_turned_moved_cloud(board):
    cloud, poses, widths = board
    a = pair_features(cloud, poses, widths, np.array([0.7]), CAMERAS[:1])
    b = pair_features(cloud, poses[:, ::-1], widths[:, ::-1], np.array([0.7]), CAMERAS[:1])
    T = pose(yaw_rotation(0.9), [0.3, -0.2, 0.1])
    c = pair_features(
        cloud @ T[:3, :3].T + T[:3, 3], T @ poses, widths, np.array([0.7]), CAMERAS[:1] @ T[:3, :3].T + T[:3, 3]
    )
    assert a.shape == (1, len(PAIR_FEATURES))
    assert a[0, PAIR_FEATURES.index("hidden_max_hi")] > 0  # one camera: the far finger is hidden
    np.testing.assert_allclose(a, b)
    np.testing.assert_allclose(a, c, atol=1e-4)
    length, breadth, height = a[0, -3:]
    assert length == pytest.approx(SIZE[0], abs=0.03) and breadth == pytest.approx(SIZE[1], abs=0.01)
    assert height == pytest.approx(SIZE[2], abs=0.02)


def test_a_finger_behind_the_board_from_the_only_camera_is_in_its_shadow(board):
    _, poses, widths = board
    one_camera = finger_shadow(board[0], poses[0], widths[0], CAMERAS[:1])  # (2 grasps, 2 fingers)
    # The camera on -y sees the board's -y face: the finger on +y is behind the whole board
    # (4 cm, then the gap to its pad) below the top edge; the one on -y is in plain view.
    finger_y = poses[0, :, 1, 3][:, None] + np.array([-1.0, 1.0]) * poses[0, :, 1, 0][:, None]  # left at -x
    far = np.argmax(finger_y, axis=1)
    assert np.all(one_camera[np.arange(2), far] > 0.02) and np.all(one_camera <= SHADOW_CAP)
    assert np.all(one_camera[np.arange(2), 1 - far] < 0.005)
    np.testing.assert_array_equal(finger_shadow(board[0], poses[0], widths[0], CAMERAS), 0.0)  # both faces seen
    np.testing.assert_array_equal(finger_shadow(board[0], poses[0], widths[0], np.zeros((0, 3))), 0.0)


def _width_ranker(sha: str = "") -> OutcomeRanker:
    """A one-layer ranker whose chance grows with the pair's wider grasp."""
    W = np.zeros((len(PAIR_FEATURES), 1))
    W[PAIR_FEATURES.index("width_hi"), 0] = 50.0
    return OutcomeRanker(((W, np.array([-4.0])),), np.zeros(len(PAIR_FEATURES)), np.ones(len(PAIR_FEATURES)), sha)


def test_a_patch_holds_the_cloud_near_the_gripper_in_its_frame_and_moves_with_it(board):
    cloud, poses, _ = board
    T = poses[0, 0]
    between = T[:3, :3] @ [0.01, 0.0, 0.05] + T[:3, 3]  # 5 cm along the approach, 1 cm off the axis
    far = T[:3, :3] @ [0.0, 0.0, 0.40] + T[:3, 3]  # beyond the patch
    local, valid = gripper_patches(np.vstack([between, far]), T[None])
    assert valid[0].sum() == 1
    np.testing.assert_allclose(local[0, 0], np.array([0.01, 0.0, 0.05]) / PATCH_SCALE, atol=1e-5)
    crowded, crowded_valid = gripper_patches(cloud, poses[0])
    assert crowded_valid.sum(axis=1).tolist() == [PATCH_POINTS, PATCH_POINTS]  # the board has more to offer
    M = pose(yaw_rotation(0.9), [0.3, -0.2, 0.1])
    moved, moved_valid = gripper_patches(cloud @ M[:3, :3].T + M[:3, 3], M @ poses[0])
    np.testing.assert_array_equal(moved_valid, crowded_valid)
    np.testing.assert_allclose(moved, crowded, atol=1e-4)  # the same points, in the same grasp frame


def _patch_ranker(sha: str = "") -> OutcomeRanker:
    torch.manual_seed(0)
    net = RankerNet(len(PAIR_FEATURES), 8, POINT_WIDTHS)
    return net.export(np.zeros(len(PAIR_FEATURES)), np.ones(len(PAIR_FEATURES)))


def test_a_ranker_reading_patches_gives_its_network_s_chance_and_keeps_it_in_its_file(tmp_path, board):
    cloud, poses, widths = board
    features = pair_features(cloud, poses, widths, np.array([0.5]), CAMERAS)
    patches = pair_patches(cloud, poses)
    ranker = _patch_ranker()
    torch.manual_seed(0)
    net = RankerNet(len(PAIR_FEATURES), 8, POINT_WIDTHS)  # the same weights as the ranker's
    with torch.no_grad():
        logit = net(torch.as_tensor(features), *(torch.as_tensor(p) for p in patches))
    np.testing.assert_allclose(ranker.probability(features, patches), torch.sigmoid(logit).numpy(), rtol=1e-4)
    emptied = (patches[0], np.zeros_like(patches[1]))
    assert ranker.probability(features, emptied) != pytest.approx(ranker.probability(features, patches)[0])
    ranker.save(tmp_path / "r.ranker.npz")
    loaded = load_ranker(tmp_path / "r.ranker.npz")
    assert loaded.reads_patches
    np.testing.assert_allclose(loaded.probability(features, patches), ranker.probability(features, patches))
    with pytest.raises(ValueError, match="patches"):
        ranker.probability(features)
    arrays = dict(np.load(tmp_path / "r.ranker.npz"))
    arrays["patch"] = arrays["patch"] * 2  # another patch geometry than this code's
    np.savez(tmp_path / "other.ranker.npz", **arrays)
    with pytest.raises(CheckpointError, match="patches"):
        load_ranker(tmp_path / "other.ranker.npz")


def test_training_learns_what_a_patch_shows():
    rng = np.random.default_rng(0)
    n_groups, per_group = 40, 16
    n = n_groups * per_group
    local = rng.uniform(-1.0, 1.0, size=(n, 2, PATCH_POINTS, 3)).astype(np.float32)
    valid = rng.random((n, 2, PATCH_POINTS)) < 0.5
    lifted = rng.random(n) < 0.5
    local[lifted, :, :, 2] = np.abs(local[lifted, :, :, 2]) + 0.5  # what lifts: no point behind the knuckles
    group = np.repeat(np.arange(n_groups), per_group)
    rank = np.tile(np.arange(per_group), n_groups)
    features = rng.normal(size=(n, len(PAIR_FEATURES))).astype(np.float32)  # no help
    untried = np.full(n, np.nan, np.float32)
    target = lifted.astype(np.float32)
    data = {"features": features, "success": target, "normal": target, "disturbance": untried, "rank": rank}
    data |= {"group": group, "object": group, "patch_local": local, "patch_valid": valid}
    ranker, _ = train(data, val_share=0.25, epochs=15, hidden=16, seed=0)
    assert ranker.reads_patches
    chance = ranker.probability(features, (local, valid))
    assert top_success(chance, target, group) > top_success(-rank.astype(float), target, group) + 30


def test_the_patch_points_mlp_in_torch_is_numpy_s():
    rng = np.random.default_rng(7)
    widths = (3, 16, 32, 8)
    layers = tuple(
        (rng.normal(size=(a, b)).astype(np.float32), rng.normal(size=b).astype(np.float32))
        for a, b in zip(widths[:-1], widths[1:])
    )
    points = rng.normal(size=(500, 3)).astype(np.float32)
    expected = numpy_mlp(points, layers)
    assert (expected > 0).any() and (expected < 0).any()  # the last layer has no ReLU
    np.testing.assert_allclose(torch_point_mlp(points, layers), expected, rtol=1e-4, atol=1e-4)


def test_distinct_rows_finds_each_repeated_row_once():
    rows = np.array([[0.5, 1.0], [0.25, 2.0], [0.5, 1.0], [0.5, 1.0 + 1e-12], [0.25, 2.0]])
    first, again = distinct_rows(rows)
    assert len(first) == 3  # a row a hair apart stays apart
    np.testing.assert_array_equal(rows[first][again], rows)
    assert again[0] == again[2] and again[1] == again[4] and again[0] != again[3]


def test_the_ranker_file_is_plain_arrays_tied_to_its_weights(tmp_path, board):
    checkpoint = tmp_path / "net.pt"
    checkpoint.write_bytes(b"some weights")
    ranker = _width_ranker(weights_fingerprint(checkpoint))
    ranker.save(ranker_path(checkpoint))
    assert ranker_path(checkpoint).name == "net.ranker.npz"
    features = pair_features(*board, np.array([0.5]), CAMERAS)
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
    plain = GraspPredictor(build_model(TINY), selection=RANKER_ALONE, width_margin=0.0)
    ranked = GraspPredictor(plain.model, selection=RANKER_ALONE, width_margin=0.0, ranker=_width_ranker())
    a, b = plain.predict_candidates(cloud), ranked.predict_candidates(cloud)
    assert len(a) == len(b) > 3
    head = min(RERANK_TOP, len(a))
    wider = b.widths[:head].max(axis=1)
    assert np.all(np.diff(wider) <= 1e-9) and np.all(np.diff(b.quality) <= 1e-12)
    key = lambda c: sorted(map(tuple, np.round(c.poses[:head].reshape(head, -1), 6)))  # noqa: E731
    assert key(a) == key(b)  # the same pairs, reordered
    np.testing.assert_allclose(a.poses[head:], b.poses[head:])


def test_pairs_off_balance_follow_the_balanced_ones_in_the_ranker_s_order():
    cloud = board_object(0).cloud
    torch.manual_seed(0)
    model = build_model(TINY)
    alone = GraspPredictor(model, selection=RANKER_ALONE, width_margin=0.0, ranker=_width_ranker())
    a = alone.predict_candidates(cloud)
    head = min(RERANK_TOP, len(a))
    offsets = balance_offsets(a.poses[:head], cloud.mean(axis=0))
    limit = float(np.median(offsets))
    balanced = GraspPredictor(model, selection=replace(LOOSE, max_balance_offset=limit), width_margin=0.0,
                              ranker=_width_ranker())  # fmt: skip
    b = balanced.predict_candidates(cloud)
    off = balance_offsets(b.poses[:head], cloud.mean(axis=0)) > limit
    n_balanced = int(np.count_nonzero(~off))
    assert 0 < n_balanced < head and not off[:n_balanced].any()  # the balanced ones first
    assert np.all(np.diff(b.quality) <= 1e-12)
    wider = b.widths[:head].max(axis=1)
    assert np.all(np.diff(wider[:n_balanced]) <= 1e-9) and np.all(np.diff(wider[n_balanced:]) <= 1e-9)
    key = lambda c: sorted(map(tuple, np.round(c.poses[:head].reshape(head, -1), 6)))  # noqa: E731
    assert key(a) == key(b)  # the same pairs, reordered
    np.testing.assert_allclose(a.poses[head:], b.poses[head:])


def test_the_predictor_tells_the_ranker_where_the_cameras_stand():
    cloud = board_object(0).cloud
    torch.manual_seed(0)
    W = np.zeros((len(PAIR_FEATURES), 1))
    W[PAIR_FEATURES.index("hidden_max_hi"), 0] = -50.0  # the deeper the hidden finger, the less chance
    wary = OutcomeRanker(((W, np.zeros(1)),), np.zeros(len(PAIR_FEATURES)), np.ones(len(PAIR_FEATURES)))
    predictor = GraspPredictor(build_model(TINY), selection=RANKER_ALONE, width_margin=0.0, ranker=wary)
    seen = predictor.predict_candidates(cloud, viewpoints=CAMERAS[:1])
    head = min(RERANK_TOP, len(seen))
    hidden = pair_features(cloud, seen.poses[:head], seen.widths[:head], seen.quality[:head], CAMERAS[:1])
    hidden = hidden[:, PAIR_FEATURES.index("hidden_max_hi")]
    assert hidden.max() > 0.02 and np.all(np.diff(hidden) >= -1e-6)  # the least hidden first
    unseen = predictor.predict_candidates(cloud)  # no cameras: none is known hidden, every chance alike
    np.testing.assert_allclose(unseen.quality[:head], unseen.quality[0])
    for bad in (np.array([0.0, 1.0, 2.0]), np.array([[0.0, np.nan, 1.0]])):
        with pytest.raises(GraspingError, match="viewpoints"):
            predictor.predict_candidates(cloud, viewpoints=bad)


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


def test_the_epoch_is_picked_by_the_conditions_success_weighted_as_the_target():
    assert selection_score({"normal": 80.0, "disturbance": 60.0}, disturbance_weight=0.25) == pytest.approx(75.0)
    assert selection_score({"normal": 80.0}, disturbance_weight=0.25) == pytest.approx(80.0)  # one condition tried
    data = {"features": np.zeros((4, len(PAIR_FEATURES)), np.float32), "success": np.zeros(4, np.float32)}
    with pytest.raises(GraspingError, match="select"):
        train(data, val_share=0.25, epochs=1, hidden=4, seed=0, select="luck")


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
        viewpoints=CAMERAS[None].astype(np.float32),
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
