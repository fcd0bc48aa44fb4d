"""The bridge against the px4 profile of the SITL vehicle, over real UDP on 127.0.0.1: what the real
PX4 SITL showed. Its fixed-wing navigator refuses a mission without a landing after ACCEPTING it
(MIS_TKO_LAND_REQ 2), says why only in an EVENT, and keeps the current item by MISSION_SET_CURRENT."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest

from lavlink.bridge.core import PlanState
from lavlink.mavlink.autopilot import PX4
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_DO_LAND_START,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_SEVERITY_CRITICAL,
    MISSION_STATE_ACTIVE,
    MISSION_STATE_NOT_STARTED,
)
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mission.landing import LandingConfig
from tests.bridge_helpers import geo, make_config, rig_context, wait_until

pytestmark = pytest.mark.e2e
TARGET = (6_000.0, 0.0)          # 6 km east: the plans stay short


def landing_config(**kw: Any):  # type: ignore[no-untyped-def]
    cfg = make_config()
    landing = LandingConfig(*geo(-300.0, 0.0), heading_deg=90.0)
    return replace(cfg, mission=replace(cfg.mission, landing=landing, **kw))


def listen(rig: Any) -> MavLink:
    host, port = rig.bridge.listen_link.local_address
    link = MavLink(f"udpout:{host}:{port}", source_system=245, source_component=190).start()
    link.send(link.mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))   # the bridge answers a sender it heard
    return link


def texts(sub: Any, seconds: float) -> list[tuple[int, str]]:
    """The STATUSTEXT lines heard within ``seconds`` (then 0.5 s of quiet), chunks joined by id."""
    lines: dict[int, tuple[int, str]] = {}
    deadline = seconds
    while (m := sub.wait(lambda m: m.get_type() == "STATUSTEXT", deadline)) is not None:
        sev, text = lines.get(int(m.id), (int(m.severity), ""))
        lines[int(m.id)] = (sev, text + str(m.text).rstrip("\0"))
        deadline = 0.5
    return list(lines.values())


def test_a_px4_that_requires_a_landing_gets_none_uploaded_without_one_and_is_told_why() -> None:
    with rig_context(make_config(), target_en=TARGET, autopilot="px4", speedup=2.0) as rig:
        op = listen(rig)
        with op.subscribe() as sub:
            assert wait_until(lambda: rig.bridge.world.param("MIS_TKO_LAND_REQ") == 2.0, 10.0)
            assert wait_until(lambda: any(o.note.startswith("not uploaded") for o in rig.bridge.snapshot().outcomes),
                              15.0), rig.bridge.snapshot().outcomes
            status = sub.wait(lambda m: m.get_type() == "LAV_PLAN_STATUS" and m.state == PlanState.ERROR, 5.0)
            said = texts(sub, 1.0)
        op.close()
        snap = rig.bridge.snapshot()
        assert snap.uploads_accepted == 0 and rig.vehicle.mission() == ()      # nothing replaced on the vehicle
        assert status is not None and status.refused == 1
        assert any(sev == MAV_SEVERITY_CRITICAL and "MIS_TKO_LAND_REQ" in t for sev, t in said), said


def test_with_a_landing_configured_px4_takes_the_plan_flies_it_and_the_checks_find_it_intact() -> None:
    cfg = landing_config(check_interval_s=0.5)
    with rig_context(cfg, target_en=TARGET, autopilot="px4", speedup=4.0) as rig:
        assert rig.wait_accepted(1, 15.0), rig.bridge.snapshot().outcomes
        good = rig.bridge.last_good
        assert good is not None and good.state == PlanState.ACTIVE and good.upload is MissionResult.ACCEPTED
        items = good.mission.items
        assert [it.command for it in items[-3:]] == [MAV_CMD_DO_LAND_START, 31, MAV_CMD_NAV_LAND]
        assert rig.holds(items)
        with MavLink(rig.vehicle.url, source_system=246) as gcs, gcs.subscribe() as sub:
            current = sub.wait(lambda m: m.get_type() == "MISSION_CURRENT", 3.0)
            assert current is not None and current.mission_state == MISSION_STATE_NOT_STARTED
            assert MissionLink(gcs, 1, 1).command(MAV_CMD_DO_SET_MODE, PX4.auto.set_mode_params).result \
                is MissionResult.ACCEPTED
            assert sub.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.mission_state == MISSION_STATE_ACTIVE,
                            3.0) is not None
        assert wait_until(lambda: rig.bridge.snapshot().mission_checks >= 4, 15.0)
        snap = rig.bridge.snapshot()
        assert snap.mission_restores == 0 and snap.cycles <= 2, snap.outcomes


def test_a_plan_px4_refuses_after_accepted_is_a_failed_cycle_with_its_reason_and_no_storm() -> None:
    """The landing is fine for the bridge's max_glide_deg (5 degrees) but the vehicle's FW_LND_ANG
    is 2: PX4's navigator refuses it after ACCEPTED, and says so only in an EVENT."""
    with rig_context(landing_config(), target_en=TARGET, autopilot="px4", speedup=2.0,
                     vehicle_params=(("FW_LND_ANG", 2.0),)) as rig:
        op = listen(rig)
        with op.subscribe() as sub:
            assert wait_until(lambda: any(o.upload is MissionResult.REFUSED for o in rig.bridge.snapshot().outcomes),
                              15.0), rig.bridge.snapshot().outcomes
            status = sub.wait(lambda m: m.get_type() == "LAV_PLAN_STATUS" and m.state == PlanState.ERROR, 5.0)
            said = texts(sub, 1.0)
            cycles = rig.bridge.snapshot().cycles
            assert not wait_until(lambda: rig.bridge.snapshot().cycles > cycles, 4.0)   # no retry storm
        op.close()
        snap = rig.bridge.snapshot()
        refused = next(o for o in snap.outcomes if o.upload is MissionResult.REFUSED)
        assert refused.state == PlanState.ERROR and refused.on_vehicle and "glide slope" in refused.note
        assert snap.uploads_accepted == 0 and snap.uploads_failed == 1 and snap.mission_restores == 0
        assert status is not None and status.refused == 1
        line = next(t for sev, t in said if "REFUSED" in t)
        assert "ACCEPTED" not in line and "glide slope" in line, said
        assert any(sev == MAV_SEVERITY_CRITICAL for sev, t in said if "REFUSED" in t)


def test_a_threat_on_the_route_is_replanned_once_and_set_current_needs_no_command() -> None:
    """PX4 answers DO_SET_MISSION_CURRENT with UNSUPPORTED: the bridge flags the item to continue
    from in the upload (and would use MISSION_SET_CURRENT), and never holds-and-retries."""
    with rig_context(landing_config(), target_en=TARGET, autopilot="px4", speedup=4.0) as rig:
        assert rig.wait_accepted(1, 15.0)
        rig.threat(1, 3_000.0, 0.0, 700.0)
        assert rig.wait_accepted(2, 15.0), rig.bridge.snapshot().outcomes
        cycles = rig.bridge.snapshot().cycles
        assert not wait_until(lambda: rig.bridge.snapshot().cycles > cycles, 3.0)
        snap = rig.bridge.snapshot()
        assert all(o.state == PlanState.ACTIVE for o in snap.outcomes if o.uploaded), snap.outcomes
        assert snap.holds == 0 and not any("could not be set" in o.note for o in snap.outcomes)
        assert rig.holds(rig.bridge.last_good.mission.items)
