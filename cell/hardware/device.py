"""The lifecycle every device shares: connect, disconnect, is_connected, context manager.

A device can be connected read-only: it reports its state but refuses every command,
and its backend opens no connection that could command it (no RTDE control session, no
gripper activation). `enable_commands()` later opens what commanding needs; the
pick-lift routine calls it only after the operator's go-ahead.
"""

from __future__ import annotations

import abc
from typing import Any

from cell.errors import DeviceNotConnectedError, ReadOnlyDeviceError


class Device(abc.ABC):
    """Base of arms, grippers and cameras.

    Subclasses implement `_connect` and `_disconnect` (reading `self.read_only` in
    `_connect`), and `_enable_commands` where commanding needs more than reading; the
    base class keeps the state, makes connect and disconnect idempotent, and raises
    `DeviceNotConnectedError` from `require_connected` and `ReadOnlyDeviceError` from
    `require_commandable`.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._connected = False
        self._read_only = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def read_only(self) -> bool:
        """Connected for reading only: every command is refused."""
        return self._read_only

    def connect(self, read_only: bool = False) -> None:
        """Open the device; `read_only`: state only, nothing that could command it.

        Connecting an already read-only device with `read_only=False` enables commands.
        """
        if self._connected:
            if self._read_only and not read_only:
                self.enable_commands()
            return
        self._read_only = read_only
        self._connect()
        self._connected = True

    def enable_commands(self) -> None:
        """Open what commanding needs on a read-only connection (no-op when it can command)."""
        self.require_connected()
        if self._read_only:
            self._read_only = False  # the backend's own commands (e.g. an activation) may run now
            try:
                self._enable_commands()
            except BaseException:
                self._read_only = True
                raise

    def _enable_commands(self) -> None:  # noqa: B027 (an optional hook: most backends need none)
        """Backends whose read-only connection cannot command override this."""

    def disconnect(self) -> None:
        if not self._connected:
            return
        try:
            self._disconnect()
        finally:
            self._connected = False

    def require_connected(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{type(self).__name__} {self.name!r} is not connected; call connect() first")

    def require_commandable(self) -> None:
        self.require_connected()
        self.refuse_if_read_only()

    def refuse_if_read_only(self) -> None:
        """Raise `ReadOnlyDeviceError` on a read-only connection (backends check this before any command)."""
        if self._read_only:
            raise ReadOnlyDeviceError(
                f"{type(self).__name__} {self.name!r} is connected read-only and takes no command "
                "(`cell run` commands only with --execute and the operator's go-ahead)"
            )

    @abc.abstractmethod
    def _connect(self) -> None: ...

    @abc.abstractmethod
    def _disconnect(self) -> None: ...

    def __enter__(self) -> Device:
        self.connect()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.disconnect()

    def __repr__(self) -> str:
        state = ("connected read-only" if self._read_only else "connected") if self._connected else "disconnected"
        return f"{type(self).__name__}({self.name!r}, {state})"
