"""A Robotiq 2F-140 through the Robotiq URCap's socket on the UR controller (port 63352).

The protocol is ASCII lines: `SET <VAR> <n> [<VAR> <n> ...]` answered by `ack`, and
`GET <VAR>` answered by `<VAR> <n>`. The variables used here:

- ACT: activation (1 = activate); STA: status (0 reset, 1 activating, 3 active);
- GTO: go to the requested position; POS: requested/actual position 0 (open) .. 255
  (closed); PRE: the position request the gripper has taken; SPE, FOR: speed and force
  0..255;
- OBJ: 0 moving, 1 stopped on an object while opening, 2 stopped on an object while
  closing, 3 at the requested position (nothing in the way);
- FLT: fault code (0 = none).

Activation follows the URCap's sequence: reset (ACT 0, ATR 0) until STA 0, then ACT 1
until STA 3. Activation makes the fingers travel, so a read-only connection does not
activate: it only reads (`GET`), and `enable_commands()` activates.

Deadlines: connecting, and every reply line as a whole, must finish within
`socket_timeout`; a reply longer than `MAX_REPLY_BYTES` without a line end is refused
(a server that trickles bytes can hold the routine no longer than one deadline).
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass

from cell.errors import DeviceConnectionError, GripperFaultError, HardwareConfigError
from cell.hardware.gripper import Gripper, GripperDeviceConfig, GripResult
from cell.hardware.safety import GripCommand
from robots import robotiq_2f140

DEFAULT_PORT = 63352
FAULTS: dict[int, str] = {
    0x05: "action delayed: activation must complete first",
    0x07: "the activation bit must be set before moving",
    0x08: "maximum operating temperature exceeded",
    0x09: "no communication for 1 s",
    0x0A: "under minimum operating voltage",
    0x0B: "automatic release in progress",
    0x0C: "internal fault",
    0x0D: "activation fault: check for obstructions",
    0x0E: "overcurrent triggered",
    0x0F: "automatic release completed",
}
MAX_REPLY_BYTES = 256  # the longest answer is a few bytes ("POS 255")
OBJ_MOVING, OBJ_DETECTED_OPENING, OBJ_DETECTED_CLOSING, OBJ_AT_POSITION = 0, 1, 2, 3
STA_ACTIVE = 3


@dataclass(frozen=True)
class RobotiqSocketGripperConfig(GripperDeviceConfig):
    """A 2F-140 behind a UR controller's Robotiq URCap.

    open_count / closed_count: the POS counts at full opening (0.140 m) and fully
    closed (0 m); the mapping in between is linear.
    poll_period [s]: how often motion status is polled.
    socket_timeout [s]: deadline to connect and for each whole reply line.
    """

    kind: str = "robotiq_socket"
    host: str = ""
    port: int = DEFAULT_PORT
    socket_timeout: float = 2.0
    activation_timeout: float = 10.0
    poll_period: float = 0.01
    open_count: int = 0
    closed_count: int = 255

    def __post_init__(self) -> None:
        if not self.host:
            raise HardwareConfigError(f"robotiq_socket gripper {self.name!r} needs `host` (the UR controller's IP)")
        if not 0 < self.port < 65536:
            raise HardwareConfigError(f"port {self.port} is not a TCP port (1..65535)")
        for name in ("socket_timeout", "activation_timeout"):
            value = getattr(self, name)
            if not 0 < value <= 60:
                raise HardwareConfigError(f"{name} must be in (0, 60] s (a deadline), got {value!r}")
        if not 0 <= self.open_count < self.closed_count <= 255:
            raise HardwareConfigError(
                f"open_count {self.open_count} and closed_count {self.closed_count} must satisfy 0 <= open < closed <= 255"
            )


class RobotiqSocketGripper(Gripper):
    """The 2F-140 over the URCap socket."""

    config: RobotiqSocketGripperConfig

    def __init__(self, config: RobotiqSocketGripperConfig) -> None:
        super().__init__(config)
        self._socket: socket.socket | None = None
        self._buffer = b""
        self._lock = threading.Lock()
        self._last_command: GripCommand | None = None
        self._last_request = 0

    # -- unit conversion ----------------------------------------------------------------
    def width_to_count(self, width: float) -> int:
        """Opening [m] -> POS count."""
        c = self.config
        fraction = 1.0 - float(width) / robotiq_2f140.MAX_OPENING
        return int(round(c.open_count + fraction * (c.closed_count - c.open_count)))

    def count_to_width(self, count: int) -> float:
        """POS count -> opening [m]."""
        c = self.config
        fraction = (min(max(count, c.open_count), c.closed_count) - c.open_count) / (c.closed_count - c.open_count)
        return float((1.0 - fraction) * robotiq_2f140.MAX_OPENING)

    @staticmethod
    def force_to_count(force: float) -> int:
        lo, hi = robotiq_2f140.GRIP_FORCE_RANGE
        return int(round(255 * (force - lo) / (hi - lo)))

    @staticmethod
    def speed_to_count(speed: float) -> int:
        lo, hi = robotiq_2f140.SPEED_RANGE
        return int(round(255 * (speed - lo) / (hi - lo)))

    # -- the wire -----------------------------------------------------------------------
    def _readline(self) -> str:
        """The next reply line, whole within `socket_timeout` [s] of asking."""
        if self._socket is None:
            raise DeviceConnectionError(f"gripper {self.name!r} has no open connection")
        where = f"gripper {self.name!r} at {self.config.host}:{self.config.port}"
        deadline = time.monotonic() + self.config.socket_timeout
        while b"\n" not in self._buffer:
            if len(self._buffer) > MAX_REPLY_BYTES:
                raise DeviceConnectionError(
                    f"{where} sent {len(self._buffer)} bytes without a line end (a reply is at most {MAX_REPLY_BYTES}): "
                    "is that the Robotiq URCap socket?"
                )
            left = deadline - time.monotonic()
            try:
                if left <= 0:
                    raise TimeoutError
                self._socket.settimeout(left)
                chunk = self._socket.recv(1024)
            except TimeoutError:
                raise DeviceConnectionError(
                    f"{where} did not send a whole reply within {self.config.socket_timeout} s"
                    + (f" (got {self._buffer[:40]!r} without a line end)" if self._buffer else "")
                ) from None
            except OSError as error:
                raise DeviceConnectionError(f"{where}: the connection failed: {error}") from None
            if not chunk:
                raise DeviceConnectionError(f"gripper {self.name!r}: the URCap closed the connection")
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return line.decode("ascii", errors="replace").strip()

    def _transact(self, line: str) -> str:
        if self._socket is None:
            raise DeviceConnectionError(f"gripper {self.name!r} has no open connection; call connect() first")
        with self._lock:
            try:
                self._socket.sendall((line + "\n").encode("ascii"))
            except OSError as error:
                raise DeviceConnectionError(f"gripper {self.name!r}: cannot send {line!r}: {error}") from None
            return self._readline()

    def set(self, **variables: int) -> None:
        """`SET VAR n ...` in one line (atomic on the gripper); raises unless acknowledged.

        Refused (`ReadOnlyDeviceError`) on a read-only connection: it never sends a SET.
        """
        self.refuse_if_read_only()
        line = "SET " + " ".join(f"{k.upper()} {int(v)}" for k, v in variables.items())
        reply = self._transact(line)
        if reply != "ack":
            raise GripperFaultError(f"gripper {self.name!r} answered {reply!r} to {line!r} (expected 'ack')")

    def get(self, variable: str) -> int:
        """`GET VAR` -> its integer value."""
        variable = variable.upper()
        reply = self._transact(f"GET {variable}")
        parts = reply.split()
        if len(parts) != 2 or parts[0] != variable:
            raise GripperFaultError(f"gripper {self.name!r} answered {reply!r} to 'GET {variable}'")
        try:
            return int(parts[1])
        except ValueError:
            raise GripperFaultError(f"gripper {self.name!r} answered {reply!r}: not a number") from None

    # -- lifecycle ----------------------------------------------------------------------
    def _connect(self) -> None:
        try:
            self._socket = socket.create_connection((self.config.host, self.config.port), self.config.socket_timeout)
        except OSError as error:
            raise DeviceConnectionError(
                f"cannot reach the Robotiq URCap at {self.config.host}:{self.config.port}: {error}"
            ) from None
        self._buffer = b""
        try:
            self.get("STA")  # it answers; a read-only connection sends nothing else
            if not self.read_only:
                self._activate()
        except BaseException:
            self._close_socket()
            raise

    def _enable_commands(self) -> None:
        self._activate()

    def _wait_for(self, variable: str, value: int, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while self.get(variable) != value:
            if time.monotonic() > deadline:
                raise GripperFaultError(f"gripper {self.name!r}: {variable} did not become {value} within {timeout} s")
            time.sleep(self.config.poll_period)

    def _activate(self) -> None:
        """Reset, then activate, waiting for each (the URCap's own sequence)."""
        if self.get("STA") == STA_ACTIVE and self.get("ACT") == 1:
            return
        self.set(ACT=0, ATR=0)
        self._wait_for("ACT", 0, self.config.activation_timeout)
        self._wait_for("STA", 0, self.config.activation_timeout)
        self.set(ACT=1, ATR=0)
        self._wait_for("ACT", 1, self.config.activation_timeout)
        self._wait_for("STA", STA_ACTIVE, self.config.activation_timeout)
        fault = self.get("FLT")
        if fault:
            raise GripperFaultError(
                f"gripper {self.name!r} activation failed: fault {fault}: {FAULTS.get(fault, 'unknown')}"
            )

    def _close_socket(self) -> None:
        if self._socket is not None:
            try:
                self._socket.close()
            finally:
                self._socket = None

    def _disconnect(self) -> None:
        self._close_socket()

    # -- motion -------------------------------------------------------------------------
    def _command(self, command: GripCommand) -> None:
        count = self.width_to_count(command.width)
        self.set(POS=count, SPE=self.speed_to_count(command.speed), FOR=self.force_to_count(command.force), GTO=1)
        self._last_command, self._last_request = command, count

    def _wait(self, timeout: float) -> GripResult:
        command = self._last_command
        if command is None:
            return GripResult(False, self._read_width(), GripCommand(self._read_width(), 0.0, 0.0, False), None)
        deadline = time.monotonic() + timeout
        # The request is taken once PRE echoes it; only then does OBJ describe this motion.
        while self.get("PRE") != self._last_request:
            if time.monotonic() > deadline:
                return GripResult(False, self._read_width(), command, "the gripper did not take the position request")
            time.sleep(self.config.poll_period)
        while True:
            obj = self.get("OBJ")
            if obj != OBJ_MOVING:
                break
            if time.monotonic() > deadline:
                return GripResult(False, self._read_width(), command, f"motion did not end within {timeout} s")
            time.sleep(self.config.poll_period)
        fault = self._read_fault()
        return GripResult(obj in (OBJ_DETECTED_OPENING, OBJ_DETECTED_CLOSING), self._read_width(), command, fault)

    def _read_width(self) -> float:
        return self.count_to_width(self.get("POS"))

    def _read_object_detected(self) -> bool:
        return self.get("OBJ") in (OBJ_DETECTED_OPENING, OBJ_DETECTED_CLOSING)

    def _read_fault(self) -> str | None:
        code = self.get("FLT")
        if code == 0:
            return None
        return f"fault {code}: {FAULTS.get(code, 'unknown fault')}"
