"""The bridge's answers to operator tools, sans-IO: what to say, never how to send it.

The operator's tools (``lavlink threat|target|status``, the MAVProxy module) send LAV_THREAT and
LAV_TARGET and ask for the threat picture and the status. :class:`Desk` decides the answers:

- **Commands.** Every LAV_THREAT/LAV_TARGET that reached the world thread (its signature checked,
  within the rate limit) gets an :class:`Ack` at once: accepted, or rejected with a
  ``LAV_REASON`` code and the ingestion's reason text. An accepted command is then followed by
  exactly one :class:`CycleReport`: the first planning cycle that planned a world holding the
  change (matched by the world's version, so a cycle superseded by a newer world is covered by
  the newer one), or why no cycle follows (nothing changed, the change is far from the route, the
  bridge cannot plan yet), or NO_RESULT after ``desk.report_wait_s``.
- **Requests.** LAV_THREAT_LIST_REQUEST gets one :class:`ThreatItem` per threat (one with
  ``count = 0`` for an empty picture); LAV_STATUS_REQUEST a :class:`StatusAnswer`, the recent
  cycles (:class:`CycleReport`) and the counters (:class:`CounterItem`). Each requester is answered
  at most every ``desk.request_interval_s`` per kind: a list answer is up to ``threats.max_count``
  frames, and must not become an amplifier.
- **Expiry.** A LAV_THREAT with ``ttl > 0`` expires that long after it was accepted;
  :meth:`Desk.expired` names the threats whose time ran out (the bridge removes them).

The desk is owned by the bridge's world thread and is told everything it needs: the message and
what ingestion made of it, the worlds before and after, the core's planning state at each tick,
the cycle outcomes. :func:`to_mavlink` turns an answer into a message of the lavlink dialect.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Any

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.desk_fleet import PlanPointItem, VehicleItem, VehicleView, plan_points, vehicle_items
from lavlink.bridge.ingest import Rejected
from lavlink.bridge.problem import missing_input
from lavlink.bridge.world import ThreatTrack, World, ZonePartHeld
from lavlink.bridge.zone_desk import ZoneItem, zone_items
from lavlink.bridge.zone_desk import command_text as zone_command_text
from lavlink.mavlink.lav_codes import (
    ACCEPTED,
    ADD_OR_UPDATE,
    AUTOPILOT_UNKNOWN,
    CLEAR_ALL,
    GROUP_DROPPED,
    GROUP_REJECTED,
    GROUP_SIGNING,
    KIND_CYCLE,
    KIND_NO_REPLAN,
    KIND_NO_RESULT,
    KIND_NOT_READY,
    MOVE,
    MSG_LAV_TARGET,
    ORIGIN_OPERATOR,
    ORIGIN_UNKNOWN,
    MSG_LAV_THREAT,
    MSG_LAV_ZONE,
    NO_UPLOAD,
    REASON_CODES,
    REASON_NONE,
    REASON_OTHER,
    REJECTED,
    REMOVE,
    SOURCE_ADSB,
    SOURCE_FENCE,
    SOURCE_LAV,
)

log = logging.getLogger(__name__)

ACTION_NAMES = {ADD_OR_UPDATE: "add", REMOVE: "remove", CLEAR_ALL: "clear", MOVE: "move"}
MAX_PENDING = 256               # accepted commands waiting for their cycle (the oldest is answered first)
MAX_REQUESTERS = 64             # requesters whose last request time is remembered
MAX_COUNTERS = 32


# --- the answers ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Ack:
    """LAV_ACK: a command accepted or rejected."""

    target: tuple[int, int]         # (system, component) of the command's sender
    command: int                    # its message id
    seq: int                        # its frame's sequence number
    threat_id: int
    action: int
    result: int                     # ACCEPTED | REJECTED
    reason: int                     # LAV_REASON (0 if accepted)
    changed: bool
    text: str
    detail: str = ""                # the rejection in full (LAV_ACK.detail): the value and the limit


@dataclass(frozen=True)
class CycleReport:
    """LAV_CYCLE: a planning cycle, or why none followed a command."""

    target: tuple[int, int]
    kind: int
    text: str
    command: int = 0
    seq: int = 0
    threat_id: int = 0
    request_id: int = 0
    index: int = 0
    count: int = 1
    cycle: int = 0
    state: int = 0
    upload: int = NO_UPLOAD
    on_vehicle: bool = False
    items: int = 0
    threats: int = 0
    cost: float = math.nan
    planning_ms: float = math.nan
    upload_ms: float = math.nan
    age_s: float = 0.0


@dataclass(frozen=True)
class ThreatItem:
    """LAV_THREAT_ITEM: one threat of the picture (``count = 0``: the picture is empty)."""

    target: tuple[int, int]
    request_id: int
    index: int
    count: int
    threat_id: int = 0
    source: int = SOURCE_LAV
    source_system: int = 0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    radius_m: float = 0.0
    degree: float = 0.0
    vel_north_mps: float = 0.0
    vel_east_mps: float = 0.0
    age_s: float = math.nan
    expires_in_s: float = math.nan


@dataclass(frozen=True)
class StatusAnswer:
    """LAV_STATUS: the bridge at a glance."""

    target: tuple[int, int]
    request_id: int
    uptime_s: float
    state: int
    cycles: int
    uploads_accepted: int
    uploads_failed: int
    infeasible: int
    errors: int
    holds: int
    mission_restores: int
    threats: int
    vehicle_lost: bool
    heartbeat_age_s: float
    autopilot: int
    custom_mode: int
    lat_deg: float
    lon_deg: float
    rel_alt_m: float
    position_valid: bool
    position_age_s: float
    mission_current: int
    target_lat_deg: float
    target_lon_deg: float
    target_valid: bool
    plan_cycle: int
    plan_items: int
    plan_cost: float
    rejected: int
    dropped: int
    signing_rejected: int
    listen_signed: bool
    vehicle_signed: bool
    fence_mirror: bool
    cycles_sent: int
    counters_sent: int
    vehicles_sent: int = 0
    target_origin: int = ORIGIN_UNKNOWN
    saved_target_lat_deg: float = 0.0       # the last run's target, when --target replaced it
    saved_target_lon_deg: float = 0.0
    saved_target_unused: bool = False


@dataclass(frozen=True)
class CounterItem:
    """LAV_COUNTER: one counter of a status answer."""

    target: tuple[int, int]
    request_id: int
    index: int
    count: int
    group: int
    name: str
    value: int


Answer = Ack | CycleReport | ThreatItem | StatusAnswer | CounterItem | VehicleItem | ZoneItem | PlanPointItem
#: the requests the desk answers
REQUESTS = ("LAV_THREAT_LIST_REQUEST", "LAV_STATUS_REQUEST", "LAV_ZONE_LIST_REQUEST", "LAV_PLAN_REQUEST")


@dataclass(frozen=True)
class CoreView:
    """What the desk needs of the core's planning state at a tick (after its last poll)."""

    world: World
    in_flight_version: int | None   # the world version of the job being planned/uploaded, if any
    replan_pending: bool            # the core has a replan waiting for its debounce
    not_ready: str | None           # why nothing can be planned yet (None: it can)


@dataclass(frozen=True)
class BridgeView:
    """What a status answer reports, gathered by the bridge (``stats`` is a BridgeStats snapshot)."""

    world: World
    stats: Any
    last_good: Any                  # the CycleOutcome whose mission the vehicle holds, or None
    uptime_s: float
    listen_signed: bool
    vehicle_signed: bool
    fence_mirror: bool = False
    vehicles: tuple[VehicleView, ...] = ()     # every vehicle of the fleet (LAV_VEHICLE_STATUS)


@dataclass
class _Pending:
    target: tuple[int, int]
    command: int
    seq: int
    threat_id: int
    version: int
    since_s: float


# --- the desk ------------------------------------------------------------------------------------

class Desk:
    """Answers for one bridge. Single-threaded: the world thread calls it."""

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        self._pending: OrderedDict[int, _Pending] = OrderedDict()
        self._next_pending = 0
        self._expiry: dict[str, float] = {}                    # threat key -> bridge-clock expiry time
        self._answered: OrderedDict[tuple[int, int, str], float] = OrderedDict()
        self._ended: OrderedDict[int, float] = OrderedDict()   # cycle -> when its outcome arrived
        self.throttled = 0
        self.target_origin = ORIGIN_UNKNOWN
        self.saved_target: Any = None       # the last run's target that --target replaced (status says so)

    def note_target(self, choice: Any) -> None:
        """Where the starting bridge's target came from (:class:`lavlink.bridge.persist.TargetChoice`)."""
        self.target_origin, self.saved_target = choice.origin, choice.saved_unused

    # --- commands ----------------------------------------------------------------------------------

    def on_command(self, msg: Any, outcome: Any, before: World, after: World, now_s: float) -> list[Answer]:
        """The answer to LAV_THREAT/LAV_TARGET/LAV_ZONE ``msg`` that ingestion turned into ``outcome``."""
        kind = msg.get_type()
        if kind not in ("LAV_THREAT", "LAV_TARGET", "LAV_ZONE"):
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        command = {"LAV_THREAT": MSG_LAV_THREAT, "LAV_TARGET": MSG_LAV_TARGET, "LAV_ZONE": MSG_LAV_ZONE}[kind]
        threat_id = int(msg.threat_id) if kind == "LAV_THREAT" else int(msg.zone_id) if kind == "LAV_ZONE" else 0
        action = int(msg.action) if kind != "LAV_TARGET" else 0
        seq = msg.get_seq()
        if isinstance(outcome, ZonePartHeld):     # a zone's part, its zone not complete: no cycle follows yet
            return [Ack(src, command, seq, threat_id, action, ACCEPTED, REASON_NONE, False,
                        zone_command_text(msg, outcome, before, after))]
        if isinstance(outcome, Rejected):
            return [Ack(src, command, seq, threat_id, action, REJECTED,
                        REASON_CODES.get(outcome.reason, REASON_OTHER), False, outcome.reason, outcome.detail)]
        if outcome is None:         # e.g. dropped as another system's; nothing to say
            return []
        changed = after.version != before.version
        text = zone_command_text(msg, outcome, before, after) if kind == "LAV_ZONE" else \
            _command_text(kind, msg, src, before, after)
        if kind == "LAV_THREAT":
            self._note_expiry(msg, src, now_s)
        elif changed:               # the operator's word replaces wherever the target came from
            self.target_origin, self.saved_target = ORIGIN_OPERATOR, None
        ack = Ack(src, command, seq, threat_id, action, ACCEPTED, REASON_NONE, changed, text)
        if not changed:
            return [ack, CycleReport(src, KIND_NO_REPLAN, "nothing changed: the plan in force stays",
                                     command=command, seq=seq, threat_id=threat_id)]
        self._pending[self._next_pending] = _Pending(src, command, seq, threat_id, after.version, now_s)
        self._next_pending += 1
        out: list[Answer] = [ack]
        while len(self._pending) > MAX_PENDING:
            _, old = self._pending.popitem(last=False)
            out.append(self._report(old, KIND_NO_RESULT, "too many commands waiting: no report"))
        return out

    def _note_expiry(self, msg: Any, src: tuple[int, int], now_s: float) -> None:
        key = f"lav:{src[0]}:{msg.threat_id}"
        if msg.action == CLEAR_ALL:
            for k in [k for k in self._expiry if k.startswith(f"lav:{src[0]}:")]:
                del self._expiry[k]
        elif msg.action == REMOVE:
            self._expiry.pop(key, None)
        elif msg.action == ADD_OR_UPDATE:
            ttl = float(getattr(msg, "ttl", 0.0))
            if ttl > 0:
                self._expiry[key] = now_s + ttl
            else:
                self._expiry.pop(key, None)
        # MOVE keeps the expiry

    def expired(self, world: World, now_s: float) -> list[str]:
        """Keys of the threats whose ttl ran out (forgotten here; the caller removes them)."""
        gone = [k for k, at in self._expiry.items() if at <= now_s or world.threat(k) is None]
        for k in gone:
            del self._expiry[k]
        return [k for k in gone if world.threat(k) is not None]

    def expires_in(self, key: str, now_s: float) -> float:
        at = self._expiry.get(key)
        return math.nan if at is None else max(0.0, at - now_s)

    # --- the core's progress -----------------------------------------------------------------------

    def tick(self, view: CoreView, now_s: float) -> list[Answer]:
        """Called at every world-thread turn, after the core's last poll: commands that no cycle
        will carry are answered now."""
        out: list[Answer] = []
        wait_s = self.config.desk.report_wait_s
        coming = view.replan_pending
        for pid, p in list(self._pending.items()):
            if now_s - p.since_s > wait_s:
                report = self._report(p, KIND_NO_RESULT, f"no cycle ended within {wait_s:g} s")
            elif coming or (view.in_flight_version is not None and view.in_flight_version >= p.version):
                continue            # a cycle with this change is waiting for its debounce, or running
            elif view.not_ready is not None:
                report = self._report(p, KIND_NOT_READY, f"cannot plan yet: {view.not_ready}")
            else:
                report = self._report(p, KIND_NO_REPLAN, "the change does not touch the route: the plan in force stays")
            out.append(report)
            del self._pending[pid]
        return out

    def on_outcome(self, outcome: Any, now_s: float) -> list[Answer]:
        """A cycle ended (never a superseded one: the bridge does not pass those on)."""
        cycle = outcome.job.cycle
        self._ended[cycle] = now_s
        while len(self._ended) > max(self.config.limits.outcomes_kept, 1):
            self._ended.popitem(last=False)
        version = outcome.job.world.version
        out: list[Answer] = []
        for pid, p in list(self._pending.items()):
            if version >= p.version:
                out.append(replace_target(cycle_report(outcome, p.target, 0.0), p))
                del self._pending[pid]
        return out

    def _report(self, p: _Pending, kind: int, text: str) -> CycleReport:
        return CycleReport(p.target, kind, text, command=p.command, seq=p.seq, threat_id=p.threat_id)

    @property
    def pending(self) -> int:
        return len(self._pending)

    # --- requests ----------------------------------------------------------------------------------

    def on_request(self, msg: Any, view: BridgeView, now_s: float) -> list[Answer]:
        """The answer to one of :data:`REQUESTS` ``msg`` (empty when throttled)."""
        kind = msg.get_type()
        if kind not in REQUESTS:
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if not self._may_answer(src, kind, now_s):
            return []
        rid = int(msg.request_id)
        if kind == "LAV_THREAT_LIST_REQUEST":
            return list(self.threat_items(view.world, src, rid, now_s))
        if kind == "LAV_ZONE_LIST_REQUEST":
            return list(zone_items(view.world, src, rid))
        if kind == "LAV_PLAN_REQUEST":
            return list(plan_points(list(view.vehicles), src, rid, int(msg.vehicle)))
        return self.status(view, src, rid, now_s)

    def _may_answer(self, src: tuple[int, int], kind: str, now_s: float) -> bool:
        key = (src[0], src[1], kind)
        last = self._answered.get(key)
        if last is not None and now_s - last < self.config.desk.request_interval_s:
            self.throttled += 1
            return False
        self._answered[key] = now_s
        self._answered.move_to_end(key)
        while len(self._answered) > MAX_REQUESTERS:
            self._answered.popitem(last=False)
        return True

    def threat_items(self, world: World, target: tuple[int, int], request_id: int, now_s: float) -> list[ThreatItem]:
        tracks = sorted(world.threats, key=_picture_order)
        if not tracks:
            return [ThreatItem(target, request_id, 0, 0)]
        stale_s = self.config.adsb.stale_s
        out = []
        for i, t in enumerate(tracks):
            source, system, tid = threat_identity(t.key)
            if source == SOURCE_FENCE:
                age, expires = math.nan, math.nan
            elif source == SOURCE_ADSB:
                age = now_s - t.stamp_s
                expires = max(0.0, stale_s - age)
            else:
                age, expires = now_s - t.stamp_s, self.expires_in(t.key, now_s)
            out.append(ThreatItem(target, request_id, i, len(tracks), tid, source, system, t.lat_deg, t.lon_deg,
                                  t.radius_m, t.degree, t.vel_north_mps, t.vel_east_mps, age, expires))
        return out

    def status(self, view: BridgeView, target: tuple[int, int], request_id: int, now_s: float) -> list[Answer]:
        s, w, good = view.stats, view.world, view.last_good
        recent = [o for o in s.outcomes if o.state >= 0][-self.config.desk.recent_cycles:]
        cycles = [cycle_report(o, target, now_s - self._ended.get(o.job.cycle, o.job.queued_s))
                  for o in recent]
        cycles = [replace(c, request_id=request_id, index=i, count=len(cycles)) for i, c in enumerate(cycles)]
        counters = _counters(s)[:MAX_COUNTERS]
        items = [CounterItem(target, request_id, i, len(counters), g, name, v) for i, (g, name, v) in enumerate(counters)]
        fleet = vehicle_items(list(view.vehicles), target, request_id, now_s, self._ended)
        v = w.vehicle
        plan = good.result if good is not None else None
        answer = StatusAnswer(
            target=target, request_id=request_id, uptime_s=view.uptime_s, state=int(s.state), cycles=s.cycles,
            uploads_accepted=s.uploads_accepted, uploads_failed=s.uploads_failed, infeasible=s.infeasible,
            errors=s.errors, holds=s.holds, mission_restores=s.mission_restores, threats=len(w.threats),
            vehicle_lost=bool(s.vehicle_lost),
            heartbeat_age_s=now_s - w.heartbeat_s if w.heartbeat_s is not None else math.nan,
            autopilot=w.vehicle_autopilot if w.vehicle_autopilot is not None else AUTOPILOT_UNKNOWN,
            custom_mode=w.vehicle_mode or 0,
            lat_deg=v.lat_deg if v else 0.0, lon_deg=v.lon_deg if v else 0.0, rel_alt_m=v.rel_alt_m if v else 0.0,
            position_valid=v is not None, position_age_s=now_s - v.stamp_s if v else math.nan,
            mission_current=w.mission_current if w.mission_current is not None else -1,
            target_lat_deg=w.target.lat_deg if w.target else 0.0, target_lon_deg=w.target.lon_deg if w.target else 0.0,
            target_valid=w.target is not None,
            plan_cycle=good.job.cycle if good is not None else 0,
            plan_items=len(good.mission.items) if good is not None and good.mission is not None else 0,
            plan_cost=float(plan.cost) if plan is not None else math.nan,
            rejected=sum(s.rejected.values()), dropped=sum(s.dropped.values()),
            signing_rejected=sum(st.rejected for st in s.signing.values()),
            listen_signed=view.listen_signed, vehicle_signed=view.vehicle_signed, fence_mirror=view.fence_mirror,
            cycles_sent=len(cycles), counters_sent=len(items), vehicles_sent=len(fleet),
            target_origin=self.target_origin if w.target is not None else ORIGIN_UNKNOWN,
            saved_target_lat_deg=self.saved_target.lat_deg if self.saved_target else 0.0,
            saved_target_lon_deg=self.saved_target.lon_deg if self.saved_target else 0.0,
            saved_target_unused=self.saved_target is not None)
        return [answer, *fleet, *cycles, *items]


# --- helpers -------------------------------------------------------------------------------------

def _picture_order(t: ThreatTrack) -> tuple[int, int, int]:
    source, system, tid = threat_identity(t.key)
    return source, system, tid


def threat_identity(key: str) -> tuple[int, int, int]:
    """(LAV_THREAT_SOURCE, source system, threat id) of a world threat key."""
    parts = key.split(":")
    try:
        if parts[0] == "lav" and len(parts) == 3:
            return SOURCE_LAV, int(parts[1]), int(parts[2])
        if parts[0] == "adsb" and len(parts) == 2:
            return SOURCE_ADSB, 0, int(parts[1], 16)
        if parts[0] == "fence" and len(parts) == 3:
            return SOURCE_FENCE, int(parts[1]), int(parts[2])     # the vehicle whose fence it is
    except ValueError:
        pass
    return SOURCE_LAV, 0, 0


def _command_text(kind: str, msg: Any, src: tuple[int, int], before: World, after: World) -> str:
    if kind == "LAV_TARGET":
        return "target set" if after.version != before.version else "target unchanged"
    key = f"lav:{src[0]}:{msg.threat_id}"
    if msg.action == CLEAR_ALL:
        n = len(before.threats) - len(after.threats)
        return f"cleared {n} threats of system {src[0]}"
    if msg.action == REMOVE:
        return f"threat {key} removed" if before.threat(key) is not None else f"no threat {key}: nothing removed"
    if msg.action == MOVE:
        return f"threat {key} moved"
    if before.threat(key) is None:
        return f"threat {key} added"
    return f"threat {key} updated" if after.version != before.version else f"threat {key} unchanged"


CYCLE_TEXT_CHARS = 80           # LAV_CYCLE.text


def cycle_text(outcome: Any, limit: int = CYCLE_TEXT_CHARS) -> str:
    """One line for people about a cycle outcome, with its triggers (like the bridge's STATUSTEXT),
    in at most ``limit`` characters: the triggers go first, then the figures, never the note (why
    the cycle ended so, and what the vehicle keeps)."""
    from lavlink.bridge.core import PlanState

    r, m = outcome.result, outcome.mission
    head = f"replan {outcome.job.cycle}: {PlanState.name(outcome.state)}"
    parts = [f"{len(outcome.job.world.threats)} threats"]
    if r is not None and r.feasible:
        parts.append(f"cost {r.cost:.1f}")
    if math.isfinite(outcome.planning_ms):
        parts.append(f"{outcome.planning_ms:.0f} ms")
    if m is not None and outcome.upload is not None:
        parts.append(f"{len(m.items)} items {outcome.upload.name}")
    note = f"; {outcome.note}" if outcome.note else ""
    triggers = f" ({', '.join(outcome.job.reasons)})"
    figures = f", {', '.join(parts)}"
    for text in (f"{head}{figures}{note}{triggers}", f"{head}{figures}{note}", f"{head}{note}{triggers}", f"{head}{note}"):
        if len(text) <= limit:
            return text
    return text[:limit - 3] + "..."


def cycle_report(outcome: Any, target: tuple[int, int], age_s: float) -> CycleReport:
    """The LAV_CYCLE of a cycle outcome (:class:`lavlink.bridge.core.CycleOutcome`)."""
    r, m = outcome.result, outcome.mission
    return CycleReport(
        target=target, kind=KIND_CYCLE, text=cycle_text(outcome), cycle=outcome.job.cycle, state=int(outcome.state),
        upload=int(outcome.upload) if outcome.upload is not None and outcome.uploaded else NO_UPLOAD,
        on_vehicle=bool(outcome.on_vehicle), items=len(m.items) if m is not None else 0,
        threats=len(outcome.job.world.threats), cost=float(r.cost) if r is not None else math.nan,
        planning_ms=float(outcome.planning_ms), upload_ms=float(outcome.upload_ms), age_s=max(0.0, age_s))


def replace_target(report: CycleReport, p: _Pending) -> CycleReport:
    return replace(report, target=p.target, command=p.command, seq=p.seq, threat_id=p.threat_id)


def _counters(stats: Any) -> list[tuple[int, str, int]]:
    out = [(GROUP_REJECTED, k, v) for k, v in sorted(stats.rejected.items())]
    out += [(GROUP_DROPPED, k, v) for k, v in sorted(stats.dropped.items())]
    for link, st in sorted(stats.signing.items()):
        for name in ("good", "unsigned_rejected", "wrong_key", "replayed"):
            out.append((GROUP_SIGNING, f"{link} {name}", int(getattr(st, name))))
    return out


def not_ready_reason(world: World, autopilot_known: bool) -> str | None:
    """Why the bridge cannot plan ``world`` yet (None: it can)."""
    if not autopilot_known:
        return "no HEARTBEAT of a known autopilot yet"
    missing = missing_input(world)
    return None if missing is None else f"no {missing} yet"
