"""Defect 6: SIGTERM and SIGHUP, like Ctrl-C, stop both arms and leave the grippers as they are.

`cell run --execute --yes` runs in a child process on faked hardware
(tests/safety/fake_cell_process.py), which logs every stop the fake arms receive and
every gripper command. The test waits for the child to report that the arms stream,
sends the signal, and reads the log; it never sleeps.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cell.interrupt import StopSignal, stop_on_signals

REPO = Path(__file__).resolve().parents[2]
HANG_GUARD = 240.0  # [s] the child normally streams within ~20 s; past this it is stuck


def _wait_for_line(process: subprocess.Popen, wanted: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    buffer = b""
    while wanted.encode() not in buffer:
        left = deadline - time.monotonic()
        ready = select.select([process.stdout], [], [], max(left, 0.0))[0] if left > 0 else []
        if not ready:
            process.kill()
            pytest.fail(f"the child never printed {wanted!r}: {process.communicate()[1].decode()[-3000:]}")
        chunk = os.read(process.stdout.fileno(), 4096)
        if not chunk:
            pytest.fail(
                f"the child exited ({process.wait()}) before {wanted!r}: {process.stderr.read().decode()[-3000:]}"
            )
        buffer += chunk


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_stops_both_arms_and_leaves_the_grippers(signum, tmp_path):
    log = tmp_path / "devices.log"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, "-m", "tests.safety.fake_cell_process", str(tmp_path), str(log)],
                             cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        _wait_for_line(child, "STREAMING", HANG_GUARD)
        with open(log, "a") as marker:
            marker.write("SIGNAL\n")
        child.send_signal(signum)
        _, err = child.communicate(timeout=HANG_GUARD)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    lines = log.read_text().splitlines()
    after = lines[lines.index("SIGNAL") + 1 :]
    assert "left servoStop" in after and "right servoStop" in after, (lines, err.decode()[-2000:])
    assert not [line for line in after if line.startswith("gripper")]  # the grippers were left as they are
    assert child.returncode == 130 and b"interrupted" in err


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_stop_on_signals_stops_first_then_raises_once(signum):
    calls = []
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)}
    with pytest.raises(StopSignal, match=signal.Signals(signum).name):
        with stop_on_signals(lambda: calls.append("stop")):
            signal.raise_signal(signum)
    assert calls == ["stop"]
    assert {s: signal.getsignal(s) for s in before} == before  # the handlers found on entry are back

    calls.clear()
    with pytest.raises(StopSignal), stop_on_signals(lambda: calls.append("stop")):
        try:
            signal.raise_signal(signum)
        finally:  # a second signal during the clean-up stops again but does not cut it short
            signal.raise_signal(signal.SIGTERM)
            calls.append("clean-up finished")
    assert calls == ["stop", "stop", "clean-up finished"]
