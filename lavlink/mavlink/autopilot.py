"""What lavlink must know of an autopilot flavour, and how to tell the flavour from a HEARTBEAT.

ArduPilot and PX4 differ where a mission planner notices: ArduPilot keeps home at seq 0 (an upload
carries a placeholder there) and reports ``MISSION_CURRENT.total`` without it; it writes an upload
into the stored mission item by item, so a vehicle flying in AUTO can read a half-written mission;
and the two number their flight modes differently. PX4 keeps uploads atomic, but its navigator
checks a mission only after the mission manager ACCEPTED it, and may refuse to fly it
(:mod:`lavlink.mavlink.flight_check`); its commander answers MAV_CMD_DO_SET_MISSION_CURRENT with
UNSUPPORTED (``Commander::handle_command``: no case for it), while its mission manager takes the
legacy MISSION_SET_CURRENT (``MavlinkMissionManager::handle_mission_set_current``) and an item
flagged ``current`` in the upload itself (``_transfer_current_seq``); it reports
``MISSION_CURRENT.total`` 65535 for no mission. :data:`ARDUPILOT` (ArduPlane's mode numbers) and
:data:`PX4` hold these facts; :func:`detect` picks one from ``HEARTBEAT.autopilot``.
"""

from __future__ import annotations

from dataclasses import dataclass

from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
)

# ArduPlane's flight modes (HEARTBEAT.custom_mode, DO_SET_MODE param2)
PLANE_AUTO, PLANE_RTL, PLANE_LOITER = 10, 11, 12
# PX4: custom_mode = main_mode << 16 | sub_mode << 24; DO_SET_MODE param2 = main, param3 = sub
PX4_MAIN_AUTO = 4
PX4_SUB_LOITER, PX4_SUB_MISSION, PX4_SUB_RTL = 3, 4, 5


#: every mode's name, for what a vehicle reports (the bridge itself selects only auto, hold and rtl)
PLANE_MODE_NAMES = {0: "MANUAL", 5: "FBWA", 6: "FBWB", 7: "CRUISE", PLANE_AUTO: "AUTO", PLANE_RTL: "RTL",
                    PLANE_LOITER: "LOITER", 15: "GUIDED"}
PX4_MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", PX4_MAIN_AUTO: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                  7: "STABILIZED"}
PX4_AUTO_NAMES = {1: "READY", 2: "TAKEOFF", PX4_SUB_LOITER: "LOITER", PX4_SUB_MISSION: "MISSION",
                  PX4_SUB_RTL: "RTL", 6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND"}


def px4_custom_mode(main: int, sub: int) -> int:
    return (main << 16) | (sub << 24)


def mode_name(mav_autopilot: int, custom_mode: int) -> str:
    """HEARTBEAT.custom_mode as the autopilot's own name ("AUTO", "AUTO.MISSION"), else "mode N"."""
    if mav_autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA and custom_mode in PLANE_MODE_NAMES:
        return PLANE_MODE_NAMES[custom_mode]
    if mav_autopilot == MAV_AUTOPILOT_PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        if main == PX4_MAIN_AUTO and sub in PX4_AUTO_NAMES:
            return f"AUTO.{PX4_AUTO_NAMES[sub]}"
        if main in PX4_MAIN_NAMES:
            return PX4_MAIN_NAMES[main]
    return f"mode {custom_mode}"


@dataclass(frozen=True)
class Mode:
    """A flight mode as HEARTBEAT reports it, and the DO_SET_MODE parameters that select it."""

    name: str
    custom_mode: int
    set_mode_params: tuple[float, float, float]


@dataclass(frozen=True)
class Autopilot:
    """One flavour's mission conventions and the modes the bridge uses."""

    name: str
    mav_autopilot: int
    home_at_seq0: bool          # missions carry home at seq 0 (a placeholder on upload)
    writes_in_place: bool       # an upload overwrites the stored mission item by item
    total_excludes_home: bool   # MISSION_CURRENT.total counts the items after home
    auto: Mode                  # flies the mission
    hold: Mode                  # circles where it is
    rtl: Mode
    checks_after_accept: bool = False     # its navigator may refuse a mission it ACCEPTED (PX4)
    set_current_command: bool = True      # takes MAV_CMD_DO_SET_MISSION_CURRENT (PX4: MISSION_SET_CURRENT only)
    current_in_upload: bool = False       # makes an uploaded item flagged ``current`` the current one
    no_mission_total: int | None = None   # MISSION_CURRENT.total that means "no mission" (PX4: 65535)

    def mission_total(self, total: int | None) -> int | None:
        """MISSION_CURRENT.total as an item count (PX4's 65535 is 0 items)."""
        return 0 if total is not None and total == self.no_mission_total else total

    def mode_named(self, custom_mode: int) -> str:
        for mode in (self.auto, self.hold, self.rtl):
            if mode.custom_mode == custom_mode:
                return mode.name
        return f"mode {custom_mode}"


ARDUPILOT = Autopilot(
    "ardupilot", MAV_AUTOPILOT_ARDUPILOTMEGA, home_at_seq0=True, writes_in_place=True, total_excludes_home=True,
    auto=Mode("AUTO", PLANE_AUTO, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PLANE_AUTO, 0)),
    hold=Mode("LOITER", PLANE_LOITER, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PLANE_LOITER, 0)),
    rtl=Mode("RTL", PLANE_RTL, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PLANE_RTL, 0)))
PX4 = Autopilot(
    "px4", MAV_AUTOPILOT_PX4, home_at_seq0=False, writes_in_place=False, total_excludes_home=False,
    auto=Mode("AUTO.MISSION", px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_MISSION),
              (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_AUTO, PX4_SUB_MISSION)),
    hold=Mode("AUTO.LOITER", px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_LOITER),
              (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_AUTO, PX4_SUB_LOITER)),
    rtl=Mode("AUTO.RTL", px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_RTL),
             (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_AUTO, PX4_SUB_RTL)),
    checks_after_accept=True, set_current_command=False, current_in_upload=True, no_mission_total=0xFFFF)
AUTOPILOTS: dict[str, Autopilot] = {a.name: a for a in (ARDUPILOT, PX4)}


def detect(mav_autopilot: int) -> Autopilot | None:
    """The flavour a HEARTBEAT's ``autopilot`` field names, or None (a GCS, a companion, …)."""
    return next((a for a in AUTOPILOTS.values() if a.mav_autopilot == mav_autopilot), None)
