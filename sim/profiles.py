"""The autopilots the SITL vehicle can imitate: ``ardupilot`` (the default), ``px4`` and ``ideal``.

A profile joins the mission server's behaviour (:mod:`lavlink.mavlink.server`) to what the rest of
the autopilot does with a mission:

- ``ardupilot``: ArduPlane. Its main loop runs at 50 Hz and handles MAVLink input once per loop, so
  an upload is paced at one item per 20 ms of simulated time (a 22-item upload: about 0.46 s at
  real time, as measured against ArduPlane 4.7-dev SITL). The nav command being flown is a cached
  copy: an upload that overwrites it has no effect until the vehicle moves on, and then it reads
  whatever the storage holds (``AP_Mission::replace_cmd``). At the end of the mission it switches to
  RTL. ``MISSION_CURRENT.total`` leaves home out.
- ``px4``: PX4's mission manager handles each item on the MAVLink receive thread as it arrives (no
  pacing modelled), switches to a new mission atomically, holds at the last item when done. It
  takes only the frames and commands PX4's does (:func:`lavlink.mavlink.px4_items.check_like_px4`),
  and its navigator (:mod:`sim.px4_navigator`) checks every new mission after the ACK, as PX4's
  does: a fixed-wing's ``MIS_TKO_LAND_REQ 2`` refuses one without a landing (an EVENT, MISSION_CURRENT
  NO_MISSION, AUTO.MISSION falls back to AUTO.LOITER). ``MISSION_CURRENT.total`` is 65535 without
  a mission; DO_SET_MISSION_CURRENT is UNSUPPORTED, MISSION_SET_CURRENT and an item flagged
  ``current`` in the upload set the current item; parameters are read and set bytewise.
  Its MISSION_CURRENT carries the plans' ids, ``mission_id`` and ``fence_id`` (the CRC32 of each
  plan: ``MavlinkMissionManager::send_mission_current`` in PX4's ``mavlink_mission.cpp``), so a
  changed geofence is announced.
- Fences: ArduPilot announces none. Its ``GCS_MAVLINK::send_mission_current``
  (``libraries/GCS_MAVLink/GCS_Common.cpp``, master of 2025) fills seq, total, mission_state and
  mission_mode only: ``fence_id`` stays 0, and a GCS learns of another fence only by reading it.
- ``ideal``: lavlink's own forgiving vehicle (atomic, immediate, holds at the last item, home at
  seq 0 like ArduPilot): for unit tests of lavlink's own machines only; every end-to-end test,
  bench and the demo use a realistic profile.
"""

from __future__ import annotations

from dataclasses import dataclass

from collections.abc import Callable

from lavlink.mavlink import server
from lavlink.mavlink.autopilot import ARDUPILOT, PX4, Autopilot
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.px4_items import check_like_px4
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.server import ServerBehaviour, check_like_an_autopilot


@dataclass(frozen=True)
class VehicleProfile:
    name: str
    autopilot: Autopilot            # mission numbering, heartbeat autopilot code, flight modes
    server: ServerBehaviour
    tick_s: float = 0.0             # MAVLink input handled once per tick of simulated time (0: at once)
    rtl_at_mission_end: bool = False
    total_excludes_home: bool = False
    validate: Callable[[MissionItem], MissionResult] = check_like_an_autopilot   # per item, at upload
    navigator: bool = False         # checks a mission after the ACK and may refuse it (PX4: sim.px4_navigator)
    announces_plan_ids: bool = False    # MISSION_CURRENT.mission_id/fence_id (PX4), or 0 (ArduPilot)

    @property
    def home_at_seq0(self) -> bool:
        return self.autopilot.home_at_seq0

    @property
    def caches_active_item(self) -> bool:
        """True: a new plan takes effect when the vehicle next reads its storage (in-place writes)."""
        return self.server.writes_in_place


PROFILES: dict[str, VehicleProfile] = {
    "ardupilot": VehicleProfile("ardupilot", ARDUPILOT, server.ARDUPILOT, tick_s=0.02, rtl_at_mission_end=True,
                                total_excludes_home=True),
    "px4": VehicleProfile("px4", PX4, server.PX4, validate=check_like_px4, navigator=True, announces_plan_ids=True),
    "ideal": VehicleProfile("ideal", ARDUPILOT, server.IDEAL, total_excludes_home=True),
}
