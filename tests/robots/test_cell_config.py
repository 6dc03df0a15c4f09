import tomllib
from importlib import resources

import numpy as np
import pytest

import robots
from robots.cell_config import load_cell_config, parse_cell_config
from robots.errors import CellConfigError


def _raw() -> dict:
    return tomllib.loads(resources.files("robots.data").joinpath("default_cell.toml").read_text())


def test_default_cell_loads():
    config = load_cell_config()
    assert [a.name for a in config.arms] == ["left", "right"]
    assert len(config.cameras) == 2
    # The bases face +x; home pans them toward the table.
    for arm in config.arms:
        np.testing.assert_allclose(arm.T_world_base[:3, :3], np.eye(3))
        assert abs(arm.home[0] - np.pi) < 0.1


def _broken(edit) -> dict:
    raw = _raw()
    edit(raw)
    return raw


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r["arms"].pop(), "exactly 2 \\[\\[arms\\]\\]"),
        (lambda r: r["arms"][1].update(name="left"), "must be named"),
        (lambda r: r["arms"][0].update(name="middle"), "arms\\[0\\].name"),
        (lambda r: r["arms"][0].pop("home"), "missing key\\(s\\) \\['home'\\] in arms\\[0\\]"),
        (lambda r: r["arms"][0].update(base_xyz=[0.0, 0.0]), "arms\\[0\\].base_xyz"),
        (lambda r: r["arms"][1].update(base_rpy=[0.0, "up", 0.0]), "arms\\[1\\].base_rpy"),
        (lambda r: r["arms"][0].update(base_xyz=[0.0, float("nan"), 0.0]), "arms\\[0\\].base_xyz"),
        (lambda r: r["arms"][0].update(home=[0, 0, 4.0, 0, 0, 0]), "elbow_joint"),
        (lambda r: r["arms"][0].update(gripper="robotiq_2f85"), "Allowed grippers"),
        (lambda r: r["arms"][0].update(colour="red"), "unknown key\\(s\\) \\['colour'\\] in arms\\[0\\]"),
        (lambda r: r.update(lights=[]), "unknown key\\(s\\) \\['lights'\\]"),
        (lambda r: r["table"].update(height="tall"), "table.height"),
        (lambda r: r["table"].update(size=[1.0, -1.0]), "table.size"),
        (lambda r: r["workspace"].update(min=[0, 0, 0], max=[1, -1, 1]), "workspace.min"),
        (lambda r: r["cameras"][0].update(width=640.5), "cameras\\[0\\].width"),
        (lambda r: r["cameras"][1].update(cx="centre"), "cameras\\[1\\].cx"),
        (lambda r: r["cameras"][0].update(fx=-1.0), "cameras\\[0\\].fx"),
        (lambda r: r["cameras"][0].update(look_at=r["cameras"][0]["position"]), "look_at"),
        (lambda r: r.pop("table"), "missing key\\(s\\) \\['table'\\]"),
        (lambda r: r.update(table=[1, 2]), "\\[table\\] must be a table"),
    ],
)
def test_broken_cell_is_rejected_naming_the_field(edit, message):
    with pytest.raises(CellConfigError, match=message):
        parse_cell_config(_broken(edit))


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(CellConfigError, match="does not exist"):
        robots.load_cell(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[table\nsize = 1")
    with pytest.raises(CellConfigError, match="not valid TOML"):
        robots.load_cell(bad)
