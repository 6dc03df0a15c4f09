"""Training: augmentation frames, pair targets, overfitting one object, checkpoints, resume."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from grasping.errors import CheckpointError
from grasping.grasp import poses_to_control_points
from grasping.grasp_set import GraspSet
from grasping.model import ModelConfig, build_model
from grasping.model.checkpoint import load_checkpoint, save_checkpoint
from grasping.train import TrainConfig, train
from grasping.train.augmentation import NO_AUGMENTATION, AugmentationConfig
from grasping.train.pair_evaluation import distance_to_labels, pad_centres
from grasping.train.pair_targets import PairTargetSource
from grasping.train.trainer import Schedule, validation_set_id
from grasping.train.training_set import GraspTrainingSet, collate
from tests.grasping.synthetic_board import board_object

TINY = ModelConfig(
    n_points=256,
    n_centres=32,
    sa_samples=(8, 8),
    sa_mlp1=(16, 16),
    sa_mlp2=(32, 32),
    width=32,
    heads=2,
    ffn=64,
    encoder_blocks=1,
    sgp_blocks=1,
    bgg_blocks=1,
    single_queries=16,
    bimanual_queries=16,
    pointers=True,
)


def test_augmented_sample_keeps_cloud_and_targets_together():
    obj = board_object(0)
    ds = GraspTrainingSet(
        [obj], 256, n_target_singles=8, n_target_pairs=5, augmentation=AugmentationConfig(jitter_sigma=0.0)
    )
    for epoch in range(3):
        ds.set_epoch(epoch)
        s = ds[0]
        cloud_metric = s.points.numpy() * float(s.scale)  # metric frame: centred, unscaled
        # every target grasp centre is on the board's top edge, so near the cloud
        centres = s.single_cp.numpy()[:, 1:3].mean(1) + 0.0  # between the finger bases
        gap = np.linalg.norm(centres[:, None] - cloud_metric[None], axis=-1).min(1)
        assert gap.max() < 0.06
        # T_object_metric maps the targets back onto the object-frame labels
        T = s.T_object_metric
        back = (s.single_cp.numpy().reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]).reshape(-1, 5, 3)
        labels = poses_to_control_points(np.linalg.inv(obj.T_world_object) @ obj.single_poses, obj.single_widths)
        err = np.abs(back[:, None] - labels[None]).max(axis=(2, 3)).min(1)
        assert err.max() < 1e-5
    assert s.pair_cp.shape == (5, 2, 5, 3)


def test_samples_are_reproducible_and_vary_with_the_epoch():
    ds = GraspTrainingSet([board_object(0)], 256, seed=3)
    a, b = ds[0], ds[0]
    assert torch.equal(a.points, b.points)
    ds.set_epoch(1)
    assert not torch.equal(a.points, ds[0].points)


class _RecordingMatcher:
    """Pairs grasp i with grasp K-1-i; records what it was given (object frame)."""

    def __init__(self):
        self.seen: list[GraspSet] = []

    def match(self, grasps: GraspSet):
        self.seen.append(grasps)
        K = len(grasps)
        return SimpleNamespace(partner=np.arange(K)[::-1].copy(), quality=np.full(K, 0.7), valid=np.arange(K) % 2 == 0)


def test_pair_targets_come_from_the_proposals_in_the_object_frame():
    obj = board_object(1)
    matcher = _RecordingMatcher()
    source = PairTargetSource([obj], use_matcher=True, warmup_steps=2, min_pairs=1, matcher_factory=lambda o: matcher)
    ds = GraspTrainingSet([obj], 256, n_target_singles=6, n_target_pairs=4)
    batch = collate([ds[0]])
    # Outputs that reproduce the sample's own target singles (metric frame).
    obj_poses = np.linalg.inv(obj.T_world_object) @ obj.single_poses[:6]
    metric_poses = np.linalg.inv(batch["T_object_metric"][0]) @ obj_poses
    outputs = {
        "single_rotation": torch.as_tensor(metric_poses[None, :, :3, :3], dtype=torch.float32),
        "single_translation": torch.as_tensor(metric_poses[None, :, :3, 3], dtype=torch.float32),
        "single_width": torch.as_tensor(obj.single_widths[None, :6], dtype=torch.float32),
    }
    early = source(1, batch, outputs)
    assert early.from_matcher == 0 and torch.equal(early.pair_cp[0], batch["pair_cp"][0])
    late = source(2, batch, outputs)
    assert late.from_matcher == 1 and np.isclose(late.valid_fraction, 0.5)
    assert np.allclose(matcher.seen[0].poses, obj_poses, atol=1e-5)
    assert late.pair_cp[0].shape == (3, 2, 5, 3)  # anchors 0, 2, 4
    cp = poses_to_control_points(metric_poses, obj.single_widths[:6])
    assert np.allclose(late.pair_cp[0][1].numpy(), np.stack([cp[2], cp[3]]), atol=1e-5)
    assert torch.allclose(late.pair_quality[0], torch.full((3,), 0.7))


def test_a_tiny_model_overfits_one_object(tmp_path):
    torch.manual_seed(0)
    obj = board_object(0)
    config = TrainConfig(
        batch_size=1,
        lr=1e-3,
        minutes=None,
        max_steps=160,
        val_every=40,
        log_every=20,
        n_target_singles=12,
        n_target_pairs=12,
        bpm=False,
        augmentation=NO_AUGMENTATION,
    )
    result = train(
        [obj], [obj], config, tmp_path / "tiny.pt", log_path=tmp_path / "log.txt", progress=False, model_config=TINY
    )
    first, last = result.history[0]["val"], result.history[-1]["val"]
    assert result.steps == 160 and len(result.history) == 4
    # single grasps from ~0.3 m off at random init to a couple of cm
    assert last["single"] < 0.03 and last["single"] < 0.5 * first["single"]
    assert last["pair"] < 0.5 * first["pair"]
    log = (tmp_path / "log.txt").read_text()
    assert "val step 160" in log


def test_checkpoint_round_trip_and_resume(tmp_path):
    torch.manual_seed(1)
    obj = board_object(2)
    config = TrainConfig(
        batch_size=1,
        minutes=None,
        max_steps=6,
        val_every=3,
        log_every=3,
        n_target_singles=8,
        n_target_pairs=8,
        bpm=False,
    )
    out = tmp_path / "ck.pt"
    train([obj], [obj], config, out, progress=False, model_config=TINY)
    loaded = load_checkpoint(out)
    assert loaded.data["step"] == 6 and loaded.data["optimizer"] is not None
    assert loaded.config == TINY
    x = torch.rand(1, TINY.n_points, 3)
    again = load_checkpoint(out)
    loaded.model.eval(), again.model.eval()
    with torch.no_grad():
        a, b = loaded.model(x), again.model(x)
    for k in a:
        assert torch.equal(a[k], b[k])
    # a re-saved checkpoint gives the same outputs
    save_checkpoint(tmp_path / "copy.pt", loaded.model, "tiny")
    with torch.no_grad():
        c = load_checkpoint(tmp_path / "copy.pt").model.eval()(x)
    assert all(torch.equal(a[k], c[k]) for k in a)
    # resume continues the step count
    result = train(
        [obj], [obj], TrainConfig(**{**config.__dict__, "max_steps": 9, "lr": 1e-5}), out, resume=out, progress=False
    )
    resumed = load_checkpoint(out).data
    assert result.steps == 9 and resumed["step"] == 9
    # and anneals at the learning rate it was given, not the saved one
    assert [g["lr"] for g in resumed["optimizer"]["param_groups"]] == [1e-5]


def test_a_resume_on_other_validation_objects_measures_its_best_again(tmp_path):
    """Losses on two validation sets do not compare: a grown dataset's new split starts a new best."""
    kept = Schedule(1e-3, best_val=0.1, val_set="a")
    assert kept.on_validation_set("a") and not kept.after_validation(0.5, TrainConfig())
    other = Schedule(1e-3, best_val=0.1, val_set="a")
    assert not other.on_validation_set("b") and other.after_validation(0.5, TrainConfig())
    assert other.val_set == "b" and other.best_val == 0.5

    torch.manual_seed(1)
    first, second = board_object(2), board_object(3)
    config = TrainConfig(batch_size=1, minutes=None, max_steps=3, val_every=3, log_every=3, n_target_singles=8,
                         n_target_pairs=8, bpm=False)  # fmt: skip
    out, log = tmp_path / "ck.pt", tmp_path / "log.txt"
    train([first], [first], config, out, progress=False, model_config=TINY, log_path=log)
    assert load_checkpoint(out).data["schedule"]["val_set"] == validation_set_id([first])
    more = TrainConfig(**{**config.__dict__, "max_steps": 6})
    train([first], [second], more, out, resume=out, progress=False, log_path=log)
    lines = log.read_text().splitlines()
    assert any(line.startswith("# resumed on other validation objects (1)") for line in lines)
    assert " best " in next(line for line in lines if line.startswith("val step 6"))
    assert load_checkpoint(out).data["schedule"]["val_set"] == validation_set_id([second])


def test_bad_checkpoints_raise(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"something": 1}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a BiGraspFormer checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    model = build_model(TINY)
    save_checkpoint(tmp_path / "ok.pt", model, "tiny")
    data = torch.load(tmp_path / "ok.pt", weights_only=True)
    data["model_config"]["width"] = 64
    torch.save(data, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="does not fit"):
        load_checkpoint(tmp_path / "bad.pt")


def test_precision_is_the_pad_distance_to_the_nearest_label():
    obj = board_object(0)
    labels = obj.single_poses
    assert distance_to_labels(labels, labels) == pytest.approx(0.0, abs=1e-12)
    shifted = labels.copy()
    shifted[:, :3, 3] += np.array([0.0, 0.0, 0.5])  # far above every label: the nearest is 0.5 m off or less
    d = distance_to_labels(shifted, labels)
    assert 0.0 < d <= 0.5 + 1e-9
    # the pad centre is GRASP_DEPTH along the approach from the grasp origin
    assert np.allclose(pad_centres(labels) - labels[:, :3, 3], 0.04 * labels[:, :3, 2])
