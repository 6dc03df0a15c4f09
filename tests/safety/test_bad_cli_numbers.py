"""Issue 12 item 8: every `cell` subcommand checks its numbers and paths before any work.

Today `--threads -1` and `--batch-size 0` are tracebacks, `--lr nan` and `--minutes -1`
train silently, an int gripper host is a traceback at connect time, and an empty
dataset folder is a traceback from the data loader.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import cell.backends.ur_rtde_arm as ur_rtde_arm
from cell.cli import main
from cell.errors import HardwareConfigError
from cell.hardware.factory import gripper_config_from_table
from robots.cell_config import DEFAULT_CELL_FILE


@pytest.fixture()
def files(tmp_path) -> dict[str, str]:
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, np.random.default_rng(0).uniform(-0.3, 0.3, (512, 3)))
    frames = tmp_path / "frames"
    frames.mkdir()
    empty = tmp_path / "empty"
    empty.mkdir()
    cell = tmp_path / "cell.toml"
    cell.write_text(resources.files("robots.data").joinpath(DEFAULT_CELL_FILE).read_text())
    return {
        "CLOUD": str(cloud), "FRAMES": str(frames), "EMPTY": str(empty), "CELL": str(cell),
        "OUT": str(tmp_path / "out" / "result"), "CKPT": str(tmp_path / "out" / "model.pt"),
        "MISSING": str(tmp_path / "missing.pt"), "DIR": str(tmp_path),
    }  # fmt: skip


BAD = [
    # (argv with placeholders, words the error must hold)
    ("grasp --cloud CLOUD --threads -1", "--threads: must be an integer >= 1, got -1"),
    ("grasp --cloud CLOUD --top 0", "--top"),
    ("grasp --cloud CLOUD --views 0", "--views"),
    ("grasp --cloud CLOUD --checkpoint MISSING", "--checkpoint: file"),
    ("grasp --cloud DIR", "--cloud"),
    ("grasp --cloud CLOUD --viewpoint 0 nan 1", "--viewpoint: 'nan' is not a finite number"),
    ("grasp --cloud CLOUD --viewpoint 0 1", "--viewpoint: expected 3 arguments"),
    ("train --data EMPTY --out CKPT --batch-size 0", "--batch-size"),
    ("train --data EMPTY --out CKPT --lr nan", "--lr: 'nan' is not a finite number"),
    ("train --data EMPTY --out CKPT --lr -0.1", "--lr: must be a positive number"),
    ("train --data EMPTY --out CKPT --minutes -1", "--minutes: must be a positive number"),
    ("train --data EMPTY --out CKPT --max-steps 0", "--max-steps"),
    ("train --data EMPTY --out CKPT --threads -1", "--threads"),
    ("train --data EMPTY --out CKPT --val-every 0", "--val-every"),
    ("train --data EMPTY --out CKPT --seed -2", "--seed"),
    ("train --data EMPTY --out CKPT --resume MISSING", "--resume"),
    ("train --data EMPTY --out CKPT --train-only head", "train_only names ['head']"),
    ("train --data EMPTY --out DIR", "--out: "),
    ("train --data MISSING --out CKPT", "--data: folder"),
    ("train --data EMPTY --out CKPT", "holds no object files"),
    ("dataset --out OUT --objects 0", "--objects"),
    ("dataset --out OUT --objects 2 --seed -1", "--seed"),
    ("dataset --out OUT --objects 2 --workers 0", "--workers"),
    ("dataset --out OUT --objects 2 --friction nan", "--friction"),
    ("dataset --out OUT --objects 2 --points 0", "--points"),
    ("dataset --out OUT --objects 2 --grasps 1", "--grasps"),
    ("dataset --out OUT --objects 2 --mesh-dir MISSING", "--mesh-dir"),
    ("dataset --out CLOUD --objects 2", "--out: "),
    ("perceive --frames FRAMES --points 0", "--points"),
    ("perceive --frames FRAMES --out OUT.txt", "--out: "),
    ("perceive --frames MISSING", "--frames"),
    ("plan --cloud CLOUD --top 0", "--top"),
    ("plan --cloud CLOUD --seed -3", "--seed"),
    ("plan --cloud CLOUD --cell MISSING", "--cell"),
    ("eval --pairs 0", "--pairs"),
    ("eval --grip-force 500", "--grip-force: must be within"),
    ("eval --timestep 0", "--timestep"),
    ("eval --workers 0", "--workers"),
    ("eval --target-size inf", "--target-size"),
    ("eval --out DIR", "--out: "),
    ("dry-run --attempts 0", "--attempts"),
    ("dry-run --seed -1", "--seed"),
    ("dry-run --preview OUT.png", "--preview: "),
    ("preview --top 0", "--top"),
    ("preview --out OUT.txt", "--out: "),
    ("run --config CELL --grip-force 5", "--grip-force"),
    ("run --config CELL --attempts 0", "--attempts"),
    ("run --config CELL --preview OUT.txt", "--preview: "),
    ("run --config MISSING", "--config"),
    ("info --config DIR", "--config"),
]


@pytest.mark.parametrize("argv, words", BAD, ids=[argv for argv, _ in BAD])
def test_a_bad_option_stops_the_command_before_any_work(files, capsys, argv, words):
    args = [files.get(word, word) for word in argv.split()]
    args = [arg.replace("OUT.", files["OUT"] + ".") if arg.startswith("OUT.") else arg for arg in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error:" in err
    assert words in err, err
    assert not Path(files["OUT"]).parent.exists()  # nothing was written


def test_an_int_gripper_host_is_refused_before_connecting(files, monkeypatch, capsys):
    def no_connection(host: str, frequency: float):
        raise AssertionError("an arm was connected although the hardware table is wrong")

    monkeypatch.setattr(ur_rtde_arm, "_rtde_receive", no_connection)
    monkeypatch.setattr(ur_rtde_arm, "_rtde_control", no_connection)
    text = Path(files["CELL"]).read_text()
    for side, host in (("left", "192.0.2.1"), ("right", "192.0.2.2")):
        text += f'[hardware.arms.{side}]\nkind = "ur_rtde"\nhost = "{host}"\n'
    text += '[hardware.grippers.left]\nkind = "robotiq_socket"\nhost = 5\n'
    text += '[hardware.grippers.right]\nkind = "robotiq_socket"\nhost = "192.0.2.2"\n'
    for camera, sync in (("kinect_left", "master"), ("kinect_right", "subordinate")):
        text += f'[hardware.cameras.{camera}]\nkind = "azure_kinect"\ndevice_id = {int(sync != "master")}\nsync = "{sync}"\n'
    Path(files["CELL"]).write_text(text)
    assert main(["run", "--config", files["CELL"], "--preview", files["OUT"] + ".html"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "[hardware.grippers.left].host must be a string, got 5" in err
    assert not Path(files["OUT"]).parent.exists()


def test_a_port_of_the_wrong_type_is_named(files, capsys):
    with pytest.raises(HardwareConfigError, match=r"grippers.left\].port must be an integer"):
        gripper_config_from_table("[hardware.grippers.left]", {"kind": "robotiq_socket", "host": "h", "port": "63352"})
    config = gripper_config_from_table("[g]", {"kind": "robotiq_socket", "host": "h", "socket_timeout": 2})
    assert config.socket_timeout == 2.0 and isinstance(config.socket_timeout, float)


def test_help_still_exits_zero(capsys):
    assert main(["grasp", "--help"]) == 0
    assert "--threads" in capsys.readouterr().out
