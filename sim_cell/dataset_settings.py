"""The settings a `cell dataset` folder was made with (DIR/dataset.json), and the resume check.

Object i of a dataset depends only on the seed, i, the mesh files and the per-object
settings (`GenerationConfig`), so those are the dataset's identity: a resume with any of
them different would mix two datasets in one folder and is refused, naming each
difference. The config is recorded as `asdict(config)`, so a field added to
`GenerationConfig` is covered without a change here. The number of objects is recorded
but may change between runs (a dataset grows by resuming with a larger count).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasping.dataset import FORMAT_NAME, FORMAT_VERSION, SETTINGS_FILE, read_json_file, write_json_atomically
from sim_cell.errors import SimCellError

SETTINGS_FORMAT = "bigrasp-cell-dataset"
SETTINGS_VERSION = 1
IDENTITY_KEYS = ("format", "version", "object_format", "seed", "meshes", "config")  # must match to resume


class DatasetSettingsError(SimCellError):
    """A dataset folder was made with other settings, or its settings record is unreadable."""


def dataset_settings(
    seed: int, n_objects: int, mesh_dir: str | Path | None, mesh_paths: list[Path] | None, config: Any
) -> dict[str, Any]:
    """The JSON record of one generation run (`config`: a `GenerationConfig`)."""
    return {
        "format": SETTINGS_FORMAT,
        "version": SETTINGS_VERSION,
        "object_format": {"name": FORMAT_NAME, "version": FORMAT_VERSION},
        "seed": int(seed),
        "n_objects": int(n_objects),
        "mesh_dir": None if mesh_dir is None else str(Path(mesh_dir).resolve()),
        "meshes": None if mesh_paths is None else [{"file": p.name, "sha256": _sha256(p)} for p in mesh_paths],
        "config": _plain(asdict(config)),
    }


def read_settings(folder: str | Path) -> dict[str, Any] | None:
    """The settings record of a dataset folder, or None if it has none."""
    path = Path(folder) / SETTINGS_FILE
    if not path.is_file():
        return None
    content = read_json_file(path)
    if not isinstance(content, dict) or content.get("format") != SETTINGS_FORMAT:
        raise DatasetSettingsError(f"{str(path)!r} is not a {SETTINGS_FORMAT!r} settings record")
    return content


def write_settings(folder: str | Path, settings: dict[str, Any]) -> Path:
    """Write DIR/dataset.json atomically."""
    return write_json_atomically(Path(folder) / SETTINGS_FILE, settings)


def check_resume(folder: str | Path, settings: dict[str, Any], n_object_files: int) -> None:
    """Refuse to generate `settings` into `folder` if it holds a dataset made otherwise.

    n_object_files: how many .h5 files the folder already holds; such a folder without a
    settings record (made by an older version, or by hand) is refused too: its files'
    settings are unknown.
    """
    recorded = read_settings(folder)
    if recorded is None:
        if n_object_files:
            raise DatasetSettingsError(
                f"{str(folder)!r} holds {n_object_files} object file(s) but no {SETTINGS_FILE} saying how they were "
                "made, so a resume could mix two datasets; generate into a new folder"
            )
        return
    differences = settings_differences(recorded, settings)
    if differences:
        raise DatasetSettingsError(
            f"{str(folder)!r} was made with other settings, so resuming would mix two datasets: "
            + "; ".join(differences)
            + ". Resume with the recorded settings, or generate into a new folder"
        )


def settings_differences(recorded: dict[str, Any], wanted: dict[str, Any]) -> list[str]:
    """Each identity setting that differs, as 'name: recorded X, asked Y'."""
    differences: list[str] = []
    for key in IDENTITY_KEYS:
        old, new = recorded.get(key), wanted.get(key)
        if key == "config" and isinstance(old, dict) and isinstance(new, dict):
            for name in sorted(set(old) | set(new)):
                a, b = old.get(name, "<absent>"), new.get(name, "<absent>")
                if a != b:
                    differences.append(f"config.{name}: recorded {a!r}, asked {b!r}")
        elif key == "meshes" and isinstance(old, list) and isinstance(new, list):
            differences += _mesh_differences(old, new)
        elif key == "meshes" and old != new:
            differences.append(f"meshes: recorded {_meshes(old)}, asked {_meshes(new)}")
        elif old != new:
            differences.append(f"{key}: recorded {_short(old)}, asked {_short(new)}")
    return differences


def _mesh_differences(old: list[dict], new: list[dict]) -> list[str]:
    before = {m["file"]: m["sha256"] for m in old}
    after = {m["file"]: m["sha256"] for m in new}
    out = []
    for label, names in (
        ("meshes removed", sorted(set(before) - set(after))),
        ("meshes added", sorted(set(after) - set(before))),
        ("meshes changed", sorted(n for n in set(before) & set(after) if before[n] != after[n])),
    ):
        if names:
            out.append(f"{label}: {names[:5]}" + (f" and {len(names) - 5} more" if len(names) > 5 else ""))
    if not out and list(before) != list(after):
        out.append("meshes: the same files in another order")
    return out


def _meshes(value: Any) -> str:
    return "procedural objects" if value is None else f"{len(value)} mesh file(s)"


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _plain(value: Any) -> Any:
    """`value` as it reads back from JSON (tuples as lists, numpy values as Python ones)."""
    return json.loads(json.dumps(value, default=_jsonable))


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if is_dataclass(value) and not isinstance(value, type):
        return asdict(value)
    return str(value)
