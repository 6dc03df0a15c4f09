"""Dataset generation end to end on a tiny dataset: content, frames, seeding, resume."""

import json

import numpy as np
import pytest

from grasping.dataset import DatasetIndex, read_object_file
from grasping.gripper_collision import ObjectCollisionModel
from grasping.pair_matcher import PairScores
from sim_cell.dataset_generation import DatasetGenerationError, GenerationConfig, generate_dataset, select_pairs

CONFIG = GenerationConfig(n_grasps=24, n_pairs=40, n_cloud_points=300)


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    out = tmp_path_factory.mktemp("dataset_a")
    summary = generate_dataset(out, 2, seed=7, workers=1, config=CONFIG, progress=False)
    return out, summary


def test_writes_every_object_with_consistent_frames(first):
    out, summary = first
    assert summary.written == 2 and not summary.failed
    index = DatasetIndex(out)
    assert len(index) == 2
    for path in sorted(out.glob("object_*.h5")):
        record = read_object_file(path)
        assert 0 < record.n_pairs <= CONFIG.n_pairs
        assert 0 < len(record.grasp_poses) <= CONFIG.n_grasps
        for values in (record.force_closure, record.dexterity, record.torque):
            assert np.all((values >= 0) & (values <= 1))
        # pairs are the single grasps they index
        assert np.allclose(record.pair_transforms[:, 0], record.grasp_poses[record.pair_indices[:, 0]])
        # the cloud (world frame) lies on the object's surface (object frame) moved by T_world_object
        model = ObjectCollisionModel(record.mesh())
        T_object_world = np.linalg.inv(record.T_world_object)
        cloud = record.cloud_points.astype(np.float64) @ T_object_world[:3, :3].T + T_object_world[:3, 3]
        assert 50 <= len(cloud) <= CONFIG.n_cloud_points
        assert set(np.unique(record.cloud_camera)) <= {0, 1}
        distance = np.abs(model._scene.compute_signed_distance(cloud.astype(np.float32)).numpy())
        assert np.median(distance) < 0.01
        # grasps in the world stay above the table top
        assert record.pairs_in_world()[..., 2, 3].min() > 0.0


def test_same_seed_same_dataset_and_resume_skips_finished_objects(first, tmp_path):
    out, _ = first
    again = generate_dataset(tmp_path, 2, seed=7, workers=1, config=CONFIG, progress=False)
    assert again.written == 2
    for name in ("object_00000.h5", "object_00001.h5"):
        a, b = read_object_file(out / name), read_object_file(tmp_path / name)
        for field in ("pair_transforms", "force_closure", "grasp_poses", "cloud_points", "T_world_object", "vertices"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
    stamp = (tmp_path / "object_00000.h5").stat().st_mtime_ns
    (tmp_path / "object_00001.h5").unlink()  # as if interrupted before the second object
    (tmp_path / "object_00001.h5.tmp").write_bytes(b"partial")
    resumed = generate_dataset(tmp_path, 2, seed=7, workers=1, config=CONFIG, progress=False)
    assert resumed.skipped == 1 and resumed.written == 1
    assert (tmp_path / "object_00000.h5").stat().st_mtime_ns == stamp
    assert not list(tmp_path.glob("*.tmp"))
    assert np.array_equal(
        read_object_file(tmp_path / "object_00001.h5").pair_transforms,
        read_object_file(out / "object_00001.h5").pair_transforms,
    )
    splits = json.loads((tmp_path / "splits.json").read_text())
    assert sorted(splits["train"] + splits["val"] + splits["test"]) == ["object_00000.h5", "object_00001.h5"]


def test_bad_arguments_raise(tmp_path):
    with pytest.raises(DatasetGenerationError):
        generate_dataset(tmp_path, 0, seed=1, progress=False)
    with pytest.raises(DatasetGenerationError):
        generate_dataset(tmp_path, 1, seed=1, mesh_dir=tmp_path / "nowhere", progress=False)


def test_pair_selection_keeps_the_best_half_and_spreads_the_rest():
    quality = np.random.default_rng(0).random(1000)
    zeros = np.zeros(1000)
    scores = PairScores(np.arange(1000), np.arange(1000) + 1, zeros, zeros, zeros, quality)
    keep = select_pairs(scores, 101)
    assert len(keep) == 101 and len(np.unique(keep)) == 101
    best = np.argsort(-quality)[:51]
    assert set(best) <= set(keep)
    rest = quality[np.setdiff1d(keep, best)]
    assert rest.min() == quality.min()  # the spread reaches down to the worst pair
    assert np.array_equal(np.sort(select_pairs(scores, 5000)), np.arange(1000))  # fewer than asked: all
