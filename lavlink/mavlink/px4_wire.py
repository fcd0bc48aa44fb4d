"""What PX4 puts on the wire that pymavlink 2.4.50's ``common.xml`` cannot decode, decoded here.

PX4 (main, July 2025) speaks a newer ``common.xml`` than the one lavlink's dialect is built on, and
three things a mission bridge needs travel in the parts pymavlink drops:

- **EVENT (410)**, PX4's events protocol: how its navigator says *why* it will not fly a mission
  (``FeasibilityChecker.cpp``: ``events::send(events::ID("navigator_mis_land_missing"), …)``).
  The same reason goes out as a STATUSTEXT too (``mavlink_log_critical``), but
  ``MavlinkStreamStatustext::send`` (``src/modules/mavlink/streams/STATUSTEXT.hpp``) sends
  STATUSTEXT only on a link where a HEARTBEAT of ``MAV_TYPE_GCS`` was heard lately
  (``Mavlink::is_gcs_connected``): a companion on the API link, which heartbeats as an onboard
  controller, never gets it. EVENT goes out on every link (``events::SendProtocol::update`` in
  ``mavlink_events.cpp``). pymavlink hands an EVENT frame over as ``MAVLink_unknown`` without
  checking its CRC or reading its header (its source ids stay 0); :func:`decode_event` checks it (CRC extra 160, as PX4's generated
  ``mavlink_msg_event.h`` says) and decodes the fields. An event id is ``1 << 24 | (FNV-1a 32 of
  the event's name) & 0xFFFFFF`` (``events::ID`` in ``px4_platform_common/events.h``):
  :func:`event_id` computes it, and :data:`MISSION_REFUSALS` names the navigator's mission
  refusals by id.
- **MISSION_CURRENT's ids** (``mission_id``, …): the CRC32 of the stored plan
  (``MavlinkMissionManager::send_mission_current``), after the fields pymavlink knows.
  :func:`mission_id` reads it from the raw payload.
- **Parameter values**: PX4 encodes an INT32 parameter *bytewise* in PARAM_VALUE's float
  (``MavlinkParametersManager::send_param``: ``memcpy(&msg.param_value, &param_value, …)``;
  ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``): :func:`param_int` undoes that, and
  :func:`bytewise_float` makes the float a PARAM_SET must carry.

Nothing here sends or receives: it turns frames into values and values into frames.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import MAV_PARAM_TYPE_INT32, MAVLink_message, x25crc

EVENT_MSG_ID = 410
EVENT_CRC_EXTRA = 160              # MAVLINK_MSG_ID_EVENT_CRC
EVENT_PAYLOAD_LEN = 53             # id, event_time_boot_ms, sequence, dest. comp., dest. sys., log_levels, args[40]
_EVENT = struct.Struct("<IIHBBB40s")
_V2_MAGIC, _V2_HEADER_LEN = 0xFD, 10
_PX4_COMPONENT_BIT = 1 << 24       # "autopilot component" (events::ID)



def event_id(name: str) -> int:
    """PX4's id of the event called ``name`` (``events::ID``)."""
    h = 0x811C9DC5
    for byte in name.encode("ascii"):
        h = ((h ^ byte) * 0x01000193) & 0xFFFFFFFF
    return _PX4_COMPONENT_BIT | (h & 0xFFFFFF)


#: The navigator's refusals of a mission (``src/modules/navigator/MissionFeasibility/FeasibilityChecker.cpp``
#: and ``mission_base.cpp``): event name -> what PX4 says (its STATUSTEXT wording).
_REFUSAL_TEXTS = {
    "navigator_mis_land_missing": "Mission rejected: Landing waypoint/pattern required",
    "feasibility_mis_in_air_landing_req": "Mission rejected: Landing waypoint/pattern required",
    "navigator_mis_takeoff_missing": "Mission rejected: Takeoff waypoint required",
    "navigator_mis_takeoff_or_land_missing": "Mission rejected: Takeoff or Landing item missing",
    "navigator_mis_add_land_or_rm_to": "Mission rejected: Add Landing item or remove Takeoff",
    "navigator_mis_add_to_or_rm_land": "Mission rejected: Add Takeoff item or remove Landing",
    "navigator_mis_no_home_rel_alt": "Mission rejected: No home position, a waypoint uses relative altitude",
    "navigator_mis_unsup_cmd": "Mission rejected: unsupported command",
    "navigator_mis_starts_w_landing": "Mission rejected: starts with landing",
    "navigator_mis_starts_w_landing2": "Mission rejected: starts with landing",
    "navigator_mis_takeoff_too_low": "Mission rejected: takeoff altitude too low",
    "navigator_mis_takeoff_not_first": "Mission rejected: takeoff is not the first waypoint item",
    "navigator_mis_approach_wp_below_land": "Mission rejected: the approach waypoint must be above the landing point",
    "navigator_mis_land_wp_inside_orbit_radius": "Mission rejected: the landing point must be outside the orbit radius",
    "navigator_mis_unsupported_landing_approach_wp":
        "Mission rejected: unsupported landing approach entrance waypoint type",
    "navigator_mis_glide_slope_too_steep":
        "Mission rejected: the landing glide slope is steeper than the vehicle setting (FW_LND_ANG)",
    "navigator_mis_multiple_land": "Mission rejected: more than one land start commands",
    "navigator_mis_land_before_rtl": "Mission rejected: land start item before RTL item is not possible",
    "navigator_mis_invalid_land": "Mission rejected: invalid land start",
    "navigator_mis_wp_gate_too_close": "Distance between waypoint and gate too close",
    "navigator_mis_vtol_items": "Mission rejected: Mission contains VTOL items but vehicle is not a VTOL",
}
MISSION_REFUSALS: dict[int, tuple[str, str]] = {event_id(n): (n, t) for n, t in _REFUSAL_TEXTS.items()}


@dataclass(frozen=True)
class Px4Event:
    """One EVENT frame's fields."""

    id: int
    time_boot_ms: int
    sequence: int
    destination_component: int
    destination_system: int
    log_levels: int
    arguments: bytes
    source: tuple[int, int] = (0, 0)   # the frame's (system, component): pymavlink leaves them unset

    @property
    def refusal(self) -> tuple[str, str] | None:
        """(event name, PX4's wording) when this is one of the navigator's mission refusals."""
        return MISSION_REFUSALS.get(self.id)


def _payload(msg: Any) -> bytes | None:
    """The payload of a received MAVLink 2 frame (its trailing zeros put back), or None."""
    buf = bytes(msg.get_msgbuf())
    if len(buf) < _V2_HEADER_LEN + 2 or buf[0] != _V2_MAGIC:
        return None
    n = buf[1]
    if len(buf) < _V2_HEADER_LEN + n + 2:
        return None
    return buf[_V2_HEADER_LEN:_V2_HEADER_LEN + n]


def decode_event(msg: Any) -> Px4Event | None:
    """The EVENT in a frame pymavlink could not decode (``MAVLink_unknown`` of id 410), CRC
    checked; None for anything else, a v1 frame or a bad CRC."""
    if not msg.get_type() == f"UNKNOWN_{EVENT_MSG_ID}":
        return None
    buf = bytes(msg.get_msgbuf())
    payload = _payload(msg)
    if payload is None or len(payload) > EVENT_PAYLOAD_LEN:
        return None
    crc = x25crc(buf[1:_V2_HEADER_LEN + len(payload)])
    crc.accumulate(struct.pack("B", EVENT_CRC_EXTRA))
    end = _V2_HEADER_LEN + len(payload)
    if struct.unpack("<H", buf[end:end + 2])[0] != crc.crc:
        return None
    fields = _EVENT.unpack(payload.ljust(EVENT_PAYLOAD_LEN, b"\0"))
    return Px4Event(*fields[:6], arguments=fields[6], source=(buf[5], buf[6]))


def event_frame(mav: Any, event: Px4Event) -> bytes:
    """An EVENT frame with ``mav``'s ids and next sequence number (``mav.send`` advances it)."""
    payload = _EVENT.pack(event.id, event.time_boot_ms, event.sequence, event.destination_component,
                          event.destination_system, event.log_levels, event.arguments.ljust(40, b"\0")[:40])
    payload = payload.rstrip(b"\0") or b"\0"         # MAVLink 2 trims trailing zeros (one byte stays)
    header = struct.pack("<BBBBBBBHB", _V2_MAGIC, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                         EVENT_MSG_ID & 0xFFFF, EVENT_MSG_ID >> 16)
    crc = x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", EVENT_CRC_EXTRA))
    return header + payload + struct.pack("<H", crc.crc)


class EventMessage(MAVLink_message):
    """An EVENT to send through an ordinary link (``MavLink.send``): it packs itself with
    :func:`event_frame`. For a vehicle imitating PX4; unsigned only."""

    def __init__(self, event: Px4Event) -> None:
        super().__init__(EVENT_MSG_ID, "EVENT")
        self.event = event

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        self._msgbuf = bytearray(event_frame(mav, self.event))
        return bytes(self._msgbuf)


def mission_id(msg: Any) -> int | None:
    """MISSION_CURRENT.mission_id (PX4: the stored plan's CRC32), or None when the frame is too
    old to carry it or says 0 (no ids)."""
    payload = _payload(msg)
    if payload is None or msg.get_type() != "MISSION_CURRENT":
        return None
    value = struct.unpack_from("<I", payload.ljust(18, b"\0"), 6)[0]
    return value or None


def param_int(msg: Any) -> int | None:
    """An INT32 PARAM_VALUE of PX4's, decoded bytewise; None if it is not an INT32 parameter."""
    if int(msg.param_type) != MAV_PARAM_TYPE_INT32:
        return None
    return int(struct.unpack("<i", struct.pack("<f", float(msg.param_value)))[0])


def bytewise_float(value: int) -> float:
    """The float whose bytes are the INT32 ``value``: what a PARAM_SET to PX4 carries."""
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
