"""What PX4 sends that pymavlink 2.4.50 cannot decode (EVENT, MISSION_CURRENT's ids, bytewise
parameters), the items PX4's mission manager takes and hands back, and the verdict after ACCEPTED."""

from __future__ import annotations

import struct

import pytest

from lavlink.mavlink.dialects import lavlink_v20 as d
from lavlink.mavlink.flight_check import FlightCheck, Verdict
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.px4_items import check_like_px4, store_like_px4
from lavlink.mavlink.px4_wire import (
    EventMessage,
    Px4Event,
    bytewise_float,
    decode_event,
    event_id,
    mission_id,
    param_int,
)
from lavlink.mavlink.result import MissionResult
from lavlink.testing.plugin import from_peer
from tests.mav_helpers import mav


def _frames(*msgs: object, src: tuple[int, int] = (4, 1)) -> list:
    enc = mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    data = b"".join(m.pack(enc) for m in msgs)  # type: ignore[attr-defined]
    return mav.MAVLink(None, 255, 190).parse_buffer(data)


def test_event_ids_are_pxs_and_the_land_missing_refusal_is_the_one_seen_on_px4_sitl() -> None:
    assert event_id("navigator_mis_land_missing") == 0x01811691       # received from the real PX4 SITL
    assert event_id("navigator_mis_glide_slope_too_steep") >> 24 == 1


def test_an_event_frame_round_trips_with_its_crc_and_source_and_a_bad_crc_is_refused() -> None:
    e = Px4Event(event_id("navigator_mis_land_missing"), 1234, 7, 0, 0, 0x63, b"\x02")
    [msg] = _frames(EventMessage(e))
    assert msg.get_type() == "UNKNOWN_410"
    got = decode_event(msg)
    assert got is not None and got.id == e.id and got.sequence == 7 and got.arguments[:1] == b"\x02"
    assert got.source == (4, 1) and got.refusal == ("navigator_mis_land_missing",
                                                    "Mission rejected: Landing waypoint/pattern required")
    raw = bytearray(msg.get_msgbuf())
    raw[11] ^= 0x40                                                      # one bit of the payload
    [bad] = mav.MAVLink(None, 255, 190).parse_buffer(bytes(raw))
    assert decode_event(bad) is None
    [hb] = _frames(mav.MAVLink_heartbeat_message(1, 12, 0, 0, 4, 3))
    assert decode_event(hb) is None


def test_mission_current_id_is_read_from_the_payload_pymavlink_drops() -> None:
    [m] = _frames(mav.MAVLink_mission_current_message(2, 5, 3, 1))
    assert mission_id(m) is None                                          # an older sender: no ids
    buf = bytearray(m.get_msgbuf())
    payload = bytes(buf[10:10 + buf[1]]).ljust(6, b"\0") + struct.pack("<I", 0xDEADBEEF)
    header = bytes([0xFD, len(payload)]) + bytes(buf[2:10])
    crc = d.x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", d.MAVLink_mission_current_message.crc_extra))
    [px4] = mav.MAVLink(None, 255, 190).parse_buffer(header + payload + struct.pack("<H", crc.crc))
    assert px4.seq == 2 and mission_id(px4) == 0xDEADBEEF


@pytest.mark.parametrize("value", [0, 2, 5, -1, 123456])
def test_int32_parameters_travel_bytewise(value: int) -> None:
    [m] = _frames(mav.MAVLink_param_value_message(b"MIS_TKO_LAND_REQ", bytewise_float(value), d.MAV_PARAM_TYPE_INT32,
                                                  1, 0))
    assert param_int(m) == value
    [f] = _frames(mav.MAVLink_param_value_message(b"FW_LND_ANG", 5.0, d.MAV_PARAM_TYPE_REAL32, 1, 0))
    assert param_int(f) is None


def test_px4_takes_its_frames_and_commands_only() -> None:
    wp = MissionItem.waypoint(0, 47.4, 8.5, 100.0)
    assert check_like_px4(wp) is MissionResult.ACCEPTED
    assert check_like_px4(MissionItem(0, 16, 0, 0, 1.0, frame=d.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)) \
        is MissionResult.UNSUPPORTED_FRAME
    assert check_like_px4(MissionItem(0, 82, 474000000, 85000000, 100.0)) is MissionResult.UNSUPPORTED
    assert check_like_px4(MissionItem(0, d.MAV_CMD_DO_LAND_START, frame=d.MAV_FRAME_MISSION)) is MissionResult.ACCEPTED
    assert check_like_px4(MissionItem(0, 91, frame=d.MAV_FRAME_MISSION)) is MissionResult.UNSUPPORTED


def test_px4_hands_back_what_mission_item_s_keeps() -> None:
    wp = store_like_px4(MissionItem(0, 16, 474000000, 85000000, 100.0, 5.0, 12.0, 30.0, -90.0))
    assert (wp.param1, wp.param2, wp.param3, wp.param4) == (5.0, 12.0, 0.0, 270.0)     # as the real PX4 did
    lo = store_like_px4(MissionItem(1, 17, 474000000, 85000000, 100.0, 1.0, 2.0, -150.0, 45.0))
    assert (lo.param1, lo.param2, lo.param3, lo.param4) == (0.0, 0.0, -150.0, 45.0)
    land = store_like_px4(MissionItem(2, 21, 474000000, 85000000, 0.0, 15.0, 0.0, 0.0, 0.0))
    assert land.param1 == 0.0


def _current(seq: int, total: int, state: int, src: tuple[int, int] = (1, 1)) -> object:
    return from_peer(mav.MAVLink_mission_current_message(seq, total, state, 2), *src)


def test_the_verdict_waits_out_the_settle_and_reads_the_state_of_this_upload() -> None:
    check = FlightCheck(1, 1, 3, accepted_s=10.0)
    assert check.receive(_current(0, 3, 1), 10.2) is None                 # too soon: the old mission's state
    assert check.receive(_current(0, 5, 2), 10.8) is None                 # another mission's count
    assert check.receive(_current(0, 3, 2, src=(9, 1)), 10.8) is None     # another vehicle
    got = check.receive(_current(0, 3, 2), 10.9)
    assert got is not None and got.verdict is Verdict.FLOWN and got.seq == 0


def test_no_state_within_the_timeout_is_unconfirmed_and_a_heard_refusal_is_refused() -> None:
    quiet = FlightCheck(1, 1, 3, accepted_s=0.0)
    quiet.receive(_current(0, 3, 0), 1.0)                                 # MISSION_STATE_UNKNOWN
    assert quiet.poll(2.9) is None and quiet.poll(3.0).verdict is Verdict.UNCONFIRMED   # type: ignore[union-attr]
    heard = FlightCheck(1, 1, 3, accepted_s=0.0)
    [ev] = _frames(EventMessage(Px4Event(event_id("navigator_mis_invalid_land"), 1, 1, 0, 0, 0x63, b"")), src=(1, 1))
    heard.receive(ev, 0.1)
    got = heard.poll(3.0)
    assert got is not None and got.verdict is Verdict.REFUSED and got.reason == "Mission rejected: invalid land start"
