"""Physics labels on a one-object dataset: written with the width margin, redone when it changed."""

from dataclasses import replace

import numpy as np
import pytest

from grasping.dataset import read_object_file, write_object_file
from grasping.pair_selection import DEFAULT_WIDTH_MARGIN
from sim_cell.dataset_generation import DatasetGenerationError, GenerationConfig, generate_dataset
from sim_cell.objects.training_meshes import write_training_meshes
from sim_cell.physics_labels import add_outcomes, is_current

CONFIG = GenerationConfig(n_grasps=24, n_pairs=40, n_cloud_points=400, dense_points=400, dense_partners=8)


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    out = tmp_path_factory.mktemp("outcomes")
    generate_dataset(out, 1, seed=11, workers=1, config=CONFIG, progress=False)
    path = next(out.glob("object_*.h5"))
    assert read_object_file(path).dense.outcomes is None
    assert add_outcomes(out, 4, progress=False) == 1
    return out, path


def test_lifts_are_written_with_the_deployed_width_margin_and_not_redone(labelled):
    out, path = labelled
    outcomes = read_object_file(path).dense.outcomes
    assert len(outcomes.pair) == 4 and outcomes.success.dtype == bool
    assert outcomes.width_margin == pytest.approx(DEFAULT_WIDTH_MARGIN) and is_current(outcomes)
    assert add_outcomes(out, 4, progress=False) == 0  # current: skipped


def test_lifts_made_with_another_margin_are_redone_on_the_same_pairs(labelled):
    out, path = labelled
    record = read_object_file(path)
    first = record.dense.outcomes
    for stale in (first._replace(width_margin=None), first._replace(width_margin=0.005)):  # older; another margin
        write_object_file(path, replace(record, dense=replace(record.dense, outcomes=stale)))
        assert not is_current(read_object_file(path).dense.outcomes)
        assert add_outcomes(out, 4, progress=False) == 1
        again = read_object_file(path).dense.outcomes
        assert is_current(again)
        np.testing.assert_array_equal(again.pair, first.pair)  # seeded by the object: the same pairs
        np.testing.assert_array_equal(again.rotation, first.rotation)


def test_mesh_objects_are_labelled_from_the_mesh_folder_they_were_made_from(tmp_path):
    meshes, other = tmp_path / "meshes", tmp_path / "other"
    chairs = [p for p in write_training_meshes(meshes, 14, seed=2) if "chair_of_boxes" in p.name]  # cheap to import
    for path in meshes.iterdir():
        if path not in chairs:
            path.unlink()
    other.mkdir()
    chairs[1].rename(other / chairs[1].name)  # a folder whose first mesh is another chair
    out = tmp_path / "data"
    generate_dataset(out, 1, seed=11, mesh_dir=meshes, workers=1, config=CONFIG, progress=False)
    path = next(out.glob("object_*.h5"))
    assert read_object_file(path).object_file == chairs[0].name
    assert add_outcomes(out, 4, progress=False) == 0  # its meshes unknown: left as it is
    with pytest.raises(DatasetGenerationError, match="not the folder"):
        add_outcomes(out, 4, progress=False, mesh_dir=other)
    assert read_object_file(path).dense.outcomes is None
    assert add_outcomes(out, 4, progress=False, mesh_dir=meshes) == 1
    assert is_current(read_object_file(path).dense.outcomes)
