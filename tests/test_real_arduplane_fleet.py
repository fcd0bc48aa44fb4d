"""Three real ArduPlane SITL instances, one bridge: the crossing on real autopilots (opt-in, never in CI).

Set ``LAVLINK_ARDUPLANE_OUT`` as for ``tests/test_real_arduplane.py``. The test starts instances 1, 2
and 3 of ``start-plane.sh`` at real time with ``-I i --sysid i`` (each its own ports, 5760 + 10 i …,
and its own system id), takes each off with a mission of its own to its start point on a 3 km circle
round the common SITL home, and once all three circle there hands them to one bridge (a link each,
on their SERIAL2) with targets at the opposite points: their straight routes meet in the centre at
the same moment. It measures the separation they fly (their GLOBAL_POSITION_INTs as the bridge
received them), and that every one arrives clear of the threat. Figures go to
``$LAVLINK_ARDUPLANE_OUT/lavlink-fleet-check.json``. Without the variable it is skipped, and says so.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import pytest

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, VehicleConfig, unsigned_config
from lavlink.foundations.geo import LocalFrame
from lavlink.foundations.polling import wait_until
from lavlink.mavlink.autopilot import ARDUPILOT
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
)
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.replay.flown import closest_flown, distance_to, flown_tracks
from tests.test_real_arduplane import OUT, START, _connect

pytestmark = [pytest.mark.e2e, pytest.mark.slow,
              pytest.mark.skipif(not OUT, reason="no real ArduPlane: set LAVLINK_ARDUPLANE_OUT (see the module docstring)")]

INSTANCES = (1, 2, 3)
RADIUS_M = 1500.0
THREAT = (350.0, -700.0, 250.0)


def _at(frame: LocalFrame, e: float, n: float) -> tuple[float, float]:
    lat, lon = frame.to_geodetic(e, n)
    return float(lat), float(lon)


def test_three_real_arduplanes_cross_through_one_centre_keeping_their_separation(tmp_path: Path) -> None:
    assert OUT is not None
    planes = [subprocess.Popen([START, "--serial0", "tcp:0", "-I", str(i), "--sysid", str(i)],
                               env=dict(os.environ, OUT=OUT, INSTANCE=str(i), SPEEDUP="1", WIPE="1"),
                               stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT) for i in INSTANCES]
    figures: dict[str, object] = {"vehicles": "3 x ArduPlane V4.7.0-dev SITL (90700977), speedup 1, -I i --sysid i"}
    links = []
    try:
        angles = [90.0 + 120.0 * k for k in range(3)]
        starts = [(RADIUS_M * math.cos(math.radians(a)), RADIUS_M * math.sin(math.radians(a))) for a in angles]
        frame = None
        for i, (e, n) in zip(INSTANCES, starts):
            gcs = wait_until(lambda i=i: _connect(f"tcp:127.0.0.1:{5762 + 10 * i}"), 60.0, 1.0)
            assert gcs is not None, f"ArduPlane instance {i} did not open its SERIAL1 port"
            links.append(gcs)
            sub = gcs.subscribe()
            assert gcs.wait_heartbeat(60.0, system=i) == (i, 1)
            home = wait_until(lambda g=gcs, s=sub: _home_of(g, s, i), 90.0, 0.0)
            assert home is not None, f"no HOME_POSITION from instance {i}"
            frame = frame or LocalFrame(*home)
            missions = MissionLink(gcs, i, 1)
            takeoff = [MissionItem.waypoint(0, home[0], home[1], 0.0),
                       MissionItem(1, MAV_CMD_NAV_TAKEOFF, 0, 0, 120.0, param1=15.0),
                       MissionItem.loiter(2, *_at(frame, e, n), 120.0, 150.0)]
            assert missions.upload(takeoff).result is MissionResult.ACCEPTED
            assert wait_until(lambda m=missions: m.command(MAV_CMD_COMPONENT_ARM_DISARM, (1,)).result
                              is MissionResult.ACCEPTED, 90.0, 2.0), f"instance {i} refused to arm"
            assert missions.command(MAV_CMD_DO_SET_MODE, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                          ARDUPILOT.auto.custom_mode)).result is MissionResult.ACCEPTED
            sub.close()
        assert frame is not None
        # all three circle their start points before the bridge takes them
        assert wait_until(lambda: all(_near(link, i, frame, p, 450.0) for link, i, p in zip(links, INSTANCES, starts)),
                          240.0, 1.0), "not every plane reached its start point"
        base = unsigned_config(BridgeConfig())
        config = replace(base, vehicle=tuple(VehicleConfig(system=i, link=k + 1, target=_at(frame, -e, -n))
                                             for k, (i, (e, n)) in enumerate(zip(INSTANCES, starts))))
        tlog = tmp_path / "real-fleet.tlog"
        urls = [f"tcp:127.0.0.1:{5763 + 10 * i}" for i in INSTANCES]
        started = time.monotonic()
        with Bridge(config, urls, "udpin:127.0.0.1:0", tlog=tlog) as bridge:
            from lavlink_sim.feed import ThreatFeed

            host, port = bridge.listen_link.local_address
            with ThreatFeed(f"udpout:{host}:{port}") as feed:
                feed.threat(1, *_at(frame, THREAT[0], THREAT[1]), THREAT[2])
                assert wait_until(lambda: all((rt := bridge.vehicle(i)) is not None and rt.last_good is not None
                                              for i in INSTANCES), 60.0), "not every plane took a plan"
                figures["first_plans_s"] = time.monotonic() - started
                targets = {i: (-e, -n) for i, (e, n) in zip(INSTANCES, starts)}
                arrived = wait_until(lambda: all(distance_to(t, targets[s]) < 450.0 for s, t in
                                                 flown_tracks(tlog, frame, set(INSTANCES)).items())
                                     and len(flown_tracks(tlog, frame, set(INSTANCES))) == 3, 420.0, 2.0)
                snap = bridge.snapshot()
        tracks = flown_tracks(tlog, frame, set(INSTANCES))
        closest = closest_flown(tracks)
        clearance = min(float(min(math.dist(p, THREAT[:2]) for p in t.en_m)) - THREAT[2] for t in tracks.values())
        figures.update(arrived=bool(arrived), closest_flown_m=closest.distance_m if closest else None,
                       closest_pair=[closest.a, closest.b] if closest else None, threat_clearance_m=clearance,
                       cycles=snap.cycles, uploads_accepted=snap.uploads_accepted, uploads_failed=snap.uploads_failed,
                       mission_restores=snap.mission_restores, holds=snap.holds)
        (Path(OUT) / "lavlink-fleet-check.json").write_text(json.dumps(figures, indent=2))
        print(json.dumps(figures, indent=2))
        assert arrived, "not every plane arrived at its target"
        assert closest is not None and closest.distance_m >= 270.0, closest
        assert clearance > 0.0
    finally:
        for link in links:
            link.close()
        for plane in planes:
            plane.terminate()
        for plane in planes:
            try:
                plane.wait(10.0)
            except subprocess.TimeoutExpired:
                plane.kill()


def _home_of(link, sub, system: int):  # type: ignore[no-untyped-def]
    """Ask instance ``system`` for HOME_POSITION once and wait 2 s for it."""
    from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_HOME_POSITION

    link.send(link.mav.MAVLink_command_long_message(system, 1, MAV_CMD_REQUEST_MESSAGE, 0,
                                                    MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
    m = sub.wait(lambda m: m.get_type() == "HOME_POSITION" and m.get_srcSystem() == system, 2.0)
    return None if m is None else (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)


def _near(link, system: int, frame: LocalFrame, point: tuple[float, float], within_m: float) -> bool:  # type: ignore[no-untyped-def]
    with link.subscribe() as sub:
        m = sub.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == system, 2.0)
    if m is None or m.relative_alt < 80_000:
        return False
    e, n = frame.to_enu(m.lat / 1e7, m.lon / 1e7)
    return math.dist((float(e), float(n)), point) < within_m
