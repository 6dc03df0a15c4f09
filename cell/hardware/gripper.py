"""The gripper interface: open, close with a force, object detection, width."""

from __future__ import annotations

import abc
from dataclasses import dataclass

from cell.hardware.device import Device
from cell.hardware.safety import GripCommand, clamp_grip_command
from robots import robotiq_2f140


@dataclass(frozen=True)
class GripperDeviceConfig:
    """Fields every gripper backend has. `kind` picks the backend in `make_gripper`."""

    name: str = "gripper"
    kind: str = ""
    default_force: float = 60.0  # [N]
    default_speed: float = 0.1  # [m/s]
    timeout: float = 5.0  # [s] longest a motion may take before it counts as a fault


@dataclass(frozen=True)
class GripResult:
    """How a gripper motion ended.

    object_detected: the fingers stopped on something before reaching the target.
    width: measured opening [m]. fault: the gripper's fault text, or None.
    """

    object_detected: bool
    width: float
    command: GripCommand
    fault: str | None = None


class Gripper(Device):
    """One parallel gripper. Backends implement `_command`, `_wait` and the two readings.

    `command` is non-blocking and `wait` blocks, so two grippers can close together.
    """

    def __init__(self, config: GripperDeviceConfig) -> None:
        super().__init__(config.name)
        self.config = config

    @abc.abstractmethod
    def _command(self, command: GripCommand) -> None: ...

    @abc.abstractmethod
    def _wait(self, timeout: float) -> GripResult: ...

    @abc.abstractmethod
    def _read_width(self) -> float: ...

    @abc.abstractmethod
    def _read_object_detected(self) -> bool: ...

    def _read_fault(self) -> str | None:
        return None

    def command(self, width: float, force: float | None = None, speed: float | None = None) -> GripCommand:
        """Start moving to `width` [m] with `force` [N] and `speed` [m/s]; returns what was sent.

        Raises `ReadOnlyDeviceError` on a read-only connection.
        """
        self.require_commandable()
        command = clamp_grip_command(
            width,
            self.config.default_force if force is None else force,
            self.config.default_speed if speed is None else speed,
        )
        self._command(command)
        return command

    def wait(self, timeout: float | None = None) -> GripResult:
        """Block until the fingers stop (on an object or at the target)."""
        self.require_connected()
        return self._wait(self.config.timeout if timeout is None else timeout)

    def close(self, force: float | None = None, speed: float | None = None) -> GripResult:
        """Close fully with `force` [N] at `speed` [m/s]; the fingers stop on an object."""
        self.command(robotiq_2f140.MIN_OPENING, force, speed)
        return self.wait()

    def open(self, speed: float | None = None) -> GripResult:
        """Open fully."""
        self.command(robotiq_2f140.MAX_OPENING, None, speed)
        return self.wait()

    @property
    def width(self) -> float:
        """Measured opening [m]."""
        self.require_connected()
        return self._read_width()

    @property
    def object_detected(self) -> bool:
        """Whether the fingers are stopped on an object now."""
        self.require_connected()
        return self._read_object_detected()

    @property
    def fault(self) -> str | None:
        self.require_connected()
        return self._read_fault()
