"""The SITL vehicle's PX4 side: what its ``px4`` profile adds to the mission server and the flight.

:class:`Px4Side` is driven by :class:`sim.vehicle.SitlVehicle` (under its lock) when the profile
has a navigator: it runs :mod:`sim.px4_navigator`'s check on every changed mission the server
ACCEPTED, sends the refusals as PX4's EVENT frames, keeps the current item the way PX4's mission
manager and navigator do, builds MISSION_CURRENT with PX4's fields, and answers the parameter
protocol for the parameters the profile models (bytewise, ``MavlinkParametersManager``).

What PX4 does, and where (``src/modules/mavlink/mavlink_mission.cpp``, ``MavlinkMissionManager``):

- an upload whose items' CRC equals the stored mission's changes nothing ("Only need to update if
  the mission actually changed"): neither the current item, nor the check, and an item flagged
  ``current`` in it is ignored;
- a changed upload makes the item flagged ``current`` the current one (``_transfer_current_seq``),
  or, with none flagged, keeps the navigator's index, clamped to the new mission
  (``MissionBase::updateMavlinkMission``);
- a vehicle without a valid mission is never in AUTO.MISSION: the SITL vehicle starts in
  AUTO.LOITER, and an upload does not start a mission (AUTO.MISSION by DO_SET_MODE does);
- HOME_POSITION is streamed at 0.5 Hz, and SIH's float32 home wanders a few tenths of a metre;
- MISSION_CURRENT: ``total`` is 65535 without a mission, ``mission_mode`` 1 in AUTO.MISSION and 2
  otherwise, ``mission_state`` as :class:`sim.px4_navigator.NavigatorState` says.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
from lavlink.mavlink.items import MissionItem, deg_to_e7
from lavlink.mavlink.px4_wire import EventMessage, Px4Event, bytewise_float, event_id, param_int

from .flight import FlightModel
from .px4_navigator import DEFAULT_PARAMS, INT_PARAMS, NavigatorState, refusals

log = logging.getLogger(__name__)

NO_MISSION_TOTAL = 0xFFFF          # MISSION_CURRENT.total of PX4 without a mission (UINT16_MAX)
EVENT_LOG_LEVELS = 0x63            # as PX4 sends its mission refusals: external Error, internal Info
HOME_INTERVAL_S = 2.0              # HOME_POSITION's stream rate on PX4's onboard link (0.5 Hz)
HOME_WOBBLE_DEG = 3e-6             # about 0.3 m: the float32 resolution of a latitude near 47 degrees


def _content(items: Sequence[MissionItem]) -> tuple[tuple[Any, ...], ...]:
    """What PX4's mission CRC covers (``crc32_for_mission_item``): not ``seq``, not ``current``."""
    return tuple((it.frame, it.command, it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                  it.lat_e7, it.lon_e7, it.alt_m) for it in items)


class Px4Side:
    def __init__(self, model: FlightModel, mav: Any, home: tuple[float, float, float], params: dict[str, float]) -> None:
        self.model, self.mav, self.home = model, mav, home
        self.home_alt_m = home[2]
        self._homes = 0
        self.params: dict[str, int | float] = {**DEFAULT_PARAMS, **params}
        self.nav = NavigatorState()
        self._content: tuple[tuple[Any, ...], ...] = ()
        self._event_seq = 0
        # without a valid mission PX4 cannot be in AUTO.MISSION: it starts circling home in AUTO.LOITER
        model.mode = "hold"

    # -- the mission --
    def mission_accepted(self, items: Sequence[MissionItem]) -> list[Any]:
        """The server stored ``items``: check them if they changed; returns the EVENTs to send."""
        content = _content(items)
        if content == self._content:
            return []
        self._content = content
        refused = refusals(items, self.params, home_alt_m=self.home_alt_m)
        self.nav.valid, self.nav.reached = not refused, -1
        flagged = next((it.seq for it in items if it.current), None)
        if flagged is None or not self.model.set_current(flagged):
            self.model.mission_replaced()
        if refused and self.model.mode == "auto":
            log.debug("px4: no valid mission available, loitering")
            self.model.set_mode("hold")
        for name in refused:
            log.debug("px4: mission rejected: %s", name)
        return [self._event(name) for name in refused]

    def mission_cleared(self) -> None:
        self._content = ()
        self.nav.valid, self.nav.reached = False, -1

    def reached(self, seq: int) -> None:
        self.nav.reached = seq

    def mission_current(self, count: int) -> Any:
        m = self.model
        in_mission = m.mode == "auto"
        state = self.nav.update(count, m.complete, in_mission, m.current)
        return self.mav.MAVLink_mission_current_message(m.current, count or NO_MISSION_TOTAL, state,
                                                        1 if in_mission else 2)

    def home_position(self) -> Any:
        """HOME_POSITION as PX4 streams it on its API link (0.5 Hz): SIH keeps home in float32, so
        its degE7 wander by a few tenths of a metre from one report to the next."""
        lat, lon, alt = self.home
        self._homes += 1
        wobble = HOME_WOBBLE_DEG * (1 if self._homes % 2 else -1)
        return self.mav.MAVLink_home_position_message(deg_to_e7(lat + wobble), deg_to_e7(lon - wobble),
                                                      round(alt * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)

    def _event(self, name: str) -> Any:
        self._event_seq = (self._event_seq + 1) % 65536
        t_ms = int(self.model.time_s * 1000) & 0xFFFFFFFF
        return EventMessage(Px4Event(event_id(name), t_ms, self._event_seq, 0, 0, EVENT_LOG_LEVELS, b""))

    # -- parameters --
    def param(self, msg: Any) -> list[Any]:
        """PARAM_REQUEST_READ (by name) and PARAM_SET of a modelled parameter: its PARAM_VALUE.
        PX4 answers nothing for a name it does not know (``unknown param``)."""
        name = str(msg.param_id).rstrip("\0")
        if name not in self.params:
            return []
        if msg.get_type() == "PARAM_SET":
            is_int = name in INT_PARAMS
            if int(msg.param_type) != (MAV_PARAM_TYPE_INT32 if is_int else MAV_PARAM_TYPE_REAL32):
                return []                                     # "param types mismatch"
            self.params[name] = param_int(msg) if is_int else float(msg.param_value)   # type: ignore[assignment]
        value = self.params[name]
        is_int = name in INT_PARAMS
        names = sorted(self.params)
        return [self.mav.MAVLink_param_value_message(
            name.encode(), bytewise_float(int(value)) if is_int else float(value),
            MAV_PARAM_TYPE_INT32 if is_int else MAV_PARAM_TYPE_REAL32, len(names), names.index(name))]
