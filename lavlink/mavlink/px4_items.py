"""Which mission items PX4's mission manager takes, and what it hands back on download.

Read in ``src/modules/mavlink/mavlink_mission.cpp`` (PX4 main, July 2025):

- ``MavlinkMissionManager::parse_mavlink_mission_item`` takes an item in a global frame (0 and 3,
  and 5 and 6 in int mode, which a MISSION_ITEM_INT switches on) for the commands it knows
  (waypoint, loiters, land, takeoff, ROI, VTOL, gate, fence and rally items, arm/disarm), or an
  item in ``MAV_FRAME_MISSION`` (2) for its DO and condition commands. Any other frame (terrain
  frames 10/11 among them) is ``MAV_MISSION_UNSUPPORTED_FRAME``; any other command
  ``MAV_MISSION_UNSUPPORTED``. It checks no position range: that is the navigator's business.
- It keeps of each item only what ``mission_item_s`` holds, and
  ``MavlinkMissionManager::format_mavlink_mission_item`` sends that back: a waypoint's hold time
  (param1), acceptance radius (param2) and yaw (param4, wrapped to [0, 360) degrees), but no
  pass-by radius (param3 comes back 0); a LOITER_UNLIM's radius (param3) and yaw, param1/param2
  0; a LOITER_TO_ALT's heading flag, radius and exit flag as 0/1; a LAND's precision-land mode and
  yaw (param1, the abort altitude, comes back 0); MISSION-frame items with their four params and
  x/y rounded to integers. Positions round-trip through a double in degrees, exactly.

:func:`check_like_px4` and :func:`store_like_px4` are these rules for lavlink's SITL vehicle in its
``px4`` profile (:mod:`sim.profiles`).
"""

from __future__ import annotations

import math
from dataclasses import replace

from lavlink.mavlink.dialects import lavlink_v20 as d
from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.result import MissionResult

#: frames a global item may use (``parse_mavlink_mission_item``)
GLOBAL_FRAMES = frozenset({d.MAV_FRAME_GLOBAL, d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_INT,
                           d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
#: commands taken in a global frame
GLOBAL_COMMANDS = frozenset({
    d.MAV_CMD_NAV_WAYPOINT, d.MAV_CMD_NAV_LOITER_UNLIM, d.MAV_CMD_NAV_LOITER_TIME, d.MAV_CMD_NAV_LAND,
    d.MAV_CMD_NAV_TAKEOFF, d.MAV_CMD_NAV_LOITER_TO_ALT, d.MAV_CMD_NAV_ROI, d.MAV_CMD_DO_SET_ROI,
    d.MAV_CMD_DO_SET_ROI_LOCATION, d.MAV_CMD_NAV_VTOL_TAKEOFF, d.MAV_CMD_NAV_VTOL_LAND, d.MAV_CMD_CONDITION_GATE,
    d.MAV_CMD_NAV_FENCE_RETURN_POINT, d.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    d.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, d.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    d.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, d.MAV_CMD_NAV_RALLY_POINT, d.MAV_CMD_COMPONENT_ARM_DISARM,
})
#: commands taken in MAV_FRAME_MISSION
MISSION_FRAME_COMMANDS = frozenset({
    d.MAV_CMD_DO_JUMP, d.MAV_CMD_NAV_ROI, d.MAV_CMD_DO_SET_ROI, d.MAV_CMD_DO_WINCH, d.MAV_CMD_DO_GRIPPER,
    d.MAV_CMD_DO_CHANGE_SPEED, d.MAV_CMD_DO_SET_HOME, d.MAV_CMD_DO_LAND_START, d.MAV_CMD_DO_TRIGGER_CONTROL,
    d.MAV_CMD_DO_DIGICAM_CONTROL, d.MAV_CMD_DO_MOUNT_CONFIGURE, d.MAV_CMD_DO_MOUNT_CONTROL,
    d.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, d.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, d.MAV_CMD_IMAGE_START_CAPTURE,
    d.MAV_CMD_IMAGE_STOP_CAPTURE, d.MAV_CMD_VIDEO_START_CAPTURE, d.MAV_CMD_VIDEO_STOP_CAPTURE,
    d.MAV_CMD_DO_CONTROL_VIDEO, d.MAV_CMD_DO_SET_CAM_TRIGG_DIST, d.MAV_CMD_OBLIQUE_SURVEY,
    d.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, d.MAV_CMD_SET_CAMERA_MODE, d.MAV_CMD_DO_VTOL_TRANSITION,
    d.MAV_CMD_NAV_DELAY, d.MAV_CMD_NAV_RETURN_TO_LAUNCH, d.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET,
    d.MAV_CMD_DO_SET_ROI_NONE, d.MAV_CMD_CONDITION_DELAY, d.MAV_CMD_CONDITION_DISTANCE, d.MAV_CMD_DO_SET_ACTUATOR,
    d.MAV_CMD_COMPONENT_ARM_DISARM,
})


def check_like_px4(item: MissionItem) -> MissionResult:
    """What PX4's mission manager answers an item with (ACCEPTED, UNSUPPORTED_FRAME, UNSUPPORTED)."""
    if item.mission_type is not MissionType.MISSION:
        return MissionResult.ACCEPTED
    if item.frame in GLOBAL_FRAMES:
        return MissionResult.ACCEPTED if item.command in GLOBAL_COMMANDS else MissionResult.UNSUPPORTED
    if item.frame == d.MAV_FRAME_MISSION:
        return MissionResult.ACCEPTED if item.command in MISSION_FRAME_COMMANDS else MissionResult.UNSUPPORTED
    return MissionResult.UNSUPPORTED_FRAME


def _yaw(deg: float) -> float:
    """param4 as PX4 keeps it: ``wrap_2pi(radians(deg))``, reported back in degrees."""
    if not math.isfinite(deg):
        return deg
    return math.degrees(math.radians(deg) % (2 * math.pi))


def store_like_px4(item: MissionItem) -> MissionItem:
    """The item as PX4 keeps and reports it (see the module docstring)."""
    if item.mission_type is not MissionType.MISSION:
        return item
    c = item.command
    if item.frame == d.MAV_FRAME_MISSION:
        return replace(item, lat_e7=round(item.lat_e7), lon_e7=round(item.lon_e7))
    if c == d.MAV_CMD_NAV_WAYPOINT:
        return replace(item, param3=0.0, param4=_yaw(item.param4))
    if c == d.MAV_CMD_NAV_LOITER_UNLIM:
        return replace(item, param1=0.0, param2=0.0, param4=_yaw(item.param4))
    if c == d.MAV_CMD_NAV_LOITER_TO_ALT:
        return replace(item, param1=float(item.param1 > 0), param3=0.0, param4=float(item.param4 > 0))
    if c == d.MAV_CMD_NAV_LAND:
        return replace(item, param1=0.0, param3=0.0, param4=_yaw(item.param4))
    if c == d.MAV_CMD_NAV_TAKEOFF:
        return replace(item, param1=0.0, param2=0.0, param3=0.0, param4=_yaw(item.param4))
    return item
