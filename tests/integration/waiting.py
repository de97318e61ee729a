"""Polling for the integration tests, where a thread or a child process has no signal to await."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait_until(pred: Callable[[], bool], timeout: float = 2.0, step: float = 0.002) -> bool:
    """Poll ``pred`` until it holds or ``timeout`` [s] passes; the last answer of ``pred``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()
