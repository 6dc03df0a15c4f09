"""Defect 7: the preview server listens on loopback unless asked, and is stopped on every exit.

The listening sockets are read from /proc/net/tcp{,6} (Linux); the SIGTERM case runs
`cell preview`'s `serve` in a child process and checks its server process is gone after.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest

from cell.preview import meshcat_visualizer

REPO = Path(__file__).resolve().parents[2]
HANG_GUARD = 120.0
LISTEN = "0A"

pytestmark = pytest.mark.skipif(not Path("/proc/net/tcp").is_file(), reason="reads Linux's /proc/net/tcp")


def _ipv4(hex_address: str) -> str:
    return socket.inet_ntop(socket.AF_INET, bytes.fromhex(hex_address)[::-1])


def _ipv6(hex_address: str) -> str:
    raw = bytes.fromhex(hex_address)
    return socket.inet_ntop(socket.AF_INET6, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4)))


def listening_addresses(port: int) -> set[str]:
    """Addresses with a socket listening on TCP `port` on this machine."""
    found = set()
    for table, decode in (("/proc/net/tcp", _ipv4), ("/proc/net/tcp6", _ipv6)):
        if not Path(table).is_file():
            continue
        for row in Path(table).read_text().splitlines()[1:]:
            local, state = row.split()[1], row.split()[3]
            address, port_hex = local.rsplit(":", 1)
            if state == LISTEN and int(port_hex, 16) == port:
                found.add(decode(address))
    return found


def _ports(vis) -> tuple[int, int]:
    return urlparse(vis.url()).port, urlparse(vis.window.zmq_url).port


def test_the_preview_server_listens_on_loopback_only():
    with meshcat_visualizer() as vis:
        web, zmq = _ports(vis)
        assert listening_addresses(web) == {"127.0.0.1"}, listening_addresses(web)
        assert listening_addresses(zmq) == {"127.0.0.1"}
        server = vis.window.server_proc
    assert server.poll() is not None and listening_addresses(web) == set()


def test_another_host_only_when_asked():
    with meshcat_visualizer(host="0.0.0.0") as vis:
        web, zmq = _ports(vis)
        assert listening_addresses(web) == {"0.0.0.0"}
        assert listening_addresses(zmq) == {"127.0.0.1"}  # the command socket stays private


CHILD_SERVE = """
from cell.commands.preview import serve
from cell.preview import PreviewContent
from robots import load_cell
serve(PreviewContent(cell=load_cell()))
"""


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.is_file() else []


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    try:
        state = next(line for line in status.read_text().splitlines() if line.startswith("State:"))
    except (FileNotFoundError, StopIteration):
        return False
    return "zombie" not in state


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_to_cell_preview_serve_stops_its_server(signum):
    child = subprocess.Popen([sys.executable, "-c", CHILD_SERVE], cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    servers: list[int] = []
    try:
        deadline, buffer = time.monotonic() + HANG_GUARD, b""
        while b"meshcat: http" not in buffer:
            ready = select.select([child.stderr], [], [], max(deadline - time.monotonic(), 0.0))[0]
            chunk = os.read(child.stderr.fileno(), 4096) if ready else b""
            if not chunk:
                pytest.fail(f"`serve` never reported its URL: {buffer.decode()[-2000:]}")
            buffer += chunk
        url = buffer.decode().split("meshcat: ", 1)[1].split()[0]
        servers = _children(child.pid)
        assert servers, "the server is a child of the serving process"
        child.send_signal(signum)
        child.wait(timeout=HANG_GUARD)
        port = urlparse(url).port
        assert not any(_alive(pid) for pid in servers), "the preview server outlived the process that started it"
        assert listening_addresses(port) == set()
    finally:
        for pid in servers:  # an orphan of a failed run: this test's own grandchild, by pid
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if child.poll() is None:
            child.kill()
            child.wait()
