"""STATUSTEXT chunking (MAVLink 2 ``id``/``chunk_seq``) and reassembly, through real packed frames."""

from __future__ import annotations

import pytest

from lavlink.mavlink.dialect import load
from lavlink.mavlink.statustext import CHUNK, StatusTextAssembler, statustext_chunks


def _over_the_wire(msgs: list, system: int, component: int) -> list:
    mav = load()
    packer, parser = mav.MAVLink(None, srcSystem=system, srcComponent=component), mav.MAVLink(None)
    return [parser.decode(bytearray(m.pack(packer))) for m in msgs]


@pytest.mark.parametrize("length", [0, 1, CHUNK - 1, CHUNK, CHUNK + 1, 2 * CHUNK, 2 * CHUNK + 7, 255])
def test_every_length_comes_back_whole_and_only_at_its_last_chunk(length: int) -> None:
    text = "".join(chr(ord("a") + i % 26) for i in range(length))
    msgs = _over_the_wire(statustext_chunks(load(), 6, text, ident=9), 1, 191)
    assert all(len(m.text) <= CHUNK for m in msgs)
    assembler = StatusTextAssembler()
    got = [assembler.add(m) for m in msgs]
    assert got[-1] == text and all(g is None for g in got[:-1])
    # a text that fits is one message with id 0; a longer one needs a final short (maybe empty) chunk
    assert (len(msgs) == 1 and msgs[0].id == 0) if length <= CHUNK else (len(msgs) == length // CHUNK + 1)


def test_two_senders_with_the_same_id_interleaved_are_kept_apart() -> None:
    mav = load()
    a = _over_the_wire(statustext_chunks(mav, 6, "A" * 120, ident=5), 1, 191)
    b = _over_the_wire(statustext_chunks(mav, 6, "B" * 70, ident=5), 2, 191)
    assembler = StatusTextAssembler()
    order = [a[0], b[0], a[1], b[1], a[2]]
    done = [t for m in order if (t := assembler.add(m)) is not None]
    assert done == ["B" * 70, "A" * 120]


def test_texts_that_never_finish_do_not_grow_the_assembler() -> None:
    mav = load()
    assembler = StatusTextAssembler()
    for ident in range(1, 200):
        first = _over_the_wire(statustext_chunks(mav, 6, "x" * 80, ident=ident), 1, 191)[0]
        assert assembler.add(first) is None
    assert assembler.pending <= 33
