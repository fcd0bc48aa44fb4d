"""Reading real telemetry logs robustly and fast.

A tlog is ``[uint64 big-endian µs since the epoch][one MAVLink 1 or 2 frame]`` repeated; MAVProxy
keeps its link number in the low bits of the timestamp. Real logs end mid-frame, carry corrupt frames
(radio noise, a crash while writing) and messages of dialects we do not know. This reader splits
frames by their headers, decodes only the message ids asked for (decoding is most of the cost), and
resynchronises after damage by looking for the next plausible ``[timestamp][start byte]``; what it
skipped it counts, so a report can say how much of a log was unusable.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lavlink.mavlink.dialect import load

log = logging.getLogger(__name__)

STX_V1, STX_V2 = 0xFE, 0xFD
_STAMP = struct.Struct(">Q")
SIGNATURE_LEN = 13
MAX_SKEW_US = 86_400 * 10**6      # a timestamp more than a day from its neighbours is not one


@dataclass
class ReadStats:
    """What the reader saw: frames by fate, and bytes it could not use."""

    frames: int = 0
    decoded: int = 0
    unknown: int = 0              # frames of message ids the dialect does not define
    corrupt: int = 0              # bad CRC or a broken header
    garbage_bytes: int = 0        # bytes skipped while resynchronising
    truncated_bytes: int = 0      # an incomplete frame at the end of the file
    by_type: dict[str, int] = field(default_factory=dict)

    def damage(self) -> dict[str, int]:
        return {"corrupt_frames": self.corrupt, "unknown_frames": self.unknown,
                "garbage_bytes": self.garbage_bytes, "truncated_bytes": self.truncated_bytes}


def _frame_length(data: bytes, at: int) -> int | None:
    """Length of the frame starting at ``at`` from its header, or None if no frame starts there."""
    if at + 3 > len(data):
        return None
    stx, payload = data[at], data[at + 1]
    if stx == STX_V2:
        signed = data[at + 2] & 0x01
        return 10 + payload + 2 + (SIGNATURE_LEN if signed else 0)
    if stx == STX_V1:
        return 6 + payload + 2
    return None


def _msgid(data: bytes, at: int) -> int:
    if data[at] == STX_V2:
        return data[at + 7] | data[at + 8] << 8 | data[at + 9] << 16
    return data[at + 5]


@dataclass(frozen=True)
class Frame:
    """One well-formed frame of a log, not decoded yet."""

    timestamp_s: float
    msg_id: int
    data: bytes

    @property
    def source(self) -> tuple[int, int]:
        """(system, component) from the header, without decoding."""
        return (self.data[5], self.data[6]) if self.data[0] == STX_V2 else (self.data[3], self.data[4])


class TlogReader:
    """Frames of a tlog in file order, and decoding on demand (it is most of the cost)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.mav = load()
        self.stats = ReadStats()
        self._parser = self.mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._names = {msg_id: cls.msgname for msg_id, cls in self.mav.mavlink_map.items()}

    def ids(self, names: Iterable[str]) -> set[int]:
        wanted = {n.upper() for n in names}
        return {msg_id for msg_id, name in self._names.items() if name in wanted}

    def frames(self) -> Iterator[Frame]:
        """Every well-formed frame of a known message id (the rest is counted and skipped)."""
        data = self.path.read_bytes()
        stats = self.stats
        at, end, last_us = 0, len(data), None
        while at + 8 < end:
            stamp_us = _STAMP.unpack_from(data, at)[0]
            length = _frame_length(data, at + 8)
            if length is None or (last_us is not None and abs(stamp_us - last_us) >= MAX_SKEW_US):
                nxt = _resync(data, at + 1, last_us)
                stats.garbage_bytes += nxt - at
                at = nxt
                continue
            if at + 8 + length > end:
                stats.truncated_bytes += end - at
                return
            frame = data[at + 8: at + 8 + length]
            at += 8 + length
            last_us = stamp_us
            stats.frames += 1
            msg_id = _msgid(frame, 0)
            if msg_id not in self._names:
                stats.unknown += 1
                continue
            yield Frame(stamp_us / 1e6, msg_id, frame)
        stats.truncated_bytes += max(0, end - at)

    def decode(self, frame: Frame) -> Any | None:
        """The message of a frame (with ``_timestamp``), or None if its CRC or payload is bad."""
        try:
            msg = self._parser.decode(bytearray(frame.data))
        except Exception:       # pymavlink raises MAVError and assorted struct errors on damage
            msg = None
        if msg is None or msg.get_type() == "BAD_DATA":
            self.stats.corrupt += 1
            return None
        self.stats.decoded += 1
        kind = msg.get_type()
        self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
        msg._timestamp = frame.timestamp_s
        return msg


def _resync(data: bytes, start: int, last_us: int | None) -> int:
    """The next offset that looks like ``[timestamp near last_us][STX]``, or the end."""
    end = len(data)
    at = start
    while at + 9 < end:
        if data[at + 8] in (STX_V1, STX_V2):
            stamp = _STAMP.unpack_from(data, at)[0]
            if (last_us is None and 10**15 < stamp < 10**17) or (last_us is not None and abs(stamp - last_us) < MAX_SKEW_US):
                if _frame_length(data, at + 8) is not None:
                    return at
        at += 1
    return end
