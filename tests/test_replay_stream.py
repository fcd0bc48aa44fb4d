"""The streaming tlog reader: the frames and counts of reading the file whole, in bounded memory;
and ``lavlink replay`` of files that hold no MAVLink at all."""

from __future__ import annotations

import struct
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from lavlink.bridge.config import BridgeConfig
from lavlink.cli import main
from lavlink.replay.replay import LogUnreadable, _Track, replay_log
from lavlink.replay.tlog_reader import MAX_SKEW_US, TlogReader, _frame_length, _msgid

DATA = Path(__file__).resolve().parent / "data"
REAL = DATA / "mavproxy-sitl.tlog"
_STAMP = struct.Struct(">Q")


def whole_file_frames(data: bytes, known: set[int]) -> tuple[list[tuple[float, int, bytes]], tuple[int, ...]]:
    """The reader as it was before streaming (the file in memory, one index): the reference.

    Returns the frames of known ids and (frames, unknown, garbage_bytes, truncated_bytes).
    """
    def resync(start: int, last_us: int | None) -> int:
        at = start
        while at + 9 < len(data):
            if data[at + 8] in (0xFE, 0xFD):
                stamp = _STAMP.unpack_from(data, at)[0]
                if (last_us is None and 10**15 < stamp < 10**17) or \
                        (last_us is not None and abs(stamp - last_us) < MAX_SKEW_US):
                    if _frame_length(data, at + 8) is not None:
                        return at
            at += 1
        return len(data)

    out: list[tuple[float, int, bytes]] = []
    frames, unknown, garbage, truncated = 0, 0, 0, 0
    at, end, last_us = 0, len(data), None
    while at + 8 < end:
        stamp_us = _STAMP.unpack_from(data, at)[0]
        length = _frame_length(data, at + 8)
        if length is None or (last_us is not None and abs(stamp_us - last_us) >= MAX_SKEW_US):
            nxt = resync(at + 1, last_us)
            garbage += nxt - at
            at = nxt
            continue
        if at + 8 + length > end:
            truncated += end - at
            return out, (frames, unknown, garbage, truncated)
        frame = data[at + 8: at + 8 + length]
        at += 8 + length
        last_us = stamp_us
        frames += 1
        if _msgid(frame, 0) in known:
            out.append((stamp_us / 1e6, _msgid(frame, 0), frame))
        else:
            unknown += 1
    truncated += max(0, end - at)
    return out, (frames, unknown, garbage, truncated)


def damaged_variants(seed: int, count: int) -> Iterator[bytes]:
    """The real log three times over, with flipped bytes, inserted junk, random lead-ins and cuts."""
    base = REAL.read_bytes() * 3
    rng = np.random.default_rng(seed)
    for i in range(count):
        data = bytearray(base)
        for at in rng.integers(0, len(data), size=int(rng.integers(0, 60))):
            data[at] ^= int(rng.integers(1, 256))
        for _ in range(int(rng.integers(0, 4))):
            at = int(rng.integers(0, len(data)))
            data[at:at] = rng.integers(0, 256, size=int(rng.integers(1, 2000)), dtype=np.uint8).tobytes()
        if i % 4 == 0:
            data[:0] = rng.integers(0, 256, size=3000, dtype=np.uint8).tobytes()
        yield bytes(data[: len(data) - int(rng.integers(0, 120))])


def test_streaming_reads_exactly_what_reading_the_whole_file_did(tmp_path: Path) -> None:
    path = tmp_path / "damaged.tlog"
    known = set(TlogReader(REAL)._names)
    damaged = 0
    for data in damaged_variants(seed=1, count=12):
        path.write_bytes(data)
        expected, counts = whole_file_frames(data, known)
        damaged += counts[2] > 0
        # chunks of one byte, smaller than a record, odd, and larger than the file
        for chunk in (1, 97, 300, 4096, 1 << 20):
            reader = TlogReader(path, chunk_bytes=chunk)
            got = [(f.timestamp_s, f.msg_id, f.data) for f in reader.frames()]
            st = reader.stats
            assert (st.frames, st.unknown, st.garbage_bytes, st.truncated_bytes) == counts, chunk
            assert got == expected, chunk
    assert damaged >= 6          # the variants did exercise resynchronisation


def test_reading_a_log_holds_one_chunk_not_the_file(tmp_path: Path) -> None:
    big = tmp_path / "big.tlog"
    big.write_bytes(REAL.read_bytes() * 50)            # 1.4 MB
    reader = TlogReader(big, chunk_bytes=64 * 1024)
    tracemalloc.start()
    try:
        frames = sum(1 for _ in reader.frames())
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert frames == 693 * 50
    assert peak < 0.5e6, peak                           # reading it whole took more than 1.4 MB


def test_the_replayed_track_stays_bounded_and_spans_the_flight() -> None:
    track = _Track(limit=1000)
    for i in range(200_000):
        track.add(i * 0.2, float(i), 0.0)
    assert 400 <= len(track.points) < 1000
    assert track.points[0][0] == 0.0 and track.points[-1][0] > 0.99 * 199_999 * 0.2
    gaps = np.diff([p[0] for p in track.points])
    assert gaps.max() < 3 * np.median(gaps)            # evenly spread, not just the start kept


@pytest.mark.parametrize("kind", ["empty", "random", "text"])
def test_replay_of_a_file_without_mavlink_is_one_line_and_exit_2(kind: str, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / f"{kind}.tlog"
    content = {"empty": b"", "random": np.random.default_rng(5).integers(0, 256, 200_000, dtype=np.uint8).tobytes(),
               "text": b"2024-05-01 12:00:00 flight notes, no telemetry here\n" * 500}[kind]
    path.write_bytes(content)
    with pytest.raises(LogUnreadable, match="no MAVLink frames found"):
        replay_log(path, BridgeConfig())
    assert main(["replay", str(path), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    assert captured.err.strip() == f"lavlink: error: {path}: no MAVLink frames found"      # one line
    assert captured.out == ""
    assert not (tmp_path / "out").exists()


def test_replay_of_a_missing_file_or_a_folder_without_logs_is_one_line_and_exit_2(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["replay", str(tmp_path / "nope.tlog")]) == 2
    assert capsys.readouterr().err.strip() == f"lavlink: error: {tmp_path / 'nope.tlog'}: no such log file"
    assert main(["replay", str(tmp_path), "--workers", "0"]) == 2
    assert capsys.readouterr().err.strip() == f"lavlink: error: {tmp_path}: no *.tlog found"


def _outcome(run) -> list[tuple]:  # type: ignore[no-untyped-def,type-arg]
    return [(r.reasons, r.note, round(r.log_time_s, 6)) for r in run.replans]


def test_telemetry_without_a_target_is_decoded_sparsely_and_decides_as_every_frame(tmp_path: Path,  # type: ignore[no-untyped-def]
                                                                                   monkeypatch) -> None:
    """A ground station's log of the vehicle alone: nothing can be planned, so only the latest
    fix, heartbeat and MISSION_CURRENT are decoded, yet the lost link (a 7 s silence) and its
    resync come at the very log times of decoding every frame. With a target, every frame is."""
    from lavlink.bridge.config import TargetConfig
    from lavlink.replay.synth import telemetry_log

    log = tmp_path / "telemetry.tlog"
    info = telemetry_log(log, seed=7, duration_s=240.0, position_hz=20.0, gaps=[(100.0, 7.0)])
    sparse = replay_log(log, BridgeConfig())
    monkeypatch.setattr("lavlink.replay.replay.COALESCED", ())
    every = replay_log(log, BridgeConfig())
    monkeypatch.undo()
    assert not sparse.aligned and sparse.stats.frames == info["frames"]
    assert _outcome(sparse) == _outcome(every) == [(("link restored",), "no target", pytest.approx(107.0, abs=0.06))]
    assert sparse.rejected == every.rejected
    assert sparse.stats.decoded < 0.2 * every.stats.decoded
    targeted = replay_log(log, BridgeConfig(), target=TargetConfig(47.5, 8.7, 120.0, 300.0))
    assert targeted.stats.decoded == targeted.stats.frames and targeted.replans[0].reasons == ("initial",)


def test_the_track_projects_each_point_from_the_home_it_was_seen_from() -> None:
    from lavlink.foundations.geo import LocalFrame

    first, second = LocalFrame(47.0, 8.0, 400.0), LocalFrame(47.2, 8.3, 500.0)
    track = _Track(limit=100)
    fixes = [(float(i), 47.0 + 0.001 * i, 8.0 + 0.002 * i) for i in range(60)]
    for t, lat, lon in fixes:
        track.add_geodetic(t, lat, lon, first if t < 30 else second)
    got = track.en_points()
    assert [p[0] for p in got] == [t for t, _, _ in fixes]
    for (t, lat, lon), (_, e, n) in zip(fixes, got):
        want = (first if t < 30 else second).point_en(lat, lon)
        assert abs(e - want[0]) < 1e-6 and abs(n - want[1]) < 1e-6
