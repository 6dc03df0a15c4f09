"""Ctrl-C, SIGTERM and SIGHUP stop both arms at once, then end whatever the program was doing.

`stop_on_signals(stop)` is the one place the process's stop signals are handled: the
first signal calls `stop()` and raises `StopSignal` (a `KeyboardInterrupt`) in the main
thread, so every `finally` and context manager on the way out runs (disconnecting the
devices, terminating the preview server). A second signal during that clean-up calls
`stop()` again and lets the clean-up finish. Grippers are left as they are: opening them
under a lifted object would drop it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cell.hardware.bimanual_cell import BimanualCell

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StopSignal(KeyboardInterrupt):
    """A stop signal arrived (SIGINT, SIGTERM or SIGHUP); `signum` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


@contextlib.contextmanager
def stop_on_signals(stop: Callable[[], None] | None = None) -> Iterator[None]:
    """While inside, SIGINT, SIGTERM and SIGHUP call `stop()` first and then raise `StopSignal`.

    Python runs the handler in the main thread between bytecodes, so `stop()` runs
    before any `finally` block or error handling of the interrupted code. The previous
    handlers are restored on the way out. Outside the main thread (where handlers
    cannot be installed) this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised = False

    def handler(signum: int, frame: FrameType | None) -> None:
        nonlocal raised
        if stop is not None:
            stop()
        if not raised:  # later signals must not cut the clean-up short
            raised = True
            raise StopSignal(signum)

    previous = {signum: signal.signal(signum, handler) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


def stop_on_interrupt(hardware: BimanualCell) -> contextlib.AbstractContextManager[None]:
    """`stop_on_signals(hardware.stop)`: any stop signal stops both arms first."""
    return stop_on_signals(hardware.stop)
