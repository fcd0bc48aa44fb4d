"""Decoding a log's plain frames in a quarter of pymavlink's time, to the very same message objects.

pymavlink's generated ``MAVLink.decode`` (``lavlink_v20.py``) spends about 25 µs on a frame of
GLOBAL_POSITION_INT, most of it in general-purpose Python (header structs unpacked twice, the
buffer sliced and copied four times, a loop over the fields to reorder them, another for strings).
A replay decodes hundreds of thousands of such frames. Nearly all are of the simple kind: every
field a number or a string, no arrays of numbers. For those, :class:`FastDecoder` checks the length
and the CRC (``fastcrc``'s MCRF4XX, as pymavlink does, with the message's CRC_EXTRA), unpacks the
payload with the message class's own ``struct``, and builds the message with the class's own
constructor, setting what pymavlink's ``decode`` sets afterwards (``_msgbuf``, ``_payload``,
``_crc``, ``_header``, ``_signed``). A signed frame's signature is not checked: pymavlink checks it
only with a key, and a log reader has none (the bridge checked it live). Everything else (arrays,
an unknown incompatibility flag, a length that does not match the header) goes to pymavlink, and
so do all frames when ``fastcrc`` is missing. ``tests/test_replay_decode.py`` checks message for
message that both give the same.

The MAVLink 2 rules followed are those of the serialization spec (mavlink.io, "Packet
Serialization": the payload's trailing zeros truncated on the wire and restored on receipt, the
CRC over the header after the start byte, the payload, then CRC_EXTRA).
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import (
    HEADER_LEN_V1,
    HEADER_LEN_V2,
    MAVLINK_IFLAG_SIGNED,
    MAVLINK_SIGNATURE_BLOCK_LEN,
    PROTOCOL_MARKER_V1,
    PROTOCOL_MARKER_V2,
)

#: a frame's length beyond its payload: MAVLink 2 (plain or signed), MAVLink 1
V2_PLAIN = HEADER_LEN_V2 + 2
V2_SIGNED = V2_PLAIN + MAVLINK_SIGNATURE_BLOCK_LEN
V1_PLAIN = HEADER_LEN_V1 + 2


def frame_length(data: bytes, at: int) -> int | None:
    """Length of the frame starting at ``at`` from its header, or None if no frame starts there."""
    if at + 3 > len(data):
        return None
    stx, payload = data[at], data[at + 1]
    if stx == PROTOCOL_MARKER_V2:
        return payload + (V2_SIGNED if data[at + 2] & MAVLINK_IFLAG_SIGNED else V2_PLAIN)
    if stx == PROTOCOL_MARKER_V1:
        return payload + V1_PLAIN
    return None


class _Kind:
    """What decoding one message type takes, looked up once."""

    __slots__ = ("cls", "unpack", "size", "extra", "order", "identity", "strings")

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.unpack = cls.unpacker.unpack
        self.size = cls.unpacker.size
        self.extra = bytes((cls.crc_extra,))
        self.order = tuple(cls.orders)
        self.identity = self.order == tuple(range(len(self.order)))
        # the char fields (arriving as bytes), in the order the constructor takes them
        self.strings = tuple(i for i, o in enumerate(self.order) if cls.fieldtypes[i].startswith("char"))


def _simple(cls: Any) -> bool:
    """No arrays of numbers (pymavlink's other branch): every field one number or one string."""
    return all(n == 1 for n in cls.lengths) and \
        all(a == 0 or t.startswith("char") for a, t in zip(cls.array_lengths, cls.fieldtypes))


class FastDecoder:
    """Decodes the frames of a dialect module's simple kinds; :meth:`decode` says when it cannot."""

    def __init__(self, mav: ModuleType) -> None:
        self._crc = getattr(mav, "mcrf4xx", None)
        self._header = mav.MAVLink_header
        self._kinds: dict[int, _Kind] = {}
        if self._crc is not None:
            self._kinds = {msg_id: _Kind(cls) for msg_id, cls in mav.mavlink_map.items() if _simple(cls)}

    def crc_check(self) -> tuple[Any, dict[int, bytes]]:
        """The CRC function and each simple kind's CRC_EXTRA byte (see :meth:`intact`)."""
        return self._crc, {msg_id: kind.extra for msg_id, kind in self._kinds.items()}

    @staticmethod
    def _layout(data: bytes) -> tuple[int, int] | None:
        """(header length, signature length) of a frame whose length its header confirms, else None."""
        if len(data) != frame_length(data, 0):
            return None             # a length pymavlink refuses
        if data[0] == PROTOCOL_MARKER_V1:
            return HEADER_LEN_V1, 0
        flags = data[2]
        if flags & ~MAVLINK_IFLAG_SIGNED:
            return None             # an incompatibility flag pymavlink does not know either
        return HEADER_LEN_V2, MAVLINK_SIGNATURE_BLOCK_LEN if flags else 0

    def intact(self, data: bytes, msg_id: int) -> bool | None:
        """Whether the frame ``data`` passes the checks :meth:`decode` makes (length, CRC) without
        decoding it, or None when it is not of the kind decoded here."""
        kind = self._kinds.get(msg_id)
        layout = self._layout(data) if kind is not None else None
        if kind is None or layout is None:
            return None
        end = len(data) - layout[1]
        return self._crc(kind.extra, self._crc(data[1:end - 2], 0xFFFF)) == (data[end - 2] | data[end - 1] << 8)

    def decode(self, data: bytes, msg_id: int) -> Any | bool | None:
        """The message of the frame ``data`` (a complete frame, from its start byte), False when it
        is corrupt (bad CRC), None when this frame is not of the kind decoded here (then pymavlink
        decodes it). A signature is not checked (nor does pymavlink without a key)."""
        kind = self._kinds.get(msg_id)
        if kind is None:
            return None
        layout = self._layout(data)
        if layout is None:
            return None
        header, signature = layout
        end = len(data) - signature
        crc = data[end - 2] | data[end - 1] << 8
        if self._crc(kind.extra, self._crc(data[1:end - 2], 0xFFFF)) != crc:
            return False
        payload = data[header:end - 2]
        if len(payload) < kind.size:
            payload += bytes(kind.size - len(payload))     # MAVLink 2 drops the payload's trailing zeros
        fields = kind.unpack(payload[:kind.size])
        if not kind.identity or kind.strings:
            fields = [fields[i] for i in kind.order]
            for i in kind.strings:
                fields[i] = fields[i].rstrip(b"\x00")
        msg = kind.cls(*fields)
        buf = bytearray(data)
        msg._signed = False               # as pymavlink has it without a key to check with
        msg._msgbuf = buf
        msg._payload = buf[6:end - 2]     # as pymavlink keeps it (from byte 6 for either version)
        msg._crc = crc
        if header == HEADER_LEN_V2:
            msg._header = self._header(msg_id, data[2], data[3], data[1], data[4], data[5], data[6])
        else:
            msg._header = self._header(msg_id, 0, 0, data[1], data[2], data[3], data[4])
        return msg
