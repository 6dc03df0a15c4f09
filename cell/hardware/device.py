"""The lifecycle every device shares: connect, disconnect, is_connected, context manager."""

from __future__ import annotations

import abc
from typing import Any

from cell.errors import DeviceNotConnectedError


class Device(abc.ABC):
    """Base of arms, grippers and cameras.

    Subclasses implement `_connect` and `_disconnect`; the base class keeps the state,
    makes both idempotent and raises `DeviceNotConnectedError` from `require_connected`.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        if self._connected:
            return
        self._connect()
        self._connected = True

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

    @abc.abstractmethod
    def _connect(self) -> None: ...

    @abc.abstractmethod
    def _disconnect(self) -> None: ...

    def __enter__(self) -> "Device":
        self.connect()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.disconnect()

    def __repr__(self) -> str:
        state = "connected" if self._connected else "disconnected"
        return f"{type(self).__name__}({self.name!r}, {state})"
