"""Issue 12 item 2: a checkpoint is loaded weights-only; one that would run code is refused.

The crafted file is a real (tiny) checkpoint with one metadata value whose unpickling
calls `exec` to write a marker file: loaded the unsafe way, the marker appears.
"""

from __future__ import annotations

import datetime
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import torch

import cell.backends.ur_rtde_arm as ur_rtde_arm
from cell.cli import main
from grasping.errors import CheckpointError
from grasping.model import ModelConfig, build_model
from grasping.model.checkpoint import export_inference_checkpoint, load_checkpoint, save_checkpoint
from grasping.predictor import default_checkpoint_path
from robots.cell_config import DEFAULT_CELL_FILE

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
)


class _WritesMarker:
    """Unpickles by calling exec(code): what a hostile checkpoint would do."""

    def __init__(self, marker: Path) -> None:
        self.code = f"open({str(marker)!r}, 'w').write('code from a checkpoint ran')"

    def __reduce__(self):
        return (exec, (self.code,))


@pytest.fixture()
def hostile_checkpoint(tmp_path) -> tuple[Path, Path]:
    marker = tmp_path / "marker.txt"
    path = tmp_path / "hostile.pt"
    save_checkpoint(path, build_model(TINY), "tiny")
    data = torch.load(path, weights_only=True)
    data["val"] = _WritesMarker(marker)
    torch.save(data, path)
    assert not marker.exists()
    return path, marker


def _no_traceback_error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def test_load_checkpoint_refuses_code_and_never_runs_it(hostile_checkpoint):
    path, marker = hostile_checkpoint
    with pytest.raises(CheckpointError, match=r"refused.*'exec'.*could run code"):
        load_checkpoint(path)
    assert not marker.exists()


def test_cell_grasp_refuses_a_hostile_checkpoint(hostile_checkpoint, tmp_path, capsys):
    path, marker = hostile_checkpoint
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, np.random.default_rng(0).uniform(-0.2, 0.2, (512, 3)))
    assert main(["grasp", "--cloud", str(cloud), "--checkpoint", str(path)]) == 2
    assert "refused" in _no_traceback_error(capsys)
    assert not marker.exists()


def test_cell_dry_run_refuses_a_hostile_checkpoint(hostile_checkpoint, capsys):
    path, marker = hostile_checkpoint
    assert main(["dry-run", "--grasp-source", "model", "--checkpoint", str(path), "--no-noise"]) == 2
    assert "refused" in _no_traceback_error(capsys)
    assert not marker.exists()


def test_cell_run_refuses_a_hostile_checkpoint_before_connecting(hostile_checkpoint, tmp_path, monkeypatch, capsys):
    path, marker = hostile_checkpoint

    def no_connection(host: str, frequency: float):
        raise AssertionError("an arm was connected before the checkpoint was checked")

    monkeypatch.setattr(ur_rtde_arm, "_rtde_receive", no_connection)
    monkeypatch.setattr(ur_rtde_arm, "_rtde_control", no_connection)
    text = resources.files("robots.data").joinpath(DEFAULT_CELL_FILE).read_text()
    for side, host in (("left", "192.0.2.1"), ("right", "192.0.2.2")):
        text += f'[hardware.arms.{side}]\nkind = "ur_rtde"\nhost = "{host}"\n'
        text += f'[hardware.grippers.{side}]\nkind = "robotiq_socket"\nhost = "{host}"\n'
    for camera, sync in (("kinect_left", "master"), ("kinect_right", "subordinate")):
        text += f'[hardware.cameras.{camera}]\nkind = "azure_kinect"\ndevice_id = {int(sync != "master")}\nsync = "{sync}"\n'
    config = tmp_path / "cell.toml"
    config.write_text(text)
    preview = tmp_path / "preview.html"
    assert main(["run", "--config", str(config), "--checkpoint", str(path), "--preview", str(preview)]) == 2
    assert "refused" in _no_traceback_error(capsys)
    assert not marker.exists() and not preview.exists()


def test_metadata_that_is_not_plain_is_refused_at_save(tmp_path):
    with pytest.raises(CheckpointError, match=r"history\[0\]\.when is a datetime"):
        save_checkpoint(tmp_path / "x.pt", build_model(TINY), "tiny", history=[{"when": datetime.datetime.now()}])
    assert not (tmp_path / "x.pt").exists()


def test_weights_only_save_and_export_keep_the_outputs(tmp_path):
    torch.manual_seed(0)
    model = build_model(TINY)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    sum(p.square().sum() for p in model.parameters()).backward()
    optimizer.step()  # a real optimiser state (moments) to strip
    full = tmp_path / "full.pt"
    save_checkpoint(full, model, "tiny", optimizer, step=3, history=[{"val": np.float64(0.5)}], val={"total": 0.5})
    assert load_checkpoint(full).data["optimizer"] is not None
    save_checkpoint(tmp_path / "bare.pt", model, "tiny", optimizer=None)
    assert load_checkpoint(tmp_path / "bare.pt").data["optimizer"] is None
    shipped = export_inference_checkpoint(full, tmp_path / "ship" / "model.pt")
    loaded = load_checkpoint(shipped)
    assert loaded.data["optimizer"] is None and loaded.data["step"] == 3 and loaded.config == TINY
    assert loaded.data["history"] == [{"val": 0.5}]
    x = torch.rand(1, TINY.n_points, 3)
    model.eval(), loaded.model.eval()
    with torch.no_grad():
        a, b = model(x), loaded.model(x)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert shipped.stat().st_size < full.stat().st_size


def test_the_shipped_checkpoint_loads_weights_only():
    loaded = load_checkpoint(default_checkpoint_path())
    assert loaded.config.n_points == 1024 and loaded.data["preset"] == "small"
    assert default_checkpoint_path().stat().st_size < 20_000_000


def test_no_unsafe_load_anywhere_in_the_repository():
    root = Path(__file__).resolve().parents[2]
    unsafe = "weights_only" + "=False"
    offenders = [
        str(path.relative_to(root))
        for path in root.rglob("*.py")
        if ".venv" not in path.parts and unsafe in path.read_text(errors="replace")
    ]
    assert offenders == []
