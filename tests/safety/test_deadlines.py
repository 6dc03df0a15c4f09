"""Defect 4: every connection and every reply has a deadline and a clear error.

- An RTDE controller that accepts the connection and then says nothing: a loopback
  server on the RTDE port, reached by ur_rtde's own classes (the default factories).
  ur_rtde's constructors block holding the interpreter lock, so this runs in a child
  process: a hang there must not hang the test run.
- A gripper server that trickles bytes without a line end, or floods them.
- A controller that stops answering mid-motion (servoJ never returns).
"""

from __future__ import annotations

import random
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from cell.backends.robotiq_socket import RobotiqSocketGripperConfig
from cell.backends.rtde_handshake import rtde_handshake
from cell.backends.ur_rtde_arm import URRTDEArmConfig
from cell.errors import DeviceConnectionError, HardwareConfigError
from cell.hardware import BimanualCell, make_arm, make_gripper, prefixed
from cell.hardware.factory import camera_config_from_table, make_camera
from robots.cell_config import load_cell_config
from tests.cell.test_ur_rtde_arm import HOME, FakeControl, FakeReceive
from tests.safety.test_arm_faults import _Gripper, _trajectory

RTDE_PORT = 30004  # ur_rtde's, fixed
REPO = Path(__file__).resolve().parents[2]
HANG_GUARD = 60.0  # [s] a test that is still blocked after this has found a hang (it never waits that long otherwise)


class SilentServer:
    """Accepts TCP connections on (host, port) and never sends a byte (or sends `reply` to each chunk)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, reply=None) -> None:
        self.reply = reply  # chunk -> bytes to send back, or None: silence
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind((host, port))
        self._server.listen(4)
        self.host, self.port = self._server.getsockname()
        self._stop = threading.Event()
        self._connections: list[socket.socket] = []
        self._thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self) -> None:
        self._server.settimeout(0.05)
        while not self._stop.is_set():
            try:
                connection, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            self._connections.append(connection)
            if self.reply is not None:
                threading.Thread(target=self._answer, args=(connection,), daemon=True).start()

    def _answer(self, connection: socket.socket) -> None:
        connection.settimeout(0.05)
        while not self._stop.is_set():
            try:
                chunk = connection.recv(1024)
            except TimeoutError:
                continue
            except OSError:
                return
            if not chunk:
                return
            try:
                self.reply(connection, chunk, self._stop)
            except OSError:
                return

    def __enter__(self) -> SilentServer:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5.0)
        for connection in self._connections:
            connection.close()
        self._server.close()


def _loopback_address() -> str:
    """A random address in 127/8 (all loopback on Linux), so the fixed RTDE port is free on it."""
    rng = random.Random()
    return f"127.{rng.randint(1, 254)}.{rng.randint(1, 254)}.{rng.randint(2, 254)}"


CHILD_CONNECT = """
import sys, time
from cell.backends.ur_rtde_arm import URRTDEArm, URRTDEArmConfig
from cell.errors import DeviceConnectionError
arm = URRTDEArm(URRTDEArmConfig(name="left_arm", host=sys.argv[1]))  # ur_rtde's own interfaces
try:
    arm.connect(read_only=True) if sys.argv[2] == "read_only" else arm.connect()
except DeviceConnectionError as error:
    print("error:", error, flush=True)
    sys.exit(3)
print("connected", flush=True)
"""


@pytest.mark.parametrize("mode", ["read_only", "commands"])
def test_an_rtde_controller_that_accepts_and_says_nothing_is_a_clear_error_not_a_hang(mode):
    pytest.importorskip("rtde_receive")
    host = _loopback_address()
    with SilentServer(host, RTDE_PORT):
        try:
            done = subprocess.run([sys.executable, "-c", CHILD_CONNECT, host, mode], cwd=REPO, capture_output=True, check=False,
                                  text=True, timeout=HANG_GUARD, env={"PYTHONPATH": str(REPO), "PATH": ""})  # fmt: skip
        except subprocess.TimeoutExpired:
            pytest.fail(f"connecting to a silent RTDE controller hung for {HANG_GUARD} s")
    assert done.returncode == 3, done.stdout + done.stderr
    assert host in done.stdout and "did not answer the RTDE handshake within 5.0 s" in done.stdout


def test_the_handshake_refuses_what_is_not_rtde():
    def flood(connection, chunk, stop):
        connection.sendall(b"x" * 8192)

    def refuse(connection, chunk, stop):
        connection.sendall(bytes([0, 4, ord("V"), 0]))  # version not accepted

    def accept(connection, chunk, stop):
        connection.sendall(bytes([0, 4, ord("M"), 0]) + bytes([0, 4, ord("V"), 1]))  # a text message first

    with SilentServer(reply=flood) as server, pytest.raises(DeviceConnectionError, match="not RTDE"):
        rtde_handshake(server.host, 2.0, server.port)
    with SilentServer(reply=refuse) as server, pytest.raises(DeviceConnectionError, match="refused RTDE protocol"):
        rtde_handshake(server.host, 2.0, server.port)
    with SilentServer(reply=accept) as server:
        rtde_handshake(server.host, 2.0, server.port)
    with SilentServer() as server, pytest.raises(DeviceConnectionError, match="within 0.2 s"):
        rtde_handshake(server.host, 0.2, server.port)


def _connect_in_thread(device) -> tuple[threading.Thread, dict]:
    outcome: dict = {}

    def connect() -> None:
        try:
            device.connect()
            outcome["connected"] = True
        except Exception as error:
            outcome["error"] = error

    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    return thread, outcome


def test_a_gripper_server_trickling_bytes_without_a_line_end_ends_at_the_deadline():
    def trickle(connection, chunk, stop):
        while not stop.wait(0.01):  # the fake's pace: one byte every 10 ms, never a line end
            connection.sendall(b"S")

    with SilentServer(reply=trickle) as server:
        gripper = make_gripper(RobotiqSocketGripperConfig(name="left_gripper", host="127.0.0.1", port=server.port,
                                                          socket_timeout=0.3))  # fmt: skip
        thread, outcome = _connect_in_thread(gripper)
        thread.join(HANG_GUARD)
        hung = thread.is_alive()
    assert not hung, "a trickling gripper server hung the connection"
    assert isinstance(outcome.get("error"), DeviceConnectionError)
    assert "did not send a whole reply within 0.3 s" in str(outcome["error"])
    assert not gripper.is_connected


def test_a_gripper_server_flooding_bytes_without_a_line_end_is_refused_at_a_bounded_size():
    def flood(connection, chunk, stop):
        connection.sendall(b"S" * 65536)

    with SilentServer(reply=flood) as server:
        gripper = make_gripper(RobotiqSocketGripperConfig(name="left_gripper", host="127.0.0.1", port=server.port))
        thread, outcome = _connect_in_thread(gripper)
        thread.join(HANG_GUARD)
    assert isinstance(outcome.get("error"), DeviceConnectionError)
    assert "without a line end" in str(outcome["error"])


class StallingControl(FakeControl):
    """servoJ stops returning after `stall_after` points, as a controller that stopped answering."""

    def __init__(self, q0: np.ndarray, stall_after: int) -> None:
        super().__init__(q0, period_sleep=0.0005)
        self.stall_after = stall_after
        self.release = threading.Event()

    def servoJ(self, q, speed, acceleration, t, lookahead, gain) -> bool:
        if len(self.servo) >= self.stall_after:
            self.release.wait(HANG_GUARD)
        return super().servoJ(q, speed, acceleration, t, lookahead, gain)


def test_a_controller_that_stops_answering_mid_motion_is_a_fault_and_stops_the_other_arm():
    left = StallingControl(HOME, stall_after=50)
    right = FakeControl(HOME, period_sleep=0.0005)
    controls = {"left": left, "right": right}
    arms = {
        side: make_arm(URRTDEArmConfig(name=prefixed(side, "arm"), host=f"10.0.0.{k + 1}", reply_timeout=0.2,
                                       control_factory=lambda h, f, c=controls[side]: c,
                                       receive_factory=lambda h, f, c=controls[side]: FakeReceive(c)))
        for k, side in enumerate(("left", "right"))
    }  # fmt: skip
    hardware = BimanualCell(arms, {s: _Gripper(prefixed(s, "gripper")) for s in ("left", "right")}, [])
    hardware.connect()
    outcome: dict = {}
    thread = threading.Thread(target=lambda: outcome.update(execution=hardware.execute(*_trajectory(4.0))), daemon=True)
    thread.start()
    thread.join(HANG_GUARD)
    hung = thread.is_alive()
    left.release.set()  # let the stuck call return
    thread.join(5.0)
    hardware.disconnect()
    assert not hung, "a silent controller hung the two-arm motion"
    execution = outcome["execution"]
    assert execution.results["left"].reason == "fault" and "stopped answering" in execution.results["left"].detail
    assert execution.results["right"].reason == "stopped" and len(right.servo) < 2001


@pytest.mark.parametrize("timeout_ms", [-1, 0, 10**9])
def test_a_camera_frame_wait_without_a_deadline_is_refused(timeout_ms):
    calibration = load_cell_config().camera("kinect_left")
    config = camera_config_from_table("[hardware.cameras.kinect_left]", {"name": "kinect_left", "kind": "azure_kinect",
                                      "timeout_ms": timeout_ms}, calibration=calibration)  # fmt: skip
    with pytest.raises(HardwareConfigError, match="timeout_ms"):
        make_camera(config)
