"""STATUSTEXT longer than one message: MAVLink 2 chunks, both directions.

A STATUSTEXT carries 50 characters. MAVLink 2 sends a longer text as chunks with the same nonzero
``id`` and ``chunk_seq`` 0, 1, …; the receiver knows the text is complete at the first chunk shorter
than 50 characters (so a text of an exact multiple of 50 ends with an empty chunk). ``id`` 0 is a
text that fits in one message.
"""

from __future__ import annotations

from typing import Any

#: characters of text in one STATUSTEXT
CHUNK = 50
#: partial texts kept at most (a sender that never finishes one cannot grow the assembler)
MAX_PARTIAL = 32


def statustext_chunks(mav: Any, severity: int, text: str, ident: int) -> list[Any]:
    """STATUSTEXT messages (of the dialect module ``mav``) carrying ``text``; ``ident`` (1..65535)
    names the chunks of one long text."""
    data = text.encode("ascii", "replace")
    if len(data) <= CHUNK:
        return [mav.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i:i + CHUNK] for i in range(0, len(data), CHUNK)]
    if len(chunks[-1]) == CHUNK:
        chunks.append(b"")
    return [mav.MAVLink_statustext_message(severity, c, ident, i) for i, c in enumerate(chunks)]


def _text(msg: Any) -> str:
    raw = msg.text
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\x00")[0].decode("ascii", "replace")
    return str(raw)


class StatusTextAssembler:
    """Received STATUSTEXTs back into whole texts, per sender (system, component) and ``id``."""

    def __init__(self) -> None:
        self._parts: dict[tuple[int, int, int], dict[int, str]] = {}

    @property
    def pending(self) -> int:
        """Texts begun and not finished."""
        return len(self._parts)

    def add(self, msg: Any) -> str | None:
        """The whole text once ``msg`` completes one (a single message is one), else None."""
        text = _text(msg)
        ident = int(getattr(msg, "id", 0))
        if not ident:
            return text
        key = (msg.get_srcSystem(), msg.get_srcComponent(), ident)
        parts = self._parts.setdefault(key, {})
        parts[int(getattr(msg, "chunk_seq", 0))] = text
        if len(text) < CHUNK:
            del self._parts[key]
            return "".join(parts[i] for i in sorted(parts))
        if len(self._parts) > MAX_PARTIAL:
            self._parts.pop(next(iter(self._parts)))
        return None
