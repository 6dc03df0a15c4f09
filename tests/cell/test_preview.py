"""The meshcat preview page, opened in real headless Chromium."""

from __future__ import annotations

import shutil
import subprocess
import urllib.request

import numpy as np
import pytest
from PIL import Image

from cell.errors import CellError
from cell.preview import PreviewContent, build_scene, gripper_segments, meshcat_visualizer, quality_color, write_preview
from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp, Grasp
from robots import load_cell
from tests.cell.scripted_plan import BAR, bar_pair, scripted_plan

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def cell():
    return load_cell()


def _screenshot(html_path, tmp_path) -> tuple[np.ndarray, str]:
    """The page rendered at 800 x 600 (RGB) and Chromium's log (JavaScript console lines included)."""
    png = tmp_path / f"{html_path.stem}.png"
    command = [
        CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--enable-logging=stderr", "--v=0",
        f"--user-data-dir={tmp_path / 'chromium-profile'}", f"--screenshot={png}", "--window-size=800,600",
        "--virtual-time-budget=5000", html_path.resolve().as_uri(),
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=90, check=False)
    assert png.is_file(), f"chromium wrote no screenshot: {done.stderr[-2000:]}"
    return np.asarray(Image.open(png).convert("RGB"), dtype=np.float64), done.stderr


def _brown_fraction(image: np.ndarray) -> float:
    """Share of pixels coloured like the table top (r > g > b, clearly warm)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return float(np.mean((r > g + 10) & (g > b + 10) & (r - b > 40)))


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (setup.sh installs it with apt-get)")
def test_preview_page_draws_the_cell_in_chromium(cell, tmp_path):
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.5, 0.5, (1500, 3)) * np.array(BAR) + np.array([0.0, 0.0, BAR[2] / 2])
    pair = bar_pair()
    worse = BimanualGrasp(Grasp(pair.first.pose, 0.08), Grasp(pair.second.pose, 0.08), 0.2)
    plan = scripted_plan(cell, GraspCandidates.from_pairs([pair]), points, cell.q_home)
    content = PreviewContent(cell=cell, points=points, pairs=(pair, worse), chosen=pair, plan=plan, fps=4.0)
    page = tmp_path / "preview.html"
    with meshcat_visualizer() as vis:  # the live server (`--serve`) and the static page from the same scene
        counts = build_scene(vis, content)
        url = vis.url()
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as live:
            assert live.status == 200 and b"<html" in live.read(2000).lower()
        page.write_text(vis.static_html())
        server = vis.window.server_proc
    assert server.poll() is not None  # the server was stopped
    assert counts["points"] == 1500 and counts["pairs"] == 2 and counts["frames"] == int(plan.duration * 4) + 1
    html = page.read_text()
    assert "<script" in html and 'src="http' not in html  # self-contained: no script fetched from a server

    shot, log = _screenshot(page, tmp_path)
    console = [line for line in log.splitlines() if ":CONSOLE" in line]
    assert not [line for line in console if "Uncaught" in line or "rror" in line], console
    assert shot.shape == (600, 800, 3)
    assert shot.std(axis=(0, 1)).mean() > 10.0  # not a blank page
    assert _brown_fraction(shot) > 0.05  # the table is drawn
    cloud_blue = np.mean((shot[..., 2] > 150) & (shot[..., 0] < 90) & (shot[..., 1] > 90) & (shot[..., 1] < 190))
    assert cloud_blue > 0.0005  # the cloud / chosen pair is drawn
    grey = np.mean(
        (np.abs(shot[..., 0] - shot[..., 1]) < 8) & (np.abs(shot[..., 1] - shot[..., 2]) < 8) & (shot[..., 0] > 120)
    )
    assert grey > 0.01  # the arms are drawn


def test_colours_and_gripper_lines():
    colors = quality_color(np.array([0.2, 0.5, 0.9]))
    assert colors[0, 0] > colors[2, 0] and colors[2, 1] > colors[0, 1]  # low red, high green
    T = np.eye(4)
    T[:3, 3] = (0.1, 0.2, 0.3)
    segments = gripper_segments(T, 0.1)
    assert segments.shape == (8, 3)
    np.testing.assert_allclose(segments[4], (0.05, 0.2, 0.3))  # a finger base, width / 2 along x
    with pytest.raises(CellError, match="html"):
        write_preview("preview.png", PreviewContent(cell=None))
