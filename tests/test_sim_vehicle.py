"""Our client against the SITL vehicle over real UDP on 127.0.0.1, and the vehicle's flight."""

from __future__ import annotations

import contextlib
import math
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest

from lavlink.mavlink.autopilot import PX4
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_DO_SET_MODE
from lavlink.mavlink.items import MissionItem, MissionType, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import TransferConfig, TransferProgress as Progress
from lavlink_sim.flight import FlightModel, FlightSettings
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

HOME = VehicleOptions().home


def square(n: int, spacing_deg: float = 0.004, home_seq0: bool = True) -> list[MissionItem]:
    """n waypoints on a line heading north-east of home, then a loiter; seq 0 home when asked."""
    lat, lon, _ = HOME
    out = [MissionItem.waypoint(0, lat, lon, 0.0)] if home_seq0 else []
    for i in range(1, n + 1):
        out.append(MissionItem.waypoint(len(out), lat + spacing_deg * i, lon + spacing_deg * (i % 2), 120.0))
    return out


@pytest.fixture
def gcs(sitl_vehicle: SitlVehicle) -> Iterator[MissionLink]:
    with MavLink(sitl_vehicle.url, source_system=255, source_component=190) as link:
        assert link.wait_heartbeat(5.0) == (1, 1)
        yield MissionLink(link, 1, 1)


def test_upload_download_round_trip_and_home_at_seq0(sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    plan = square(21)
    progress: list[Progress] = []
    done = gcs.upload(plan, on_progress=progress.append)
    assert done.result is MissionResult.ACCEPTED
    assert [p.done for p in progress] == sorted(p.done for p in progress) and progress[-1].done == 22
    down = gcs.download()
    assert down.result is MissionResult.ACCEPTED and len(down.items) == 22
    assert same_mission(down.items[1:], plan[1:])
    # ArduPilot flavour: seq 0 is the vehicle's home, whatever was uploaded there
    assert down.items[0].lat_e7 == round(HOME[0] * 1e7) and down.items[0].alt_m == pytest.approx(HOME[2])
    assert same_mission(sitl_vehicle.mission(), down.items)


def test_fence_is_kept_apart_from_mission(sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    mission = square(3)
    lat, lon, _ = HOME
    fence = [MissionItem(0, 5004, round(lat * 1e7), round((lon + 0.01) * 1e7), 0.0, param1=150.0, frame=5, mission_type=MissionType.FENCE)]
    assert gcs.upload(mission).result is MissionResult.ACCEPTED
    assert gcs.upload(fence).result is MissionResult.ACCEPTED
    assert len(sitl_vehicle.mission()) == 4 and same_mission(sitl_vehicle.mission(MissionType.FENCE), fence)
    assert same_mission(gcs.download(MissionType.FENCE).items, fence)
    assert gcs.clear(MissionType.FENCE).result is MissionResult.ACCEPTED
    assert sitl_vehicle.mission(MissionType.FENCE) == () and len(gcs.download().items) == 4
    assert gcs.clear().result is MissionResult.ACCEPTED and gcs.download().items == ()


def test_nack_from_vehicle_reaches_the_client(gcs: MissionLink) -> None:
    bad = [MissionItem(0, 16, frame=9)]  # a frame the vehicle refuses
    assert gcs.upload(bad).result is MissionResult.UNSUPPORTED_FRAME


@pytest.mark.sitl(speedup=10.0, capacity=5)
def test_no_space(gcs: MissionLink) -> None:
    assert gcs.upload(square(7)).result is MissionResult.NO_SPACE


def test_set_current_by_command(sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    assert gcs.upload(square(4)).result is MissionResult.ACCEPTED
    assert gcs.set_current(3).result is MissionResult.ACCEPTED and sitl_vehicle.current_seq() == 3
    quick = MissionLink(gcs.link, 1, 1, TransferConfig(timeout_s=0.2, item_timeout_s=0.1, retries=1))
    # denied; the fallback MISSION_SET_CURRENT is ignored too: no MISSION_CURRENT 9 ever comes
    assert quick.set_current(9).result is MissionResult.TIMEOUT and sitl_vehicle.current_seq() == 3


@pytest.mark.sitl(speedup=10.0, set_current_command=False)
def test_set_current_falls_back_when_command_unsupported(sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    assert gcs.upload(square(4)).result is MissionResult.ACCEPTED
    assert gcs.set_current(2).result is MissionResult.ACCEPTED and sitl_vehicle.current_seq() == 2


def test_timeout_when_nobody_listens() -> None:
    with MavLink("udpin:127.0.0.1:0") as silent:
        host, port = silent.local_address
        with MavLink(f"udpout:{host}:{port}") as link:
            cfg = TransferConfig(timeout_s=0.05, item_timeout_s=0.02, retries=2)
            assert MissionLink(link, 1, 1, cfg).upload(square(2)).result is MissionResult.TIMEOUT


# a mission without a landing: PX4 flies it only with MIS_TKO_LAND_REQ 0 (its fixed-wing default, 2, refuses it)
@pytest.mark.sitl(speedup=40.0, autopilot="px4", params=(("MIS_TKO_LAND_REQ", 0),))
def test_vehicle_flies_five_waypoints_and_reports_each_reached_in_order(sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    lat, lon, _ = HOME
    plan = [MissionItem.waypoint(i, lat + 0.003 * math.cos(i), lon + 0.004 * math.sin(i), 100.0 + 5 * i) for i in range(5)]
    plan.append(MissionItem.loiter(5, lat, lon, 100.0, 100.0))
    with gcs.link.subscribe() as sub:
        assert gcs.upload(plan).result is MissionResult.ACCEPTED
        # PX4 waits in AUTO.LOITER until told to fly the mission
        assert gcs.command(MAV_CMD_DO_SET_MODE, PX4.auto.set_mode_params).result is MissionResult.ACCEPTED
        assert sitl_vehicle.wait_for(lambda v: 5 in v.reached(), timeout_s=30.0), sitl_vehicle.reached()
        reached: list[int] = []

        def collect(m) -> bool:
            if m.get_type() == "MISSION_ITEM_REACHED":
                reached.append(m.seq)
            return bool(reached) and reached[-1] == 5

        assert sub.wait(collect, 2.0) is not None  # the messages already queued, and the last one
    assert sitl_vehicle.reached() == [0, 1, 2, 3, 4, 5]
    assert reached == [0, 1, 2, 3, 4, 5]  # as broadcast on the link, in order
    lat_v, lon_v, alt_v = sitl_vehicle.position()
    assert abs(lat_v - lat) < 0.002 and abs(lon_v - lon) < 0.003 and alt_v == pytest.approx(100.0, abs=1.0)


def test_telemetry_streams_home_and_message_interval(sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    link = gcs.link
    mav = link.mav
    with link.subscribe() as sub:
        link.send(mav.MAVLink_command_long_message(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0))
        ack = sub.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 512, 3.0)
        home = sub.wait(lambda m: m.get_type() == "HOME_POSITION", 3.0)
    assert ack is not None and ack.result == 0 and home is not None and home.latitude == round(HOME[0] * 1e7)

    def mean_position_gap_ms(interval_us: float) -> float:
        with link.subscribe() as sub:
            link.send(mav.MAVLink_command_long_message(1, 1, 511, 0, 33, interval_us, 0, 0, 0, 0, 0))
            assert sub.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 511, 3.0) is not None
            stamps = []
            for _ in range(8):
                msg = sub.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 3.0)
                assert msg is not None
                stamps.append(msg.time_boot_ms)
        gaps = [b - a for a, b in zip(stamps[2:], stamps[3:])]
        return sum(gaps) / len(gaps)

    assert mean_position_gap_ms(500_000) == pytest.approx(500, abs=60)  # 2 Hz of simulated time
    assert mean_position_gap_ms(0) == pytest.approx(200, abs=60)  # back to the default 5 Hz


def test_unknown_command_and_garbage_are_answered_or_dropped(sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    mav = gcs.link.mav
    packer, parser = mav.MAVLink(None, srcSystem=255, srcComponent=190), mav.MAVLink(None)
    parser.robust_parsing = True
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
        peer.settimeout(0.2)
        # from one peer: a datagram holding the start of a frame and no more must not swallow the next
        peer.sendto(b"\xfd\x09garbage-that-is-not-mavlink", ("127.0.0.1", sitl_vehicle.port))
        peer.sendto(b"\x00\x01junk", ("127.0.0.1", sitl_vehicle.port))
        peer.sendto(bytes(mav.MAVLink_command_long_message(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0).pack(packer)),
                    ("127.0.0.1", sitl_vehicle.port))
        got, deadline = None, time.monotonic() + 3.0
        while got is None and time.monotonic() < deadline:
            with contextlib.suppress(TimeoutError):
                got = next((m for m in parser.parse_buffer(peer.recv(4096)) or []
                            if m.get_type() == "COMMAND_ACK" and m.command == 31000), None)
    assert got is not None and got.result == 3  # UNSUPPORTED, and the vehicle is still alive
    assert sitl_vehicle.link.bad >= 1
    assert gcs.upload(square(1)).result is MissionResult.ACCEPTED


class Store:
    """A mission storage for the flight model alone: (items, complete)."""

    def __init__(self) -> None:
        self.items: tuple[MissionItem, ...] = ()
        self.complete = True

    def __call__(self) -> tuple[tuple[MissionItem, ...], bool]:
        return self.items, self.complete


def model_for(autopilot: str) -> tuple[FlightModel, Store]:
    o = VehicleOptions(autopilot=autopilot)
    p = o.profile
    store = Store()
    settings = FlightSettings(home=o.home, speed_mps=o.speed_mps, start_alt_m=o.start_alt_m,
                              loiter_radius_m=o.loiter_radius_m, bank_deg=o.bank_deg, climb_mps=o.climb_mps,
                              home_at_seq0=p.home_at_seq0, rtl_at_mission_end=p.rtl_at_mission_end)
    return FlightModel(settings, store), store


def test_flight_model_is_deterministic() -> None:
    def fly() -> list[tuple[float, float, float, int]]:
        model, store = model_for("px4")
        trace = []
        for k in range(3000):
            if k == 100:
                store.items = tuple(square(4, home_seq0=False))
                model.mission_replaced()
            if k == 1500:
                model.set_current(1)
            model.step()
            trace.append((model.east_m, model.north_m, model.up_m, model.current))
        return trace

    assert fly() == fly()


def test_flight_model_turn_rate_is_bounded() -> None:
    model, store = model_for("px4")
    lat, lon, _ = HOME
    store.items = (MissionItem.waypoint(0, lat - 0.01, lon, 100.0),)  # behind the vehicle
    model.mission_replaced()
    headings = []
    for _ in range(400):
        model.step()
        headings.append(model.heading_rad)
    max_turn = max(abs((b - a + math.pi) % (2 * math.pi) - math.pi) for a, b in zip(headings, headings[1:]))
    assert max_turn <= model.turn_rate_rps * 0.05 + 1e-9


def fly_until(model: FlightModel, predicate, steps: int = 20_000) -> bool:
    for _ in range(steps):
        if predicate():
            return True
        model.step()
    return predicate()


def test_ardupilot_flies_its_cached_item_then_reads_a_partial_mission_and_says_so() -> None:
    """In-place writes do not touch the item being flown; the next read takes what is stored."""
    model, store = model_for("ardupilot")
    old = tuple(square(3, spacing_deg=0.002))
    store.items = old
    model.set_current(1)
    # an upload has begun: item 1 rewritten far away, item 2 not yet; the storage is partial
    lat, lon, _ = HOME
    store.items = (old[0], MissionItem.waypoint(1, lat - 0.05, lon, 120.0), old[2])
    store.complete = False
    assert model.active is not None and model.active.seq == 1
    target_before = (model.active.east_m, model.active.north_m)
    assert fly_until(model, lambda: model.current == 2)
    assert target_before != (0.0, 0.0) and model.partial_spans and model.partial_spans[-1][1] == math.inf
    model.set_mode("hold")                                   # held: not flying the partial mission
    assert model.partial_spans[-1][1] == model.time_s


def test_ardupilot_goes_rtl_when_a_truncated_mission_runs_out_px4_holds() -> None:
    for autopilot, mode in (("ardupilot", "rtl"), ("px4", "auto")):
        model, store = model_for(autopilot)
        plan = square(2, spacing_deg=0.002, home_seq0=autopilot == "ardupilot")
        store.items = tuple(plan)
        model.set_current(len(plan) - 1)
        assert fly_until(model, lambda: model.complete)
        assert model.mode == mode


def test_vehicle_runs_as_a_subprocess(tmp_path) -> None:
    log = tmp_path / "sitl.tlog"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim.vehicle", "--listen", "udpin:127.0.0.1:0", "--speedup", "5", "--autopilot", "px4", "--sysid", "7", "--log", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )
    try:
        line = proc.stdout.readline()  # bounded: the child prints it first, or dies (EOF)
        assert line.startswith("listening "), line
        url = line.split()[-1]
        with MavLink(url) as link:
            assert link.wait_heartbeat(10.0) == (7, 1)
            hb = link.heartbeat_of(7, 1)
            assert hb.autopilot == 12 and hb.type == 1
            assert MissionLink(link, 7, 1).upload(square(2, home_seq0=False)).result is MissionResult.ACCEPTED
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0
    assert log.stat().st_size > 0


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_cancel_mid_upload(autopilot: str) -> None:
    """PX4 drops a cancelled upload and keeps the old plan; ArduPilot ignores the cancel (MISSION_ACK
    is "not used") and keeps what it has written in place, marked incomplete, until the same GCS
    uploads again."""
    with SitlVehicle(VehicleOptions(speedup=10.0, autopilot=autopilot)) as vehicle, \
            MavLink(vehicle.url, source_system=255, source_component=190) as link:
        assert link.wait_heartbeat(5.0) == (1, 1)
        gcs = MissionLink(link, 1, 1)
        seq0 = vehicle.options.home_seq0
        old = square(3, home_seq0=seq0)
        assert gcs.upload(old).result is MissionResult.ACCEPTED
        cancel = threading.Event()

        def on_progress(p: Progress) -> None:
            if p.done >= 2:
                cancel.set()

        done = gcs.upload(square(21, spacing_deg=0.001, home_seq0=seq0), on_progress=on_progress, cancel=cancel)
        assert done.result is MissionResult.CANCELLED
        if autopilot == "px4":
            assert vehicle.wait_for(lambda v: not v.server.uploading(), 3.0)
            assert same_mission(vehicle.mission(), old) and vehicle.mission_complete()
        else:
            assert vehicle.server.uploading() and not vehicle.mission_complete()
            assert gcs.download().result is MissionResult.DENIED          # still receiving
            assert gcs.upload(old).result is MissionResult.ACCEPTED        # the same GCS starts over
            assert same_mission(vehicle.mission(), old, home_at_seq0=True) and vehicle.mission_complete()


def test_ardupilot_profile_reports_total_without_home_modes_and_refuses_nan_commands(
        sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    plan = square(4)
    assert gcs.upload(plan).result is MissionResult.ACCEPTED
    with gcs.link.subscribe() as sub:
        current = sub.wait(lambda m: m.get_type() == "MISSION_CURRENT", 5.0)
        assert current is not None and current.total == len(plan) - 1
        assert gcs.command(176, (1, 12)).result is MissionResult.ACCEPTED          # LOITER
        # heartbeats queued before the command still say AUTO: the next ones must say LOITER
        hb = sub.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and m.custom_mode == 12, 5.0)
        assert hb is not None and sitl_vehicle.mode == "hold"
    assert gcs.command(176, (1, 10)).result is MissionResult.ACCEPTED and sitl_vehicle.mode == "auto"
    assert gcs.command(224, (math.nan,)).result is MissionResult.ERROR            # MAV_RESULT_FAILED
    assert gcs.command(176, (1, 99)).result is MissionResult.DENIED               # no such mode


def test_two_ground_stations_share_the_vehicle(sitl_vehicle: SitlVehicle, gcs: MissionLink) -> None:
    """A GCS and a companion (another sysid/compid) on the same vehicle port both get answers."""
    with MavLink(sitl_vehicle.url, source_system=1, source_component=191) as companion:
        peer = companion.wait_heartbeat(5.0)
        assert peer == (1, 1)
        plan = square(5)
        assert gcs.upload(plan).result is MissionResult.ACCEPTED
        down = MissionLink(companion, 1, 1).download()
        assert down.result is MissionResult.ACCEPTED and same_mission(down.items[1:], plan[1:])
        assert gcs.download().result is MissionResult.ACCEPTED
