"""The replay's fast decoding gives pymavlink's messages exactly, and ``frames(only=...)`` the
frames and counts of reading everything."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lavlink.mavlink.dialect import load
from lavlink.mavlink.tlog import record
from lavlink.replay.fast_decode import FastDecoder, _simple
from lavlink.replay.tlog_reader import TlogReader
from tests.test_replay_stream import REAL, damaged_variants

MAV = load()
_INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-2**15, 2**15 - 1),
               "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
               "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}


def pymavlink_decode(data: bytes) -> Any | None:
    try:
        msg = MAV.MAVLink(None).decode(bytearray(data))
    except Exception:
        return None
    return None if msg.get_type() == "BAD_DATA" else msg


def assert_same(fast: Any, slow: Any) -> None:
    assert type(fast) is type(slow)
    assert [getattr(fast, f) for f in slow.get_fieldnames()] == [getattr(slow, f) for f in slow.get_fieldnames()]
    assert vars(fast._header) == vars(slow._header)
    for attr in ("_crc", "_payload", "_msgbuf", "_signed", "_type", "_fieldnames", "_link_id", "_instance_field"):
        assert getattr(fast, attr) == getattr(slow, attr), attr


def random_fields(cls: Any, rng: np.random.Generator) -> list[Any]:
    """Values for every field of a simple message class; the last ones zero half the time, so that
    MAVLink 2 truncates the payload's trailing zeros."""
    values: list[Any] = []
    for kind in cls.fieldtypes:
        base = kind.split("_mavlink_version")[0]
        if base == "char":
            values.append(bytes(rng.integers(32, 127, size=int(rng.integers(0, 6)), dtype=np.uint8)))
        elif base in ("float", "double"):
            values.append(float(np.float32(rng.normal(0, 1e4))) if base == "float" else float(rng.normal(0, 1e9)))
        else:
            lo, hi = _INT_RANGES[base]
            values.append(int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if hi < 2**63 else np.uint64)))
    if rng.uniform() < 0.5:
        for i in range(len(values) - int(rng.integers(1, len(values) + 1)), len(values)):
            values[i] = type(values[i])()
    return values


def test_every_simple_message_kind_decodes_as_pymavlink_decodes_it() -> None:
    rng = np.random.default_rng(3)
    fast = FastDecoder(MAV)
    kinds = [cls for cls in MAV.mavlink_map.values() if _simple(cls)]
    assert len(kinds) > 100 and {c.msgname for c in kinds} >= {"HEARTBEAT", "GLOBAL_POSITION_INT", "MISSION_CURRENT"}
    checked = 0
    for cls in kinds:
        for v1 in (False, True):
            if v1 and cls.id > 255:
                continue
            sender = MAV.MAVLink(None, srcSystem=int(rng.integers(1, 255)), srcComponent=int(rng.integers(1, 255)))
            sender.seq = int(rng.integers(0, 255))
            data = bytes(cls(*random_fields(cls, rng)).pack(sender, force_mavlink1=v1))
            got = fast.decode(data, cls.id)
            assert got is not None and got is not False, cls.msgname
            assert_same(got, pymavlink_decode(data))
            bad = bytearray(data)
            bad[-1] ^= 0x5A                     # a wrong CRC: corrupt for both
            assert fast.decode(bytes(bad), cls.id) is False and pymavlink_decode(bytes(bad)) is None
            checked += 1
    assert checked > 150


def test_a_real_log_and_its_damaged_copies_decode_as_pymavlink_decodes_them(tmp_path: Path) -> None:
    fast = FastDecoder(MAV)
    path = tmp_path / "damaged.tlog"
    for data in [REAL.read_bytes(), *damaged_variants(seed=2, count=4)]:
        path.write_bytes(data)
        reader = TlogReader(path)
        for frame in reader.frames():
            got = fast.decode(frame.data, frame.msg_id)
            slow = pymavlink_decode(frame.data)
            if got is None:
                continue                        # not the fast path's kind: pymavlink decodes it
            if got is False:
                assert slow is None
            else:
                assert_same(got, slow)


def test_signed_frames_decode_as_pymavlink_decodes_them_and_unusual_ones_are_left_to_it() -> None:
    fast = FastDecoder(MAV)
    sender = MAV.MAVLink(None, srcSystem=250, srcComponent=190)
    sender.signing.secret_key = b"k" * 32
    sender.signing.link_id = 1
    sender.signing.sign_outgoing = True
    for msg in (MAV.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3),
                MAV.MAVLink_statustext_message(6, b"replan 3: 12 items (threat added)", 0, 0),
                MAV.MAVLink_lav_target_message(473977420, 85455940, 120.0, 300.0)):
        signed = bytes(msg.pack(sender))
        assert signed[2] & 1
        kind = type(msg).id         # (STATUSTEXT has a field named id)
        assert_same(fast.decode(signed, kind), pymavlink_decode(signed))
        assert fast.intact(signed, kind) is True
    plain = bytes(MAV.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(MAV.MAVLink(None)))
    assert fast.decode(plain[:-3] + plain[-2:], 0) is None       # shorter than its header says
    odd = bytearray(plain)
    odd[2] = 0x02                                                 # an incompatibility flag nobody knows
    assert fast.decode(bytes(odd), 0) is None and fast.intact(bytes(odd), 0) is None
    home = MAV.MAVLink_home_position_message(1, 2, 3, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
    assert fast.decode(bytes(home.pack(MAV.MAVLink(None))), type(home).id) is None    # an array of numbers


@pytest.mark.parametrize("chunk", [97, 1 << 20])
def test_frames_of_some_kinds_are_those_of_all_frames_filtered(chunk: int, tmp_path: Path) -> None:
    path = tmp_path / "damaged.tlog"
    for data in damaged_variants(seed=4, count=3):
        path.write_bytes(data)
        everything = TlogReader(path, chunk_bytes=chunk)
        wanted = everything.ids(["GLOBAL_POSITION_INT", "MISSION_ITEM_INT"])
        expected = [f for f in everything.frames() if f.msg_id in wanted]
        some = TlogReader(path, chunk_bytes=chunk)
        assert list(some.frames(only=wanted)) == expected
        assert some.stats == everything.stats
        assert len(expected) > 100


def test_the_stats_are_current_when_a_reading_is_abandoned(tmp_path: Path) -> None:
    path = tmp_path / "log.tlog"
    mav = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
    beat = MAV.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
    path.write_bytes(b"".join(record(beat.pack(mav), 1_700_000_000_000_000 + i) for i in range(1000)))
    reader = TlogReader(path, chunk_bytes=4096)
    frames = reader.frames()
    for _ in range(10):
        next(frames)
    frames.close()
    assert reader.stats.frames == 10
