"""Bounded fuzzing of the bridge's ingestion path (the long run is ``lavlink bench fuzz``).

Random bytes, mutated valid frames and well-formed frames with random field values go through the
parser, the signature check and the bridge core: no exception escapes, no invalid threat (or
target, or home) enters the world model.
"""

from __future__ import annotations

import math
from dataclasses import replace

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lavlink.bench.fuzz import KEY, FuzzTarget, fuzz_config, run_fuzz, world_problems
from lavlink.bridge.world import ThreatTrack, World
from lavlink.security import signed_frame, wall_ticks
from tests.bridge_helpers import MAV

FUZZ = settings(max_examples=120, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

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


@st.composite
def datagrams(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["bytes", "frame", "mutated", "signed"]))
    if kind == "bytes":
        return draw(st.binary(max_size=300))
    frame = signed_frame(MAV, draw(messages), KEY if kind == "signed" else None, draw(source),
                         timestamp=wall_ticks() + draw(st.integers(0, 10**6)))
    if kind != "mutated":
        return frame
    data = bytearray(frame)
    for i, b in draw(st.lists(st.tuples(st.integers(0, len(data) - 1), u8), min_size=1, max_size=4)):
        data[i] = b
    return bytes(data[: draw(st.integers(0, len(data)))])


@FUZZ
@given(st.lists(datagrams(), min_size=1, max_size=30))
def test_hypothesis_datagrams_never_crash_nor_leave_an_invalid_world(batch: list[bytes]) -> None:
    target = FuzzTarget()
    for data in batch:
        target.feed(data)
    stats = target.finish()
    assert stats.crashes == 0, stats.failures
    assert stats.invalid_accepted == 0
    assert world_problems(target.core.world, target.config) == []


def test_seeded_generator_reaches_acceptance_and_rejection_without_crashing() -> None:
    stats = run_fuzz(6000, seed=3)
    assert stats.frames >= 6000
    assert stats.crashes == 0 and stats.invalid_accepted == 0, stats.failures
    # the generator gets past the parser and the checks, and into every kind of refusal
    assert stats.accepted["LAV_THREAT"] > 0 and stats.accepted["GLOBAL_POSITION_INT"] > 0
    assert stats.bad_data > 0 and stats.rejected["source not allowed"] > 0
    assert {"latitude out of range", "unknown action"} <= set(stats.rejected)


def test_the_world_check_catches_invalid_threats() -> None:
    config = fuzz_config()
    good = ThreatTrack("lav:250:1", "lav", 47.0, 8.0, 500.0)
    assert world_problems(World(threats=(good,)), config) == []
    for bad in (replace(good, radius_m=math.nan), replace(good, radius_m=-1.0), replace(good, lat_deg=91.0),
                replace(good, key="lav:9:1"), replace(good, vel_east_mps=1e6)):
        assert world_problems(World(threats=(bad,)), config), bad
    crowd = tuple(replace(good, key=f"lav:250:{i}") for i in range(config.threats.max_count + 1))
    assert world_problems(World(threats=crowd), config)
