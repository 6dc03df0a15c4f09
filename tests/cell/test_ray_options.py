"""`--ray [ADDRESS]` of `cell dataset` (and `cell eval`): checked while parsing, Ray imported only when asked."""

from __future__ import annotations

import sys

import pytest

from cell.cli import main

COMMANDS = {  # each command's arguments besides --ray, and what it must not create
    "dataset": lambda tmp: (["dataset", "--out", str(tmp / "made"), "--objects", "2"], tmp / "made"),
    "eval": lambda tmp: (
        ["eval", "--objects", "long_board", "--methods", "distance", "--out", str(tmp / "made")],
        tmp / "made",
    ),
}


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--ray", "head"], "'head' is not a Ray address; give auto, local, HOST:PORT or ray://HOST:PORT"),
        (["--ray", "ray://head:port"], "is not a Ray address"),
        (["--ray", "head:70000"], "is not a Ray address"),
        (["--workers", "2", "--ray"], "argument --ray: not allowed with argument --workers"),
    ],
)
def test_a_bad_ray_option_is_refused_while_parsing(tmp_path, capsys, command, extra, words):
    argv, made = COMMANDS[command](tmp_path)
    assert main([*argv, *extra]) == 2 and words in capsys.readouterr().err
    assert not made.exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_without_ray_installed_the_option_says_how_to_install_it_before_any_work(
    tmp_path, capsys, monkeypatch, command
):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    argv, made = COMMANDS[command](tmp_path)
    code = main([*argv, "--ray"])
    err = capsys.readouterr().err
    assert code == 2 and "--ray needs Ray, an optional extra: pip install" in err and "Traceback" not in err
    assert not made.exists()


def test_the_commands_do_not_import_ray_unless_asked():
    import subprocess

    script = (
        "import sys; from cell.cli import build_parser; import sim_cell.dataset_generation, cell.evaluation; "
        "build_parser(); sys.exit(10 if 'ray' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", script], capture_output=True).returncode == 0
