"""The meshcat server behind the preview: bound to loopback unless asked, and never orphaned.

meshcat 0.3.2's own server (`meshcat.servers.zmqserver`) serves its web page on every
interface (tornado's `listen(port)` binds 0.0.0.0 and [::]) and is started in a session
of its own, so a SIGTERM to the program leaves it running. This module runs the same
bridge with the web page bound to `--host` (127.0.0.1 by default; its ZeroMQ socket,
which only this program talks to, is always on 127.0.0.1), and the server ends itself
when the program that started it is gone (it polls its parent's pid), whatever way that
program ended. `start_server` launches it and reads its addresses with a deadline.

Run as `python -m cell.preview_server --host H --parent PID`.
"""

from __future__ import annotations

import argparse
import os
import select
import subprocess
import sys
import time
import warnings
from typing import NamedTuple

from cell.errors import CellError

LOOPBACK = "127.0.0.1"
PARENT_POLL_MS = 500  # how often the server checks that its parent still runs
START_TIMEOUT = 20.0  # [s] longest wait for the server to report its addresses


class PreviewServer(NamedTuple):
    """A running server: its process, the ZeroMQ address the visualizer talks to, the page's URL."""

    process: subprocess.Popen
    zmq_url: str
    web_url: str


def start_server(host: str = LOOPBACK, timeout: float = START_TIMEOUT) -> PreviewServer:
    """Start the server process for a page on `host`; raises `CellError` if it does not come up in `timeout` [s]."""
    command = [sys.executable, "-u", "-m", "cell.preview_server", "--host", host, "--parent", str(os.getpid())]
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
        env=env,
        start_new_session=True,
    )
    try:
        found = _read_addresses(process, timeout)
    except BaseException:
        stop_server(process)
        raise
    return PreviewServer(process, found["zmq_url"], found["web_url"])


def _read_addresses(process: subprocess.Popen, timeout: float) -> dict[str, str]:
    deadline = time.monotonic() + timeout
    stdout = process.stdout
    if stdout is None:
        raise CellError("the meshcat preview server was started without a pipe on its stdout")
    found: dict[str, str] = {}
    buffer = b""
    while len(found) < 2:
        left = deadline - time.monotonic()
        if left <= 0:
            raise CellError(f"the meshcat preview server did not start within {timeout} s")
        ready, _, _ = select.select([stdout], [], [], left)
        if not ready:
            continue
        chunk = os.read(stdout.fileno(), 4096)
        if not chunk:
            raise CellError(f"the meshcat preview server exited at start (exit code {process.wait()})")
        buffer += chunk
        *lines, buffer = buffer.split(b"\n")
        for line in lines:
            key, _, value = line.decode("utf-8", errors="replace").strip().partition("=")
            if key in ("zmq_url", "web_url"):
                found[key] = value
    return found


def stop_server(process: subprocess.Popen, timeout: float = 5.0) -> None:
    """Terminate the server process and reap it (killed if it does not end within `timeout` [s])."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=timeout)
    if process.stdout is not None:
        process.stdout.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="meshcat server for the BiGrasp Cell preview")
    parser.add_argument("--host", default=LOOPBACK, help="address the web page is served on (default: 127.0.0.1)")
    parser.add_argument("--parent", type=int, default=None, help="exit when this process is gone")
    args = parser.parse_args(argv)
    with warnings.catch_warnings():  # meshcat's server module imports a deprecated pyzmq module
        warnings.simplefilter("ignore", DeprecationWarning)
        import tornado.ioloop  # the server process alone needs tornado and meshcat
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class BoundBridge(ZMQWebSocketBridge):
        """meshcat's bridge with its web application listening on `web_host` only."""

        def __init__(self, web_host: str) -> None:
            self.web_host = web_host
            super().__init__(host=LOOPBACK)

        def make_app(self):  # type: ignore[no-untyped-def]
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kw: listen(port, address=self.web_host, **kw)
            return app

    bridge = BoundBridge(args.host)
    if args.host not in ("0.0.0.0", "::", ""):  # a wildcard page is still reached on loopback
        shown = f"[{args.host}]" if ":" in args.host else args.host
        bridge.web_url = bridge.web_url.replace(f"//{LOOPBACK}:", f"//{shown}:")
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    sys.stdout.flush()
    if args.parent is not None:

        def parent_gone() -> None:
            if os.getppid() != args.parent:
                tornado.ioloop.IOLoop.current().stop()

        tornado.ioloop.PeriodicCallback(parent_gone, PARENT_POLL_MS).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
