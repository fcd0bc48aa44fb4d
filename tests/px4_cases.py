"""PX4's mission-transfer cases, scripted once and played against the real PX4 and against the profile.

A *case* sends raw MAVLink messages to a vehicle, as one or two ground stations would, and writes
down what came back: an *observation*, a short list of tokens such as ``REQ(0) REQ_INT(1)
ACK(ACCEPTED)``. The same case runs against the real PX4 SITL (``tests/test_real_px4.py``, opt-in)
and against lavlink's ``px4`` profile of the SITL vehicle (``tests/test_px4_profile.py``, in
``make test``); :data:`REAL` holds what the real PX4 (main of 2025-07-24, fixed-wing SIH, airframe
10041) answered, and each profile test asserts the profile answers the same. ``docs/autopilots.md``
tabulates them side by side.

Times in a case are the vehicle's seconds: a :class:`Peer` against a sped-up SITL waits
``seconds / speedup`` of wall time.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from lavlink.mavlink.dialect import load
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_DO_SET_MISSION_CURRENT,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAV_PARAM_TYPE_INT32,
    MAV_TYPE_GCS,
    MAVLink_message,
)
from lavlink.mavlink.items import MissionItem, deg_to_e7
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.px4_wire import decode_event, mission_id, param_int
from lavlink.mavlink.result import MissionResult

mav = load()
GCS = (255, 190)            # the ground station a case speaks as
OTHER = (254, 190)          # a second ground station on the same link
MISSION_REPLIES = {"MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM",
                   "MISSION_ITEM_INT", "COMMAND_ACK", "PARAM_VALUE"}


class _AsSource(MAVLink_message):
    """A message packed with other source ids than the link's (a second ground station)."""

    def __init__(self, msg: Any, system: int, component: int) -> None:
        super().__init__(msg.get_msgId(), msg.get_type())
        self.msg, self.system, self.component = msg, system, component

    def pack(self, link_mav: Any, force_mavlink1: bool = False) -> bytes:
        enc = mav.MAVLink(None, srcSystem=self.system, srcComponent=self.component)
        enc.seq = link_mav.seq
        self._msgbuf = bytearray(self.msg.pack(enc))
        return bytes(self._msgbuf)


class Peer:
    """One link to a vehicle, speaking as :data:`GCS` (or :data:`OTHER`), collecting what the
    vehicle sends. ``speedup``: the vehicle's simulated time runs that much faster."""

    def __init__(self, link: MavLink, vehicle: tuple[int, int], speedup: float = 1.0) -> None:
        self.link, self.vehicle, self.speedup = link, vehicle, speedup
        self.sub = link.subscribe()

    # -- sending --
    def send(self, msg: Any, source: tuple[int, int] = GCS) -> None:
        self.link.send(msg if source == (self.link.source_system, self.link.source_component)
                       else _AsSource(msg, *source))

    def count(self, n: int, source: tuple[int, int] = GCS, mission_type: int = 0) -> None:
        self.send(mav.MAVLink_mission_count_message(*self.vehicle, n, mission_type), source)

    def item(self, it: MissionItem, source: tuple[int, int] = GCS, *, legacy: bool = False) -> None:
        if legacy:
            msg = mav.MAVLink_mission_item_message(*self.vehicle, it.seq, 3 if it.frame == 6 else it.frame,
                                                   it.command, it.current, it.autocontinue, it.param1, it.param2,
                                                   it.param3, it.param4, it.lat_deg, it.lon_deg, it.alt_m, 0)
        else:
            msg = it.to_message(mav, *self.vehicle)
        self.send(msg, source)

    def request_list(self, source: tuple[int, int] = GCS, mission_type: int = 0) -> None:
        self.send(mav.MAVLink_mission_request_list_message(*self.vehicle, mission_type), source)

    def request(self, seq: int, source: tuple[int, int] = GCS, *, legacy: bool = False) -> None:
        cls = mav.MAVLink_mission_request_message if legacy else mav.MAVLink_mission_request_int_message
        self.send(cls(*self.vehicle, seq, 0), source)

    def ack(self, code: MissionResult, source: tuple[int, int] = GCS) -> None:
        self.send(mav.MAVLink_mission_ack_message(*self.vehicle, int(code), 0), source)

    def clear(self, source: tuple[int, int] = GCS) -> None:
        self.send(mav.MAVLink_mission_clear_all_message(*self.vehicle, 0), source)

    def command(self, command: int, *params: float) -> None:
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        self.send(mav.MAVLink_command_long_message(*self.vehicle, command, 0, *p))

    def gcs_heartbeat(self) -> None:
        self.send(mav.MAVLink_heartbeat_message(MAV_TYPE_GCS, 8, 0, 0, 4, 3))

    # -- receiving --
    def drain(self) -> None:
        self.sub.drain()

    def collect(self, seconds: float, *, until: Callable[[Any], bool] | None = None,
                kinds: set[str] | None = None) -> list[Any]:
        """What the vehicle sent within ``seconds`` (vehicle time) of the kinds asked for
        (default: transfer replies), stopping early after a message ``until`` accepts."""
        kinds = MISSION_REPLIES if kinds is None else kinds
        out: list[Any] = []
        deadline = time.monotonic() + seconds / self.speedup
        while (left := deadline - time.monotonic()) > 0:
            msg = self.sub.get(left)
            if msg is None:
                break
            if (msg.get_srcSystem(), msg.get_srcComponent()) != self.vehicle:
                continue
            kind = msg.get_type()
            if kind in kinds or (kind.startswith("UNKNOWN_") and kind in kinds):
                out.append(msg)
                if until is not None and until(msg):
                    break
        return out

    def close(self) -> None:
        self.sub.close()


def token(msg: Any) -> str:
    """A received message as a short token."""
    kind = msg.get_type()
    if kind == "MISSION_REQUEST":
        return f"REQ({msg.seq})"
    if kind == "MISSION_REQUEST_INT":
        return f"REQ_INT({msg.seq})"
    if kind == "MISSION_ACK":
        return f"ACK({MissionResult.from_ack(int(msg.type)).name})"
    if kind == "MISSION_COUNT":
        return f"COUNT({msg.count})"
    if kind in ("MISSION_ITEM", "MISSION_ITEM_INT"):
        return f"{'ITEM' if kind == 'MISSION_ITEM' else 'ITEM_INT'}({msg.seq},frame={msg.frame})"
    if kind == "COMMAND_ACK":
        return f"CMD_ACK({msg.command},{int(msg.result)})"
    if kind == "PARAM_VALUE":
        return f"PARAM({msg.param_id},{param_int(msg) if int(msg.param_type) == MAV_PARAM_TYPE_INT32 else msg.param_value})"
    if kind == "MISSION_CURRENT":
        return f"CURRENT(seq={msg.seq},total={msg.total},state={msg.mission_state})"
    return kind


def tokens(msgs: list[Any]) -> str:
    return " ".join(token(m) for m in msgs)


HOME = (47.397742, 8.545594)


def plan(n: int, *, shift: int = 0) -> list[MissionItem]:
    """n - 1 waypoints north of home, then a loiter: a mission PX4 takes (``shift`` varies it)."""
    lat, lon = HOME
    out = [MissionItem.waypoint(i, lat + 0.002 * (i + 1), lon + 0.0001 * shift, 100.0) for i in range(n - 1)]
    out.append(MissionItem.loiter(n - 1, lat + 0.002 * n, lon, 100.0, 80.0))
    return out


def upload(peer: Peer, items: list[MissionItem], source: tuple[int, int] = GCS, window_s: float = 1.0) -> list[Any]:
    """A well-behaved upload: every request answered until the final ACK; returns the replies."""
    seen: list[Any] = []
    peer.count(len(items), source)
    deadline = time.monotonic() + 10.0 / peer.speedup
    while time.monotonic() < deadline:
        got = peer.collect(window_s, until=lambda m: m.get_type() in ("MISSION_ACK", "MISSION_REQUEST",
                                                                      "MISSION_REQUEST_INT"))
        if not got:
            break
        seen += got
        last = got[-1]
        if last.get_type() == "MISSION_ACK":
            break
        if last.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            peer.item(items[last.seq], source)
    return seen


def download(peer: Peer, source: tuple[int, int] = GCS, legacy: bool = False) -> tuple[list[Any], list[Any]]:
    """A well-behaved download: (the replies, the items)."""
    seen: list[Any] = []
    peer.request_list(source)
    got = peer.collect(2.0, until=lambda m: m.get_type() in ("MISSION_COUNT", "MISSION_ACK"))
    seen += got
    counts = [m for m in got if m.get_type() == "MISSION_COUNT"]
    if not counts:
        return seen, []
    received = []
    for seq in range(counts[-1].count):
        peer.request(seq, source, legacy=legacy)
        got = peer.collect(2.0, until=lambda m: m.get_type() in ("MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_ACK"))
        seen += got
        its = [m for m in got if m.get_type() in ("MISSION_ITEM", "MISSION_ITEM_INT")]
        if not its:
            return seen, received
        received.append(its[-1])
    peer.ack(MissionResult.ACCEPTED, source)
    return seen, received
