"""Object files: our round trip, a DA2-style file with only DA2's keys, splits, bad files."""

import json

import h5py
import numpy as np
import pytest
import trimesh

from grasping.dataset import (
    DatasetIndex,
    ObjectRecord,
    read_object_file,
    split_objects,
    write_object_file,
    write_splits,
)
from grasping.errors import DatasetError


def _record(rng: np.random.Generator, M: int = 7, K: int = 5) -> ObjectRecord:
    mesh = trimesh.creation.box((0.4, 0.3, 0.2))
    T = np.tile(np.eye(4), (M, 2, 1, 1))
    T[..., :3, 3] = rng.normal(size=(M, 2, 3))
    T_world_object = np.eye(4)
    T_world_object[:3, 3] = (0.1, 0.0, 0.1)
    return ObjectRecord(
        object_file="box.procedural",
        object_scale=1.0,
        pair_transforms=T,
        force_closure=rng.random(M),
        dexterity=rng.random(M),
        torque=rng.random(M),
        pair_widths=rng.uniform(0, 0.14, (M, 2)),
        pair_contacts=rng.normal(size=(M, 4, 3)),
        pair_indices=rng.integers(0, K, (M, 2)),
        vertices=mesh.vertices,
        faces=mesh.faces,
        com=np.array([0.0, 0.0, 0.1]),
        mass=3.5,
        name="box_0001",
        family="box",
        seed=11,
        T_world_object=T_world_object,
        grasp_poses=np.tile(np.eye(4), (K, 1, 1)),
        grasp_widths=rng.uniform(0, 0.14, K),
        grasp_contacts=rng.normal(size=(K, 2, 3)),
        grasp_normals=rng.normal(size=(K, 2, 3)),
        cloud_points=rng.normal(size=(50, 3)).astype(np.float32),
        cloud_camera=rng.integers(0, 2, 50).astype(np.int8),
    )


def test_round_trip_keeps_every_field(tmp_path):
    record = _record(np.random.default_rng(0))
    path = write_object_file(tmp_path / "object_00000.h5", record)
    assert not list(tmp_path.glob("*.tmp"))
    back = read_object_file(path)
    for name in record.__dataclass_fields__:
        a, b = getattr(record, name), getattr(back, name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b), name
        else:
            assert a == b, name
    assert np.allclose(back.quality, 0.5 * record.force_closure + 0.4 * record.dexterity + 0.1 * record.torque)
    assert np.allclose(back.pairs_in_world()[..., :3, 3], record.pair_transforms[..., :3, 3] + [0.1, 0.0, 0.1])
    assert back.mesh().is_watertight
    assert len(back.single_grasps()) == 5


def test_reads_a_da2_file_with_only_da2_keys(tmp_path):
    path = tmp_path / "1a2b3c_0.012.h5"
    M = 4
    with h5py.File(path, "w") as f:
        f["grasps/transforms"] = np.tile(np.eye(4), (M, 2, 1, 1))
        f["grasps/qualities/Force_closure"] = np.full((M, 1), 0.5)
        f["grasps/qualities/Dexterity"] = np.full((M, 1), 0.25)
        f["grasps/qualities/Torque_optimization"] = np.full((M, 1), 1.0)
        f["object/file"] = "1a2b3c.obj"
        f["object/scale"] = 0.012
    record = read_object_file(path)
    assert record.n_pairs == M and record.object_file == "1a2b3c.obj" and record.object_scale == 0.012
    assert np.allclose(record.quality, 0.5 * 0.5 + 0.4 * 0.25 + 0.1)
    assert record.vertices is None and record.cloud_points is None and record.T_world_object is None
    assert record.mesh() is None and record.single_grasps() is None
    with pytest.raises(DatasetError):
        record.pairs_in_world()
    index = DatasetIndex(tmp_path)  # a folder of DA2 files, no splits.json
    assert [p.name for p in index.files("train")] == [path.name]


def test_missing_keys_and_missing_files_raise(tmp_path):
    path = tmp_path / "broken.h5"
    with h5py.File(path, "w") as f:
        f["grasps/transforms"] = np.zeros((1, 2, 4, 4))
    with pytest.raises(DatasetError, match="Force_closure"):
        read_object_file(path)
    with pytest.raises(DatasetError):
        read_object_file(tmp_path / "absent.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(DatasetError):
        read_object_file(tmp_path / "text.h5")


def test_splits_are_by_object_seeded_and_complete(tmp_path):
    names = [f"object_{i:05d}.h5" for i in range(20)]
    splits = split_objects(names, seed=3)
    assert sorted(name for split in splits.values() for name in split) == names
    assert len(splits["train"]) == 16 and len(splits["val"]) == 2 and len(splits["test"]) == 2
    assert split_objects(names, seed=3) == splits and split_objects(names, seed=4) != splits
    record = _record(np.random.default_rng(1))
    for name in names[:3]:
        write_object_file(tmp_path / name, record)
    write_splits(tmp_path, split_objects(names[:3], seed=0), {"seed": 0})
    index = DatasetIndex(tmp_path)
    assert len(index) == 3 and json.loads((tmp_path / "splits.json").read_text())["seed"] == 0
    assert all(len(index.files(s)) == 1 for s in ("train", "val", "test"))
    assert index.read("test", 0).name == "box_0001"
    with pytest.raises(DatasetError):
        index.files("holdout")
