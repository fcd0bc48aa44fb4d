"""The bridge against a real ArduPlane SITL built from ArduPilot's source (opt-in, never in CI).

Set ``LAVLINK_ARDUPLANE_OUT`` to the folder ``../shared/tools/arduplane-sitl/build.sh`` built into
(and ``LAVLINK_ARDUPLANE_START`` to its ``start-plane.sh`` if it is not beside this repository's
shared tools): the test starts ArduPlane at real time (speedup 1), takes off with a mission of its
own, hands the vehicle to a running bridge, pops a threat up on the route and checks what a mission bridge
must get from the real autopilot: the plan ACCEPTED and flown clear of the threat, the periodic mission
check finding the plan intact (zero restores), and how long threat -> ACCEPTED takes. Without the
variable it is skipped, and says so. Figures go to ``$LAVLINK_ARDUPLANE_OUT/lavlink-check.json``.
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
from lavlink_sim.feed import ThreatFeed

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, TargetConfig, unsigned_config
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.autopilot import ARDUPILOT
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAVLINK_MSG_ID_HOME_POSITION,
)
from lavlink.mavlink.items import MissionItem, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.foundations.polling import wait_until

OUT = os.environ.get("LAVLINK_ARDUPLANE_OUT")
START = os.environ.get("LAVLINK_ARDUPLANE_START",
                       str(Path(__file__).resolve().parents[2] / "shared/tools/arduplane-sitl/start-plane.sh"))
pytestmark = [pytest.mark.e2e, pytest.mark.slow,
              pytest.mark.skipif(not OUT, reason="no real ArduPlane: set LAVLINK_ARDUPLANE_OUT (see the module docstring)")]

GCS_URL, BRIDGE_URL = "tcp:127.0.0.1:5762", "tcp:127.0.0.1:5763"    # ArduPlane's SERIAL1 and SERIAL2
TARGET_EN = (8_000.0, 0.0)          # 8 km east of home
THREAT_EN, THREAT_R = (4_000.0, 0.0), 700.0


def test_the_bridge_flies_a_real_arduplane_round_a_popup_threat() -> None:
    assert OUT is not None
    env = dict(os.environ, OUT=OUT, INSTANCE="0", SPEEDUP="1", WIPE="1")
    plane = subprocess.Popen([START, "--serial0", "tcp:0"], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.STDOUT)
    figures: dict[str, object] = {"vehicle": "ArduPlane V4.7.0-dev SITL (90700977), speedup 1"}
    try:
        gcs_link = wait_until(lambda: _connect(GCS_URL), 60.0, 1.0)
        assert gcs_link is not None, "ArduPlane did not open its SERIAL1 port"
        with gcs_link as gcs, gcs.subscribe() as sub:
            assert gcs.wait_heartbeat(60.0) == (1, 1)
            # home, not the first position: before its GPS and EKF settle ArduPlane reports positions
            # near (0, 0)
            home = wait_until(lambda: _home(gcs, sub), 90.0, 0.0)
            assert home is not None, "no HOME_POSITION within 90 s"
            frame = LocalFrame(*home)
            missions = MissionLink(gcs, 1, 1)
            takeoff = [MissionItem.waypoint(0, home[0], home[1], 0.0),
                       MissionItem(1, MAV_CMD_NAV_TAKEOFF, 0, 0, 120.0, param1=15.0),
                       MissionItem.waypoint(2, *_geo(frame, 1_000.0, 1_000.0), 120.0),
                       MissionItem.loiter(3, *_geo(frame, 0.0, 1_500.0), 120.0, 300.0)]
            assert missions.upload(takeoff).result is MissionResult.ACCEPTED
            armed = wait_until(lambda: missions.command(MAV_CMD_COMPONENT_ARM_DISARM, (1,)).result
                             is MissionResult.ACCEPTED, 90.0, 2.0)
            assert armed, "ArduPlane refused to arm within 90 s"
            assert missions.command(MAV_CMD_DO_SET_MODE, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                          ARDUPILOT.auto.custom_mode)).result is MissionResult.ACCEPTED
            up = wait_until(lambda: (m := sub.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 1.0)) is not None
                          and m.relative_alt > 80_000, 180.0, 0.0)
            assert up, "no climb to 80 m within 180 s"

            base = unsigned_config(BridgeConfig())
            config = replace(base, mission=replace(base.mission, check_interval_s=15.0))
            target = TargetConfig(*_geo(frame, *TARGET_EN), 120.0, 300.0)
            with Bridge(config, BRIDGE_URL, "udpin:127.0.0.1:0", target=target) as bridge:
                host, port = bridge.listen_link.local_address
                assert wait_until(lambda: bridge.snapshot().uploads_accepted >= 1, 60.0), \
                    f"no first plan ACCEPTED: {bridge.world.home} {bridge.world.vehicle} {bridge.world.target}"
                with ThreatFeed(f"udpout:{host}:{port}") as feed:
                    sent = time.monotonic()
                    feed.threat(1, *_geo(frame, *THREAT_EN), THREAT_R)
                    good = wait_until(lambda: (g := bridge.last_good) is not None and g.accepted_s is not None
                                    and g.job.world.threat("lav:250:1") is not None and g, 30.0)
                    assert good, "the threat's plan was not ACCEPTED within 30 s"
                    figures["threat_to_accepted_ms"] = 1000 * (good.accepted_s - sent)
                    figures["items"] = len(good.mission.items)
                    # fly on for two minutes: the route must stay clear and the checks find it intact
                    closest, deadline = math.inf, time.monotonic() + 120.0
                    while time.monotonic() < deadline:
                        m = sub.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 1.0)
                        if m is not None:
                            e, n = frame.to_enu(m.lat / 1e7, m.lon / 1e7)
                            closest = min(closest, math.dist((float(e), float(n)), THREAT_EN))
                    snap = bridge.snapshot()
                    held = missions.download()
                figures.update(closest_to_threat_centre_m=closest, mission_checks=snap.mission_checks,
                               mission_restores=snap.mission_restores, uploads_accepted=snap.uploads_accepted,
                               uploads_failed=snap.uploads_failed, holds=sum(o.held for o in snap.outcomes))
                assert held.result is MissionResult.ACCEPTED
                assert same_mission(held.items, bridge.last_good.mission.items, home_at_seq0=True)
        (Path(OUT) / "lavlink-check.json").write_text(json.dumps(figures, indent=2))
        print(json.dumps(figures, indent=2))
        assert figures["mission_restores"] == 0 and figures["mission_checks"] >= 2
        assert closest > THREAT_R, f"the vehicle came within {closest:.0f} m of the threat's centre"
    finally:
        plane.terminate()
        try:
            plane.wait(10.0)
        except subprocess.TimeoutExpired:
            plane.kill()


def _home(link: MavLink, sub) -> tuple[float, float, float] | None:  # type: ignore[no-untyped-def]
    """Ask for HOME_POSITION once and wait 2 s for it."""
    link.send(link.mav.MAVLink_command_long_message(1, 1, MAV_CMD_REQUEST_MESSAGE, 0,
                                                    MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
    m = sub.wait(lambda m: m.get_type() == "HOME_POSITION", 2.0)
    return None if m is None else (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)


def _connect(url: str) -> MavLink | None:
    try:
        return MavLink(url, source_system=255, source_component=190).start()
    except Exception:                  # not listening yet: ArduPlane opens its ports a moment after exec
        return None


def _geo(frame: LocalFrame, e: float, n: float) -> tuple[float, float]:
    lat, lon = frame.to_geodetic(e, n)
    return float(lat), float(lon)


