"""Field safety in the bridge: the threat picture survives a crash; a plan ACCEPTED but not made current
is never replaced by an older one; one safety predicate (margin and prediction) for every upload
path; a bounded planning area; a vehicle inside a threat; a prompt, consistent shutdown."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lavlink.bridge.bridge import PlanState
from lavlink.bridge.config import BridgeConfig, unsigned_config
from lavlink.bridge.core import BridgeCore
from lavlink.bridge.guard import clears_newer_world
from lavlink.bridge.ingest import Rejected
from lavlink.bridge.persist import WorldFile
from lavlink.bridge.problem import build_problem, route_clear, way_out
from lavlink.bridge.world import HomeSet, TargetSet, ThreatTrack, ThreatUpsert, VehicleFix, VehicleState, World, apply, Target
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mission.route import mission_from_route
from lavlink_sim.lossy import LossConfig, LossyProxy
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import FRAME, HOME, avoids, geo, make_config, rig_context, threat, wait_until

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

MISSION_ITEM_INT, COMMAND_LONG, MISSION_SET_CURRENT = 73, 76, 41


def world_at(vehicle_en: tuple[float, float], target_en: tuple[float, float], *threats: ThreatTrack) -> World:
    w = apply(World(), HomeSet(FRAME))
    lat, lon = geo(*vehicle_en)
    w = apply(w, VehicleFix(VehicleState(lat, lon, 120.0, 0.0, 30.0, 0.0)))
    w = apply(w, TargetSet(Target(*geo(*target_en), 120.0, 300.0)))
    for t in threats:
        w = apply(w, ThreatUpsert(t))
    return w


def track(key: str, e: float, n: float, r: float, vn: float = 0.0, ve: float = 0.0, stamp_s: float = 0.0
          ) -> ThreatTrack:
    lat, lon = geo(e, n)
    return ThreatTrack(key, "lav", lat, lon, r, vel_north_mps=vn, vel_east_mps=ve, stamp_s=stamp_s)


# --- the threat picture survives a crash -----------------------------------------------------------

def bridge_process(config_path: Path, vehicle_url: str, listen_port: int) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "lavlink.cli", "bridge", "--config", str(config_path),
                             "--vehicle", vehicle_url, "--listen", f"udpin:127.0.0.1:{listen_port}",
                             "--target", ",".join(f"{v:.7f}" for v in geo(30_000.0, 0.0))],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def write_config(tmp_path: Path) -> Path:
    path = tmp_path / "bridge.toml"
    path.write_text(f"""[security]
sign_listen = false
state_dir = "{tmp_path}"
[planner]
n = 10
evaluations = 1500
[fence]
enabled = false
""")
    return path


def test_a_crash_forgets_no_threat(tmp_path: Path) -> None:
    """kill -9 after a threat was accepted; the restarted bridge, told nothing again, plans round it."""
    from lavlink_sim.feed import ThreatFeed

    config = write_config(tmp_path)
    centre, radius = (15_000.0, 0.0), 4_000.0
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=2.0)) as vehicle, \
            MavLink(vehicle.url, source_system=255, source_component=190) as gcs_link:
        gcs = MissionLink(gcs_link, 1, 1)
        port = free_udp_port()
        proc = bridge_process(config, vehicle.url, port)
        try:
            with ThreatFeed(f"udpout:127.0.0.1:{port}") as feed:
                assert feed.link.wait_heartbeat(20.0, autopilot=False), "the bridge did not come up"
                feed.threat(1, *geo(*centre), radius)
                assert vehicle.wait_for(lambda v: len(v.mission()) > 2, 20.0), "no plan round the threat"
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
        assert (tmp_path / "world.json").exists()
        # whatever the first run uploaded goes (once ArduPilot gave up a transfer the kill cut short)
        assert vehicle.wait_for(lambda v: not v.server.uploading(), 10.0)
        assert gcs.clear().result is MissionResult.ACCEPTED
        proc = bridge_process(config, vehicle.url, port)
        try:
            assert vehicle.wait_for(lambda v: len(v.mission()) >= 2, 20.0), "the restarted bridge planned nothing"
            route = np.array([FRAME.point_en(it.lat_deg, it.lon_deg) for it in vehicle.mission()[1:]])
            lat, lon, _ = vehicle.position()
            route = np.vstack([FRAME.point_en(lat, lon), route])
            assert avoids(route, centre, radius), "the restarted bridge ignored a threat it had been told about"
        finally:
            proc.terminate()
            proc.wait(10)


def test_the_world_file_restores_threats_ages_and_forgets_stale_adsb(tmp_path: Path) -> None:
    f = WorldFile(tmp_path / "world.json")
    w = world_at((0.0, 0.0), (10_000.0, 0.0), track("lav:250:1", 5000.0, 0.0, 800.0, vn=10.0),
                 ThreatTrack("adsb:ABCDEF", "adsb", *geo(1000.0, 1000.0), 1500.0, stamp_s=95.0),
                 ThreatTrack("fence:1:0", "fence", *geo(2000.0, 0.0), 300.0))
    w = apply(w, ThreatUpsert(replace(w.threat("lav:250:1"), stamp_s=90.0)))   # observed 10 s ago
    f.save(w, {1: w.target}, now_s=100.0, wall_s=1_000_000.0)
    back = f.load(now_s=5.0, wall_s=1_000_002.0, adsb_stale_s=10.0, max_count=64)
    assert back is not None and back.targets == {1: w.target}
    assert [t.key for t in back.threats] == ["adsb:ABCDEF", "lav:250:1"]            # the fence is re-read
    assert back.threats[1].stamp_s == pytest.approx(5.0 - 12.0)                       # 12 s old now
    later = f.load(now_s=5.0, wall_s=1_000_020.0, adsb_stale_s=10.0, max_count=64)
    assert later is not None and [t.key for t in later.threats] == ["lav:250:1"] and later.forgotten == 1
    (tmp_path / "world.json").write_text("{not json")
    assert f.load(0.0, 0.0, 10.0, 64) is None                                         # logged, never fatal


# --- ACCEPTED but not current ----------------------------------------------------------------------------

def test_accepted_but_not_current_is_named_and_never_replaced_by_an_older_plan() -> None:
    """Every set-current is lost on the way to the vehicle: the new plan is on the vehicle, the bridge
    says so (and holds it), and the next mission check does not restore the older plan over it."""
    drop_set_current = DropSetCurrent()
    cfg = make_config(n=8)
    cfg = replace(cfg, fence=replace(cfg.fence, enabled=False),
                  mission=replace(cfg.mission, check_interval_s=1.0, upload_retries=0, timeout_s=0.5))
    proxies: list[LossyProxy] = []

    def via(vehicle: SitlVehicle) -> str:
        proxies.append(LossyProxy(("127.0.0.1", vehicle.port), LossConfig(), rules=[drop_set_current]).start())
        return proxies[-1].url

    try:
        with rig_context(cfg, speedup=4.0, vehicle_url=via) as rig:
            assert rig.wait_accepted(1, 10.0)
            older = rig.bridge.last_good
            drop_set_current.armed = True
            rig.threat(1, 12_000.0, 0.0, 2500.0)
            assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g is not older, 20.0)
            newer = rig.bridge.last_good
            assert newer.on_vehicle and newer.state == PlanState.HOLDING and "could not be set" in newer.note
            assert rig.holds(newer.mission.items) and rig.vehicle.mode == "hold"
            checks = rig.bridge.snapshot().mission_checks
            drop_set_current.armed = False
            assert wait_until(lambda: rig.bridge.snapshot().mission_checks >= checks + 2, 10.0)
            assert rig.bridge.snapshot().mission_restores == 0
            assert rig.holds(rig.bridge.last_good.mission.items)
            assert not rig.holds(older.mission.items)
    finally:
        for p in proxies:
            p.stop()


class DropSetCurrent:
    """A proxy rule: while armed, drop every DO_SET_MISSION_CURRENT and MISSION_SET_CURRENT on the
    way to the vehicle (other commands pass)."""

    def __init__(self) -> None:
        self.armed = False

    def __call__(self, direction: int, data: bytes, now: float) -> bool:
        from lavlink_sim.lossy import UP, message_ids

        if not self.armed or direction != UP:
            return False
        ids = message_ids(data)
        # COMMAND_LONG's payload (after the 10-byte header): 7 float params, then the uint16 command
        return MISSION_SET_CURRENT in ids or (COMMAND_LONG in ids and len(data) > 39
                                              and data[38] | data[39] << 8 == 224)


class StallItems:
    """A proxy rule: once armed and ``n`` items have passed, drop every further MISSION_ITEM_INT on
    the way to the vehicle (an upload that stalls half-way; commands still pass)."""

    def __init__(self, n: int) -> None:
        self.n, self.armed, self.passed = n, False, 0

    def __call__(self, direction: int, data: bytes, now: float) -> bool:
        from lavlink_sim.lossy import UP, message_ids

        if not self.armed or direction != UP or MISSION_ITEM_INT not in message_ids(data):
            return False
        self.passed += 1
        return self.passed > self.n


# --- one safety predicate ------------------------------------------------------------------------------

def test_the_overdue_upload_path_uses_the_planners_margin_and_prediction() -> None:
    """Under a stream of changes a finished plan is uploaded if it clears the newer world, judged
    as the planner does: ``margin_m`` larger, moving threats where the vehicle will meet them."""
    config = BridgeConfig()
    old = world_at((0.0, 0.0), (30_000.0, 0.0))
    problem = build_problem(old, config, 0.0)
    assert not isinstance(problem, str)
    mission = mission_from_route(FRAME, np.array([[30_000.0, 0.0]]), altitude_m=120.0, loiter_radius_m=300.0)
    # 100 m off the straight route: outside the reported 1000 m disc, inside it plus the 250 m margin
    grazing = world_at((0.0, 0.0), (30_000.0, 0.0), track("lav:1:1", 15_000.0, 1_100.0, 1_000.0))
    assert not clears_newer_world(mission, problem, grazing, config, 0.0)
    # far off the route now, but flying onto it: predicted to be on the route when the vehicle passes
    # (reaching 15 km at 30 m/s takes 500 s: 9 km south at 18 m/s)
    moving = world_at((0.0, 0.0), (30_000.0, 0.0), track("lav:1:2", 15_000.0, 9_000.0, 500.0, vn=-18.0, stamp_s=0.0))
    assert not clears_newer_world(mission, problem, moving, config, 0.0)
    # the same threat standing still where it is now is far from the route: the plan still clears
    parked = world_at((0.0, 0.0), (30_000.0, 0.0), track("lav:1:4", 15_000.0, 9_000.0, 500.0, stamp_s=0.0))
    assert clears_newer_world(mission, problem, parked, config, 0.0)
    clear = world_at((0.0, 0.0), (30_000.0, 0.0), track("lav:1:3", 15_000.0, 3_000.0, 1_000.0))
    assert clears_newer_world(mission, problem, clear, config, 0.0)


def test_route_clear_is_the_planners_view() -> None:
    config = unsigned_config(BridgeConfig())
    w = world_at((0.0, 0.0), (30_000.0, 0.0), track("lav:1:1", 15_000.0, 1_100.0, 1_000.0))
    problem = build_problem(w, config, 0.0)
    assert not isinstance(problem, str)
    straight = np.array([[0.0, 0.0], [30_000.0, 0.0]])
    assert not route_clear(problem, straight)
    assert route_clear(problem, straight + [0.0, -400.0])


# --- the planning area ----------------------------------------------------------------------------------

def test_positions_beyond_the_planning_area_are_refused_and_the_frame_cannot_alias() -> None:
    assert all(math.isnan(v) for v in LocalFrame(0.0, 0.0).to_enu(0.0, 180.0))   # the antipode, once (0, 0)
    config = unsigned_config(BridgeConfig())
    core = BridgeCore(config)
    core.on_message(__import__("tests.bridge_helpers", fromlist=["home_position"]).home_position(), 0.0)
    far = geo(0.0, 600_000.0)                                    # 600 km north of home
    out = core.on_message(threat(1, *far, 1000.0), 0.0)
    assert isinstance(out, Rejected) and out.reason == "beyond the planning area"
    assert core.ingestor.rejected["beyond the planning area"] == 1 and core.world.threats == ()
    w = world_at((0.0, 0.0), (0.0, 0.0))
    w = apply(w, TargetSet(Target(-HOME[0], HOME[1] - 180.0, 120.0, 300.0)))    # the antipode of home
    assert build_problem(w, config, 0.0).startswith("the target (") and "beyond the planning area (limits.area_km = 500)" in build_problem(w, config, 0.0)


def test_a_world_that_cannot_be_planned_is_planned_once_not_at_every_vehicle_fix() -> None:
    """Seen against the real ArduPlane: a target beyond the planning area started a cycle (and a
    STATUSTEXT) at every GLOBAL_POSITION_INT. Only a change of the world may plan again."""
    from lavlink.bridge.core import CycleOutcome
    from lavlink.mavlink.dialects.lavlink_v20 import MAV_AUTOPILOT_ARDUPILOTMEGA
    from lavlink.bridge.world import HeartbeatSeen

    core = BridgeCore(unsigned_config(BridgeConfig()))
    core.world = apply(world_at((0.0, 0.0), (0.0, 0.0)), HeartbeatSeen(0.0, MAV_AUTOPILOT_ARDUPILOTMEGA, 10))
    core.world = apply(core.world, TargetSet(Target(-HOME[0], HOME[1] - 180.0, 120.0, 300.0)))   # unplannable
    jobs = []
    for k in range(20):                             # 4 s of 5 Hz fixes along the route
        lat, lon = geo(0.0, 30.0 * k)
        core.world = apply(core.world, VehicleFix(VehicleState(lat, lon, 120.0, 30.0, 0.0, 0.2 * k)))
        if (job := core.poll(0.2 * k + 1.0)) is not None:
            jobs.append(job)
            problem = build_problem(job.world, core.config, 0.2 * k)
            assert isinstance(problem, str)
            core.on_outcome(CycleOutcome(job=job, state=PlanState.IDLE, note=problem))
    assert [j.reasons for j in jobs] == [("initial",)]
    core.world = apply(core.world, TargetSet(Target(*geo(20_000.0, 0.0), 120.0, 300.0)))          # now it can
    job = core.poll(10.0) or core.poll(10.1)                   # after the debounce
    assert job is not None and "target moved" in job.reasons


# --- a vehicle inside a threat ------------------------------------------------------------------------

def test_the_way_out_is_radial_and_leaves_every_disc() -> None:
    centres, radii = np.array([[0.0, 0.0], [1500.0, 0.0]]), np.array([1000.0, 800.0])
    out = way_out(np.array([-300.0, 100.0]), centres, radii)
    assert out is not None and np.all(np.hypot(*(centres - out).T) >= radii)
    assert abs(math.atan2(out[1], out[0]) - math.atan2(100.0, -300.0)) < 1e-9     # straight away from the centre
    assert 1000.0 < np.hypot(*out) < 1003.0                                         # just outside the edge
    both = way_out(np.array([800.0, 100.0]), centres, radii)                        # in two overlapping discs
    assert both is not None and np.all(np.hypot(*(centres - both).T) >= radii)
    assert np.hypot(*(both - [800.0, 100.0])) < 1000.0                              # not the long way round
    # a target behind the threat: a way out to the side, barely longer, beats the one straight back
    side = way_out(np.array([-300.0, 0.0]), centres[:1], radii[:1], target=np.array([20_000.0, 0.0]))
    assert side is not None and np.hypot(*side) >= 1000.0 and abs(side[1]) > 500.0


def test_a_vehicle_inside_a_threat_is_led_straight_out_and_onwards() -> None:
    with rig_context(speedup=5.0) as rig:
        assert rig.wait_accepted(1)
        text = rig.feed.link.subscribe()
        here = rig.vehicle_en()
        rig.threat(1, float(here[0]) + 300.0, float(here[1]), 2000.0)              # right over the vehicle
        assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.job.world.threat("lav:250:1")
                          is not None, 10.0), "no plan out of the threat"
        good = rig.bridge.last_good
        assert good.problem.escaping and good.result.feasible and "inside a threat" in good.note
        first = good.mission.route_en_m[0]
        centre = here + [300.0, 0.0]
        assert np.hypot(*(first - centre)) >= 2000.0 + rig.bridge.config.planner.margin_m
        assert rig.bridge.snapshot().infeasible == 0
        texts = text.drain()
        assert not [m for m in texts if m.get_type() == "STATUSTEXT" and "INFEASIBLE" in str(m.text)]
        text.close()


# --- shutdown ------------------------------------------------------------------------------------------

def test_sigterm_mid_upload_stops_within_2_s_and_leaves_the_vehicle_held(tmp_path: Path) -> None:
    """An upload stalls half-way (its items stop arriving); SIGTERM then. The bridge cancels the
    transfer, sets the vehicle (whose storage is half written) to LOITER and exits within 2 s."""
    from lavlink_sim.feed import ThreatFeed

    config = write_config(tmp_path)
    stall = StallItems(2)
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=1.0)) as vehicle, \
            LossyProxy(("127.0.0.1", vehicle.port), LossConfig(), rules=[stall]) as proxy:
        port = free_udp_port()
        proc = bridge_process(config, proxy.url, port)
        try:
            with ThreatFeed(f"udpout:127.0.0.1:{port}") as feed:
                assert feed.link.wait_heartbeat(20.0, autopilot=False), "the bridge did not come up"
                assert vehicle.wait_for(lambda v: len(v.mission()) >= 2, 20.0)
                stall.armed = True
                feed.threat(1, *geo(12_000.0, 0.0), 2500.0)
                assert vehicle.wait_for(lambda v: v.server.uploading() and not v.mission_complete(), 10.0)
                assert wait_until(lambda: stall.passed > 2, 5.0)
                started = time.monotonic()
                proc.send_signal(signal.SIGTERM)
                assert proc.wait(5.0) == 0
                took = time.monotonic() - started
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(5)
        # within 2 s on a quiet machine (0.7 to 1.1 s measured); two CPU hogs took 2.1 s, and a
        # machine at load 5 to 7 on 2 cores 3.4 s: slack there, still below the transfer's own
        # timeouts (5 retries of 1.5 s) that an exit must not wait out
        assert took < (2.0 if os.getloadavg()[0] < 2 * (os.cpu_count() or 1) else 5.0), took
        assert vehicle.wait_for(lambda v: v.mode == "hold", 2.0)      # not flying the half-written mission
