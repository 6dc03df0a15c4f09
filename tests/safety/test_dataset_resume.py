"""Issue 12 item 9: `cell dataset` records its settings and resumes only into its own data.

Today a resume with another seed or settings mixes two datasets silently, a truncated
.h5 counts as done, and splits.json is rewritten as if every file had the new seed.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import pytest

import sim_cell.dataset_generation as generation
from cell.cli import main
from grasping.dataset import DatasetIndex, check_object_file, read_object_file
from grasping.errors import DatasetError
from sim_cell.dataset_generation import GenerationConfig, generate_dataset
from sim_cell.dataset_settings import DatasetSettingsError, dataset_settings, settings_differences

CONFIG = GenerationConfig(n_grasps=24, n_pairs=40, n_cloud_points=300)
CLI = ["--objects", "2", "--grasps", "24", "--pairs", "40", "--points", "300", "--workers", "1", "--json"]


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("made") / "data"
    summary = generate_dataset(out, 2, seed=7, workers=1, config=CONFIG, progress=False)
    assert summary.written == 2 and not summary.failed
    return out


@pytest.fixture()
def folder(made, tmp_path) -> Path:
    copy = tmp_path / "data"
    shutil.copytree(made, copy)
    return copy


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_the_settings_are_recorded_in_the_folder(folder):
    settings = json.loads((folder / "dataset.json").read_text())
    assert settings["seed"] == 7 and settings["n_objects"] == 2 and settings["meshes"] is None
    assert settings["config"] == json.loads(json.dumps(asdict(CONFIG)))
    assert settings["object_format"]["version"] >= 1 and settings["version"] == 1


def test_the_settings_are_written_before_any_object(tmp_path, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(generation, "generate_object", interrupted)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset(tmp_path / "data", 2, seed=3, workers=1, config=CONFIG, progress=False)
    assert json.loads((tmp_path / "data" / "dataset.json").read_text())["seed"] == 3
    assert not list((tmp_path / "data").glob("*.h5"))


@pytest.mark.parametrize(
    "flags, words",
    [(["--seed", "8"], "seed: recorded 7, asked 8"), (["--seed", "7", "--pairs", "50"], "config.n_pairs: recorded 40, asked 50"),
     (["--seed", "7", "--no-noise"], "config.noise: recorded True, asked False")],
)  # fmt: skip
def test_a_resume_with_other_settings_is_refused_and_changes_nothing(folder, capsys, flags, words):
    before = _snapshot(folder)
    argv = ["dataset", "--out", str(folder), *CLI, *flags]  # a repeated flag: the last one counts
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and words in err and "mix two datasets" in err, err
    assert _snapshot(folder) == before


def test_a_folder_of_unrecorded_objects_is_refused(folder):
    (folder / "dataset.json").unlink()
    with pytest.raises(DatasetSettingsError, match="2 object file.*no dataset.json"):
        generate_dataset(folder, 2, seed=7, workers=1, config=CONFIG, progress=False)


def test_a_truncated_file_is_redone_not_counted_as_done(folder, made):
    path = folder / "object_00001.h5"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(DatasetError, match="object_00001.h5"):
        check_object_file(path)
    summary = generate_dataset(folder, 2, seed=7, workers=1, config=CONFIG, progress=False)
    assert summary.skipped == 1 and summary.written == 1 and len(summary.redone) == 1
    assert "object_00001.h5" in summary.redone[0]
    check_object_file(path, seed=7)
    assert (read_object_file(path).pair_transforms == read_object_file(made / path.name).pair_transforms).all()


def test_splits_list_only_what_really_is_there(folder, monkeypatch):
    path = folder / "object_00000.h5"
    path.write_bytes(b"")  # a crash left an empty file; and its redo fails too
    monkeypatch.setattr(generation, "generate_object", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("boom")))
    summary = generate_dataset(folder, 2, seed=7, workers=1, config=CONFIG, progress=False)
    assert summary.failed and "boom" in summary.failed[0]
    splits = json.loads((folder / "splits.json").read_text())
    assert sorted(splits["train"] + splits["val"] + splits["test"]) == ["object_00001.h5"]
    assert splits["seed"] == 7
    assert [p.name for s in ("train", "val", "test") for p in DatasetIndex(folder).files(s)] == ["object_00001.h5"]
    assert not list(folder.glob("*.tmp"))


def test_a_file_of_another_seed_is_redone(folder, tmp_path):
    other = generate_dataset(tmp_path / "other", 1, seed=9, workers=1, config=CONFIG, progress=False)
    assert other.written == 1
    shutil.copy(tmp_path / "other" / "object_00000.h5", folder / "object_00000.h5")
    summary = generate_dataset(folder, 2, seed=7, workers=1, config=CONFIG, progress=False)
    assert len(summary.redone) == 1 and "seed 9, not 7" in summary.redone[0]
    assert read_object_file(folder / "object_00000.h5").seed == 7


def test_a_dataset_grows_by_resuming_with_more_objects(folder, monkeypatch):
    made_now = []
    real = generation.generate_object
    monkeypatch.setattr(
        generation, "generate_object", lambda index, *a, **k: made_now.append(index) or real(index, *a, **k)
    )
    summary = generate_dataset(folder, 3, seed=7, workers=1, config=CONFIG, progress=False)
    assert made_now == [2] and summary.skipped == 2
    assert json.loads((folder / "dataset.json").read_text())["n_objects"] == 3


def test_mesh_files_are_part_of_the_identity(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    (meshes / "a.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (meshes / "b.obj").write_text("v 0 0 0\nv 2 0 0\nv 0 2 0\nf 1 2 3\n")
    paths = sorted(meshes.iterdir())
    recorded = dataset_settings(7, 2, meshes, paths, CONFIG)
    assert [m["file"] for m in recorded["meshes"]] == ["a.obj", "b.obj"]
    (meshes / "b.obj").write_text("v 0 0 0\nv 3 0 0\nv 0 3 0\nf 1 2 3\n")
    (meshes / "c.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\n")
    now = dataset_settings(7, 2, meshes, sorted(meshes.iterdir()), CONFIG)
    assert settings_differences(recorded, now) == ["meshes added: ['c.obj']", "meshes changed: ['b.obj']"]
    assert settings_differences(recorded, dataset_settings(7, 2, None, None, CONFIG)) == [
        "meshes: recorded 2 mesh file(s), asked procedural objects"
    ]
    moved = dataset_settings(7, 5, tmp_path / "elsewhere", paths[:1], CONFIG)
    assert settings_differences(dataset_settings(7, 2, meshes, paths[:1], CONFIG), moved) == []  # path and count: free


def test_a_new_generation_field_is_covered_without_a_change(tmp_path):
    @dataclass(frozen=True)
    class WithNewField(GenerationConfig):
        label_views: int = 3

    recorded = dataset_settings(7, 2, None, None, WithNewField())
    assert recorded["config"]["label_views"] == 3
    changed = dataset_settings(7, 2, None, None, replace(WithNewField(), label_views=4))
    assert settings_differences(recorded, changed) == ["config.label_views: recorded 3, asked 4"]
    assert settings_differences(recorded, dataset_settings(7, 2, None, None, GenerationConfig())) == [
        "config.label_views: recorded 3, asked '<absent>'"
    ]
