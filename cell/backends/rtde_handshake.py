"""The RTDE protocol-version handshake, with a deadline, before ur_rtde is let near a controller.

ur_rtde's interface constructors block inside C++ while holding Python's interpreter
lock: a controller that accepts the TCP connection and then says nothing freezes the
whole process (no thread, no signal handler runs again). So the backend first speaks the
first exchange of the protocol itself, on a plain socket with one overall deadline, and
constructs ur_rtde's interfaces only for a controller that answered it.

The exchange (UR's RTDE guide): every package is `uint16 size` (header included), `uint8
type`, payload, big-endian. The client sends RTDE_REQUEST_PROTOCOL_VERSION ('V', 86)
with `uint16 version`; the controller answers 'V' with `uint8 accepted`. Text messages
('M') that may come first are skipped.
"""

from __future__ import annotations

import socket
import struct
import time

from cell.errors import DeviceConnectionError

RTDE_PORT = 30004
PROTOCOL_VERSION = 2
REQUEST_PROTOCOL_VERSION = ord("V")
MAX_HANDSHAKE_BYTES = 4096  # a controller that sends more than this without answering is not speaking RTDE


def rtde_handshake(host: str, timeout: float, port: int = RTDE_PORT) -> None:
    """Connect to `host:port`, ask for RTDE protocol `PROTOCOL_VERSION`, and close.

    Raises:
        DeviceConnectionError: no connection, no answer within `timeout` [s] (from the
            start of the connection attempt), an answer that is not RTDE, or the
            version refused.
    """
    where = f"UR controller {host!r} (RTDE port {port})"
    deadline = time.monotonic() + timeout
    try:
        connection = socket.create_connection((host, port), timeout=timeout)
    except OSError as error:
        raise DeviceConnectionError(f"cannot reach {where}: {error}") from None
    with connection:
        try:
            connection.sendall(struct.pack(">HBH", 5, REQUEST_PROTOCOL_VERSION, PROTOCOL_VERSION))
            buffer = b""
            while True:
                while len(buffer) >= 3:
                    size, kind = struct.unpack(">HB", buffer[:3])
                    if size < 3:
                        raise DeviceConnectionError(
                            f"{where} answered with a malformed package (size {size}): not RTDE"
                        )
                    if len(buffer) < size:
                        break
                    package, buffer = buffer[:size], buffer[size:]
                    if kind == REQUEST_PROTOCOL_VERSION:
                        if size < 4 or package[3] != 1:
                            raise DeviceConnectionError(f"{where} refused RTDE protocol version {PROTOCOL_VERSION}")
                        return
                if len(buffer) > MAX_HANDSHAKE_BYTES:
                    raise DeviceConnectionError(
                        f"{where} sent {len(buffer)} bytes without answering the handshake: not RTDE"
                    )
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError
                connection.settimeout(left)
                chunk = connection.recv(1024)
                if not chunk:
                    raise DeviceConnectionError(f"{where} closed the connection during the RTDE handshake")
                buffer += chunk
        except TimeoutError:
            raise DeviceConnectionError(
                f"{where} accepted the connection but did not answer the RTDE handshake within {timeout} s; "
                "is the controller booted and RTDE enabled?"
            ) from None
        except OSError as error:
            raise DeviceConnectionError(f"{where}: the RTDE handshake failed: {error}") from None
