"""`--ray [ADDRESS]` of `cell dataset` (and `cell eval`): checked while parsing, Ray imported only when asked."""

from __future__ import annotations

import sys

import pytest

from cell.cli import main


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--ray", "head"], "'head' is not a Ray address; give auto, local, HOST:PORT or ray://HOST:PORT"),
        (["--ray", "ray://head:port"], "is not a Ray address"),
        (["--ray", "head:70000"], "is not a Ray address"),
        (["--workers", "2", "--ray"], "argument --ray: not allowed with argument --workers"),
    ],
)
def test_a_bad_ray_option_is_refused_while_parsing(tmp_path, capsys, extra, words):
    code = main(["dataset", "--out", str(tmp_path / "data"), "--objects", "2", *extra])
    assert code == 2 and words in capsys.readouterr().err
    assert not (tmp_path / "data").exists()


def test_without_ray_installed_the_option_says_how_to_install_it_before_any_work(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    code = main(["dataset", "--out", str(tmp_path / "data"), "--objects", "2", "--ray"])
    err = capsys.readouterr().err
    assert code == 2 and "--ray needs Ray, an optional extra: pip install" in err and "Traceback" not in err
    assert not (tmp_path / "data").exists()


def test_the_commands_do_not_import_ray_unless_asked():
    import subprocess

    script = (
        "import sys; from cell.cli import build_parser; import sim_cell.dataset_generation, cell.commands.dataset; "
        "build_parser(); sys.exit(10 if 'ray' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", script], capture_output=True).returncode == 0
