"""Decoding a log's plain frames in a quarter of pymavlink's time, to the very same message objects.

pymavlink's generated ``MAVLink.decode`` (``lavlink_v20.py``) spends about 25 µs on a frame of
GLOBAL_POSITION_INT, most of it in general-purpose Python (header structs unpacked twice, the
buffer sliced and copied four times, a loop over the fields to reorder them, another for strings).
A replay decodes hundreds of thousands of such frames. Most of them are the simple kind: unsigned,
every field a number, no arrays, no strings. For those, :class:`FastDecoder` checks the length and
the CRC (``fastcrc``'s MCRF4XX, as pymavlink does, with the message's CRC_EXTRA), unpacks the
payload with the message class's own ``struct``, and builds the message with the class's own
constructor, setting what pymavlink's ``decode`` sets afterwards (``_msgbuf``, ``_payload``,
``_crc``, ``_header``, ``_signed``). Everything else (signed frames, arrays, strings, a length
that does not match the header) goes to pymavlink, and so do all frames when ``fastcrc`` is
missing. ``tests/test_replay_decode.py`` checks message for message that both give the same.

The MAVLink 2 rules followed are those of the serialization spec (mavlink.io, "Packet
Serialization": the payload's trailing zeros truncated on the wire and restored on receipt, the
CRC over the header after the start byte, the payload, then CRC_EXTRA).
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import HEADER_LEN_V1, HEADER_LEN_V2, PROTOCOL_MARKER_V1, PROTOCOL_MARKER_V2


class _Kind:
    """What decoding one message type takes, looked up once."""

    __slots__ = ("cls", "unpack", "size", "extra", "order", "identity")

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.unpack = cls.unpacker.unpack
        self.size = cls.unpacker.size
        self.extra = bytes((cls.crc_extra,))
        self.order = tuple(cls.orders)
        self.identity = self.order == tuple(range(len(self.order)))


def _simple(cls: Any) -> bool:
    """Every field one number: no arrays, no strings (pymavlink's slow branches)."""
    return all(n == 1 for n in cls.lengths) and sum(cls.lengths) == len(cls.lengths) and \
        not any(t.startswith("char") for t in cls.fieldtypes)


class FastDecoder:
    """Decodes the plain frames of a dialect module; :meth:`decode` says when it cannot."""

    def __init__(self, mav: ModuleType) -> None:
        self._crc = getattr(mav, "mcrf4xx", None)
        self._header = mav.MAVLink_header
        self._kinds: dict[int, _Kind] = {}
        if self._crc is not None:
            self._kinds = {msg_id: _Kind(cls) for msg_id, cls in mav.mavlink_map.items() if _simple(cls)}

    def intact(self, data: bytes, msg_id: int) -> bool | None:
        """Whether the frame ``data`` passes the checks :meth:`decode` makes (length, CRC) without
        decoding it, or None when it is not of the kind decoded here."""
        kind = self._kinds.get(msg_id)
        if kind is None:
            return None
        stx = data[0]
        if stx == PROTOCOL_MARKER_V2:
            if data[2] or len(data) != HEADER_LEN_V2 + 2 + data[1]:
                return None
        elif stx != PROTOCOL_MARKER_V1 or len(data) != HEADER_LEN_V1 + 2 + data[1]:
            return None
        return self._crc(kind.extra, self._crc(data[1:-2], 0xFFFF)) == (data[-2] | data[-1] << 8)

    def decode(self, data: bytes, msg_id: int) -> Any | bool | None:
        """The message of the frame ``data`` (a complete frame, from its start byte), False when it
        is corrupt (bad CRC), None when this frame is not of the kind decoded here (then pymavlink
        decodes it)."""
        kind = self._kinds.get(msg_id)
        if kind is None:
            return None
        stx = data[0]
        if stx == PROTOCOL_MARKER_V2:
            if data[2] or len(data) != HEADER_LEN_V2 + 2 + data[1]:
                return None         # signed, an unknown incompatibility flag, or a length pymavlink refuses
            header = HEADER_LEN_V2
        elif stx == PROTOCOL_MARKER_V1:
            if len(data) != HEADER_LEN_V1 + 2 + data[1]:
                return None
            header = HEADER_LEN_V1
        else:
            return None
        crc = data[-2] | data[-1] << 8
        if self._crc(kind.extra, self._crc(data[1:-2], 0xFFFF)) != crc:
            return False
        payload = data[header:-2]
        if len(payload) < kind.size:
            payload += bytes(kind.size - len(payload))     # MAVLink 2 drops the payload's trailing zeros
        fields = kind.unpack(payload[:kind.size])
        if not kind.identity:
            fields = [fields[i] for i in kind.order]
        msg = kind.cls(*fields)
        buf = bytearray(data)
        msg._signed = False
        msg._msgbuf = buf
        msg._payload = buf[6:-2]          # as pymavlink keeps it (from byte 6 for either version)
        msg._crc = crc
        if header == HEADER_LEN_V2:
            msg._header = self._header(msg_id, data[2], data[3], data[1], data[4], data[5], data[6])
        else:
            msg._header = self._header(msg_id, 0, 0, data[1], data[2], data[3], data[4])
        return msg
