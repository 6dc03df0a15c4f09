"""Ctrl-C stops both arms at once, then interrupts whatever the program was doing."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any, Iterator


@contextlib.contextmanager
def stop_on_interrupt(hardware: Any) -> Iterator[None]:
    """While inside, SIGINT calls `hardware.stop()` first and then raises KeyboardInterrupt.

    Python delivers the signal to the main thread between bytecodes, so the arms are told
    to stop before any `finally` block or error handling of the interrupted code runs.
    Outside the main thread (where handlers cannot be installed) this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        hardware.stop()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
