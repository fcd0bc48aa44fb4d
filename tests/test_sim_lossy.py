"""The lossy proxy itself, and mission transfer through it: 20 % loss each way."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from lavlink.mavlink.items import MissionItem, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import SETTLE_S, MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import TransferConfig
from lavlink_sim.lossy import Impairment, LossConfig, LossyProxy
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

FAST = TransferConfig(timeout_s=0.4, item_timeout_s=0.1, retries=5)


def test_impairment_is_seeded_and_honours_probabilities() -> None:
    cfg = LossConfig(drop=0.2, duplicate=0.1, reorder=0.1)
    a, b, c = Impairment(cfg, 7), Impairment(cfg, 7), Impairment(cfg, 8)
    fates_a = [a.fate(0.0) for _ in range(5000)]
    assert fates_a == [b.fate(0.0) for _ in range(5000)]
    assert fates_a != [c.fate(0.0) for _ in range(5000)]
    assert 0.18 < a.stats.dropped / 5000 < 0.22
    passed = 5000 - a.stats.dropped  # duplication and reordering apply to what was not dropped
    assert 0.08 < a.stats.duplicated / passed < 0.12 and 0.08 < a.stats.reordered / passed < 0.12
    assert max(len(f) for f in fates_a) == 2 and Impairment(LossConfig(delay_s=0.5), 1).fate(1.0) == [1.5]


@pytest.fixture
def echo() -> Iterator[socket.socket]:
    """A UDP echo peer: one datagram in, the same out, until closed (driven by the test)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(3.0)
    yield sock
    sock.close()


def test_proxy_drops_duplicates_reorders_and_delays(echo: socket.socket) -> None:
    cfg = LossConfig(drop=0.3, duplicate=0.2, reorder=0.2, delay_s=0.002, reorder_delay_s=0.05)
    # the same seed replays the proxy's decisions: this is how many copies must arrive
    replay = Impairment(cfg, "3-up")
    # 100 datagrams: a burst that fits the default socket buffers even on a loaded machine
    expected = sum(len(replay.fate(0.0)) for _ in range(100))
    with LossyProxy(echo.getsockname(), cfg, LossConfig(), seed=3) as proxy:
        client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for i in range(100):
                client.sendto(i.to_bytes(2, "big"), ("127.0.0.1", proxy.port))
            got: list[int] = []
            for _ in range(expected):
                data, _ = echo.recvfrom(100)  # 3 s timeout: a missing datagram fails the test
                got.append(int.from_bytes(data, "big"))
        finally:
            client.close()
        stats = proxy.up.stats
    assert stats.received == 100 and stats.dropped == replay.stats.dropped and stats.duplicated == replay.stats.duplicated
    assert len(set(got)) == 100 - stats.dropped and len(got) > len(set(got))  # duplicates arrived
    assert got != sorted(got)  # some were overtaken


def test_proxy_passes_answers_back(echo: socket.socket) -> None:
    with LossyProxy(echo.getsockname(), LossConfig(), seed=1) as proxy:
        client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        client.settimeout(2.0)
        try:
            client.sendto(b"ping", ("127.0.0.1", proxy.port))
            data, addr = echo.recvfrom(100)
            echo.sendto(b"pong:" + data, addr)
            assert client.recvfrom(100)[0] == b"pong:ping"
        finally:
            client.close()


def mission(k: int, n: int = 10) -> list[MissionItem]:
    lat, lon, _ = VehicleOptions().home
    return [MissionItem.waypoint(0, lat, lon, 0.0)] + [
        MissionItem.waypoint(i, lat + 0.001 * i, lon + 0.0001 * k, 100.0 + k) for i in range(1, n)
    ]


@pytest.mark.sitl(speedup=20.0, transfer=FAST)
def test_repeated_uploads_at_20_percent_loss_each_way(sitl_vehicle: SitlVehicle) -> None:
    """Every upload ends ACCEPTED with the plan in force, or fails clearly (TIMEOUT, or ArduPilot's
    own OPERATION_CANCELLED after 8 s of simulated time: 0.4 s here, which a loaded machine can
    reach). The ArduPilot profile writes in place, so a failed upload may leave a splice of two
    plans, and then (only then) the vehicle marks its storage incomplete; the download agrees."""
    assert sitl_vehicle.options.autopilot == "ardupilot"
    host, port = sitl_vehicle.link.local_address
    loss = LossConfig(drop=0.2)
    results = []
    with LossyProxy((host, port), loss, seed=20) as proxy, MavLink(proxy.url) as link:
        assert link.wait_heartbeat(10.0) is not None
        gcs = MissionLink(link, 1, 1, FAST)
        complete_plans: list[list[MissionItem]] = []
        in_force: list[MissionItem] | None = None
        for k in range(6):
            plan = mission(k)
            result = gcs.upload(plan).result
            results.append(result)
            assert result in (MissionResult.ACCEPTED, MissionResult.TIMEOUT, MissionResult.OPERATION_CANCELLED), result
            complete_plans.append(plan)
            held = sitl_vehicle.mission()
            whole = held == () or any(same_mission(held[1:], p[1:]) for p in complete_plans)   # seq 0: home
            if result is MissionResult.ACCEPTED:
                assert same_mission(held[1:], plan[1:]) and sitl_vehicle.mission_complete()
            else:
                assert whole or not sitl_vehicle.mission_complete()
                if whole:
                    assert in_force is None or same_mission(held[1:], in_force[1:]) or same_mission(held[1:], plan[1:])
            down = None
            for _ in range(5):  # downloads go through the same lossy link
                down = gcs.download()
                if down.result is MissionResult.ACCEPTED:
                    break
            assert down is not None and down.result is MissionResult.ACCEPTED
            assert same_mission(down.items, held)
            in_force = list(held)
        assert proxy.up.stats.dropped > 0 and proxy.down.stats.dropped > 0
    assert results.count(MissionResult.ACCEPTED) >= 3  # the protocol's retries work at 20 %


def test_back_to_back_operations_over_a_duplicating_link_are_not_ended_by_the_last_ones_answers() -> None:
    """A link that duplicates and reorders (two radios, a routing loop): ArduPilot answers each late
    copy of an upload's last item with MISSION_ACK ERROR, and a download begun at once would read
    that answer as its own. The pause between two transfers lets those answers go by. Without it, 5 to
    11 of 40 such downloads were accepted, and 14 to 21 of the uploads (``SETTLE_S`` has the
    figures); the bounds here leave room for a loaded machine."""
    accepted = MissionResult.ACCEPTED
    loss = LossConfig(duplicate=0.3, reorder=0.3, reorder_delay_s=0.03)
    vehicle = SitlVehicle(VehicleOptions()).start()
    try:
        with LossyProxy(("127.0.0.1", vehicle.port), loss, seed=5) as proxy, MavLink(proxy.url) as link:
            assert link.wait_heartbeat(10.0) is not None
            gcs = MissionLink(link, 1, 1)
            assert gcs.settle_s == SETTLE_S > 0
            uploads = downloads = 0
            for k in range(12):
                uploads += gcs.upload(mission(k % 3)).result is accepted
                down = gcs.download()                                   # at once
                if down.result is accepted:
                    downloads += 1
                    assert same_mission(down.items, vehicle.mission())
            assert proxy.up.stats.duplicated > 0 and proxy.down.stats.duplicated > 0
    finally:
        vehicle.stop()
    assert downloads >= 10 and uploads >= 8, (uploads, downloads)


HARSH = TransferConfig(timeout_s=0.3, item_timeout_s=0.05, retries=1)


@pytest.mark.parametrize("autopilot", ["px4", "ideal", "ardupilot"])
def test_timeouts_at_heavy_loss_leave_a_whole_mission_or_one_marked_partial(autopilot: str) -> None:
    """45 % loss each way with a client that gives up fast. An atomic autopilot (PX4, the ideal
    vehicle) always holds a whole plan. ArduPilot writes in place: after a failed upload it may hold
    a splice of two plans, and then (only then) its storage is marked incomplete."""
    with SitlVehicle(VehicleOptions(speedup=20.0, transfer=HARSH, autopilot=autopilot)) as vehicle:
        host, port = vehicle.link.local_address
        with LossyProxy((host, port), LossConfig(drop=0.45), seed=45) as proxy, MavLink(proxy.url) as link:
            assert link.wait_heartbeat(10.0) is not None
            gcs = MissionLink(link, 1, 1, HARSH)
            home_seq0 = vehicle.options.home_seq0
            plans: list[list[MissionItem]] = []
            results, partial = [], 0
            for k in range(5):
                plan = mission(k, n=15) if home_seq0 else mission(k, n=15)[1:]
                plan = [it.with_seq(i) for i, it in enumerate(plan)]
                plans.append(plan)
                results.append(gcs.upload(plan).result)
                held = vehicle.mission()
                whole = held == () or any(same_mission(held, p, home_at_seq0=home_seq0) for p in plans)
                if results[-1] is MissionResult.ACCEPTED:
                    assert same_mission(held, plan, home_at_seq0=home_seq0)
                if autopilot == "ardupilot":
                    assert whole or not vehicle.mission_complete()
                    partial += not whole
                else:
                    assert whole and vehicle.mission_complete()
            assert proxy.up.stats.dropped > 0 and proxy.down.stats.dropped > 0
            says_cancelled = vehicle.server.behaviour.cancel_on_give_up
            idle_nack = vehicle.server.behaviour.idle_item_nack
    # a vehicle that gives up by itself (ArduPilot after 8 s without an item, the ideal one after
    # its config's patience) may say so with OPERATION_CANCELLED; PX4 gives up silently. When that
    # word is lost, our answer to its last request reaches a vehicle no longer receiving, which
    # NACKs a stray item (ArduPilot and PX4: ERROR)
    ends = {MissionResult.ACCEPTED, MissionResult.TIMEOUT} | ({MissionResult.OPERATION_CANCELLED} if says_cancelled else set())
    ends |= {idle_nack} if idle_nack is not None else set()
    assert set(results) <= ends, results
