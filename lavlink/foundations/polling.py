"""Bounded waits on state that signals nothing: another thread's counters, a peer's state.

Where there is an event or a condition to wait on, wait on it. Where there is none (a bridge's
snapshot, an autopilot over the wire), poll, but always with a bound in time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_until(predicate: Callable[[], T], timeout_s: float, poll_s: float = 0.02) -> T:
    """Poll ``predicate`` every ``poll_s`` until it returns something truthy, at most ``timeout_s``
    seconds; returns that value (or the falsy value of one last call at the deadline)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(poll_s)
    return predicate()
