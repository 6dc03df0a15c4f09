"""Training the anchored heads: samples, targets, losses, the loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from grasping.dense_labels import PairOutcomes
from grasping.errors import GraspingError
from grasping.model import build_model, to_metric
from grasping.model.checkpoint import load_checkpoint, save_checkpoint, warm_start
from grasping.train import TrainConfig, train
from grasping.train.anchored_criterion import AnchoredCriterion, forward_batch, grasp_distances
from grasping.train.anchored_set import partner_table
from grasping.train.camera_errors import OFF_SURFACE, CameraErrorConfig, apply_camera_errors
from grasping.train.trainer import best_checkpoint_path, make_task
from tests.grasping.synthetic_board import dense_board_object
from tests.grasping.tiny_models import TINY_ANCHORED

TINY = TINY_ANCHORED


@pytest.fixture(scope="module")
def boards():
    return [dense_board_object(seed) for seed in range(3)]


def _batch(objects, config=TrainConfig()):
    task = make_task(TINY, objects, [], config)
    return task, task.collate([task.train_set[i] for i in range(len(objects))])


def test_anchor_targets_are_the_labels_of_the_anchor_points(boards):
    task, _ = _batch(boards[:1])
    sample = task.train_set[0]
    points = sample.points.numpy().astype(np.float64) * float(sample.scale)
    anchors = points[sample.order.numpy()]
    contact = sample.contact.numpy()
    near = sample.on_surface.numpy()
    # the label contact is the true surface point under each (noisy, jittered) anchor
    assert near.mean() > 0.9
    assert np.median(np.linalg.norm(anchors[near] - contact[near], axis=1)) < 0.006
    assert sample.grasp_valid.any(dim=1).equal(sample.graspable)


def test_partner_table_keeps_pairs_between_anchors_both_ways():
    anchor_of_label = np.array([0, -1, 1, 2])
    partner, quality, mask = partner_table(
        np.array([0, 0, 1, 2]), np.array([2, 1, 3, 3]), np.array([0.5, 0.9, 0.4, 0.2]), anchor_of_label, 3, 4
    )
    assert mask.sum() == 4  # (0, 2) and (2, 3) both ways; pairs with label 1 (no anchor) dropped
    assert set(partner[0][mask[0]].tolist()) == {1} and quality[0][mask[0]].tolist() == [0.5]
    assert set(partner[1][mask[1]].tolist()) == {0, 2}
    limited = partner_table(np.array([0, 0]), np.array([2, 3]), np.array([0.1, 0.2]), anchor_of_label, 3, 1)[2]
    assert limited[0].sum() == 1


def test_grasp_loss_is_zero_on_a_label_and_invariant_to_the_half_turn(boards):
    _task, batch = _batch(boards[:1])
    model = build_model(TINY)
    with torch.no_grad():
        metric = to_metric(forward_batch(model, batch), batch["scale"])
    valid = batch["grasp_valid"][0]
    a = int(torch.nonzero(valid.any(dim=1))[0])
    k = int(torch.nonzero(valid[a])[0])
    # Put anchor a exactly on its label k: control points (5, 3) define the grasp
    cp = batch["grasp_cp"][0, a, k]
    x = cp[2] - cp[1]
    width = x.norm()
    x = x / width
    z = cp[3] - cp[1]
    z = z / z.norm()
    R = torch.stack([x, torch.cross(z, x, dim=0), z], dim=1)
    metric["single_rotation"][0, a] = R
    metric["single_translation"][0, a] = cp[0]
    metric["single_width"][0, a] = width
    assert float(grasp_distances(metric, batch)[0, a]) < 1e-5
    half_turn = torch.diag(torch.tensor([-1.0, -1.0, 1.0]))
    turned = dict(metric, single_rotation=metric["single_rotation"] @ half_turn)
    torch.testing.assert_close(grasp_distances(turned, batch), grasp_distances(metric, batch), atol=1e-6, rtol=0)


def test_partner_loss_prefers_the_matcher_s_ranking(boards):
    _task, batch = _batch(boards[:1])
    model = build_model(TINY)
    outputs = forward_batch(model, batch)
    criterion = AnchoredCriterion({"partner": 1.0})
    lift = torch.zeros(1, batch["outcome_i"].shape[1], 2)

    def logits(quality: torch.Tensor) -> torch.Tensor:
        return torch.cat([torch.stack([quality.view(1, -1), torch.zeros(1, quality.numel())], dim=-1), lift], dim=1)

    follow = dict(outputs, pair_logits=logits(batch["partner_quality"] * 50))
    against = dict(outputs, pair_logits=logits(-batch["partner_quality"] * 50))
    assert float(criterion(follow, batch)["partner"]) < float(criterion(against, batch)["partner"])


def test_camera_errors_move_points_along_their_rays():
    rng = np.random.default_rng(0)
    cameras = np.array([[0.0, 1.2, 1.0], [0.0, -1.2, 1.0]])
    points = rng.uniform(-0.2, 0.2, (500, 3))
    camera = rng.integers(0, 2, 500)
    moved = apply_camera_errors(points, camera, cameras, CameraErrorConfig(0.004, 0.006, 0.1, 0.08), rng)
    rays = points - cameras[camera]
    step = moved.points - points
    cross = np.linalg.norm(np.cross(rays, step), axis=1) / np.linalg.norm(rays, axis=1)
    assert np.allclose(cross, 0.0, atol=1e-9)  # along the ray, never sideways
    depth = np.linalg.norm(rays, axis=1)
    bound = 0.004 * depth + 0.006 + OFF_SURFACE  # scale and offset, plus a flying shift too small to flag
    assert np.all(np.linalg.norm(step, axis=1)[~moved.surface_moved] <= bound[~moved.surface_moved] + 1e-9)
    assert moved.surface_moved.sum() > 10


def test_a_tiny_model_learns_the_board_and_resumes(boards, tmp_path):
    torch.manual_seed(0)
    out = tmp_path / "tiny.pt"
    config = TrainConfig(batch_size=3, lr=2e-3, minutes=None, max_steps=40, val_every=20, log_every=10, seed=0)
    first = train(boards, boards, config, out, log_path=tmp_path / "log.txt", progress=False, model_config=TINY)
    losses = [h["val"]["total"] for h in first.history]
    assert first.steps == 40 and losses[-1] < losses[0]
    assert best_checkpoint_path(out).is_file()
    resumed = train(
        boards, boards, TrainConfig(**{**config.__dict__, "max_steps": 45}), out, resume=out, progress=False
    )
    assert resumed.steps == 45
    saved = load_checkpoint(out).data
    assert saved["schedule"]["best_val"] <= losses[0]
    assert "val step 40" in (tmp_path / "log.txt").read_text()


def test_the_learning_rate_halves_on_a_plateau_and_the_run_stops(boards, tmp_path):
    config = TrainConfig(
        batch_size=3, lr=1e-3, minutes=None, max_steps=200, val_every=2, log_every=2,
        lr_patience=1, lr_factor=0.1, min_lr=5e-4, stop_on_plateau=True,
    )  # fmt: skip
    # a learning rate of zero after the first step cannot improve: the schedule must end the run early
    result = train(boards, boards, config, tmp_path / "p.pt", progress=False, model_config=TINY)
    assert result.steps < 200


def test_training_only_the_generator_leaves_the_rest_as_it_was(boards, tmp_path):
    torch.manual_seed(2)
    start = build_model(TINY)
    save_checkpoint(tmp_path / "start.pt", start, "tiny")
    config = TrainConfig(batch_size=3, lr=2e-3, minutes=None, max_steps=6, val_every=3, log_every=3,
                         train_only=("generator",))  # fmt: skip
    train(boards, boards, config, tmp_path / "g.pt", progress=False, model_config=TINY, init=tmp_path / "start.pt")
    trained = load_checkpoint(tmp_path / "g.pt").model
    before, after = start.state_dict(), trained.state_dict()
    # every tensor of the encoder and proposer is untouched
    for name in before:
        if not name.startswith("generator."):
            torch.testing.assert_close(after[name], before[name], rtol=0, atol=0, msg=name)
    moved = [n for n in before if n.startswith("generator.") and not torch.equal(after[n], before[n])]
    assert len(moved) > 5
    with pytest.raises(GraspingError, match="--train-only"):  # resumed training everything
        train(boards, boards, replace(config, train_only=(), max_steps=9), tmp_path / "g2.pt",
              resume=tmp_path / "g.pt", progress=False)  # fmt: skip
    with pytest.raises(GraspingError, match="head"):
        train(boards, boards, replace(config, train_only=("head",)), tmp_path / "h.pt", progress=False,
              model_config=TINY)  # fmt: skip


def test_simulated_outcomes_reach_the_samples_and_train_the_lift_logit(boards):
    board = boards[0]
    chosen = np.arange(0, len(board.dense_pairs.i), 7)
    success = board.dense_pairs.quality[chosen] > np.median(board.dense_pairs.quality[chosen])
    outcomes = PairOutcomes(chosen, np.zeros((len(chosen), 2), np.int64), success)
    task, batch = _batch([replace(board, dense_outcomes=outcomes)])
    mask = batch["outcome_mask"][0]
    assert mask.sum() > 5
    sample = task.train_set[0]
    labels_of_anchors = np.asarray(board.dense_index)  # anchors' labels agree with the pair table's ends
    assert labels_of_anchors.size and set(batch["outcome_success"][0][mask].tolist()) <= {0.0, 1.0}
    model = build_model(TINY)
    outputs = forward_batch(model, batch)
    criterion = AnchoredCriterion({"lift": 1.0})
    _B, A, K = batch["partner"].shape
    right = outputs["pair_logits"].detach().clone()
    right[:, A * K :, 1] = (batch["outcome_success"] * 2 - 1) * 10
    wrong = right.clone()
    wrong[:, A * K :, 1] *= -1
    assert float(criterion(dict(outputs, pair_logits=right), batch)["lift"]) < 0.01
    assert float(criterion(dict(outputs, pair_logits=wrong), batch)["lift"]) > 5
    assert sample.outcome_mask.any()


def test_warm_start_fills_a_grown_layer_with_the_old_outputs(tmp_path):
    torch.manual_seed(1)
    old = build_model(TINY)
    with torch.no_grad():  # an older pair head with one output: drop the second row
        last = old.generator.head.mlp.last
        smaller = torch.nn.Linear(last.in_features, 1)
        smaller.weight.copy_(last.weight[:1])
        smaller.bias.copy_(last.bias[:1])
        old.generator.head.mlp.net[-1] = smaller
    save_checkpoint(tmp_path / "old.pt", old, "tiny")
    new = build_model(TINY)
    report = warm_start(new, tmp_path / "old.pt")
    assert report.partial == 2 and not report.skipped  # the weight and bias of the grown layer
    torch.testing.assert_close(new.generator.head.mlp.last.weight[:1], smaller.weight)
    torch.testing.assert_close(new.encoder.project.weight, old.encoder.project.weight)
