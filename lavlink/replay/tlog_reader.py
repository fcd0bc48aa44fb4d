"""Reading real telemetry logs robustly and fast.

A tlog is ``[uint64 big-endian µs since the epoch][one MAVLink 1 or 2 frame]`` repeated; MAVProxy
keeps its link number in the low bits of the timestamp. Real logs end mid-frame, carry corrupt frames
(radio noise, a crash while writing) and messages of dialects we do not know. This reader splits
frames by their headers, decodes only the message ids asked for (decoding is most of the cost), and
resynchronises after damage by looking for the next plausible ``[timestamp][start byte]``; what it
skipped it counts, so a report can say how much of a log was unusable. It streams: a log is read a
chunk at a time, never whole, so a replay's memory does not grow with the size of its log.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from lavlink.mavlink.dialect import load
from lavlink.mavlink.dialects.lavlink_v20 import HEADER_LEN_V2, MAVLINK_IFLAG_SIGNED, MAVLINK_SIGNATURE_BLOCK_LEN
from lavlink.mavlink.dialects.lavlink_v20 import PROTOCOL_MARKER_V1 as STX_V1
from lavlink.mavlink.dialects.lavlink_v20 import PROTOCOL_MARKER_V2 as STX_V2
from lavlink.mavlink.tlog import STAMP
from lavlink.replay.fast_decode import V1_PLAIN, V2_PLAIN, V2_SIGNED, FastDecoder
from lavlink.replay.fast_decode import frame_length as _frame_length

log = logging.getLogger(__name__)

SIGNATURE_LEN = MAVLINK_SIGNATURE_BLOCK_LEN
MAX_SKEW_US = 86_400 * 10**6      # a timestamp more than a day from its neighbours is not one
#: the longest record: timestamp, MAVLink 2 header, 255-byte payload, CRC, signature
MAX_RECORD = 8 + HEADER_LEN_V2 + 255 + 2 + SIGNATURE_LEN
_WINDOW = MAX_RECORD + 16         # bytes kept ahead of the read position while the file goes on
CHUNK_BYTES = 1 << 20


@dataclass
class ReadStats:
    """What the reader saw: frames by fate, and bytes it could not use."""

    frames: int = 0
    decoded: int = 0
    unknown: int = 0              # frames of message ids the dialect does not define
    corrupt: int = 0              # bad CRC or a broken header (of the frames decoded or skipped: see TlogReader.skip)
    garbage_bytes: int = 0        # bytes skipped while resynchronising
    truncated_bytes: int = 0      # an incomplete frame at the end of the file
    by_type: dict[str, int] = field(default_factory=dict)

    def damage(self) -> dict[str, int]:
        return {"corrupt_frames": self.corrupt, "unknown_frames": self.unknown,
                "garbage_bytes": self.garbage_bytes, "truncated_bytes": self.truncated_bytes}


def _msgid(data: bytes, at: int) -> int:
    if data[at] == STX_V2:
        return data[at + 7] | data[at + 8] << 8 | data[at + 9] << 16
    return data[at + 5]


class Frame(NamedTuple):
    """One well-formed frame of a log, not decoded yet (a named tuple: a replay makes millions)."""

    timestamp_s: float
    msg_id: int
    data: bytes

    @property
    def source(self) -> tuple[int, int]:
        """(system, component) from the header, without decoding."""
        return (self.data[5], self.data[6]) if self.data[0] == STX_V2 else (self.data[3], self.data[4])


class TlogReader:
    """Frames of a tlog in file order, and decoding on demand (it is most of the cost)."""

    def __init__(self, path: Path | str, *, chunk_bytes: int | None = None,
                 on_chunk: Callable[[int], None] | None = None) -> None:
        """``on_chunk`` is told the bytes read so far after each chunk (a progress line)."""
        self.path = Path(path)
        self.chunk_bytes = max(1, CHUNK_BYTES if chunk_bytes is None else chunk_bytes)
        self.on_chunk = on_chunk
        self.mav = load()
        self.stats = ReadStats()
        self._parser = self.mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._names = {msg_id: cls.msgname for msg_id, cls in self.mav.mavlink_map.items()}
        self._fast = FastDecoder(self.mav)

    def ids(self, names: Iterable[str]) -> set[int]:
        wanted = {n.upper() for n in names}
        return {msg_id for msg_id, name in self._names.items() if name in wanted}

    def frames(self, only: Iterable[int] | None = None) -> Iterator[Frame]:
        """Every well-formed frame of a known message id (the rest is counted and skipped), or
        only those of the ids ``only`` (the others are counted as read, and skipped unseen).

        The file is read ``chunk_bytes`` at a time and only a window of at most one chunk and one
        record is held, so memory does not grow with the log; frames, resynchronisation and counts
        are those of reading the file whole. :attr:`stats` is brought up to date at every chunk
        and when the iteration ends (or is abandoned).
        """
        stats = self.stats
        known = self._names
        wanted = known if only is None else set(only) & set(known)
        unpack_stamp = STAMP.unpack_from
        new_frame = tuple.__new__
        frames = unknown = 0
        with self.path.open("rb") as fh:
            buf, at, eof = b"", 0, False
            last_us: int | None = None

            def refill(keep_from: int) -> bool:
                """Append the next chunk, dropping ``buf[:keep_from]``; False at the end of the file."""
                nonlocal buf
                chunk = fh.read(self.chunk_bytes)
                if not chunk:
                    return False
                buf = buf[keep_from:] + chunk
                if self.on_chunk is not None:
                    self.on_chunk(fh.tell())
                return True

            try:
                # bounded: every pass consumes a record or at least one byte, or reads a chunk
                while True:
                    if not eof and len(buf) - at < _WINDOW:
                        stats.frames += frames
                        stats.unknown += unknown
                        frames = unknown = 0
                        if refill(at):
                            at = 0
                        else:
                            eof = True
                        continue
                    end = len(buf)
                    # the common case, while a whole record of the longest kind fits before the
                    # window's edge: well-formed records back to back, in as few steps as Python
                    # allows (a replay reads millions); anything else goes the careful way below
                    fast_end = end - _WINDOW if not eof else end - MAX_RECORD
                    while at <= fast_end:
                        stx = buf[at + 8]
                        if stx == STX_V2:
                            length = buf[at + 9] + (V2_SIGNED if buf[at + 10] & MAVLINK_IFLAG_SIGNED else V2_PLAIN)
                            msg_id = buf[at + 15] | buf[at + 16] << 8 | buf[at + 17] << 16
                        elif stx == STX_V1:
                            length = buf[at + 9] + V1_PLAIN
                            msg_id = buf[at + 13]
                        else:
                            break
                        stamp_us = unpack_stamp(buf, at)[0]
                        if last_us is not None and abs(stamp_us - last_us) >= MAX_SKEW_US:
                            break
                        last_us = stamp_us
                        start = at + 8
                        at = start + length
                        frames += 1
                        if msg_id in wanted:
                            yield new_frame(Frame, (stamp_us / 1e6, msg_id, buf[start:at]))
                        elif msg_id not in known:
                            unknown += 1
                    if not eof and len(buf) - at < _WINDOW:
                        continue
                    if at + 8 >= end:
                        break
                    stamp_us = unpack_stamp(buf, at)[0]
                    length = _frame_length(buf, at + 8)
                    if length is None or (last_us is not None and abs(stamp_us - last_us) >= MAX_SKEW_US):
                        scan = at + 1
                        while True:
                            found, nxt = _resync(buf, scan, last_us, final=eof)
                            if found:
                                break
                            stats.garbage_bytes += nxt - at       # ruled out; the scan goes on from nxt
                            if refill(nxt):
                                at = scan = 0
                            else:
                                eof, at, scan = True, nxt, nxt
                        stats.garbage_bytes += nxt - at
                        at = nxt
                        continue
                    if at + 8 + length > end:      # only at the end of the file: the window holds a record
                        stats.truncated_bytes += end - at
                        return
                    frame = buf[at + 8: at + 8 + length]
                    at += 8 + length
                    last_us = stamp_us
                    frames += 1
                    msg_id = _msgid(frame, 0)
                    if msg_id in wanted:
                        yield Frame(stamp_us / 1e6, msg_id, frame)
                    elif msg_id not in known:
                        unknown += 1
                stats.truncated_bytes += max(0, len(buf) - at)
            finally:
                stats.frames += frames
                stats.unknown += unknown

    def messages(self, names: Iterable[str] | None = None) -> Iterator[Any]:
        """The decoded messages of the log in file order (only ``names``' types if given); frames
        that do not decode are counted in :attr:`stats` and skipped."""
        wanted = None if names is None else self.ids(names)
        for frame in self.frames():
            if wanted is None or frame.msg_id in wanted:
                msg = self.decode(frame)
                if msg is not None:
                    yield msg

    def crc_check(self) -> tuple[Any, dict[int, bytes]]:
        """``(crc, extras)`` for checking plain MAVLink 2 frames inline, as :meth:`skip` does:
        ``crc(extras[msg_id], crc(data[1:-2], 0xFFFF))`` is the frame's CRC (``extras`` is empty
        when ``fastcrc`` is missing: then every check goes through :meth:`skip`)."""
        return self._fast.crc_check()

    def skip(self, frame: Frame) -> bool:
        """A frame the reader's user will not decode: its CRC checked all the same, so that the
        damage counted (:attr:`ReadStats.corrupt`) is the log's, not what was decoded of it.
        True when it is intact. A frame the fast path cannot judge (an array, an unknown flag) is
        decoded to tell."""
        ok = self._fast.intact(frame.data, frame.msg_id)
        if ok is None:
            return self.decode(frame) is not None
        if not ok:
            self.stats.corrupt += 1
        return ok

    def decode(self, frame: Frame) -> Any | None:
        """The message of a frame (with ``_timestamp``), or None if its CRC or payload is bad."""
        msg = self._fast.decode(frame.data, frame.msg_id)
        if msg is None:
            try:
                msg = self._parser.decode(bytearray(frame.data))
            except Exception:       # pymavlink raises MAVError and assorted struct errors on damage
                msg = None
        elif msg is False:
            msg = None
        stats = self.stats
        if msg is None or msg.get_type() == "BAD_DATA":
            stats.corrupt += 1
            return None
        stats.decoded += 1
        kind = msg._type
        stats.by_type[kind] = stats.by_type.get(kind, 0) + 1
        msg._timestamp = frame.timestamp_s
        return msg


def _resync(data: bytes, start: int, last_us: int | None, *, final: bool = True) -> tuple[bool, int]:
    """``(True, offset)`` of the next place from ``start`` that looks like ``[timestamp near
    last_us][STX][header]``, or ``(True, len(data))`` when there is none and ``final``; without
    ``final`` (more data follows), ``(False, offset)`` when the scan reached bytes it cannot judge
    yet: it goes on from that offset once more data is appended."""
    end = len(data)
    # a candidate needs 8 timestamp bytes and 3 header bytes; at the very end of the file the
    # original rule (at + 9 < end) applies, the length check then rejecting a short header
    limit = end - 9 if final else end - 10
    at = start
    while at < limit:
        stx = _next_stx(data, at + 8)
        if stx < 0 or stx - 8 >= limit:
            break
        at = stx - 8
        stamp = STAMP.unpack_from(data, at)[0]
        if (last_us is None and 10**15 < stamp < 10**17) or (last_us is not None and abs(stamp - last_us) < MAX_SKEW_US):
            if _frame_length(data, at + 8) is not None:
                return True, at
        at += 1
    return (True, end) if final else (False, max(start, limit))


def _next_stx(data: bytes, start: int) -> int:
    """The offset of the next MAVLink start byte at or after ``start``, or -1."""
    v1, v2 = data.find(b"\xfe", start), data.find(b"\xfd", start)
    if v1 < 0 or v2 < 0:
        return max(v1, v2)
    return min(v1, v2)
