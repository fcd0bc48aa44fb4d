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
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from lavlink.mavlink.dialect import load
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_DO_SET_MISSION_CURRENT,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAV_PARAM_TYPE_INT32,
    MAV_TYPE_GCS,
    MAVLink_message,
)
from lavlink.mavlink.items import MissionItem, deg_to_e7
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.px4_wire import bytewise_float, decode_event, param_int
from lavlink.mavlink.result import MissionResult

mav = load()
GCS = (255, 190)            # the ground station a case speaks as
OTHER = (254, 190)          # a second ground station on the same link
MISSION_REPLIES = {"MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM",
                   "MISSION_ITEM_INT", "COMMAND_ACK"}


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

    def __init__(self, link: MavLink, vehicle: tuple[int, int], speedup: float = 1.0, *,
                 fresh_url: str | None = None, owns_link: bool = False) -> None:
        self.link, self.vehicle, self.speedup = link, vehicle, speedup
        self.fresh_url = fresh_url          # a URL that opens another socket to the vehicle's port
        self._owns_link = owns_link
        self.sub = link.subscribe()

    def fresh(self) -> Peer:
        """Another ground station's peer on a socket of its own (same ids)."""
        assert self.fresh_url is not None, "this peer cannot open another socket"
        link = MavLink(self.fresh_url, source_system=self.link.source_system,
                       source_component=self.link.source_component, heartbeat=None).start()
        return Peer(link, self.vehicle, self.speedup, owns_link=True)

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
            kind = msg.get_type()
            if kind.startswith("UNKNOWN_"):       # pymavlink leaves an unknown frame's ids unset
                event = decode_event(msg)
                source = event.source if event is not None else None
            else:
                source = (msg.get_srcSystem(), msg.get_srcComponent())
            if source != self.vehicle:
                continue
            msg.arrived_s = time.monotonic()
            if kind in kinds:
                out.append(msg)
                if until is not None and until(msg):
                    break
        return out

    def close(self) -> None:
        self.sub.close()
        if self._owns_link:
            self.link.close()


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
    """The tokens of ``msgs``, a token repeated at once written once (the vehicle re-requests an
    item every 0.25 s: how many repeats cross an answer depends on the load, not the protocol)."""
    out: list[str] = []
    for m in msgs:
        t = token(m)
        if not out or out[-1] != t:
            out.append(t)
    return " ".join(out)


HOME = (47.397742, 8.545594)


def blind_upload(peer: Peer, items: list[MissionItem], source: tuple[int, int], gap_s: float = 0.05) -> None:
    """An upload by ``source``, whose replies this link cannot see (they are addressed to another
    system): the count, then each item in order, ``gap_s`` apart (a vehicle takes the expected
    item whether it asked for it yet or not)."""
    peer.count(len(items), source)
    for it in items:
        time.sleep(gap_s / peer.speedup)
        peer.item(it, source)
    time.sleep(gap_s / peer.speedup)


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


# --- the cases ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One scripted exchange; ``play(peer)`` returns its observation."""

    name: str
    what: str                                   # the row of the table
    play: Callable[[Peer], str]
    params: dict[str, int] = field(default_factory=dict)   # PX4 parameters the case needs (PARAM_SET first)


CASES: dict[str, Case] = {}


def case(what: str, **params: int) -> Callable[[Callable[[Peer], str]], Callable[[Peer], str]]:
    def register(fn: Callable[[Peer], str]) -> Callable[[Peer], str]:
        CASES[fn.__name__] = Case(fn.__name__, what, fn, dict(params))
        return fn
    return register


def _answer_until(peer: Peer, items: list[MissionItem], stop_seq: int) -> list[Any]:
    """Count, then answer requests up to (not including) item ``stop_seq``; returns what came."""
    seen: list[Any] = []
    peer.count(len(items))
    for _ in range(stop_seq + 1):
        got = peer.collect(1.0, until=lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"))
        seen += got
        reqs = [m for m in got if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
        if not reqs or reqs[-1].seq >= stop_seq:
            break
        peer.item(items[reqs[-1].seq])
    return seen


@case("a fresh vehicle's first upload: the request flavour")
def first_upload(peer: Peer) -> str:
    return tokens(upload(peer, plan(3)))


@case("a later upload (after a MISSION_ITEM_INT)")
def later_upload(peer: Peer) -> str:
    upload(peer, plan(3))
    return tokens(upload(peer, plan(3, shift=1)))


@case("seq 0 on download: a real item, not home")
def seq0_is_an_item(peer: Peer) -> str:
    sent = plan(3)
    upload(peer, sent)
    _, got = download(peer)
    first = "the first waypoint" if got and int(got[0].x) == sent[0].lat_e7 else "something else"
    return f"{len(got)} items, item 0 is {first}"


@case("frames on download (int and legacy requests)")
def download_frames(peer: Peer) -> str:
    lat, lon = HOME
    sent = [MissionItem.waypoint(0, lat + 0.001, lon, 100.0),
            MissionItem(1, MAV_CMD_NAV_WAYPOINT, deg_to_e7(lat + 0.002), deg_to_e7(lon), 588.0, frame=MAV_FRAME_GLOBAL_INT),
            MissionItem.loiter(2, lat + 0.003, lon, 100.0, 80.0)]
    upload(peer, sent)
    seen, _ = download(peer)
    legacy, got = download(peer, legacy=True)
    degrees = "degrees" if got and abs(got[0].x - (lat + 0.001)) < 1e-4 else "not degrees"
    return f"int: {tokens([m for m in seen if m.get_type() == 'MISSION_ITEM_INT'])}; " \
           f"legacy: {tokens([m for m in legacy if m.get_type() == 'MISSION_ITEM'])} x/y in {degrees}"


@case("what comes back of a waypoint's and a loiter's parameters")
def stored_values(peer: Peer) -> str:
    lat, lon = HOME
    sent = [MissionItem(0, MAV_CMD_NAV_WAYPOINT, deg_to_e7(lat + 0.001), deg_to_e7(lon), 100.0, 5.0, 12.0, 30.0, -90.0),
            MissionItem(1, MAV_CMD_NAV_LOITER_UNLIM, deg_to_e7(lat + 0.002), deg_to_e7(lon), 100.0, 1.0, 2.0, -150.0, 45.0)]
    upload(peer, sent)
    _, got = download(peer)
    return "; ".join(f"{m.command}: {m.param1:g} {m.param2:g} {m.param3:g} {m.param4:g}" for m in got)


@case("an item in a terrain frame")
def unsupported_frame(peer: Peer) -> str:
    lat, lon = HOME
    it = MissionItem(0, MAV_CMD_NAV_WAYPOINT, deg_to_e7(lat + 0.001), deg_to_e7(lon), 100.0,
                     frame=MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
    return tokens(upload(peer, [it]))


@case("a command the mission manager does not know (NAV_SPLINE_WAYPOINT)")
def unsupported_command(peer: Peer) -> str:
    lat, lon = HOME
    it = MissionItem(0, 82, deg_to_e7(lat + 0.001), deg_to_e7(lon), 100.0)
    return tokens(upload(peer, [it]))


@case("a duplicate item during an upload")
def duplicate_item(peer: Peer) -> str:
    items = plan(3)
    _answer_until(peer, items, 1)                   # item 0 sent, item 1 asked for
    peer.item(items[0])
    return tokens(peer.collect(0.1)) or "nothing"


@case("an item ahead of the one asked for")
def item_ahead(peer: Peer) -> str:
    items = plan(3)
    _answer_until(peer, items, 1)
    peer.item(items[2])
    return tokens(peer.collect(0.1)) or "nothing"


@case("a silent ground station: re-requests and the give-up")
def silence(peer: Peer) -> str:
    peer.count(3)
    got = peer.collect(7.0)
    times = [m.arrived_s for m in got if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
    gaps = sorted(b - a for a, b in zip(times, times[1:]))
    gap = gaps[len(gaps) // 2] * peer.speedup if gaps else math.nan
    span = (times[-1] - times[0]) * peer.speedup if len(times) > 1 else 0.0
    acks = [m for m in got if m.get_type() == "MISSION_ACK"]
    return f"re-requests every {round(gap / 0.05) * 0.05:.2f} s for {round(span):.0f} s, then {tokens(acks) or 'nothing'}"


@case("the count again before item 0")
def count_again_before_item0(peer: Peer) -> str:
    peer.count(3)
    first = peer.collect(0.1, until=lambda m: m.get_type().startswith("MISSION_REQUEST"))
    peer.count(3)
    return tokens(first + peer.collect(0.1, until=lambda m: m.get_type().startswith("MISSION_REQUEST")))


@case("the count again after item 0")
def count_again_after_item0(peer: Peer) -> str:
    items = plan(3)
    _answer_until(peer, items, 1)
    peer.count(3)
    got = peer.collect(0.1, until=lambda m: m.get_type() == "MISSION_ACK")
    peer.item(items[1])                              # the upload goes on?
    nxt = peer.collect(0.2, until=lambda m: m.get_type().startswith("MISSION_REQUEST") and m.seq == 2)
    return f"{tokens(got)}; then item 1 -> {tokens(nxt) or 'nothing'}"


@case("idle: the last item again (its ACK lost)")
def last_item_again(peer: Peer) -> str:
    items = plan(3)
    upload(peer, items)
    peer.item(items[2])
    return tokens(peer.collect(0.3)) or "nothing"


@case("idle: another item from the last transfer's partner")
def idle_item(peer: Peer) -> str:
    items = plan(3)
    upload(peer, items)
    peer.item(items[0])
    return tokens(peer.collect(0.3)) or "nothing"


@case("idle: an item from another ground station")
def idle_item_from_another(peer: Peer) -> str:
    # this link speaks as the other station: the upload before is OTHER's, done blind
    items = plan(3)
    blind_upload(peer, items, OTHER)
    peer.drain()
    peer.item(items[0])
    return tokens(peer.collect(0.3)) or "nothing"


@case("a download request during an upload")
def download_during_upload(peer: Peer) -> str:
    _answer_until(peer, plan(3), 1)
    peer.request_list()
    return tokens(peer.collect(0.1)) or "nothing"


@case("another ground station's count during an upload")
def count_from_another_during_upload(peer: Peer) -> str:
    # this link speaks as the intruder; the upload under way is OTHER's, done blind
    items = plan(3)
    peer.count(3, OTHER)
    time.sleep(0.05 / peer.speedup)
    peer.item(items[0], OTHER)
    time.sleep(0.05 / peer.speedup)
    peer.drain()
    peer.count(2)
    got = peer.collect(0.1, until=lambda m: m.get_type() == "MISSION_ACK")
    for it in items[1:]:
        time.sleep(0.05 / peer.speedup)
        peer.item(it, OTHER)
    time.sleep(0.1 / peer.speedup)
    _, held = download(peer)
    ours = "the other's upload completed" if [int(m.x) for m in held] == [it.lat_e7 for it in items] else \
        f"the vehicle holds {len(held)} items"
    return f"{tokens(got) or 'nothing'}; {ours}"


@case("a second udpout socket after the first (PX4 answers the first UDP sender only)")
def second_socket(peer: Peer) -> str:
    upload(peer, plan(3))
    other = peer.fresh()
    try:
        seen, _ = download(other)
        return f"the first socket's upload: done; the second socket's download: {tokens(seen) or 'nothing'}"
    finally:
        other.close()


def _open_download(peer: Peer) -> None:
    """A 3-item mission on the vehicle, and a download of it begun (its count received)."""
    upload(peer, plan(3))
    peer.request_list()
    peer.collect(0.2, until=lambda m: m.get_type() == "MISSION_COUNT")


@case("a count while a download is open (its final ACK not yet sent)")
def count_during_download(peer: Peer) -> str:
    _open_download(peer)
    peer.count(3)
    return tokens(peer.collect(0.1)) or "nothing"


@case("a download request out of order")
def download_out_of_order(peer: Peer) -> str:
    _open_download(peer)
    peer.request(2)
    return tokens(peer.collect(0.2)) or "nothing"


@case("a download request repeated")
def download_repeat(peer: Peer) -> str:
    _open_download(peer)
    peer.request(0)
    peer.request(0)
    got = peer.collect(0.2)
    served = [m for m in got if m.get_type() == "MISSION_ITEM_INT" and m.seq == 0]
    return f"item 0 sent {len(served)} times; other answers: {tokens([m for m in got if m not in served]) or 'none'}"


@case("a download right after an upload")
def download_after_upload(peer: Peer) -> str:
    upload(peer, plan(3))
    peer.request_list()
    return tokens(peer.collect(1.0, until=lambda m: m.get_type() == "MISSION_COUNT")) or "nothing"


@case("a clear during an upload, and when idle")
def clear(peer: Peer) -> str:
    _answer_until(peer, plan(3), 1)
    peer.clear()
    busy = tokens(peer.collect(0.1)) or "nothing"
    peer.collect(6.0)                                # the upload times out
    peer.clear()
    return f"busy: {busy}; idle: {tokens(peer.collect(0.3)) or 'nothing'}"


@case("the ground station cancels an upload")
def cancel(peer: Peer) -> str:
    items = plan(3)
    _answer_until(peer, items, 1)
    peer.ack(MissionResult.OPERATION_CANCELLED)
    peer.collect(0.1)
    acks = [m for m in upload(peer, items) if m.get_type() == "MISSION_ACK"]
    return f"then a new upload: {tokens(acks) or 'nothing'}"


@case("MISSION_CURRENT with no mission, and how often it comes")
def current_empty(peer: Peer) -> str:
    got = peer.collect(3.5, kinds={"MISSION_CURRENT"})
    gaps = sorted(b.arrived_s - a.arrived_s for a, b in zip(got, got[1:]))
    every = round(gaps[len(gaps) // 2] * peer.speedup) if gaps else math.nan
    return f"{token(got[-1])} mode={got[-1].mission_mode}, every {every:g} s" if got else "nothing"


@case("MISSION_CURRENT after a mission the navigator refuses (MIS_TKO_LAND_REQ 2, no landing)",
      MIS_TKO_LAND_REQ=2)
def current_refused(peer: Peer) -> str:
    upload(peer, plan(3))
    got = peer.collect(2.5, kinds={"MISSION_CURRENT", "STATUSTEXT", "UNKNOWN_410"})
    cur = [m for m in got if m.get_type() == "MISSION_CURRENT"]
    events = [e.refusal[0] for m in got if m.get_type() == "UNKNOWN_410"
              if (e := decode_event(m)) is not None and e.refusal is not None]
    texts = [m.text for m in got if m.get_type() == "STATUSTEXT" and "rejected" in m.text]
    return f"{token(cur[-1]) if cur else 'no MISSION_CURRENT'}; events {events}; statustext {texts}"


@case("MISSION_CURRENT after a mission it takes (MIS_TKO_LAND_REQ 0)", MIS_TKO_LAND_REQ=0)
def current_taken(peer: Peer) -> str:
    upload(peer, plan(3))
    got = peer.collect(2.5, kinds={"MISSION_CURRENT", "UNKNOWN_410"})
    cur = [m for m in got if m.get_type() == "MISSION_CURRENT"]
    events = [e for m in got if m.get_type() == "UNKNOWN_410" if (e := decode_event(m)) is not None and e.refusal]
    return f"{token(cur[-1]) if cur else 'no MISSION_CURRENT'}; {len(events)} refusal events"


@case("MAV_CMD_DO_SET_MISSION_CURRENT", MIS_TKO_LAND_REQ=0)
def set_current_command(peer: Peer) -> str:
    upload(peer, plan(3))
    peer.command(MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    got = peer.collect(1.5, kinds={"COMMAND_ACK", "MISSION_CURRENT"})
    return tokens([m for m in got if m.get_type() == "COMMAND_ACK"]) + \
        f"; current {sorted({m.seq for m in got if m.get_type() == 'MISSION_CURRENT'})}"


@case("MISSION_SET_CURRENT", MIS_TKO_LAND_REQ=0)
def set_current_message(peer: Peer) -> str:
    upload(peer, plan(3))
    peer.collect(1.2, kinds={"MISSION_CURRENT"})
    peer.send(mav.MAVLink_mission_set_current_message(*peer.vehicle, 2))
    got = peer.collect(1.5, kinds={"COMMAND_ACK", "MISSION_ACK", "MISSION_CURRENT"},
                       until=lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == 2)
    acks = [m for m in got if m.get_type() != "MISSION_CURRENT"]
    reached = any(m.get_type() == "MISSION_CURRENT" and m.seq == 2 for m in got)
    return f"answer: {tokens(acks) or 'none'}; MISSION_CURRENT reports 2: {'yes' if reached else 'no'}"


@case("an uploaded item flagged current", MIS_TKO_LAND_REQ=0)
def current_flag(peer: Peer) -> str:
    items = [replace(it, current=int(it.seq == 1)) for it in plan(3)]
    upload(peer, items)
    got = peer.collect(1.5, kinds={"MISSION_CURRENT"})
    return f"current {sorted({m.seq for m in got})}"


@case("the same mission again after set-current to 2 (then flagged current at 3), then a changed one",
      MIS_TKO_LAND_REQ=0)
def reupload_keeps_current(peer: Peer) -> str:
    K = {"MISSION_CURRENT"}
    upload(peer, plan(4))
    peer.collect(1.2, kinds=K)
    peer.send(mav.MAVLink_mission_set_current_message(*peer.vehicle, 2))
    peer.collect(2.0, kinds=K, until=lambda m: m.seq == 2)
    upload(peer, plan(4))
    same = peer.collect(2.2, kinds=K)
    upload(peer, [replace(it, current=int(it.seq == 3)) for it in plan(4)])
    flagged = peer.collect(2.2, kinds=K)
    upload(peer, plan(4, shift=3))
    changed = peer.collect(2.2, kinds=K)
    seqs = [sorted({m.seq for m in got}) for got in (same, flagged, changed)]
    return f"same: current {seqs[0]}; same flagged 3: current {seqs[1]}; changed: current {seqs[2]}"


@case("PARAM_REQUEST_READ of MIS_TKO_LAND_REQ and FW_LND_ANG (airframe defaults)")
def params(peer: Peer) -> str:
    peer.send(mav.MAVLink_param_request_read_message(*peer.vehicle, b"MIS_TKO_LAND_REQ", -1))
    a = peer.collect(1.0, kinds={"PARAM_VALUE"}, until=lambda m: True)
    peer.send(mav.MAVLink_param_request_read_message(*peer.vehicle, b"FW_LND_ANG", -1))
    b = peer.collect(1.0, kinds={"PARAM_VALUE"}, until=lambda m: True)
    return tokens(a + b)


def set_params(peer: Peer, params: dict[str, int]) -> None:
    """PARAM_SET each INT32 parameter (PX4 takes it bytewise) and wait for its echo."""
    for name, value in params.items():
        for _ in range(3):
            peer.send(mav.MAVLink_param_set_message(*peer.vehicle, name.encode(), bytewise_float(value),
                                                    MAV_PARAM_TYPE_INT32))
            echo = peer.collect(1.0, kinds={"PARAM_VALUE"}, until=lambda m: m.param_id == name)
            if any(m.param_id == name and param_int(m) == value for m in echo):
                break
        else:
            raise AssertionError(f"the vehicle did not take {name} = {value}")


#: What the real PX4 answered (PX4 main 752ecd3d of 2025-07-24, SIH fixed-wing, airframe 10041, on its
#: API link, udp 14580+i; each case on a freshly started instance; ``tests/test_real_px4.py`` plays
#: them again). The profile answers the same, except where :data:`PROFILE_DIFFERS` says.
REAL: dict[str, str] = {
    "first_upload": "REQ(0) REQ_INT(1) REQ_INT(2) ACK(ACCEPTED)",
    "later_upload": "REQ_INT(0) REQ_INT(1) REQ_INT(2) ACK(ACCEPTED)",
    "seq0_is_an_item": "3 items, item 0 is the first waypoint",
    "download_frames": "int: ITEM_INT(0,frame=6) ITEM_INT(1,frame=5) ITEM_INT(2,frame=6); "
                       "legacy: ITEM(0,frame=3) ITEM(1,frame=0) ITEM(2,frame=3) x/y in degrees",
    "stored_values": "16: 5 12 0 270; 17: 0 0 -150 45",
    "unsupported_frame": "REQ(0) ACK(UNSUPPORTED_FRAME)",
    "unsupported_command": "REQ(0) ACK(UNSUPPORTED)",
    "duplicate_item": "nothing",
    "item_ahead": "nothing",
    "silence": "re-requests every 0.25 s for 5 s, then nothing",
    "count_again_before_item0": "REQ(0)",
    "count_again_after_item0": "ACK(ERROR); then item 1 -> REQ_INT(2)",
    "last_item_again": "ACK(ACCEPTED)",
    "idle_item": "ACK(ERROR)",
    "idle_item_from_another": "nothing",
    "download_during_upload": "nothing",
    "count_from_another_during_upload": "ACK(ERROR); the other's upload completed",
    "second_socket": "the first socket's upload: done; the second socket's download: nothing",
    "count_during_download": "ACK(ERROR)",
    "download_out_of_order": "ACK(ERROR)",
    "download_repeat": "item 0 sent 2 times; other answers: none",
    "download_after_upload": "COUNT(3)",
    "clear": "busy: nothing; idle: ACK(ACCEPTED)",
    "cancel": "then a new upload: ACK(ACCEPTED)",
    "current_empty": "CURRENT(seq=0,total=65535,state=1) mode=2, every 1 s",
    "current_refused": "CURRENT(seq=0,total=3,state=1); events ['navigator_mis_land_missing']; statustext []",
    "current_taken": "CURRENT(seq=0,total=3,state=2); 0 refusal events",
    "set_current_command": "CMD_ACK(224,3); current [0]",
    "set_current_message": "answer: none; MISSION_CURRENT reports 2: yes",
    "current_flag": "current [1]",
    "reupload_keeps_current": "same: current [2]; same flagged 3: current [2]; changed: current [2]",
    "params": "PARAM(MIS_TKO_LAND_REQ,2) PARAM(FW_LND_ANG,5.0)",
}

#: Where the profile cannot answer as PX4 does, what it answers instead, and why.
PROFILE_DIFFERS: dict[str, tuple[str, str]] = {
    "second_socket": (
        "the first socket's upload: done; the second socket's download: COUNT(3) ITEM_INT(0,frame=6) "
        "ITEM_INT(1,frame=6) ITEM_INT(2,frame=6)",
        "PX4's UDP link sends everything to the first address that spoke to it, for as long as it runs "
        "(MavlinkReceiver::run, set_client_source_initialized); the SITL vehicle's link answers every "
        "sender (up to 16), as lavlink's udpin links do"),
}
