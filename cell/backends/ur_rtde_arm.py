"""A UR5e through ur_rtde: the timed trajectory streamed with servoJ at 500 Hz.

The control loop is ur_rtde's own pattern: `t = initPeriod(); servoJ(q, 0, 0, dt,
lookahead, gain); waitPeriod(t)` once per control period, in a thread of its own so the
caller can start both arms and watch them. Before every point the loop reads the
safety state from the receive interface and ends at once on a protective stop or any
other non-normal safety mode; `stop()` ends it with `servoStop` (or `stopJ` when idle).

Tests inject fake interface objects through `control_factory`/`receive_factory`: the
lowest layer, so all of the streaming logic here runs as on the robot.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from cell.errors import DeviceConnectionError, HardwareConfigError
from cell.hardware.arm import Arm, ArmDeviceConfig, ArmState, ExecutionResult
from cell.hardware.safety import ClampedTrajectory

# UR safety modes (RTDE `safety_mode`).
SAFETY_MODES: dict[int, str] = {
    1: "normal",
    2: "reduced",
    3: "protective stop",
    4: "recovery",
    5: "safeguard stop",
    6: "system emergency stop",
    7: "robot emergency stop",
    8: "violation",
    9: "fault",
    10: "validate joint id",
    11: "undefined safety mode",
    12: "automatic mode safeguard stop",
    13: "system three position enabling stop",
}
_OK_SAFETY_MODES = (1, 2)
_PROTECTIVE_STOP = 3


def _rtde_control(host: str, frequency: float) -> Any:
    import rtde_control

    return rtde_control.RTDEControlInterface(host, frequency)


def _rtde_receive(host: str, frequency: float) -> Any:
    import rtde_receive

    return rtde_receive.RTDEReceiveInterface(host, frequency)


@dataclass(frozen=True)
class URRTDEArmConfig(ArmDeviceConfig):
    """A UR arm on the network.

    host: the controller's IP. frequency: servo rate [Hz] (500 for e-Series).
    lookahead_time [s] in [0.03, 0.2] and gain in [100, 2000]: servoJ's smoothing.
    stop_acceleration: stopJ's deceleration [rad/s^2]; servo_stop_acceleration:
    servoStop's tool deceleration [m/s^2].
    """

    kind: str = "ur_rtde"
    host: str = ""
    frequency: float = 500.0
    lookahead_time: float = 0.1
    gain: float = 300.0
    stop_acceleration: float = 2.0
    servo_stop_acceleration: float = 10.0
    # (host, frequency) -> interface; None: ur_rtde's own classes. Tests pass fakes here.
    control_factory: Callable[[str, float], Any] | None = field(default=None, repr=False, compare=False)
    receive_factory: Callable[[str, float], Any] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.host:
            raise HardwareConfigError(f"ur_rtde arm {self.name!r} needs `host` (the controller's IP address)")
        if not 0.03 <= self.lookahead_time <= 0.2:
            raise HardwareConfigError(f"lookahead_time {self.lookahead_time} s is outside servoJ's range [0.03, 0.2]")
        if not 100 <= self.gain <= 2000:
            raise HardwareConfigError(f"gain {self.gain} is outside servoJ's range [100, 2000]")
        if not self.frequency > 0:
            raise HardwareConfigError(f"frequency must be positive [Hz], got {self.frequency}")


class URRTDEArm(Arm):
    """A UR5e controlled over RTDE."""

    config: URRTDEArmConfig

    def __init__(self, config: URRTDEArmConfig) -> None:
        super().__init__(config)
        self._control: Any = None
        self._receive: Any = None
        self._thread: threading.Thread | None = None
        self._stop_requested = threading.Event()
        self._result: ExecutionResult | None = None
        self._lock = threading.Lock()

    # -- lifecycle ----------------------------------------------------------------------
    def _connect(self) -> None:
        try:
            receive_factory = self.config.receive_factory or _rtde_receive
            control_factory = self.config.control_factory or _rtde_control
            self._receive = receive_factory(self.config.host, self.config.frequency)
            self._control = control_factory(self.config.host, self.config.frequency)
        except RuntimeError as error:
            raise DeviceConnectionError(f"cannot reach UR controller {self.config.host!r}: {error}") from None
        if not self._control.isConnected():
            raise DeviceConnectionError(f"UR controller {self.config.host!r} refused the RTDE control connection")

    def _disconnect(self) -> None:
        self._stop()
        for interface in (self._control, self._receive):
            if interface is not None:
                interface.disconnect()
        self._control = self._receive = None

    # -- state --------------------------------------------------------------------------
    def _safety_fault(self) -> tuple[bool, str | None]:
        if self._receive.isProtectiveStopped():
            return True, None
        mode = int(self._receive.getSafetyMode())
        if mode == _PROTECTIVE_STOP:
            return True, None
        if mode not in _OK_SAFETY_MODES:
            return False, SAFETY_MODES.get(mode, f"safety mode {mode}")
        return False, None

    def _read_state(self) -> ArmState:
        protective, fault = self._safety_fault()
        return ArmState(
            q=np.asarray(self._receive.getActualQ(), dtype=np.float64),
            qd=np.asarray(self._receive.getActualQd(), dtype=np.float64),
            protective_stop=protective,
            fault=fault,
        )

    # -- motion -------------------------------------------------------------------------
    def _start(self, command: ClampedTrajectory) -> None:
        if self._thread is not None and self._thread.is_alive():
            self._stop()
        self._stop_requested.clear()
        self._result = None
        self._thread = threading.Thread(target=self._stream, args=(command,), name=f"servoJ-{self.name}", daemon=True)
        self._thread.start()

    def _stream(self, command: ClampedTrajectory) -> None:
        """The 500 Hz loop: one servoJ per period, safety checked before each."""
        dt = 1.0 / self.config.frequency
        points = command.sent.resampled(self.config.frequency).q
        # Keep commanding the last point for one lookahead so the arm settles on it.
        settle = int(np.ceil(self.config.lookahead_time * self.config.frequency))
        points = np.concatenate([points, np.repeat(points[-1:], settle, axis=0)])
        reason, detail, sent = "completed", "", 0
        for q in points:
            if self._stop_requested.is_set():
                reason, detail = "stopped", "stop requested"
                break
            protective, fault = self._safety_fault()
            if protective or fault is not None:
                reason = "protective_stop" if protective else "fault"
                detail = "protective stop reported by the controller" if protective else fault or ""
                break
            t_cycle = self._control.initPeriod()
            self._control.servoJ([float(v) for v in q], 0.0, 0.0, dt, self.config.lookahead_time, self.config.gain)
            self._control.waitPeriod(t_cycle)
            sent += 1
        if reason != "protective_stop":
            self._control.servoStop(self.config.servo_stop_acceleration)
        t_end = max(min(sent, len(points) - settle) - 1, 0) * dt  # time of the last point sent
        q_final = np.asarray(self._receive.getActualQ(), dtype=np.float64)
        with self._lock:
            self._result = ExecutionResult(reason, t_end, q_final, command, detail)

    def _wait(self, timeout: float | None) -> ExecutionResult | None:
        thread = self._thread
        if thread is not None:
            thread.join(timeout)
            if thread.is_alive():
                return None
        with self._lock:
            if self._result is not None:
                return self._result
        q = np.asarray(self._receive.getActualQ(), dtype=np.float64)
        return ExecutionResult("completed", 0.0, q, None, "idle")

    def _stop(self) -> None:
        thread = self._thread
        if thread is not None and thread.is_alive():
            self._stop_requested.set()
            thread.join(2.0)
        elif self._control is not None:
            self._control.stopJ(self.config.stop_acceleration, False)
