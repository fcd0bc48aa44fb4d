"""The vehicle side of mission transfer, sans-IO, behaving like a given autopilot.

:class:`MissionServer` holds one plan per mission type, accepts uploads and serves downloads. How
it does so is a :class:`ServerBehaviour`; the profiles are what the real autopilots do, read in
their sources (and, for ArduPilot, checked against ArduPlane 4.7-dev SITL):

- :data:`ARDUPILOT` (``libraries/GCS_MAVLink/MissionItemProtocol.cpp``,
  ``MissionItemProtocol_Waypoints.cpp``, ``libraries/AP_Mission/AP_Mission.cpp``): requests items
  with the legacy MISSION_REQUEST; at MISSION_COUNT it truncates the stored mission and then writes
  each item *in place* as it arrives, so an abandoned upload leaves a partial mission; an item other
  than the expected one gets MISSION_ACK INVALID_SEQUENCE and the transfer stays open; it
  re-requests the expected item every 1 s and gives up after 8 s with OPERATION_CANCELLED; while it
  receives it answers a download with DENIED and another peer's MISSION_COUNT with DENIED; it
  ignores a GCS's cancel (MISSION_ACK is "not used"); an item when idle gets MISSION_ACK ERROR
  (``GCS_MAVLINK::handle_mission_item`` in ``GCS_Common.cpp``, a repeated last item too); downloads
  are stateless and report the float frame codes (3 for 6, 0 for 5) with degE7 x/y; it stores
  waypoint acceptance radii as bytes, loiter radii as integers and altitudes in centimetres.
- :data:`PX4` (``src/modules/mavlink/mavlink_mission.cpp``, ``MavlinkMissionManager``; checked
  against PX4 SITL, see ``docs/autopilots.md``): uploads go to the inactive one of two storage slots
  and switch over when complete (atomic); items are requested with the legacy MISSION_REQUEST until a
  MISSION_ITEM_INT (or MISSION_REQUEST_INT) switches the link to int mode (``_int_mode``); an
  unexpected item is ignored; re-request every 0.25 s; gives up silently after 5 s; a download
  during an upload is ignored, another peer's count gets ERROR, and a repeated count is honoured
  only before item 0 arrived; a count while a download is open gets ERROR (``IGN MISSION_COUNT:
  Busy``); when idle, a repeated last item is ACKed ACCEPTED and any other item gets ERROR — but
  only from the last transfer's partner, anyone else gets nothing (``partner id mismatch``); a
  download's requests must come in order (a repeat allowed), else ERROR; a clear while busy is
  ignored. It keeps only what ``mission_item_s`` holds (:mod:`lavlink.mavlink.px4_items`).
- :data:`IDEAL`: lavlink's own forgiving vehicle (atomic, re-requests at the transfer config's item
  timeout, serves the old plan during an upload), for unit tests of lavlink's machines only.

``validate`` can refuse an item with a MAV_MISSION_RESULT (the upload then ends with that NACK);
``capacity`` bounds the item count (NO_SPACE beyond it).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_MISSION,
)
from lavlink.mavlink.items import (
    GLOBAL_FRAMES,
    MAX_ALT_M,
    MissionItem,
    MissionType,
    float_frame,
)
from lavlink.mavlink.px4_items import store_like_px4
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import (
    NOTHING,
    PlanAccepted,
    PlanCleared,
    PlanWritten,
    Step,
    TransferConfig,
    UploadAborted,
    default_mav,
    mission_type_of,
    peer_of,
)

log = logging.getLogger(__name__)


def accept_any(item: MissionItem) -> MissionResult:
    return MissionResult.ACCEPTED


def check_like_an_autopilot(item: MissionItem) -> MissionResult:
    """What ArduPilot's ``mavlink_int_to_mission_cmd`` refuses: a position outside ±90°/±180°
    (INVALID_PARAM5_X / 6_Y), an altitude that is NaN or beyond 83 km (INVALID_PARAM7), a frame it
    cannot fly (UNSUPPORTED_FRAME). Non-finite parameters are refused as INVALID_PARAM1..4."""
    for i, name in enumerate(("param1", "param2", "param3", "param4")):
        if not math.isfinite(getattr(item, name)):
            return MissionResult(MissionResult.INVALID_PARAM1 + i)
    if item.mission_type is MissionType.MISSION and item.frame not in GLOBAL_FRAMES | {MAV_FRAME_MISSION}:
        return MissionResult.UNSUPPORTED_FRAME
    if item.frame in GLOBAL_FRAMES:
        if not -900_000_000 <= item.lat_e7 <= 900_000_000:
            return MissionResult.INVALID_PARAM5_X
        if not -1_800_000_000 <= item.lon_e7 <= 1_800_000_000:
            return MissionResult.INVALID_PARAM6_Y
    if not math.isfinite(item.alt_m) or abs(item.alt_m) >= MAX_ALT_M:
        return MissionResult.INVALID_PARAM7
    return MissionResult.ACCEPTED


def store_like_ardupilot(item: MissionItem) -> MissionItem:
    """The item as ArduPlane keeps it (``AP_Mission::mavlink_int_to_mission_cmd`` and back): a
    waypoint's acceptance (param2) and pass-by (param3) radii in one byte each and no hold time; a
    loiter's radius as a whole number of metres; altitudes in whole centimetres."""
    if item.mission_type is not MissionType.MISSION:
        return item
    alt = math.trunc(item.alt_m * 100.0) / 100.0
    if item.command == MAV_CMD_NAV_WAYPOINT:
        return replace(item, param1=0.0, param2=float(int(item.param2) & 0xFF),
                       param3=float(int(item.param3) & 0xFF), param4=0.0, alt_m=alt)
    if item.command == MAV_CMD_NAV_LOITER_UNLIM:
        radius = float(min(int(abs(item.param3)), 0xFFFF))
        return replace(item, param1=0.0, param2=0.0, param3=-radius if item.param3 < 0 else radius,
                       param4=0.0, alt_m=alt)
    return replace(item, alt_m=alt)


@dataclass(frozen=True)
class ServerBehaviour:
    """How one autopilot's mission server behaves (see the module docstring for the profiles)."""

    name: str
    writes_in_place: bool = False            # MISSION plans are truncated at the count, written item by item
    legacy_requests: bool = False            # request items with MISSION_REQUEST, not MISSION_REQUEST_INT
    nack_unexpected_item: bool = False       # INVALID_SEQUENCE for an item other than the expected (kept open)
    rerequest_s: float | None = None         # re-request the expected item after this silence (None: item_timeout_s)
    give_up_s: float | None = None           # abandon an upload after this silence (None: from the config)
    cancel_on_give_up: bool = True           # ... and say so with OPERATION_CANCELLED
    honours_cancel: bool = True              # a peer's OPERATION_CANCELLED ends its upload
    busy_download: str = "serve"             # a download during an upload: "deny" (ACK DENIED), "ignore", "serve" (the old plan)
    busy_count: MissionResult | None = MissionResult.DENIED   # another peer's count during an upload
    repeated_count_restarts: bool = True     # False (PX4): a repeated count restarts only before item 0 arrived
    float_frames_on_download: bool = False   # report global frames with their float codes (x/y stay degE7)
    ack_repeated_last_item: bool = True      # idle: a repeated last item is ACKed ACCEPTED (its ACK was lost)
    idle_item_nack: MissionResult | None = None   # idle: any other item is NACKed with this (None: ignored)
    partner_only: bool = False               # idle items are answered only from the last transfer's partner
    legacy_until_int: bool = False           # legacy requests until a MISSION_ITEM_INT/REQUEST_INT arrives (PX4)
    busy_download_count: MissionResult | None = None   # a count while a download is open (None: it starts the upload)
    download_nack: MissionResult = MissionResult.INVALID_SEQUENCE   # a download's request out of order
    stateless_download: bool = False         # serve any item at any time, without a download session
    download_in_order: bool = False          # a download's requests must be the next item or a repeat
    store: Callable[[MissionItem], MissionItem] = field(default=lambda item: item, repr=False)

    def __post_init__(self) -> None:
        if self.busy_download not in ("deny", "ignore", "serve"):
            raise ValueError(f"busy_download must be deny, ignore or serve, not {self.busy_download!r}")


ARDUPILOT = ServerBehaviour(
    "ardupilot", writes_in_place=True, legacy_requests=True, nack_unexpected_item=True, rerequest_s=1.0,
    give_up_s=8.0, honours_cancel=False, busy_download="deny", busy_count=MissionResult.DENIED,
    float_frames_on_download=True, ack_repeated_last_item=False, idle_item_nack=MissionResult.ERROR,
    stateless_download=True,
    store=store_like_ardupilot)
PX4 = ServerBehaviour(
    "px4", rerequest_s=0.25, give_up_s=5.0, cancel_on_give_up=False, busy_download="ignore",
    busy_count=MissionResult.ERROR, repeated_count_restarts=False, download_in_order=True,
    idle_item_nack=MissionResult.ERROR, partner_only=True, legacy_until_int=True,
    busy_download_count=MissionResult.ERROR, download_nack=MissionResult.ERROR, store=store_like_px4)
IDEAL = ServerBehaviour("ideal")
BEHAVIOURS: dict[str, ServerBehaviour] = {b.name: b for b in (ARDUPILOT, PX4, IDEAL)}


@dataclass
class _Upload:
    peer: tuple[int, int]
    count: int
    received: list[MissionItem] = field(default_factory=list)
    next_request: float = 0.0   # when to re-request the expected item
    give_up: float = 0.0        # silence after which the upload is abandoned

    @property
    def expected(self) -> int:
        return len(self.received)


@dataclass
class _Download:
    peer: tuple[int, int]
    items: tuple[MissionItem, ...]
    next_seq: int = 0
    give_up: float = 0.0


class MissionServer:
    """The vehicle side: one plan per mission type, uploads in, downloads out."""

    def __init__(
        self,
        *,
        behaviour: ServerBehaviour = IDEAL,
        config: TransferConfig | None = None,
        mav: Any = None,
        capacity: int = 1000,
        types: Sequence[MissionType] = (MissionType.MISSION, MissionType.FENCE),
        validate: Callable[[MissionItem], MissionResult] = accept_any,
    ) -> None:
        self.behaviour = behaviour
        self.config = config or TransferConfig()
        self._mav = mav if mav is not None else default_mav()
        self.capacity = capacity
        self.types = frozenset(MissionType(t) for t in types)
        self.validate = validate
        self._plans: dict[MissionType, tuple[MissionItem, ...]] = {t: () for t in self.types}
        self._complete: dict[MissionType, bool] = {t: True for t in self.types}
        self._uploads: dict[MissionType, _Upload] = {}
        self._downloads: dict[MissionType, _Download] = {}
        # per type: (peer, count) of the last accepted upload, to answer a repeated last item
        self._last_accepted: dict[MissionType, tuple[tuple[int, int], int]] = {}
        self._int_mode = not behaviour.legacy_until_int   # PX4's _int_mode: this link's request flavour
        self._partner: tuple[int, int] | None = None       # the last transfer's peer (PX4's _transfer_partner)

    # -- what the vehicle holds --
    def plan(self, mission_type: MissionType = MissionType.MISSION) -> tuple[MissionItem, ...]:
        """The stored plan (on an in-place autopilot, during an upload: what has been written)."""
        return self._plans.get(MissionType(mission_type), ())

    def complete(self, mission_type: MissionType = MissionType.MISSION) -> bool:
        """False while the stored plan is a partial write (an in-place upload under way or abandoned)."""
        return self._complete.get(MissionType(mission_type), True)

    def set_plan(self, mission_type: MissionType, items: Sequence[MissionItem]) -> None:
        """Replace a plan locally (the vehicle puts its home at seq 0 this way)."""
        self._plans[MissionType(mission_type)] = tuple(items)

    def uploading(self, mission_type: MissionType = MissionType.MISSION) -> bool:
        return MissionType(mission_type) in self._uploads

    @property
    def deadline(self) -> float | None:
        times = [min(u.next_request, u.give_up) for u in self._uploads.values()]
        times += [d.give_up for d in self._downloads.values()]
        return min(times) if times else None

    # -- input --
    def receive(self, msg: Any, now: float) -> Step:
        """Feed one received message; unknown, stray or malformed ones are logged and dropped."""
        if msg is None:
            return NOTHING
        handler = _HANDLERS.get(msg.get_type())
        if handler is None:
            return NOTHING
        try:
            mtype = MissionType(mission_type_of(msg))
        except ValueError:
            log.warning("dropping %s with unknown mission_type %s", msg.get_type(), mission_type_of(msg))
            return NOTHING
        try:
            if mtype not in self.types:
                return self._ack(peer_of(msg), mtype, MissionResult.UNSUPPORTED)
            kind = msg.get_type()
            if self.behaviour.legacy_until_int and kind in _INT_SWITCHES:
                self._int_mode = _INT_SWITCHES[kind]   # PX4 follows the flavour the peer speaks
            return handler(self, msg, mtype, now)
        except (AttributeError, TypeError, ValueError, OverflowError) as exc:
            log.warning("dropping malformed %s: %s", msg.get_type(), exc)
            return NOTHING

    def poll(self, now: float) -> Step:
        step = NOTHING
        for mtype, up in list(self._uploads.items()):
            if now >= up.give_up:
                log.info("upload of %s from %s abandoned after silence", mtype.name, up.peer)
                del self._uploads[mtype]
                if self.behaviour.cancel_on_give_up:
                    step += self._ack(up.peer, mtype, MissionResult.OPERATION_CANCELLED)
                step += Step(events=(UploadAborted(mtype, MissionResult.TIMEOUT, up.peer),))
            elif now >= up.next_request:
                step += self._request(up, mtype, now)
        for mtype, down in list(self._downloads.items()):
            if now >= down.give_up:
                del self._downloads[mtype]   # the client went away; nothing to tell it
        return step

    # -- helpers --
    def _in_place(self, mtype: MissionType) -> bool:
        return self.behaviour.writes_in_place and mtype is MissionType.MISSION

    def _rerequest_s(self) -> float:
        b = self.behaviour
        return b.rerequest_s if b.rerequest_s is not None else self.config.item_timeout_s

    def _give_up_s(self) -> float:
        b = self.behaviour
        # longer than the client's own patience, so that a client sees its own clear TIMEOUT
        return b.give_up_s if b.give_up_s is not None else self.config.timeout_s * (self.config.retries + 2)

    def _ack(self, peer: tuple[int, int], mtype: MissionType, result: MissionResult) -> Step:
        return Step((self._mav.MAVLink_mission_ack_message(peer[0], peer[1], int(result), int(mtype)),))

    def _request(self, up: _Upload, mtype: MissionType, now: float) -> Step:
        up.next_request = now + self._rerequest_s()
        legacy = self.behaviour.legacy_requests or not self._int_mode
        cls = self._mav.MAVLink_mission_request_message if legacy else self._mav.MAVLink_mission_request_int_message
        return Step((cls(up.peer[0], up.peer[1], up.expected, int(mtype)),))

    def _abort(self, mtype: MissionType, up: _Upload, result: MissionResult) -> Step:
        del self._uploads[mtype]
        return self._ack(up.peer, mtype, result) + Step(events=(UploadAborted(mtype, result, up.peer),))

    def _written(self, mtype: MissionType) -> Step:
        return Step(events=(PlanWritten(mtype, self._plans[mtype]),))

    def _item_message(self, item: MissionItem, peer: tuple[int, int], legacy: bool) -> Any:
        frame = item.frame
        if self.behaviour.float_frames_on_download:
            frame = float_frame(frame)
        if legacy:
            return self._mav.MAVLink_mission_item_message(
                peer[0], peer[1], item.seq, float_frame(frame), item.command,
                item.current, item.autocontinue, item.param1, item.param2, item.param3, item.param4,
                item.lat_deg, item.lon_deg, item.alt_m, int(item.mission_type))
        msg = item.to_message(self._mav, peer[0], peer[1])
        msg.frame = frame
        return msg

    # -- handlers --
    def _on_count(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer, count = peer_of(msg), int(msg.count)
        b = self.behaviour
        current = self._uploads.get(mtype)
        if current is not None:
            if current.peer != peer and b.busy_count is not None:
                log.info("count from %s refused: an upload from %s is under way", peer, current.peer)
                return self._ack(peer, mtype, b.busy_count)
            if current.peer == peer and not b.repeated_count_restarts:
                if current.expected == 0:
                    return self._request(current, mtype, now)   # our first request was lost
                return self._ack(peer, mtype, MissionResult.ERROR)   # busy: the upload goes on
            del self._uploads[mtype]   # the same peer starts over
        if mtype in self._downloads and b.busy_download_count is not None:
            log.info("count from %s refused: a download is open", peer)
            return self._ack(peer, mtype, b.busy_download_count)
        if count > self.capacity:
            return self._ack(peer, mtype, MissionResult.NO_SPACE)
        self._downloads.pop(mtype, None)
        self._partner = peer
        step = NOTHING
        if self._in_place(mtype) and len(self._plans[mtype]) > count:
            self._plans[mtype] = self._plans[mtype][:count]   # AP_Mission::truncate
            self._complete[mtype] = count == 0
            step = self._written(mtype)
        if count == 0:
            self._plans[mtype] = ()
            self._complete[mtype] = True
            self._last_accepted.pop(mtype, None)
            return step + self._ack(peer, mtype, MissionResult.ACCEPTED) + Step(events=(PlanCleared(mtype, peer),))
        up = _Upload(peer, count, give_up=now + self._give_up_s())
        self._uploads[mtype] = up
        if self._in_place(mtype):
            self._complete[mtype] = False
        return step + self._request(up, mtype, now)

    def _on_item(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer, seq = peer_of(msg), int(msg.seq)
        b = self.behaviour
        up = self._uploads.get(mtype)
        if up is None:
            last = self._last_accepted.get(mtype)
            if b.partner_only and peer != self._partner:
                log.debug("MISSION_ITEM %d from %s, who is not the last transfer's partner", seq, peer)
                return NOTHING
            if b.ack_repeated_last_item and last is not None and last == (peer, seq + 1):
                return self._ack(peer, mtype, MissionResult.ACCEPTED)   # the client missed our final ACK
            log.debug("stray MISSION_ITEM %d of %s from %s", seq, mtype.name, peer)
            return self._ack(peer, mtype, b.idle_item_nack) if b.idle_item_nack is not None else NOTHING
        if up.peer != peer:
            log.debug("MISSION_ITEM %d from %s during %s's upload", seq, peer, up.peer)
            return self._ack(peer, mtype, MissionResult.DENIED) if b.busy_count is not None and b.nack_unexpected_item else NOTHING
        if seq != up.expected:
            if b.nack_unexpected_item:
                return self._ack(peer, mtype, MissionResult.INVALID_SEQUENCE)   # and the transfer stays open
            if seq > up.expected and b.rerequest_s is None:
                return self._request(up, mtype, now)   # dropped: ask for the expected one now
            return NOTHING
        item = MissionItem.from_message(msg)
        verdict = self.validate(item)
        if verdict is not MissionResult.ACCEPTED:
            log.info("item %d of %s refused: %s", seq, mtype.name, verdict.name)
            return self._abort(mtype, up, verdict)
        item = b.store(item)
        up.received.append(item)
        up.give_up = now + self._give_up_s()
        step = NOTHING
        if self._in_place(mtype):
            plan = list(self._plans[mtype])
            if seq < len(plan):
                plan[seq] = item
            else:
                plan.append(item)
            self._plans[mtype] = tuple(plan)
            step = self._written(mtype)
        if up.expected < up.count:
            return step + self._request(up, mtype, now)
        del self._uploads[mtype]
        plan_now = tuple(up.received)
        self._plans[mtype] = plan_now
        self._complete[mtype] = True
        self._last_accepted[mtype] = (peer, up.count)
        return step + self._ack(peer, mtype, MissionResult.ACCEPTED) + Step(events=(PlanAccepted(mtype, plan_now, peer),))

    def _busy_answer(self, peer: tuple[int, int], mtype: MissionType) -> Step | None:
        """What a download request gets while an upload is under way (None: serve it)."""
        mode = self.behaviour.busy_download
        if mtype not in self._uploads or mode == "serve":
            return None
        return self._ack(peer, mtype, MissionResult.DENIED) if mode == "deny" else NOTHING

    def _on_request_list(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer = peer_of(msg)
        busy = self._busy_answer(peer, mtype)
        if busy is not None:
            return busy
        open_download = self._downloads.get(mtype)
        if self.behaviour.partner_only and open_download is not None and open_download.peer != peer:
            return NOTHING            # "Mission download request ignored, already active"
        plan = self._plans[mtype]
        self._partner = peer
        if plan and not self.behaviour.stateless_download:
            self._downloads[mtype] = _Download(peer, plan, give_up=now + self._give_up_s())
        return Step((self._mav.MAVLink_mission_count_message(peer[0], peer[1], len(plan), int(mtype)),))

    def _on_request(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer, seq = peer_of(msg), int(msg.seq)
        busy = self._busy_answer(peer, mtype)
        if busy is not None:
            return busy
        legacy = msg.get_type() == "MISSION_REQUEST"
        if self.behaviour.stateless_download:
            plan = self._plans[mtype]
            if not 0 <= seq < len(plan):
                return Step((self._mav.MAVLink_mission_count_message(peer[0], peer[1], len(plan), int(mtype)),)) \
                    + self._ack(peer, mtype, MissionResult.ERROR)
            return Step((self._item_message(plan[seq], peer, legacy),))
        down = self._downloads.get(mtype)
        if down is None or down.peer != peer:
            log.debug("stray MISSION_REQUEST %d of %s from %s", seq, mtype.name, peer)
            return NOTHING
        out_of_order = self.behaviour.download_in_order and seq not in (down.next_seq, down.next_seq - 1)
        if not 0 <= seq < len(down.items) or out_of_order:
            del self._downloads[mtype]
            return self._ack(peer, mtype, self.behaviour.download_nack)
        down.next_seq = max(down.next_seq, seq + 1)
        down.give_up = now + self._give_up_s()
        return Step((self._item_message(down.items[seq], peer, legacy),))

    def _on_ack(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer = peer_of(msg)
        down = self._downloads.get(mtype)
        if down is not None and down.peer == peer:
            del self._downloads[mtype]
            return NOTHING
        up = self._uploads.get(mtype)
        if (up is not None and up.peer == peer and self.behaviour.honours_cancel
                and int(msg.type) == MissionResult.OPERATION_CANCELLED):
            del self._uploads[mtype]
            return Step(events=(UploadAborted(mtype, MissionResult.OPERATION_CANCELLED, peer),))
        return NOTHING

    def _on_clear(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer = peer_of(msg)
        if mtype in self._uploads or (self.behaviour.partner_only and mtype in self._downloads):
            # ArduPilot: "success = !receiving"; PX4 ignores a clear unless idle (its download too)
            return self._ack(peer, mtype, MissionResult.ERROR) if self.behaviour.busy_download == "deny" else NOTHING
        self._downloads.pop(mtype, None)
        self._plans[mtype] = ()
        self._complete[mtype] = True
        self._last_accepted.pop(mtype, None)
        return self._ack(peer, mtype, MissionResult.ACCEPTED) + Step(events=(PlanCleared(mtype, peer),))


#: PX4: the message kinds that set a link's int mode (True) or float mode (False)
_INT_SWITCHES = {"MISSION_ITEM_INT": True, "MISSION_REQUEST_INT": True, "MISSION_ITEM": False,
                 "MISSION_REQUEST": False}

_HANDLERS: dict[str, Callable[[MissionServer, Any, MissionType, float], Step]] = {
    "MISSION_COUNT": MissionServer._on_count,
    "MISSION_ITEM_INT": MissionServer._on_item,
    "MISSION_ITEM": MissionServer._on_item,
    "MISSION_REQUEST_LIST": MissionServer._on_request_list,
    "MISSION_REQUEST_INT": MissionServer._on_request,
    "MISSION_REQUEST": MissionServer._on_request,
    "MISSION_ACK": MissionServer._on_ack,
    "MISSION_CLEAR_ALL": MissionServer._on_clear,
}
