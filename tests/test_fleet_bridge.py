"""One bridge, several vehicles, over real UDP on 127.0.0.1 with the SITL vehicle's ardupilot profile.

The crossing: three vehicles on a 3 km circle, each bound for the point opposite its home, their
straight routes meeting in the centre at the same moment. What counts is the separation *flown*,
measured on the GLOBAL_POSITION_INTs the bridge received (its tlog).
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lavlink.bridge.core import PlanState
from lavlink.foundations.polling import wait_until
from lavlink.foundations.ratelog import LOG_EVERY_S
from lavlink.replay.flown import distance_to
from tests.fleet_helpers import crossing, fleet_config, fleet_context

pytestmark = pytest.mark.e2e

THREAT = (350.0, -700.0, 250.0)          # east, north, radius: on vehicle 1's straight route (north to south)
LOITER_M = 300.0


def logged(caplog: pytest.LogCaptureFixture, phrase: str) -> list[logging.LogRecord]:
    """The records logged so far that contain ``phrase``. The world thread logs a refusal just
    after it counts it, so a test that saw the count waits for the line."""
    return [r for r in list(caplog.records) if phrase in r.getMessage()]


def arrived(fleet, targets) -> bool:  # type: ignore[no-untyped-def]
    tracks = fleet.tracks()
    return all(s in tracks and distance_to(tracks[s], targets[s - 1]) < LOITER_M + 60.0 for s in (1, 2, 3))


def test_the_crossing_keeps_300_m_apart_as_flown_and_every_vehicle_arrives_clear_of_the_threat(tmp_path: Path) -> None:
    homes, targets = crossing()
    config = fleet_config(targets, separation_m=300.0)
    with fleet_context(config, homes, tmp_path / "fleet.tlog") as fleet:
        fleet.threat(1, *THREAT)
        assert wait_until(lambda: all((rt := fleet.bridge.vehicle(s)) is not None and rt.last_good is not None
                                      for s in (1, 2, 3)), 15.0), "not every vehicle took a plan"
        assert wait_until(lambda: arrived(fleet, targets), 60.0), "not every vehicle arrived"
        snap = fleet.bridge.snapshot()
    closest = fleet.closest()
    assert closest is not None and closest.distance_m >= 270.0, closest
    tracks = fleet.tracks()
    for s in (1, 2, 3):
        centre = np.array(THREAT[:2])
        assert float(np.min(np.hypot(*(tracks[s].en_m - centre).T))) > THREAT[2], f"vehicle {s} entered the threat"
    # every plan the vehicles took carries its certificate, and the vehicles that gave way kept it
    accepted = [o for o in snap.outcomes if o.on_vehicle and o.uploaded]
    assert {o.job.system for o in accepted} == {1, 2, 3}
    assert all(o.separation for o in accepted)
    assert all(all(s.kept for s in o.separation if s.system < o.job.system) for o in accepted)
    assert snap.errors == 0 and snap.state != PlanState.ERROR


def test_without_separation_the_same_crossing_comes_within_150_m(tmp_path: Path) -> None:
    homes, targets = crossing()
    config = fleet_config(targets, separation_m=0.0)
    with fleet_context(config, homes, tmp_path / "fleet.tlog") as fleet:
        fleet.threat(1, *THREAT)
        assert wait_until(lambda: all((rt := fleet.bridge.vehicle(s)) is not None and rt.last_good is not None
                                      for s in (1, 2, 3)), 15.0)
        fleet.run_until(90.0)                  # past the centre (1.5 km at 25 m/s)
    closest = fleet.closest()
    assert closest is not None and closest.distance_m < 150.0, closest       # an NMAC without deconfliction


def test_three_vehicles_behind_one_shared_link_are_found_from_their_heartbeats(tmp_path: Path) -> None:
    """One UDP link carries the three autopilots (as behind MAVProxy or mavlink-router): each is a
    vehicle of its own, found from its HEARTBEAT, its plan uploaded to it alone."""
    homes, targets = crossing()
    config = fleet_config(targets, shared_link=True)
    with fleet_context(config, homes, tmp_path / "shared.tlog", shared_link=True) as fleet:
        assert wait_until(lambda: all((rt := fleet.bridge.vehicle(s)) is not None and rt.last_good is not None
                                      for s in (1, 2, 3)), 20.0), "not every vehicle took a plan"
        for s, vehicle in zip((1, 2, 3), fleet.vehicles):
            rt = fleet.bridge.vehicle(s)
            assert fleet.bridge.fleet.vehicles[s].link == 0
            assert vehicle.wait_for(lambda v, r=rt: len(v.mission()) == len(r.last_good.mission.items), 5.0)
        # each vehicle holds its own plan, not another's
        ends = [v.mission()[-1] for v in fleet.vehicles]
        assert len({(it.lat_e7, it.lon_e7) for it in ends}) == 3
        fleet.run_until(40.0)
    closest = fleet.closest()
    assert closest is not None and closest.distance_m >= 270.0, closest


def test_a_lost_vehicle_keeps_its_last_plan_and_the_others_fly_on(tmp_path: Path) -> None:
    homes, targets = crossing()
    config = fleet_config(targets)
    with fleet_context(config, homes, tmp_path / "lost.tlog") as fleet:
        assert wait_until(lambda: all((rt := fleet.bridge.vehicle(s)) is not None and rt.last_good is not None
                                      for s in (1, 2, 3)), 15.0)
        lost = fleet.bridge.vehicle(3)
        kept = lost.last_good                                                           # type: ignore[union-attr]
        fleet.vehicles[2].stop()                                                        # its link goes silent
        assert wait_until(lambda: fleet.bridge.fleet.vehicles[3].core.vehicle_lost, 10.0)
        assert fleet.bridge.snapshot().vehicle_lost and fleet.bridge.snapshot(3).vehicle_lost
        assert not fleet.bridge.snapshot(1).vehicle_lost
        # a threat on the others' routes: they replan and take the new plans while vehicle 3 is gone
        before = {s: fleet.bridge.snapshot(s).uploads_accepted for s in (1, 2)}
        fleet.threat(7, 0.0, 0.0, 300.0)
        assert wait_until(lambda: all(fleet.bridge.snapshot(s).uploads_accepted > before[s] for s in (1, 2)), 10.0)
        assert lost.last_good is kept                                                   # type: ignore[union-attr]


def test_the_same_system_id_on_two_links_is_named_and_the_second_is_ignored(tmp_path: Path,
                                                                              caplog: pytest.LogCaptureFixture) -> None:
    homes, targets = crossing(2)
    config = fleet_config(targets[:1], systems=[2])
    config = replace(config, vehicle=(replace(config.vehicle[0], link=0),))        # system 2 on any link
    with fleet_context(config, homes, tmp_path / "dup.tlog", systems=[2, 2]) as fleet:
        phrase = "two autopilots with one system id"
        assert wait_until(lambda: "system id on two links" in fleet.bridge.snapshot().rejected, 10.0)
        assert wait_until(lambda: bool(logged(caplog, phrase)), 10.0)
        line = logged(caplog, phrase)[0].getMessage()
        assert "vehicle 2 is heard on link" in line and "SYSID_THISMAV" in line
        first = fleet.bridge.fleet.vehicles[2].link
        assert wait_until(lambda: (rt := fleet.bridge.vehicle(2)) is not None and rt.last_good is not None, 10.0)
        # the bridge serves the vehicle it heard first, and only that one
        served = fleet.vehicles[first]
        other = fleet.vehicles[1 - first]
        assert served.wait_for(lambda v: len(v.mission()) >= 2, 10.0) and other.mission() == ()
        assert len(fleet.bridge.fleet.vehicles) == 1


def test_a_vehicle_beyond_max_vehicles_is_refused_in_one_line_and_the_rest_is_served(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    homes, targets = crossing()
    config = fleet_config(targets[:1], shared_link=True)          # vehicle 1 declared; 2 and 3 found
    config = replace(config, fleet=replace(config.fleet, max_vehicles=2))
    with fleet_context(config, homes, tmp_path / "max.tlog", shared_link=True) as fleet:
        phrase = "fleet.max_vehicles = 2"
        assert wait_until(lambda: "more vehicles than fleet.max_vehicles" in fleet.bridge.snapshot().rejected, 10.0)
        assert wait_until(lambda: bool(logged(caplog, phrase)), 10.0)
        assert sorted(fleet.bridge.fleet.vehicles) in ([1, 2], [1, 3])
        assert wait_until(lambda: (rt := fleet.bridge.vehicle(1)) is not None and rt.last_good is not None, 10.0)
        # by now many more of its heartbeats have come: one line, then at most one every LOG_EVERY_S
        # saying how many went unlogged (a starved machine can take that long to get here)
        records = logged(caplog, phrase)
        lines = [r.getMessage() for r in records]
        assert "refused" in lines[0] and "more since the last report" not in lines[0], lines
        assert all("more since the last report" in line for line in lines[1:]), lines
        assert len(lines) <= 1 + (time.time() - records[0].created) / LOG_EVERY_S, lines


def test_a_target_beyond_the_planning_area_is_one_clear_line_and_the_other_vehicles_fly(tmp_path: Path) -> None:
    homes, targets = crossing(2)
    config = fleet_config(targets)
    far = replace(config.vehicle[1], target=(48.9, 8.55))                           # 169 km north of its home
    config = replace(config, vehicle=(config.vehicle[0], far), limits=replace(config.limits, area_km=100.0))
    with fleet_context(config, homes, tmp_path / "far.tlog") as fleet:
        assert wait_until(lambda: (rt := fleet.bridge.vehicle(1)) is not None and rt.last_good is not None, 10.0)
        assert wait_until(lambda: any(o.job.system == 2 and "beyond the planning area" in o.note
                                      for o in fleet.bridge.snapshot(2).outcomes), 10.0)
        note = next(o.note for o in fleet.bridge.snapshot(2).outcomes if "beyond" in o.note)
        assert "target (48.900000, 8.550000) is 169 km from home" in note and "limits.area_km = 100" in note
        assert fleet.bridge.vehicle(2).last_good is None and fleet.vehicles[1].mission() == ()   # type: ignore[union-attr]


def test_lavlink_bridge_takes_one_vehicle_link_per_repeated_vehicle_option(tmp_path: Path) -> None:
    """The command line as an operator types it: two --vehicle URLs, a target for both, one bridge."""
    import subprocess
    import sys

    from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

    from tests.fleet_helpers import geo

    homes, targets = crossing(2)
    cfg = tmp_path / "fleet.toml"
    cfg.write_text("[security]\nsign_listen = false\n[fleet]\nseparation_m = 300\n")
    vehicles = [SitlVehicle(VehicleOptions(home=(*geo(*h), 488.0), sysid=s, speed_mps=25.0, speedup=5.0)).start()
                for s, h in zip((1, 2), homes)]
    try:
        lat, lon = geo(*targets[0])
        proc = subprocess.run([sys.executable, "-m", "lavlink.cli", "bridge", "--config", str(cfg),
                               "--vehicle", vehicles[0].url, "--vehicle", vehicles[1].url,
                               "--listen", "udpin:127.0.0.1:0", "--target", f"{lat:.7f},{lon:.7f}",
                               "--duration", "4"], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert all(len(v.mission()) >= 2 for v in vehicles), proc.stderr[-2000:]
        assert "vehicle 2: " in proc.stderr and "2 vehicles" in proc.stderr
    finally:
        for v in vehicles:
            v.stop()
