"""A UR5e through ur_rtde: the timed trajectory streamed with servoJ at 500 Hz.

The control loop is ur_rtde's own pattern: `t = initPeriod(); servoJ(q, 0, 0, dt,
lookahead, gain); waitPeriod(t)` once per control period, in a thread of its own so the
caller can start both arms and watch them. Before every point the loop reads the
safety state from the receive interface and ends at once on a protective stop or any
other non-normal safety mode; `stop()` ends it. Every way out of the loop - its end, a
stop, a safety stop, an exception from ur_rtde - sends `servoStop` and leaves a result:
a loop that failed reports "fault", never "completed".

Deadlines: the controller must answer the RTDE handshake within `connect_timeout`
(`rtde_handshake`, before ur_rtde is constructed: its constructors block holding the
interpreter lock); a control period that takes longer than `reply_timeout` ends the
motion as a fault ("stopped answering") so the caller stops the other arm.

A read-only connection opens the receive interface only; the control interface (which
starts a control script on the controller) is opened by `enable_commands()`.

Tests inject fake interface objects through `control_factory`/`receive_factory`: the
lowest layer, so all of the streaming logic here runs as on the robot.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cell.backends.rtde_handshake import rtde_handshake
from cell.errors import ArmFaultError, DeviceConnectionError, HardwareConfigError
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


def _rtde_control(host: str, frequency: float, timeout: float) -> Any:
    """ur_rtde's control interface, once the controller has answered the handshake within `timeout` [s]."""
    rtde_handshake(host, timeout)
    import rtde_control  # ur_rtde loads only when a real arm answers: sim runs never load it

    return rtde_control.RTDEControlInterface(host, frequency)


def _rtde_receive(host: str, frequency: float, timeout: float) -> Any:
    """ur_rtde's receive interface, once the controller has answered the handshake within `timeout` [s]."""
    rtde_handshake(host, timeout)
    import rtde_receive

    return rtde_receive.RTDEReceiveInterface(host, frequency)


@dataclass(frozen=True)
class URRTDEArmConfig(ArmDeviceConfig):
    """A UR arm on the network.

    host: the controller's IP. frequency: servo rate [Hz] (500 for e-Series).
    lookahead_time [s] in [0.03, 0.2] and gain in [100, 2000]: servoJ's smoothing.
    stop_acceleration: stopJ's deceleration [rad/s^2]; servo_stop_acceleration:
    servoStop's tool deceleration [m/s^2].
    connect_timeout [s]: longest wait for the controller's RTDE handshake.
    reply_timeout [s]: longest one control period may take before the motion counts as
    a fault (the controller stopped answering).
    stop_timeout [s]: longest `stop()` waits for the streaming loop to end.
    """

    kind: str = "ur_rtde"
    host: str = ""
    frequency: float = 500.0
    lookahead_time: float = 0.1
    gain: float = 300.0
    stop_acceleration: float = 2.0
    servo_stop_acceleration: float = 10.0
    connect_timeout: float = 5.0
    reply_timeout: float = 1.0
    stop_timeout: float = 2.0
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
        for name in ("connect_timeout", "reply_timeout", "stop_timeout"):
            value = getattr(self, name)
            if not 0 < value <= 60:
                raise HardwareConfigError(f"{name} must be in (0, 60] s (a deadline), got {value!r}")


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
        self._last_cycle = 0.0  # time.monotonic() when the streaming loop last completed a period
        self._last_sent: np.ndarray | None = None  # (6,) [rad] the last point servoJ took

    # -- lifecycle ----------------------------------------------------------------------
    def _open(self, factory: Callable[[str, float], Any] | None, default: Callable[..., Any]) -> Any:
        host, frequency = self.config.host, self.config.frequency
        try:
            if factory is not None:
                return factory(host, frequency)
            return default(host, frequency, self.config.connect_timeout)
        except RuntimeError as error:
            raise DeviceConnectionError(f"cannot reach UR controller {host!r}: {error}") from None

    def _connect(self) -> None:
        self._receive = self._open(self.config.receive_factory, _rtde_receive)
        if not self.read_only:
            self._enable_commands()

    def _enable_commands(self) -> None:
        control = self._open(self.config.control_factory, _rtde_control)
        if not control.isConnected():
            raise DeviceConnectionError(f"UR controller {self.config.host!r} refused the RTDE control connection")
        self._control = control

    def _disconnect(self) -> None:
        try:
            self._stop()
        finally:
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
            q_target=np.asarray(self._receive.getTargetQ(), dtype=np.float64),
            tool_force=np.asarray(self._receive.getActualTCPForce()[:3], dtype=np.float64),
        )

    # -- motion -------------------------------------------------------------------------
    def _start(self, command: ClampedTrajectory) -> None:
        if self._thread is not None and self._thread.is_alive():
            self._stop()
            if self._thread.is_alive():
                raise ArmFaultError(
                    f"arm {self.name!r}: the previous motion's streaming loop is stuck in a call to the controller; "
                    "reconnect before moving"
                )
        self._stop_requested.clear()
        self._result = None
        self._last_sent = None
        self._last_cycle = time.monotonic()
        self._thread = threading.Thread(target=self._stream, args=(command,), name=f"servoJ-{self.name}", daemon=True)
        self._thread.start()

    def _stream(self, command: ClampedTrajectory) -> None:
        """The 500 Hz loop: one servoJ per period, safety checked before each; servoStop on every way out."""
        dt = 1.0 / self.config.frequency
        points = command.sent.resampled(self.config.frequency).q
        # Keep commanding the last point for one lookahead so the arm settles on it.
        settle = int(np.ceil(self.config.lookahead_time * self.config.frequency))
        points = np.concatenate([points, np.repeat(points[-1:], settle, axis=0)])
        reason, detail, sent = "completed", "", 0
        try:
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
                self._last_sent = q
                self._last_cycle = time.monotonic()
        except BaseException as error:  # a lost connection, a refused command: a fault, never "completed"
            reason, detail = (
                "fault",
                f"streaming failed after {sent} of {len(points)} points: {type(error).__name__}: {error}",
            )
        finally:
            try:
                self._control.servoStop(self.config.servo_stop_acceleration)
            except BaseException as error:
                detail += f"{'; ' if detail else ''}servoStop failed: {type(error).__name__}: {error}"
                if reason == "completed":
                    reason = "fault"
            t_end = max(min(sent, len(points) - settle) - 1, 0) * dt  # time of the last point sent
            q_final = points[max(sent - 1, 0)]
            try:
                q_final = np.asarray(self._receive.getActualQ(), dtype=np.float64)
            except BaseException:
                pass  # keep the last point sent
            with self._lock:
                if self._result is None:  # a result set on a stall stands
                    self._result = ExecutionResult(reason, t_end, q_final, command, detail)

    def _stall(self) -> ExecutionResult | None:
        """A fault result if the loop has not completed a period within `reply_timeout`, else None."""
        silent = time.monotonic() - self._last_cycle
        if silent <= self.config.reply_timeout:
            return None
        self._stop_requested.set()
        with self._lock:
            if self._result is None:
                q = self._last_sent if self._last_sent is not None else np.full(6, np.nan)
                self._result = ExecutionResult(
                    "fault",
                    0.0,
                    np.array(q, dtype=np.float64),
                    None,
                    f"UR controller {self.config.host!r} stopped answering: no control period completed for "
                    f"{silent:.2f} s (deadline {self.config.reply_timeout} s)",
                )
            return self._result

    def _wait(self, timeout: float | None) -> ExecutionResult | None:
        thread = self._thread
        if thread is not None:
            deadline = None if timeout is None else time.monotonic() + timeout
            while True:
                step = (
                    self.config.reply_timeout
                    if deadline is None
                    else min(self.config.reply_timeout, deadline - time.monotonic())
                )
                thread.join(max(step, 0.0))
                if not thread.is_alive():
                    break
                stalled = self._stall()
                if stalled is not None:
                    return stalled
                if deadline is not None and time.monotonic() >= deadline:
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
            thread.join(self.config.stop_timeout)
        elif self._control is not None:
            self._control.stopJ(self.config.stop_acceleration, False)
