"""The bridge against a real PX4 SITL built from PX4's source (opt-in, never in CI).

Set ``LAVLINK_PX4_OUT`` to the folder ``../shared/tools/px4-sitl/build.sh`` built into (and
``LAVLINK_PX4_START`` to its ``start.sh`` if it is not beside this repository's shared tools).
Without it every test here is skipped, and says so. PX4 runs in real time: run one test at a time
under the shared lock (``flock /work/heavy.lock pytest tests/test_real_px4.py -k transfer_case``).

- ``test_every_transfer_case_answers_as_recorded`` plays every case of :mod:`tests.px4_cases`
  against a freshly started PX4 (instance 3, its API link) and checks it still answers what
  :data:`tests.px4_cases.REAL` recorded — the answers the ``px4`` profile is tested against.
- ``test_the_real_px4s_refusals_are_reported_never_accepted``: without ``[mission.landing]`` nothing
  is uploaded (and the bridge says why); with a landing the navigator refuses, the cycle is
  reported REFUSED with PX4's reason.
- ``test_the_bridge_flies_a_real_px4_round_a_popup_threat`` takes the fixed-wing off with a
  mission of its own on PX4's GCS link (with a landing: its airframe defaults, ``MIS_TKO_LAND_REQ
  2``, are kept), hands it to a running bridge on the API link (``[mission.landing]`` set), pops
  a threat up on the route, and checks what the acceptance asks: the plan in force on the vehicle
  (downloaded, compared item by item), flown (``mission_state`` ACTIVE), the avoiding plan ACCEPTED
  and flown, the target reached without entering the threat, periodic checks over two minutes
  without a restore. Figures go to ``$LAVLINK_PX4_OUT/lavlink-check.json``.

PX4 is started with home at 0 m AMSL: with home at 488 m (start.sh's default) this PX4's TECS
altitude reference climbs from 0 m AMSL after a runway takeoff, and the aircraft dives to the
ground once the takeoff item ends (``tecs_status``: ``altitude_reference`` 150 m against an
altitude of 546 m); with home at 0 m it flies level at the mission altitude.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from lavlink_sim.feed import ThreatFeed

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, TargetConfig, unsigned_config
from lavlink.bridge.core import PlanState
from lavlink.foundations.geo import LocalFrame
from lavlink.foundations.polling import wait_until
from lavlink.mavlink.autopilot import PX4
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_REQUEST_MESSAGE,
    MAVLINK_MSG_ID_HOME_POSITION,
    MISSION_STATE_ACTIVE,
)
from lavlink.mavlink.items import MissionItem, deg_to_e7, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mission.landing import LandingConfig, landing_items
from tests.px4_cases import CASES, REAL, Peer, set_params

OUT = os.environ.get("LAVLINK_PX4_OUT")
START = os.environ.get("LAVLINK_PX4_START",
                       str(Path(__file__).resolve().parents[2] / "shared/tools/px4-sitl/start.sh"))
pytestmark = [pytest.mark.e2e, pytest.mark.slow,
              pytest.mark.skipif(not OUT, reason="no real PX4: set LAVLINK_PX4_OUT (see the module docstring)")]

INSTANCE = 3                        # system id 4; API link: PX4 listens on 14583, sends to 14543
SYSID = INSTANCE + 1
API_URL = f"udpin:127.0.0.1:{14540 + INSTANCE}"
GCS_URL = f"udpin:127.0.0.1:{14650 + INSTANCE}"     # start.sh's PX4_GCS_REMOTE_PORT
VEHICLE = "PX4 main 752ecd3d (2025-07-24) SITL, SIH fixed-wing (airframe 10041), real time"
TARGET_EN = (0.0, 3_500.0)          # 3.5 km north of home
THREAT_EN, THREAT_R = (0.0, 2_200.0), 300.0


class Px4Sitl:
    """One PX4 SITL process (its own session: stopping it stops PX4 and nothing else)."""

    def __init__(self, **env: str) -> None:
        assert OUT is not None
        full = dict(os.environ, OUT=OUT, INSTANCE=str(INSTANCE), **env)
        self.log = Path(OUT) / f"lavlink-px4-{INSTANCE}.log"
        self._out = self.log.open("w")
        self.proc = subprocess.Popen([START], env=full, stdout=self._out, stderr=subprocess.STDOUT,
                                     start_new_session=True)

    def stop(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(10.0)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5.0)
        except ProcessLookupError:
            pass
        self._out.close()


def _link(url: str, source: tuple[int, int] = (255, 190)) -> MavLink:
    link = MavLink(url, source_system=source[0], source_component=source[1], heartbeat=None).start()
    if link.wait_heartbeat(30.0, system=SYSID) is None:
        link.close()
        raise AssertionError(f"no PX4 heartbeat on {url} within 30 s")
    return link


def test_every_transfer_case_answers_as_recorded() -> None:
    differ: dict[str, str] = {}
    for name, case in CASES.items():
        px4 = Px4Sitl()
        try:
            link = _link(API_URL)
            peer = Peer(link, (SYSID, 1), fresh_url=f"udpout:127.0.0.1:{14580 + INSTANCE}")
            time.sleep(2.0)                      # PX4 settles its parameters and streams
            set_params(peer, case.params)
            peer.drain()
            observed = case.play(peer)
            peer.close()
            link.close()
        finally:
            px4.stop()
        if observed != REAL[name]:
            differ[name] = observed
    assert not differ, f"the real PX4 now answers otherwise: {differ}"


def test_the_bridge_flies_a_real_px4_round_a_popup_threat() -> None:
    assert OUT is not None
    figures: dict[str, Any] = {"vehicle": VEHICLE}
    px4 = Px4Sitl(PX4_HOME_ALT="0")
    try:
        with _link(GCS_URL) as gcs, gcs.subscribe() as sub:
            home = wait_until(lambda: _home(gcs, sub), 60.0, 0.0)
            assert home is not None, "no HOME_POSITION within 60 s"
            frame = LocalFrame(*home)
            landing = LandingConfig(*_geo(frame, 0.0, 0.0), heading_deg=0.0)
            missions = MissionLink(gcs, SYSID, 1)
            takeoff = [MissionItem(0, MAV_CMD_NAV_TAKEOFF, *(deg_to_e7(x) for x in _geo(frame, 0.0, 300.0)), 60.0),
                       MissionItem.waypoint(1, *_geo(frame, 0.0, 1_000.0), 100.0),
                       MissionItem.loiter(2, *_geo(frame, 0.0, 1_300.0), 100.0, 150.0)]
            takeoff += landing_items(landing, frame, len(takeoff))
            assert missions.upload(takeoff).result is MissionResult.ACCEPTED
            armed = wait_until(lambda: missions.command(MAV_CMD_COMPONENT_ARM_DISARM, (1,)).result
                               is MissionResult.ACCEPTED, 60.0, 1.0)
            assert armed, "PX4 refused to arm within 60 s"
            assert missions.command(MAV_CMD_DO_SET_MODE, PX4.auto.set_mode_params).result is MissionResult.ACCEPTED
            up = wait_until(lambda: (m := sub.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 1.0)) is not None
                            and m.relative_alt > 50_000, 120.0, 0.0)
            assert up, "no climb to 50 m within 120 s"

            base = unsigned_config(BridgeConfig())
            config = replace(base, ids=replace(base.ids, vehicle_system=SYSID),
                             mission=replace(base.mission, check_interval_s=15.0, altitude_m=100.0, landing=landing))
            target = TargetConfig(*_geo(frame, *TARGET_EN), 100.0, 150.0)
            with Bridge(config, API_URL, "udpin:127.0.0.1:0", target=target) as bridge:
                host, port = bridge.listen_link.local_address
                first = wait_until(lambda: (g := bridge.last_good) is not None and g.state == PlanState.ACTIVE and g,
                                   60.0)
                assert first, f"no first plan ACCEPTED and current: {bridge.snapshot().outcomes}"
                sub.drain()
                flown = sub.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.total == len(first.mission.items)
                                 and m.mission_state == MISSION_STATE_ACTIVE, 5.0)
                assert flown is not None, "PX4 does not fly the bridge's first plan (mission_state not ACTIVE)"
                with ThreatFeed(f"udpout:{host}:{port}") as feed:
                    sent = time.monotonic()
                    feed.threat(1, *_geo(frame, *THREAT_EN), THREAT_R)
                    good = wait_until(lambda: (g := bridge.last_good) is not None and g.state == PlanState.ACTIVE
                                      and g.job.world.threat("lav:250:1") is not None and g, 30.0)
                    assert good, f"the threat's plan was not ACCEPTED within 30 s: {bridge.snapshot().outcomes}"
                    figures["threat_to_accepted_ms"] = 1000 * (good.accepted_s - sent)
                    figures["threat_to_confirmed_ms"] = 1000 * (good.current_s - sent)
                    figures["items"] = len(good.mission.items)
                    sub.drain()
                    flying = sub.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.total == len(good.mission.items)
                                      and m.mission_state == MISSION_STATE_ACTIVE, 5.0)
                    assert flying is not None, "PX4 does not fly the avoiding plan (mission_state not ACTIVE)"
                    closest, to_target, started = math.inf, math.inf, time.monotonic()
                    while time.monotonic() - started < 360.0:
                        m = sub.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 1.0)
                        if m is None:
                            continue
                        e, n = frame.to_enu(m.lat / 1e7, m.lon / 1e7)
                        closest = min(closest, math.dist((float(e), float(n)), THREAT_EN))
                        to_target = math.dist((float(e), float(n)), TARGET_EN)
                        if to_target < 250.0 and time.monotonic() - started > 120.0:
                            break
                    figures["flight_s"] = time.monotonic() - started
                    snap = bridge.snapshot()
                    held = missions.download()
                figures.update(closest_to_threat_centre_m=closest, distance_to_target_m=to_target,
                               mission_checks=snap.mission_checks, mission_restores=snap.mission_restores,
                               uploads_accepted=snap.uploads_accepted, uploads_failed=snap.uploads_failed,
                               cycles=snap.cycles, holds=snap.holds)
                assert held.result is MissionResult.ACCEPTED
                figures["downloaded_equals_plan"] = same_mission(held.items, bridge.last_good.mission.items)
        (Path(OUT) / "lavlink-check.json").write_text(json.dumps(figures, indent=2))
        print(json.dumps(figures, indent=2))
        assert figures["downloaded_equals_plan"], "the vehicle's mission is not the bridge's plan"
        assert figures["mission_restores"] == 0 and figures["mission_checks"] >= 8
        assert closest > THREAT_R, f"the vehicle came within {closest:.0f} m of the threat's centre"
        assert to_target < 250.0, f"the vehicle ended {to_target:.0f} m from the target"
    finally:
        px4.stop()


def test_the_real_px4s_refusals_are_reported_never_accepted() -> None:
    """On the ground, PX4's defaults kept: without ``[mission.landing]`` the bridge uploads nothing
    and says what to change; with a landing PX4 refuses (its ``FW_LND_ANG`` set to 2 degrees, the
    landing's slope 3.2 degrees) the plan is ACCEPTED by the mission manager, refused by the navigator,
    and reported REFUSED with PX4's reason, never ACCEPTED."""
    px4 = Px4Sitl(PX4_HOME_ALT="0")
    try:
        with _link(GCS_URL) as gcs, gcs.subscribe() as sub:
            home = wait_until(lambda: _home(gcs, sub), 60.0, 0.0)
            assert home is not None, "no HOME_POSITION within 60 s"
            frame = LocalFrame(*home)
            base = unsigned_config(BridgeConfig())
            config = replace(base, ids=replace(base.ids, vehicle_system=SYSID))
            target = TargetConfig(*_geo(frame, *TARGET_EN), 100.0, 150.0)
            with Bridge(config, API_URL, "udpin:127.0.0.1:0", target=target) as bridge:
                said = wait_until(lambda: next((o for o in bridge.snapshot().outcomes if o.note.startswith("not uploaded")),
                                               None), 60.0)
                assert said is not None, bridge.snapshot().outcomes
                assert bridge.snapshot().uploads_accepted == 0 and missions_of(gcs).items == ()
            gcs.send(gcs.mav.MAVLink_param_set_message(SYSID, 1, b"FW_LND_ANG", 2.0, 9))   # REAL32
            assert sub.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "FW_LND_ANG"
                            and abs(m.param_value - 2.0) < 1e-6, 5.0) is not None
            landing = LandingConfig(*_geo(frame, 0.0, 0.0), heading_deg=0.0)
            config = replace(config, mission=replace(config.mission, landing=landing))
            with Bridge(config, API_URL, "udpin:127.0.0.1:0", target=target) as bridge:
                refused = wait_until(lambda: next((o for o in bridge.snapshot().outcomes
                                                   if o.upload is MissionResult.REFUSED), None), 60.0)
                assert refused is not None, bridge.snapshot().outcomes
                snap = bridge.snapshot()
        assert "glide slope" in refused.note and refused.state == PlanState.ERROR
        assert snap.uploads_accepted == 0 and snap.uploads_failed >= 1
        print(f"\nPX4 SITL refused: {refused.note}")
    finally:
        px4.stop()


def missions_of(link: MavLink) -> Any:
    """The vehicle's mission, downloaded on ``link``."""
    return MissionLink(link, SYSID, 1).download()


def _home(link: MavLink, sub: Any) -> tuple[float, float, float] | None:
    """Ask for HOME_POSITION once and wait 2 s for it."""
    link.send(link.mav.MAVLink_command_long_message(SYSID, 1, MAV_CMD_REQUEST_MESSAGE, 0,
                                                    MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
    m = sub.wait(lambda m: m.get_type() == "HOME_POSITION", 2.0)
    return None if m is None else (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)


def _geo(frame: LocalFrame, e: float, n: float) -> tuple[float, float]:
    lat, lon = frame.to_geodetic(e, n)
    return float(lat), float(lon)
