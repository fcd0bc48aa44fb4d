"""Telemetry logs in the standard ``.tlog`` format, both directions.

A tlog is a sequence of ``[uint64 big-endian microseconds since the epoch][raw MAVLink frame]``;
pymavlink (``mavlink_connection("x.tlog")``) and MAVProxy read it back, each message carrying its
recorded time as ``_timestamp``. pymavlink's own ``setup_logfile`` writes nothing on UDP links and
never logs sent frames, hence this recorder, which the link feeds with every frame it sends and
receives.
"""

from __future__ import annotations

import logging
import struct
import threading
import time
from pathlib import Path
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

#: the record header: microseconds since the epoch, big-endian (the one definition, writer and reader)
STAMP = struct.Struct(">Q")


def record(frame: bytes, stamp_us: int) -> bytes:
    """One tlog record: the stamp, then the raw frame."""
    return STAMP.pack(stamp_us) + bytes(frame)


class TlogWriter:
    """Appends frames with timestamps; safe to call from several threads (one lock).

    ``clock`` gives the stamps (seconds since the epoch; default: the wall clock). A program whose
    own clock runs faster than the wall's, as a bridge beside a sped-up SITL does, stamps with it, so
    that a replay sees the times it saw."""

    def __init__(self, path: Path | str, clock: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self.clock = clock
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("wb")
        self._lock = threading.Lock()
        self.frames = 0

    def write(self, frame: bytes, timestamp_s: float | None = None) -> None:
        stamp = self.clock() if timestamp_s is None else timestamp_s
        with self._lock:
            if self._fh.closed:
                return
            self._fh.write(record(frame, round(stamp * 1e6)))
            self.frames += 1

    def write_message(self, msg: Any, timestamp_s: float | None = None) -> None:
        """Record a sent (packed) or received message."""
        buf = msg.get_msgbuf()
        if buf:
            self.write(buf, timestamp_s)

    def flush(self) -> None:
        with self._lock:
            if not self._fh.closed:
                self._fh.flush()

    def close(self) -> None:
        with self._lock:
            if not self._fh.closed:
                self._fh.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

