"""The ``px4`` profile's navigator: what PX4 does with a mission after its mission manager took it.

Read in PX4's source (main, July 2025) and checked against its SITL (``docs/autopilots.md``):

- **The feasibility check** (``src/modules/navigator/MissionFeasibility/FeasibilityChecker.cpp``,
  run by ``MissionBase::check_mission_valid`` whenever the stored mission changes): :func:`refusals`
  implements what a fixed-wing mission can trip — a command the navigator does not fly
  (``checkMissionItemValidity``), a takeoff after a positional item or below home
  (``checkTakeoff``), a landing pattern that starts with the landing or has two land starts
  (``checkLandPatternValidity``), an approach below the touchdown, a touchdown inside the approach
  orbit or a glide slope steeper than ``FW_LND_ANG`` (``checkFixedWindLandApproach``), and what
  ``MIS_TKO_LAND_REQ`` demands of an airborne vehicle (``checkTakeoffLandAvailable``; the
  fixed-wing airframe defaults set 2, ``rc.fw_defaults``). Each refusal is the event PX4 sends
  (:data:`lavlink.mavlink.px4_wire.MISSION_REFUSALS`); PX4 sends no STATUSTEXT for them, because
  the checker's ``_mavlink_log_pub`` is never set (``FeasibilityChecker::setMavlinkLogPub`` has no
  caller), so ``mavlink_log_critical`` only prints on PX4's console.
- **MISSION_CURRENT's state** (``MavlinkMissionManager::update_mission_state``): NO_MISSION
  without a mission or with a refused one; COMPLETE when finished; ACTIVE in AUTO.MISSION; outside
  it PAUSED once an item of this mission was reached, NOT_STARTED while none was and the current
  item is 0, and otherwise *unchanged* — after a refusal, a valid mission whose current item is
  not 0 goes on reporting NO_MISSION until the vehicle enters AUTO.MISSION (seen on PX4 SITL).
- **A refused mission in AUTO.MISSION**: the mode's requirement fails and PX4 holds ("No valid
  mission available, loitering": AUTO.LOITER); AUTO.MISSION is then refused
  (``Commander::handle_command``: TEMPORARILY_REJECTED) until a valid mission arrives.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import pymap3d

from lavlink.mavlink.dialects import lavlink_v20 as d
from lavlink.mavlink.items import MissionItem

#: the parameters the profile models, with the fixed-wing airframe's values (rc.fw_defaults; FW_LND_ANG's default)
DEFAULT_PARAMS: dict[str, int | float] = {"MIS_TKO_LAND_REQ": 2, "FW_LND_ANG": 5.0}
INT_PARAMS = frozenset({"MIS_TKO_LAND_REQ"})

#: commands the navigator flies or executes (``checkMissionItemValidity``)
NAVIGATOR_COMMANDS = frozenset({
    d.MAV_CMD_NAV_WAYPOINT, d.MAV_CMD_NAV_LOITER_UNLIM, d.MAV_CMD_NAV_LOITER_TIME, d.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    d.MAV_CMD_NAV_LAND, d.MAV_CMD_NAV_TAKEOFF, d.MAV_CMD_NAV_LOITER_TO_ALT, d.MAV_CMD_NAV_VTOL_TAKEOFF,
    d.MAV_CMD_NAV_VTOL_LAND, d.MAV_CMD_NAV_DELAY, d.MAV_CMD_CONDITION_GATE, d.MAV_CMD_DO_WINCH, d.MAV_CMD_DO_GRIPPER,
    d.MAV_CMD_DO_JUMP, d.MAV_CMD_DO_CHANGE_SPEED, d.MAV_CMD_DO_SET_HOME, d.MAV_CMD_DO_LAND_START,
    d.MAV_CMD_DO_TRIGGER_CONTROL, d.MAV_CMD_DO_DIGICAM_CONTROL, d.MAV_CMD_COMPONENT_ARM_DISARM,
    d.MAV_CMD_IMAGE_START_CAPTURE, d.MAV_CMD_IMAGE_STOP_CAPTURE, d.MAV_CMD_VIDEO_START_CAPTURE,
    d.MAV_CMD_VIDEO_STOP_CAPTURE, d.MAV_CMD_DO_CONTROL_VIDEO, d.MAV_CMD_DO_MOUNT_CONFIGURE, d.MAV_CMD_DO_MOUNT_CONTROL,
    d.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, d.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, d.MAV_CMD_DO_SET_ACTUATOR,
    d.MAV_CMD_DO_SET_ROI, d.MAV_CMD_NAV_ROI, d.MAV_CMD_DO_SET_ROI_LOCATION, d.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET,
    d.MAV_CMD_DO_SET_ROI_NONE, d.MAV_CMD_DO_SET_CAM_TRIGG_DIST, d.MAV_CMD_OBLIQUE_SURVEY,
    d.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, d.MAV_CMD_SET_CAMERA_MODE, d.MAV_CMD_DO_VTOL_TRANSITION,
})
_VTOL = frozenset({d.MAV_CMD_NAV_VTOL_TAKEOFF, d.MAV_CMD_NAV_VTOL_LAND, d.MAV_CMD_DO_VTOL_TRANSITION})
_RELATIVE = frozenset({d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})


def _positional(it: MissionItem) -> bool:
    return it.frame != d.MAV_FRAME_MISSION and it.command in (
        d.MAV_CMD_NAV_WAYPOINT, d.MAV_CMD_NAV_LOITER_UNLIM, d.MAV_CMD_NAV_LOITER_TIME, d.MAV_CMD_NAV_LAND,
        d.MAV_CMD_NAV_TAKEOFF, d.MAV_CMD_NAV_LOITER_TO_ALT, d.MAV_CMD_NAV_VTOL_TAKEOFF, d.MAV_CMD_NAV_VTOL_LAND)


def _alt_above_home(it: MissionItem, home_alt_m: float) -> float:
    return it.alt_m if it.frame in _RELATIVE else it.alt_m - home_alt_m


def _distance_m(a: MissionItem, b: MissionItem) -> float:
    e, n, _ = pymap3d.geodetic2enu(b.lat_deg, b.lon_deg, 0.0, a.lat_deg, a.lon_deg, 0.0)
    return math.hypot(float(e), float(n))


def refusals(items: Sequence[MissionItem], params: dict[str, int | float], *, home_alt_m: float,
             landed: bool = False) -> list[str]:
    """The events PX4's navigator refuses ``items`` with (none: it flies them), for a fixed-wing."""
    out: list[str] = []
    found_position, has_takeoff, land_start, approach = False, False, -1, -1
    landing_valid = False
    prev: MissionItem | None = None
    for i, it in enumerate(items):
        if it.command not in NAVIGATOR_COMMANDS:
            return ["navigator_mis_unsup_cmd"]              # the other checks are not run
        if i == 0 and it.command == d.MAV_CMD_NAV_LAND and landed:
            return ["navigator_mis_starts_w_landing"]
        if it.command in (d.MAV_CMD_NAV_TAKEOFF, d.MAV_CMD_NAV_VTOL_TAKEOFF):
            if _alt_above_home(it, home_alt_m) <= 0:
                out.append("navigator_mis_takeoff_too_low")
            has_takeoff = True
            if found_position:
                out.append("navigator_mis_takeoff_not_first")
        found_position = found_position or _positional(it)
        if it.command in _VTOL:
            out.append("navigator_mis_vtol_items")
        if it.command == d.MAV_CMD_DO_LAND_START:
            if land_start >= 0:
                out.append("navigator_mis_multiple_land")
            land_start = i
        if it.command in (d.MAV_CMD_NAV_LAND, d.MAV_CMD_NAV_VTOL_LAND):
            if i == 0:
                out.append("navigator_mis_starts_w_landing2")
            else:
                approach = i - 1
        if it.command == d.MAV_CMD_NAV_LAND and prev is not None and _positional(prev):
            out += _approach_refusals(prev, it, params, home_alt_m)
        prev = it
    if land_start >= 0 and land_start > approach:
        out.append("navigator_mis_invalid_land")
    landing_valid = approach >= 0
    req = int(params.get("MIS_TKO_LAND_REQ", 0))
    if req == 1 and not has_takeoff:
        out.append("navigator_mis_takeoff_missing")
    elif req in (2, 5) and not landing_valid and (req == 2 or not landed):
        out.append("navigator_mis_land_missing" if req == 2 else "feasibility_mis_in_air_landing_req")
    elif req == 3 and not (has_takeoff and landing_valid):
        out.append("navigator_mis_takeoff_or_land_missing")
    elif (req == 4 or (req == 5 and landed)) and has_takeoff != landing_valid:
        out.append("navigator_mis_add_land_or_rm_to" if has_takeoff else "navigator_mis_add_to_or_rm_land")
    return list(dict.fromkeys(out))


def _approach_refusals(entry: MissionItem, land: MissionItem, params: dict[str, int | float],
                       home_alt_m: float) -> list[str]:
    height = _alt_above_home(entry, home_alt_m) - _alt_above_home(land, home_alt_m)
    if height <= 0:
        return ["navigator_mis_approach_wp_below_land"]
    dist = _distance_m(entry, land)
    if entry.command == d.MAV_CMD_NAV_LOITER_TO_ALT:
        radius = abs(entry.param2)
        if dist <= radius:
            return ["navigator_mis_land_wp_inside_orbit_radius"]
        dist = math.sqrt(dist * dist - radius * radius)
    elif entry.command != d.MAV_CMD_NAV_WAYPOINT:
        return ["navigator_mis_unsupported_landing_approach_wp"]
    max_slope = math.tan(math.radians(float(params.get("FW_LND_ANG", 5.0)) + 0.1))
    return ["navigator_mis_glide_slope_too_steep"] if height / dist > max_slope else []


@dataclass
class NavigatorState:
    """What MISSION_CURRENT reports of the mission (``update_mission_state``)."""

    valid: bool = False
    reached: int = -1               # the last item of this mission reached (-1: none)
    state: int = d.MISSION_STATE_NO_MISSION

    def update(self, count: int, finished: bool, in_mission_mode: bool, current: int) -> int:
        if count == 0 or not self.valid:
            self.state = d.MISSION_STATE_NO_MISSION
        elif finished:
            self.state = d.MISSION_STATE_COMPLETE
        elif in_mission_mode:
            self.state = d.MISSION_STATE_ACTIVE
        elif self.reached >= 0:
            self.state = d.MISSION_STATE_PAUSED
        elif current < 1:
            self.state = d.MISSION_STATE_NOT_STARTED
        return self.state                                   # otherwise: as it was
