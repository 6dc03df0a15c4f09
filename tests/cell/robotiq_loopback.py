"""A loopback TCP server that speaks the Robotiq URCap socket protocol, for tests.

It models the gripper's state machine: activation (ACT/STA), position requests
(POS/SPE/FOR with GTO), finger motion at the requested speed, an optional object that
stops the fingers while closing (OBJ 2), and injectable faults. It listens on
127.0.0.1 with an ephemeral port, serves one client at a time, and stops itself after
`lifetime` seconds at the latest.
"""

from __future__ import annotations

import socket
import threading
import time


class LoopbackRobotiq:
    def __init__(self, object_count: int | None = None, lifetime: float = 30.0, activation_delay: float = 0.05) -> None:
        self.object_count = object_count  # POS count at which closing fingers meet an object
        self.activation_delay = activation_delay
        self.lifetime = lifetime
        self.fault = 0
        self.ignore_activation = False
        self.received: list[str] = []
        self._vars = {
            "ACT": 0,
            "GTO": 0,
            "ATR": 0,
            "POS": 0,
            "PRE": 0,
            "SPE": 255,
            "FOR": 255,
            "STA": 0,
            "OBJ": 3,
            "FLT": 0,
        }
        self._position = 0.0
        self._t_last = time.monotonic()
        self._activate_at: float | None = None
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind(("127.0.0.1", 0))
        self._server.listen(1)
        self._server.settimeout(0.1)
        self.port = self._server.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._lock = threading.Lock()
        self._requested = 0

    # -- physics of the fake ------------------------------------------------------------
    def _advance(self) -> None:
        now = time.monotonic()
        dt, self._t_last = now - self._t_last, now
        v = self._vars
        if self._activate_at is not None and now >= self._activate_at:
            v["STA"], self._activate_at = 3, None
        if v["STA"] != 3 or v["GTO"] != 1:
            return
        target = self._requested
        rate = 200.0 + 2000.0 * v["SPE"] / 255.0  # counts per second
        step = rate * dt
        blocked_at = None
        if self.object_count is not None and target > self._position and target > self.object_count:
            blocked_at = self.object_count
        goal = target if blocked_at is None else blocked_at
        if abs(goal - self._position) <= step:
            self._position = float(goal)
            if blocked_at is not None:
                v["OBJ"] = 2
            else:
                v["OBJ"] = 3
        else:
            self._position += step if goal > self._position else -step
            v["OBJ"] = 0
        v["POS"] = int(round(self._position))

    def _handle(self, line: str) -> str:
        self.received.append(line)
        parts = line.split()
        with self._lock:
            self._advance()
            v = self._vars
            if len(parts) == 2 and parts[0] == "GET" and parts[1] in v:
                if parts[1] == "FLT":
                    return f"FLT {self.fault:02d}"
                return f"{parts[1]} {v[parts[1]]}"
            if parts and parts[0] == "SET" and len(parts) % 2 == 1 and len(parts) > 1:
                pairs = dict(zip(parts[1::2], (int(x) for x in parts[2::2])))
                if any(k not in v for k in pairs):
                    return "?"
                for key, value in pairs.items():
                    if key == "ACT":
                        v["ACT"] = value
                        if value == 0:
                            v["STA"], self._activate_at = 0, None
                        elif not self.ignore_activation:
                            v["STA"], self._activate_at = 1, time.monotonic() + self.activation_delay
                    elif key == "POS":
                        self._requested = max(0, min(255, value))
                        v["PRE"] = self._requested
                        v["OBJ"] = 0
                    elif key in ("SPE", "FOR", "GTO", "ATR"):
                        v[key] = max(0, min(255, value))
                return "ack"
        return "?"

    def _serve(self) -> None:
        deadline = time.monotonic() + self.lifetime
        while not self._stop.is_set() and time.monotonic() < deadline:
            try:
                conn, _ = self._server.accept()
            except TimeoutError:
                continue
            conn.settimeout(0.1)
            buffer = b""
            with conn:
                while not self._stop.is_set() and time.monotonic() < deadline:
                    try:
                        chunk = conn.recv(1024)
                    except TimeoutError:
                        continue
                    if not chunk:
                        break
                    buffer += chunk
                    while b"\n" in buffer:
                        raw, buffer = buffer.split(b"\n", 1)
                        conn.sendall((self._handle(raw.decode().strip()) + "\n").encode())
        self._server.close()

    def __enter__(self) -> LoopbackRobotiq:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)
