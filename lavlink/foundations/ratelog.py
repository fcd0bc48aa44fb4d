"""Counting what is dropped, and logging it without letting a flood become a flood of log lines.

The bridge drops input in two places (its filters before ingestion, and ingestion's validation);
both count every drop by reason and log the first of each reason at once, then at most one line
per reason every ``every_s`` seconds, saying how many went unlogged in between.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter

#: the default quiet time between two lines of the same reason
LOG_EVERY_S = 5.0


class CountingLog:
    """Counts events by reason and logs them rate-limited; safe to call from several threads."""

    def __init__(self, logger: logging.Logger, every_s: float = LOG_EVERY_S) -> None:
        self.logger = logger
        self.every_s = every_s
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()
        self._logged: dict[str, tuple[float, int]] = {}    # reason -> (last logged at, its count then)

    def count(self, reason: str, now_s: float, text: str, *, exc_info: bool = False) -> int:
        """Count one event under ``reason`` (at ``now_s``, any monotonic clock); log ``text`` unless
        this reason was logged less than ``every_s`` ago. Returns the reason's count."""
        with self._lock:
            count = self._counts[reason] = self._counts[reason] + 1
            last = self._logged.get(reason)
            if last is not None and now_s - last[0] < self.every_s:
                return count
            self._logged[reason] = (now_s, count)
        unlogged = count - last[1] - 1 if last is not None else 0
        more = f" ({unlogged} more since the last report)" if unlogged > 0 else ""
        self.logger.warning("%s%s", text, more, exc_info=exc_info)
        return count

    def counts(self) -> Counter[str]:
        """A snapshot of the counts by reason (0 for a reason never counted)."""
        with self._lock:
            return Counter(self._counts)
