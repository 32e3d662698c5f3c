"""Waiting for something another thread or process does, with a liveness bound (not a speed figure)."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait_until(predicate: Callable[[], object], timeout_s: float, poll_s: float = 0.002) -> bool:
    """Whether ``predicate()`` became true within ``timeout_s`` seconds (checked every ``poll_s``)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(poll_s)
    return True
