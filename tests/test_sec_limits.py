"""Input limits over real UDP: per-source rate limits, spoofed vehicle ids, the threat count, the
peer table and queue bounds. Every limit hit is counted and the bridge keeps working."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from dataclasses import replace

import pytest

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, LimitsConfig, unsigned_config
from lavlink.bridge.ingest import SourceRateLimiter
from lavlink.mavlink.items import deg_to_e7
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.signing import signed_frame
from tests.bridge_helpers import wait_until
from tests.bridge_helpers import MAV

pytestmark = pytest.mark.e2e       # real UDP sockets on 127.0.0.1: part of `make test`, not of `make test-fast`

LAT, LON = 47.5, 8.6


def threat_frame(tid: int, src: tuple[int, int] = (250, 190)) -> bytes:
    msg = MAV.MAVLink_lav_threat_message(0, tid, 0, deg_to_e7(LAT + tid * 1e-3), deg_to_e7(LON), 500.0, 1.0,
                                         0.0, 0.0)
    return signed_frame(MAV, msg, None, src, seq=tid)


@pytest.fixture
def bridge() -> Iterator[tuple[Bridge, tuple[str, int]]]:
    base = unsigned_config(BridgeConfig())
    config = replace(base, limits=LimitsConfig(source_rate_hz=20.0, source_burst=30),
                     threats=replace(base.threats, max_count=40), fence=replace(base.fence, enabled=False))
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    b = Bridge(config, f"udpout:127.0.0.1:{sink.getsockname()[1]}", "udpin:127.0.0.1:0").start()
    try:
        yield b, b.listen_link.local_address
    finally:
        b.stop()
        sink.close()


def test_a_flooding_source_is_rate_limited_and_others_still_get_through(bridge: tuple[Bridge, tuple[str, int]]) -> None:
    b, addr = bridge
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for tid in range(300):                     # ~300 frames in a few ms from one source
            s.sendto(threat_frame(tid), addr)
        # (the kernel may drop some of the burst itself: count what the limiter saw, not what was sent)
        assert wait_until(lambda: b.snapshot().dropped.get("rate limit (source 250)", 0) >= 150, 5.0)
        snap = b.snapshot()
        passed = b.ingestor.accepted["LAV_THREAT"] + snap.rejected.get("too many threats", 0)
        assert passed <= 40, passed                                   # burst 30 + what refilled meanwhile
        assert len(b.world.threats) <= 40
        s.sendto(threat_frame(1000, src=(251, 190)), addr)           # another source is not starved
        assert wait_until(lambda: b.world.threat("lav:251:1000") is not None, 3.0)
        time.sleep(0.2)          # the token bucket refills (4 tokens at 20 Hz): the flooder recovers
        s.sendto(threat_frame(2000), addr)
        assert wait_until(lambda: b.world.threat("lav:250:2000") is not None, 3.0)


def test_the_threat_count_is_capped_and_refusals_counted(bridge: tuple[Bridge, tuple[str, int]]) -> None:
    b, addr = bridge
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for tid in range(25):
            for src in ((250, 190), (251, 190)):    # 50 distinct threats within each source's burst
                s.sendto(threat_frame(tid, src), addr)
        assert wait_until(lambda: b.snapshot().rejected.get("too many threats", 0) >= 10, 3.0)
    assert len(b.world.threats) == 40


def test_frames_with_the_vehicle_ids_on_the_listen_link_are_dropped(bridge: tuple[Bridge, tuple[str, int]]) -> None:
    b, addr = bridge
    home = MAV.MAVLink_home_position_message(deg_to_e7(LAT), deg_to_e7(LON), 500_000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(signed_frame(MAV, home, None, (1, 1)), addr)
        assert wait_until(lambda: b.snapshot().dropped.get("listen link: frame with the vehicle's ids", 0) == 1, 3.0)
    assert b.world.home is None


def test_token_bucket() -> None:
    lim = SourceRateLimiter(rate_hz=10.0, burst=3)
    assert [lim.allow(7, 0.0) for _ in range(4)] == [True, True, True, False]
    assert not lim.allow(7, 0.05) and lim.allow(7, 0.2)       # 0.1 s buys one token
    assert lim.allow(8, 0.2)                                  # buckets are per source
    assert lim.dropped == {7: 2}
    assert all(lim.allow(7 + 256 * k, 100.0) for k in range(3))   # ids are bytes: 263 is 7
    assert lim.tracked == 2


def test_udpin_answers_a_bounded_number_of_peers_and_queues_are_bounded() -> None:
    rx = MavLink("udpin:127.0.0.1:0", source_system=1, source_component=195, heartbeat=None, max_peers=4).start()
    sub = rx.subscribe(maxsize=5)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(12)]
    try:
        for i, s in enumerate(socks):
            s.sendto(threat_frame(i), rx.local_address)
        assert wait_until(lambda: rx.received >= 12, 3.0)
        assert len(rx.answered) <= 4
        assert sub.dropped == 12 - 5 and len(sub.drain()) == 5
    finally:
        for s in socks:
            s.close()
        sub.close()
        rx.close()
