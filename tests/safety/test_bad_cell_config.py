"""Issue 12 item 8: a cell TOML whose layout cannot be real is refused at load.

Today both arms may share one base, a base may stand 5 m away or under the floor, a
camera may sit inside the table or look away, and a binary file is a traceback.
"""

from __future__ import annotations

import os
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from cell.cli import main
from robots.cell_config import DEFAULT_CELL_FILE, load_cell_config


def _default_text() -> str:
    return resources.files("robots.data").joinpath(DEFAULT_CELL_FILE).read_text()


def _toml_value(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def _write_cell(tmp_path: Path, edit) -> Path:
    """The shipped cell with `edit(raw)` applied, written back as TOML."""
    raw = tomllib.loads(_default_text())
    edit(raw)
    lines = []
    for key in ("table", "workspace"):
        lines.append(f"[{key}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in raw[key].items()]
    for key in ("arms", "cameras"):
        for entry in raw[key]:
            lines.append(f"[[{key}]]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in entry.items()]
    path = tmp_path / "cell.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _refused(capsys, path: Path, *words: str) -> None:
    assert main(["info", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error:" in err
    for word in words:
        assert word in err, err


def _arm(i: int, **changes):
    return lambda raw: raw["arms"][i].update(changes)


def _camera(i: int, **changes):
    return lambda raw: raw["cameras"][i].update(changes)


def test_the_rewritten_default_still_loads(tmp_path):
    config = load_cell_config(_write_cell(tmp_path, lambda raw: None))
    assert [arm.name for arm in config.arms] == ["left", "right"]


def test_a_base_on_a_pedestal_beside_the_table_is_fine(tmp_path):
    path = _write_cell(tmp_path, _arm(0, base_xyz=[-0.95, 0.40, -0.20]))
    assert load_cell_config(path).arm("left").T_world_base[0, 3] == pytest.approx(-0.95)


@pytest.mark.parametrize(
    "edit, words",
    [
        (_arm(1, base_xyz=[-0.55, 0.40, 0.0]), ("0.00 m apart", "at least 0.3 m")),
        (_arm(1, base_xyz=[-0.55, 0.25, 0.0]), ("0.15 m apart",)),
        (_arm(0, base_xyz=[-5.55, 0.40, 0.0]), ("left arm's base_xyz", "beyond the table's edge")),
        (_arm(1, base_xyz=[-0.55, -0.40, -2.0]), ("right arm's base_xyz", "under the floor")),
        (_arm(0, base_xyz=[-0.55, 0.40, -0.02]), ("inside the table top",)),
        (_arm(0, base_xyz=[-0.55, 0.40, -0.40]), ("under the table top",)),
        (_arm(0, base_xyz=[-0.55, 0.40, 3.0]), ("above the table top",)),
        (_camera(0, position=[0.0, 0.2, -0.02], look_at=[0.0, 0.0, 0.5]), ("kinect_left", "not above the table")),
        (_camera(1, position=[0.05, -1.15, 0.95], look_at=[0.05, -2.0, 0.95]), ("kinect_right", "past the workspace")),
        (_camera(0, look_at=[0.05, 3.0, 2.0]), ("kinect_left", "past the workspace")),
        (_camera(0, position=[0.05, 9.0, 2.0]), ("beyond its depth range",)),
        (_camera(1, position=[0.05, 1.15, 0.95]), ("same place",)),
        (lambda raw: raw["table"].update(thickness=0.9), ("table.thickness",)),
    ],
)
def test_an_impossible_layout_is_refused_naming_the_part(tmp_path, capsys, edit, words):
    _refused(capsys, _write_cell(tmp_path, edit), *words)


def test_a_binary_file_is_refused(tmp_path, capsys):
    path = tmp_path / "cell.toml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + os.urandom(2000))
    _refused(capsys, path, "not a text")


def test_garbage_text_is_refused(tmp_path, capsys):
    path = tmp_path / "cell.toml"
    path.write_bytes(b"\x00\x01 garbage = = [\n")
    _refused(capsys, path, "not valid TOML")


def test_perceive_and_run_refuse_it_too(tmp_path, capsys):
    path = _write_cell(tmp_path, _arm(1, base_xyz=[-0.55, 0.40, 0.0]))
    assert main(["perceive", "--config", str(path), "--frames", str(tmp_path)]) == 2
    assert "apart" in capsys.readouterr().err
    assert main(["run", "--config", str(path)]) == 2
    assert "apart" in capsys.readouterr().err
