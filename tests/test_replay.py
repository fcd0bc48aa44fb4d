"""Log replay: record a flight through the real bridge, replay it, compare."""

from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from lavlink.bridge.config import BridgeConfig
from lavlink.cli import main
from lavlink.bridge.core import PlanState
from lavlink.replay.replay import replay_log
from lavlink.replay.tlog_reader import TlogReader
from tests.bridge_helpers import geo, make_config, rig_context, wait_until

_STAMP = struct.Struct(">Q")


def record_flight(path: Path, config: BridgeConfig) -> list[tuple[int, tuple[str, ...]]]:
    """Fly a short scripted scenario through SITL + bridge + feed, the bridge writing ``path``.

    Returns the live (cycle, reasons) of every accepted cycle.
    """
    with rig_context(config, target_en=None, speedup=20.0, tlog=path) as rig, rig.feed.link.subscribe() as status:
        rig.feed.target(*geo(30_000.0, 0.0), 120.0, 300.0)
        assert rig.wait_accepted(1, 10.0)
        rig.threat(1, 12_000.0, 300.0, 2000.0)
        assert rig.wait_accepted(2)
        rig.threat(2, 20_000.0, -1500.0, 1500.0)
        assert rig.wait_accepted(3)
        rig.threat(1, 12_000.0, 2200.0, 2000.0)           # moved
        assert rig.wait_accepted(4)
        rig.feed.remove(2)
        assert rig.wait_accepted(5)
        assert wait_until(lambda: rig.bridge.snapshot().cycles >= 5, 2.0)
        # the last cycle's status has reached the ground station, so it is in the log too (the
        # bridge logs what it sends as it sends it)
        assert status.wait(lambda m: m.get_type() == "LAV_PLAN_STATUS" and m.replan_count >= 5
                           and m.state != PlanState.PLANNING, 3.0)
        return [(o.job.cycle, o.job.reasons) for o in rig.bridge.snapshot().outcomes]


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, BridgeConfig, list]:  # type: ignore[type-arg]
    path = tmp_path_factory.mktemp("flight") / "bridge.tlog"
    config = make_config()
    live = record_flight(path, config)
    return path, config, live


def test_same_seed_replay_reproduces_the_live_replans(flight) -> None:  # type: ignore[no-untyped-def]
    path, config, live = flight
    run = replay_log(path, config)
    assert run.aligned
    assert len(run.replans) == len(live)
    assert [r.reasons for r in run.replans] == [reasons for _, reasons in live]
    # the live bridge reported the same triggers in its STATUSTEXTs
    assert all(r.live is not None and r.live.reasons == r.reasons for r in run.replans)
    # identical plans: the missions equal the MISSION_ITEM_INTs the bridge uploaded
    assert [r.live_match for r in run.replans] == ["identical"] * len(live)
    assert run.stats.damage() == {"corrupt_frames": 0, "unknown_frames": 0, "garbage_bytes": 0,
                                  "truncated_bytes": 0}


def test_another_seed_or_method_differs_and_reports_the_cost_difference(flight) -> None:  # type: ignore[no-untyped-def]
    path, config, live = flight
    other = replay_log(path, config, seed=7)
    assert len(other.replans) == len(live)
    assert any(r.live_match == "different" for r in other.replans)
    assert all(r.to_json()["cost_diff"] is not None for r in other.replans)
    dp = replay_log(path, config, method="dp")
    assert all(r.result is not None and r.result.method == "dp" for r in dp.replans)
    # the exact solver is never worse than the live EFWA plan on the same world
    assert all(r.to_json()["cost_diff"] <= 1e-6 for r in dp.replans if r.result and r.result.feasible)


def test_truncated_and_corrupted_log_replays_and_reports_the_damage(flight, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, config, live = flight
    data = bytearray(path.read_bytes())
    whole = TlogReader(path)
    intact, last_record = 0, 0
    for frame in whole.frames():
        intact, last_record = intact + 1, 8 + len(frame.data)
    rng = np.random.default_rng(0)
    # one flipped byte per 40 frames: each can spoil a frame or two, however long the flight ran
    for at in rng.integers(1000, len(data) - 1000, size=max(3, intact // 40)):
        data[at] ^= 0xFF                                   # flipped bytes: bad CRCs, broken headers
    data[5000:5000] = b"\x00garbage\xfd\xfe" * 20           # junk between frames
    damaged = tmp_path / "damaged.tlog"
    damaged.write_bytes(bytes(data[: len(data) - last_record // 2]))   # cut in the middle of the last record
    run = replay_log(damaged, config)
    d = run.stats.damage()
    assert d["corrupt_frames"] > 0 and d["garbage_bytes"] > 0 and d["truncated_bytes"] > 0
    assert intact > 100 and 0.9 * intact < run.stats.frames < intact     # most frames survive, not all
    assert 1 <= len(run.replans) <= len(live) + 1


def test_a_mavproxy_style_log_replays(flight, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """MAVProxy's tlogs keep a link number in the low timestamp bits, and hold other systems."""
    path, config, live = flight
    reader = TlogReader(path)
    out = bytearray()
    for frame in reader.frames():
        msg = reader.decode(frame)
        if msg is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 195):
            continue                                      # a GCS log has no bridge messages
        stamp = (int(frame.timestamp_s * 1e6) & ~3) | 1
        out += _STAMP.pack(stamp) + frame.data
    foreign = reader.mav.MAVLink(None, srcSystem=42, srcComponent=1)
    out += _STAMP.pack(int(time.time() * 1e6)) + foreign.heartbeat_encode(1, 3, 0, 0, 4).pack(foreign)
    gcs = tmp_path / "mavproxy.tlog"
    gcs.write_bytes(bytes(out))
    run = replay_log(gcs, config)
    assert not run.aligned
    assert len(run.replans) >= 4                           # initial, and one per change of the threats
    assert run.replans[0].reasons == ("initial",)
    assert all(r.result is not None and r.result.feasible for r in run.replans)


def test_replay_cli_writes_its_files(flight, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    path, config, live = flight
    out = tmp_path / "replay"
    assert main(["replay", str(path), "--method", "efwa-pk,dp", "--out", str(out)]) in (0,)
    lines = (out / "replans.jsonl").read_text().splitlines()
    rows = [json.loads(x) for x in lines]
    assert {r["method"] for r in rows} == {"efwa-pk", "dp"}
    for key in ("log_time_s", "trigger", "threats", "cost", "threat_cost", "fuel_cost", "feasible",
                "planning_ms", "live_match"):
        assert key in rows[0]
    summary = (out / "summary.md").read_text()
    assert "efwa-pk" in summary and "dp" in summary and "damage" in summary
    assert (out / "replay.png").read_bytes()[:4] == b"\x89PNG"
    assert "real time" in capsys.readouterr().out


def test_a_real_mavproxy_log_replays() -> None:
    """tests/data/mavproxy-sitl.tlog: MAVProxy 1.8.75 connected to the SITL vehicle, `wp load` of a
    `lavlink plan --wpl` mission, `wp list`. It holds no HOME_POSITION and no lavlink messages."""
    from lavlink.bridge.config import TargetConfig
    from tests.conftest import CONFIGS

    log_path = CONFIGS.parent / "tests" / "data" / "mavproxy-sitl.tlog"
    config = make_config()
    run = replay_log(log_path, config, target=TargetConfig(47.8, 9.0, 120.0, 300.0))
    assert not run.aligned and run.stats.frames == 693 and run.stats.damage()["corrupt_frames"] == 0
    assert [r.reasons for r in run.replans][:1] == [("initial",)]
    assert run.replans[0].result is not None and run.replans[0].result.feasible


def _rows(run) -> list[dict]:  # type: ignore[no-untyped-def,type-arg]
    return [{k: v for k, v in r.to_json().items() if k != "planning_ms"} for r in run.replans]


def test_held_back_telemetry_gives_the_plans_of_decoding_every_frame(flight, tmp_path: Path,  # type: ignore[no-untyped-def]
                                                                     monkeypatch) -> None:
    """Between marks only the latest fix, heartbeat and MISSION_CURRENT of each source are decoded;
    every plan, live comparison and damage count is that of a replay decoding every frame."""
    from lavlink.replay.bench import long_log
    from lavlink.replay.record import damaged_copy

    path, config, live = flight
    copies = tmp_path / "copies.tlog"
    long_log(copies, [path], 3 * path.stat().st_size)
    damaged = tmp_path / "damaged.tlog"
    damaged_copy(copies, damaged, seed=11)
    for log in (copies, damaged):
        held = replay_log(log, config)
        monkeypatch.setattr("lavlink.replay.replay.COALESCED", ())
        every = replay_log(log, config)
        monkeypatch.undo()
        assert held.aligned and len(held.replans) >= len(live)
        assert _rows(held) == _rows(every)
        assert held.stats.damage() == every.stats.damage() and held.rejected == every.rejected
        assert held.stats.decoded < 0.6 * every.stats.decoded


@pytest.mark.slow      # seconds: the whole bench / a long log (make test, not make test-fast)
def test_a_long_log_replays_in_memory_that_does_not_grow_with_it(flight, tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The flight, then a long stretch of the vehicle's telemetry with nothing to plan: the
    replay's peak of Python memory (tracemalloc: numpy's arrays included) stays put when that
    stretch is four times longer. Its speed is measured in ``lavlink bench replay``, not here."""
    import tracemalloc

    from lavlink.replay.synth import telemetry_log
    from tests.bridge_helpers import HOME

    path, config, live = flight
    alone = replay_log(path, config)  # the planner's imports and kernels, outside the measurement
    # both logs several chunks long, both tracks full: what is bounded is seen at its bound
    monkeypatch.setattr("lavlink.replay.core_driver.TRACK_POINTS", 32)
    monkeypatch.setattr("lavlink.replay.tlog_reader.CHUNK_BYTES", 16 * 1024)
    end_us = round(max(f.timestamp_s for f in TlogReader(path).frames()) * 1e6)
    peaks, runs = [], []
    for seconds in (30.0, 120.0):
        tail = tmp_path / f"tail-{seconds:.0f}.tlog"
        telemetry_log(tail, seed=5, duration_s=seconds, position_hz=60.0, home=HOME, start_us=end_us + 10**6)
        log = tmp_path / f"long-{seconds:.0f}.tlog"
        log.write_bytes(path.read_bytes() + tail.read_bytes())
        tracemalloc.start()
        try:
            runs.append(replay_log(log, config))
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    short, long_ = runs
    # the tails (4x as long in time) dominate: the flight's own frames (more under load) aside
    flight_frames = alone.stats.frames
    assert long_.stats.frames - flight_frames > 3.5 * (short.stats.frames - flight_frames) > 3.5 * 1500
    assert [r.live_match for r in long_.replans] == ["identical"] * len(live) == [r.live_match for r in short.replans]
    assert long_.stats.decoded < 0.1 * long_.stats.frames
    assert peaks[1] < peaks[0] + 100_000, peaks       # a reader's chunk, a bounded track: not the log
    assert peaks[1] < 4e6, peaks


def test_replans_beyond_the_first_thousands_wait_in_a_file(flight, tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import pickle

    from lavlink.replay.bench import long_log

    path, config, live = flight
    copies = tmp_path / "copies.tlog"
    long_log(copies, [path], 3 * path.stat().st_size)
    kept = replay_log(copies, config)
    monkeypatch.setattr("lavlink.replay.replans.IN_MEMORY", 2)
    spilled = replay_log(copies, config)
    store = spilled.replans
    assert len(kept.replans) > len(live) and store.spilled == len(kept.replans) - 2    # type: ignore[attr-defined]
    assert _rows(spilled) == _rows(kept)
    assert [r.index for r in store[1:4]] == [2, 3, 4] and store[-1].index == len(kept.replans)
    shipped = pickle.loads(pickle.dumps(store))       # to another process: a tuple
    assert isinstance(shipped, tuple) and [r.to_json() for r in shipped] == [r.to_json() for r in store]


def test_replay_profile_shows_reading_and_planning_apart(flight, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    path, config, live = flight
    out = tmp_path / "replay"
    assert main(["replay", str(path), "--profile", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "reading and filtering" in printed and "frames/s" in printed and "peak_rss_mb" in printed
    profile = json.loads((out / "profile.json").read_text())
    phases = {p["phase"]: p for p in profile["phases"]}
    reading = phases["efwa-pk: reading and filtering frames"]
    assert reading["seconds"] > 0 and reading["frames_per_s"] > 0
    assert phases[f"efwa-pk: planning cycles ({len(live)})"]["seconds"] > 0
    assert profile["peak_rss_mb"] > 0 and profile["frames"] == sum(1 for _ in TlogReader(path).frames())
    summary = (out / "summary.md").read_text()
    assert "## Time" in summary and "reading and filtering frames" in summary and "planning cycles" in summary
