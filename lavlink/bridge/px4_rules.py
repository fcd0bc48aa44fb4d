"""What a PX4 vehicle demands of the bridge's missions, decided from its parameters.

A PX4 fixed-wing's navigator refuses to fly a mission without a landing when ``MIS_TKO_LAND_REQ``
says so (``FeasibilityChecker::checkTakeoffLandAvailable``), after its mission manager ACCEPTED
the upload; the fixed-wing airframe defaults set 2 (``rc.fw_defaults``). The bridge's missions end
in a LOITER_UNLIM at the target and have no landing. What the bridge does about it (the choice,
and why, is in ``docs/autopilots.md``):

- it reads the parameter at start (PARAM_REQUEST_READ, once a second until PX4 answers:
  :func:`param_requests`) and says what it found (:func:`requirement_notice`);
- with ``[mission.landing]`` configured it appends that landing to every mission
  (:func:`mission_for_vehicle`) — unless the vehicle says "both a takeoff and a landing, or
  neither" (4), where a landing without a takeoff is refused;
- a mission the parameter says PX4 will refuse is not uploaded at all (:func:`refusal_before_upload`):
  the vehicle keeps flying what it flies, and the cycle fails with the reason and what to change;
- any other refusal is heard after the upload (:mod:`lavlink.mavlink.flight_check`).

``MIS_TKO_LAND_REQ`` (``src/modules/navigator/mission_params.c``): 0 no requirement, 1 a takeoff,
2 a landing, 3 both, 4 both or neither, 5 as 4 on the ground and a landing in the air.
"""

from __future__ import annotations

import logging
from typing import Any

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.world import World
from lavlink.mavlink.autopilot import Autopilot
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_NAV_LAND, MAV_SEVERITY_CRITICAL, MAV_SEVERITY_INFO
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.statustext import statustext_chunks
from lavlink.mission.landing import with_landing
from lavlink.mission.route import Mission

log = logging.getLogger(__name__)

TAKEOFF_LAND_REQ = "MIS_TKO_LAND_REQ"
NOT_UPLOADED = "not uploaded:"       # how a cycle's note starts when the vehicle would refuse the plan
#: the parameters the bridge reads from a PX4 (and the only PARAM_VALUEs it takes in)
WATCHED_PARAMS = (TAKEOFF_LAND_REQ,)
_LANDING_REQUIRED = (2, 5)           # an airborne vehicle's mission needs a landing
_TAKEOFF_REQUIRED = (1, 3)           # ... needs a takeoff item: no airborne handover can have one
_NEITHER_OR_BOTH = 4


def _requirement(world: World) -> int | None:
    value = world.param(TAKEOFF_LAND_REQ)
    return None if value is None else int(value)


def param_requests(world: World, autopilot: Autopilot | None, config: BridgeConfig, mav: Any) -> list[Any]:
    """PARAM_REQUEST_READs for the watched parameters a PX4 has not answered yet."""
    if autopilot is None or not autopilot.checks_after_accept:
        return []
    ids = config.ids
    return [mav.MAVLink_param_request_read_message(ids.vehicle_system, ids.vehicle_component, name.encode(), -1)
            for name in WATCHED_PARAMS if world.param(name) is None]


def mission_for_vehicle(mission: Mission, world: World, config: BridgeConfig,
                        autopilot: Autopilot | None) -> Mission:
    """``mission`` with the configured landing appended, when this vehicle wants one."""
    landing = config.mission.landing
    if (landing is None or autopilot is None or not autopilot.checks_after_accept or world.home is None
            or _requirement(world) == _NEITHER_OR_BOTH):
        return mission
    return with_landing(mission, landing, world.home)


def refusal_before_upload(mission: Mission, world: World, autopilot: Autopilot | None) -> str | None:
    """Why PX4 would refuse ``mission`` (so that it is not uploaded), or None."""
    req = _requirement(world)
    if autopilot is None or not autopilot.checks_after_accept or req is None:
        return None
    has_landing = any(it.command == MAV_CMD_NAV_LAND for it in mission.items)
    if req in _LANDING_REQUIRED and not has_landing:
        return (f"{NOT_UPLOADED} this PX4 flies only missions with a landing ({TAKEOFF_LAND_REQ} = {req}) and "
                "[mission.landing] is not set; set it, or set the vehicle's MIS_TKO_LAND_REQ to 0")
    if req in _TAKEOFF_REQUIRED:
        return (f"{NOT_UPLOADED} this PX4 flies only missions with a takeoff ({TAKEOFF_LAND_REQ} = {req}), which "
                "an airborne vehicle's mission cannot have; set the vehicle's MIS_TKO_LAND_REQ to 0 or 2")
    return None


def requirement_notice(world: World, config: BridgeConfig, mav: Any, text_id: int) -> list[Any]:
    """The STATUSTEXT that tells the operator what the vehicle's ``MIS_TKO_LAND_REQ`` demands
    (logged too): CRITICAL when no plan will be uploaded; nothing before the value is known."""
    said = _requirement_text(world, config)
    if said is None:
        return []
    warn, text = said
    log.log(logging.WARNING if warn else logging.INFO, "%s", text)
    return statustext_chunks(mav, MAV_SEVERITY_CRITICAL if warn else MAV_SEVERITY_INFO, f"lavlink: {text}",
                             text_id % 65535 + 1)


def refused(outcome: Any) -> bool:
    """Whether a cycle outcome is a plan the vehicle refuses (stored, not flown) or one the bridge
    did not upload because the vehicle would refuse it."""
    return outcome.upload is MissionResult.REFUSED or outcome.note.startswith(NOT_UPLOADED)


def refusal_note(done: Any) -> str:
    """A REFUSED cycle's report, with PX4's reason (:class:`lavlink.bridge.cycle.CycleDone`)."""
    reason = done.refusal or "its navigator gave no reason (MISSION_CURRENT.mission_state NO_MISSION)"
    return f"upload REFUSED: the vehicle stored the plan but will not fly it: {reason}"


def _requirement_text(world: World, config: BridgeConfig) -> tuple[bool, str] | None:
    """(a warning?, what to say) once the vehicle's ``MIS_TKO_LAND_REQ`` is known; None before."""
    req = _requirement(world)
    if req is None:
        return None
    landing = config.mission.landing
    if req in _LANDING_REQUIRED:
        if landing is None:
            return True, (f"PX4 {TAKEOFF_LAND_REQ} = {req}: it flies only missions with a landing; [mission.landing] "
                          "is not set, so no plan will be uploaded: set it, or MIS_TKO_LAND_REQ 0 on the vehicle")
        return False, (f"PX4 {TAKEOFF_LAND_REQ} = {req}: every mission ends with the landing of [mission.landing] "
                       f"({landing.lat:.6f}, {landing.lon:.6f})")
    if req in _TAKEOFF_REQUIRED:
        return True, (f"PX4 {TAKEOFF_LAND_REQ} = {req}: it flies only missions with a takeoff; no plan will be "
                      "uploaded: set MIS_TKO_LAND_REQ 0 or 2 on the vehicle")
    if req == _NEITHER_OR_BOTH and landing is not None:
        return False, (f"PX4 {TAKEOFF_LAND_REQ} = {req}: a landing without a takeoff would be refused, so "
                       "[mission.landing] is not appended")
    return False, f"PX4 {TAKEOFF_LAND_REQ} = {req}: missions are uploaded as planned" + (
        ", each ending with the landing of [mission.landing]" if landing is not None else "")
