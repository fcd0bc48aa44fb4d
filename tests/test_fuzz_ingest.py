"""Bounded fuzzing of the live bridge through the path real datagrams take (the long run is
``lavlink bench fuzz``).

The target is a running :class:`~lavlink.bridge.bridge.Bridge` with the default configuration (a
signed listen link) and the SITL vehicle: every datagram goes into a link's reader path, the
bridge's filters and rate limiter, the world thread and, for some jobs, the planner. No frame that
is not genuine gets past the listen link, no exception is logged, no invalid threat (or target, or
home) enters the world, and no address is answered that never sent a good signed frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lavlink.bench.fuzz import (ATTACKS, KEY, Datagram, FrameGenerator, FuzzTarget, fuzz_config, run_fuzz,
                                world_problems)
from lavlink.bridge.world import ThreatTrack, World
from lavlink.mavlink.signing import signed_frame, wall_ticks
from tests.bridge_helpers import MAV

FUZZ = settings(max_examples=120, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])

f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
e7 = st.integers(-2**31, 2**31 - 1)
u8, u16, u32 = st.integers(0, 255), st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1)
source = st.sampled_from([(250, 190), (1, 1), (251, 190), (0, 0), (255, 255)])

threats = st.builds(lambda tid, action, lat, lon, r, d, vn, ve: MAV.MAVLink_lav_threat_message(
    0, tid, action, lat, lon, r, d, vn, ve), u32, u8, e7, e7, f32, f32, f32, f32)
targets = st.builds(MAV.MAVLink_lav_target_message, e7, e7, f32, f32)
adsb = st.builds(lambda icao, lat, lon, hdg, spd, flags, tslc: MAV.MAVLink_adsb_vehicle_message(
    icao, lat, lon, 0, 0, hdg, spd, 0, b"FUZZ", 1, tslc, flags, 0), u32, e7, e7, u16, u16, u16, u8)
positions = st.builds(lambda lat, lon, alt, vx, vy: MAV.MAVLink_global_position_int_message(
    0, lat, lon, 0, alt, vx, vy, 0, 0), e7, e7, e7, st.integers(-2**15, 2**15 - 1), st.integers(-2**15, 2**15 - 1))
homes = st.builds(lambda lat, lon, alt: MAV.MAVLink_home_position_message(
    lat, lon, alt, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0), e7, e7, e7)
messages = st.one_of(threats, targets, adsb, positions, homes)
_clock = [wall_ticks()]


def fresh_timestamp() -> int:
    _clock[0] = max(_clock[0] + 1, wall_ticks())
    return _clock[0]


@st.composite
def datagrams(draw: st.DrawFn) -> Datagram:
    kind = draw(st.sampled_from(["bytes", "frame", "mutated", "signed", "vehicle"]))
    if kind == "bytes":
        return Datagram(draw(st.binary(max_size=300)), "random bytes")
    signed = kind == "signed" or (kind == "mutated" and draw(st.booleans()))
    frame = signed_frame(MAV, draw(messages), KEY if signed else None, draw(source),
                         timestamp=fresh_timestamp() if signed else None)
    if kind == "vehicle":
        return Datagram(frame, "vehicle link: random telemetry", link="vehicle")
    if kind != "mutated":
        return Datagram(frame, "signed, random values" if signed else "unsigned frames",
                        genuine=frozenset({frame}) if signed else frozenset())
    data = bytearray(frame)
    for i, b in draw(st.lists(st.tuples(st.integers(0, len(data) - 1), u8), min_size=1, max_size=4)):
        data[i] = b
    cut = bytes(data[: draw(st.integers(0, len(data)))])
    return Datagram(cut, "mutated frames", genuine=frozenset({frame}) if signed and cut == frame else frozenset())


@pytest.fixture(scope="module")
def target() -> Iterator[FuzzTarget]:
    with FuzzTarget() as t:
        yield t


@FUZZ
@given(st.lists(datagrams(), min_size=1, max_size=30))
def test_hypothesis_datagrams_never_crash_nor_leave_an_invalid_world(target: FuzzTarget, batch: list[Datagram]) -> None:
    for dg in batch:
        target.feed(dg)
    target.check()
    stats = target.stats
    assert stats.crashes == 0 and stats.invalid_accepted == 0, stats.failures
    assert all(a.accepted_wrongly == 0 for a in stats.attacks.values()), stats.failures
    assert stats.attacks["unsigned frames"].delivered == 0


def test_seeded_generator_through_the_live_bridge() -> None:
    # the million-frame run is `lavlink bench fuzz`; here 2500 frames, and a rate limit of 10
    # frames/s per source after a burst of 100, which any feeding speed of this loop exceeds
    base = fuzz_config()
    config = replace(base, limits=replace(base.limits, source_rate_hz=10.0, source_burst=100))
    stats = run_fuzz(2500, seed=3, config=config)
    assert stats.frames >= 2500
    assert stats.crashes == 0 and stats.invalid_accepted == 0 and stats.answered_wrongly == 0, stats.failures
    # every attack was tried; none got a frame past the listen link that was not genuine
    assert set(ATTACKS) <= {k for k, a in stats.attacks.items() if a.tried > 0}
    assert all(a.accepted_wrongly == 0 for a in stats.attacks.values())
    for kind in ("random bytes", "unsigned frames", "wrong key", "replayed captures", "dated ahead"):
        assert stats.attacks[kind].delivered == 0, kind            # the default configuration holds
    assert {"unsigned_rejected", "wrong_key", "replayed", "future"} <= {k for k, v in stats.signing.items() if v}
    # the real path: past the link, into the filters, the rate limiter, the ingestion and the planner
    assert stats.dropped.get("listen link: frame with the vehicle's ids", 0) > 0
    assert any(k.startswith("rate limit") for k in stats.dropped)
    assert stats.accepted["LAV_THREAT"] > 0 and stats.accepted["GLOBAL_POSITION_INT"] > 0
    assert {"latitude out of range", "source not allowed"} <= set(stats.rejected)
    assert stats.cycles >= 1


def test_the_world_check_catches_invalid_threats() -> None:
    config = fuzz_config()
    good = ThreatTrack("lav:250:1", "lav", 47.0, 8.0, 500.0)
    assert world_problems(World(threats=(good,)), config) == []
    for bad in (replace(good, radius_m=math.nan), replace(good, radius_m=-1.0), replace(good, lat_deg=91.0),
                replace(good, key="lav:9:1"), replace(good, vel_east_mps=1e6)):
        assert world_problems(World(threats=(bad,)), config), bad
    crowd = tuple(replace(good, key=f"lav:250:{i}") for i in range(config.threats.max_count + 1))
    assert world_problems(World(threats=crowd), config)


def test_the_harness_notices_a_frame_that_should_not_have_passed(target: FuzzTarget) -> None:
    """The accepted-wrongly check can fail: a genuine frame not declared genuine is flagged."""
    frame = signed_frame(MAV, MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), KEY, (250, 190),
                         timestamp=fresh_timestamp())
    before = target.stats.attacks["replayed captures"].accepted_wrongly
    target.feed(Datagram(frame, "replayed captures"))
    assert target.stats.attacks["replayed captures"].accepted_wrongly == before + 1
    target.stats.attacks["replayed captures"].accepted_wrongly = before     # leave the shared target clean
    target.stats.failures.clear()


def test_unknown_message_ids_do_not_pass_a_signed_link(target: FuzzTarget) -> None:
    """Found by this harness: pymavlink returns frames of unknown ids before any CRC or signature
    check, so random bytes reached the bridge's filters as UNKNOWN_n messages."""
    unknown = bytes([0xFD, 1, 0, 0, 7, 250, 190, 0x63, 0x00, 0x00, 0x2A, 0x11, 0x22])   # msg id 99
    assert target.bridge.listen_link.receive(unknown, target.addresses[0]) == []
    assert target.bridge.listen_link.unknown_dropped >= 1
    assert FrameGenerator(0).datagram().kind in ATTACKS
