"""The operator's side of the bridge's desk, sans-IO: what to send, how to read the answers.

An *exchange* is one question to the bridge and the answers that settle it; it never touches a
socket or a clock of its own (the caller passes the time), so the CLI (a blocking loop,
:mod:`lavlink.operator.client`) and the MAVProxy module (its idle task) drive the same code.

- :class:`CommandExchange`: one LAV_THREAT or LAV_TARGET; settled by the bridge's LAV_ACK
  (rejected: done) and then its LAV_CYCLE (the cycle the change led to, or why none did). The
  command is sent again (``resend_s``) while no LAV_ACK came: a lost frame costs a resend, and a
  resent command re-applies the same change. The answers are matched by message id, threat id and
  action (a sender's frame sequence numbers are not visible through lavlink's link layer).
- :class:`ListExchange`: LAV_THREAT_LIST_REQUEST until every LAV_THREAT_ITEM (``count``) arrived.
- :class:`StatusExchange`: LAV_STATUS_REQUEST until LAV_STATUS and the LAV_CYCLEs and LAV_COUNTERs
  it announces arrived (a threat list is asked for beside it: ``lavlink status`` shows both).

Answers become frozen dataclasses (:class:`AckInfo`, :class:`CycleInfo`, :class:`ThreatInfo`,
:class:`StatusInfo`, :class:`CounterInfo`); :func:`status_json` is the documented ``--json`` form.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from lavlink.mavlink.items import deg_to_e7
from lavlink.operator.fleet_status import AUTOPILOTS, VehicleInfo
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.lav_codes import (
    ACCEPTED,
    ADD_OR_UPDATE,
    CLEAR_ALL,
    GROUP_NAMES,
    KIND_CYCLE,
    KIND_NAMES,
    KIND_NO_REPLAN,
    KIND_NOT_READY,
    MOVE,
    MSG_LAV_TARGET,
    ORIGIN_NAMES,
    MSG_LAV_THREAT,
    NO_UPLOAD,
    PLAN_STATES,
    REASON_NAMES,
    REMOVE,
    SOURCE_NAMES,
)

ADD, CLEAR = ADD_OR_UPDATE, CLEAR_ALL       # the LAV_THREAT_ACTIONs as the operator's commands name them
#: LAV_CYCLE.upload (MAV_MISSION_RESULT) by name
MISSION_RESULTS = {int(r): r.name for r in MissionResult}   # LAV_CYCLE.upload carries lavlink's own outcomes too
RESEND_S = 1.0
_request_ids = itertools.count(int(time.time() * 1000) % 60000 + 1)


def _str(value: Any) -> str:
    if isinstance(value, bytes):
        value = value.decode("ascii", "replace")
    return str(value).rstrip("\x00")


def _nan(value: float) -> float | None:
    """JSON has no NaN: None stands for "none"."""
    return None if value is None or not math.isfinite(value) else float(value)


# --- commands ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ThreatCommand:
    """One LAV_THREAT: ``action`` ADD (all fields), MOVE (id, lat, lon), REMOVE (id) or CLEAR."""

    action: int
    threat_id: int = 0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    radius_m: float = 0.0
    degree: float = 1.0
    vel_north_mps: float = 0.0
    vel_east_mps: float = 0.0
    ttl_s: float = 0.0

    def message(self, mav: Any) -> Any:
        return mav.MAVLink_lav_threat_message(int(time.time() * 1e6), self.threat_id, self.action,
                                              deg_to_e7(self.lat_deg), deg_to_e7(self.lon_deg), self.radius_m,
                                              self.degree, self.vel_north_mps, self.vel_east_mps, self.ttl_s)

    def matches(self, command: int, threat_id: int, action: int) -> bool:
        return command == MSG_LAV_THREAT and threat_id == self.threat_id and action == self.action

    def describe(self) -> str:
        if self.action == CLEAR:
            return "threat clear"
        if self.action == REMOVE:
            return f"threat remove {self.threat_id}"
        if self.action == MOVE:
            return f"threat move {self.threat_id} to {self.lat_deg:.6f},{self.lon_deg:.6f}"
        return f"threat add {self.threat_id} at {self.lat_deg:.6f},{self.lon_deg:.6f} r {self.radius_m:g} m"


@dataclass(frozen=True)
class TargetCommand:
    """One LAV_TARGET (``loiter_radius_m`` 0: the bridge's mission.loiter_radius_m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 120.0
    loiter_radius_m: float = 0.0
    vehicle: int = 0            # the vehicle's system id; 0: every vehicle of the bridge

    def message(self, mav: Any) -> Any:
        return mav.MAVLink_lav_target_message(deg_to_e7(self.lat_deg), deg_to_e7(self.lon_deg), self.alt_m,
                                              self.loiter_radius_m, self.vehicle)

    def matches(self, command: int, threat_id: int, action: int) -> bool:
        return command == MSG_LAV_TARGET

    def describe(self) -> str:
        who = f" for vehicle {self.vehicle}" if self.vehicle else ""
        return f"target {self.lat_deg:.6f},{self.lon_deg:.6f} alt {self.alt_m:g} m{who}"


Command = ThreatCommand | TargetCommand


# --- answers -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class AckInfo:
    accepted: bool
    reason: str                 # LAV_REASON name
    changed: bool
    text: str
    detail: str = ""            # LAV_ACK.detail (an extension: empty from older bridges)

    @classmethod
    def of(cls, msg: Any) -> AckInfo:
        return cls(msg.result == ACCEPTED, REASON_NAMES.get(msg.reason, str(msg.reason)), bool(msg.changed),
                   _str(msg.text), _str(getattr(msg, "detail", b"")))

    @property
    def explanation(self) -> str:
        """The rejection for people: the reason, and the detail when the bridge sent one."""
        return f"{self.text}: {self.detail}" if self.detail else self.text


@dataclass(frozen=True)
class CycleInfo:
    kind: str                   # "cycle", "no replan", "not ready", "no result"
    cycle: int
    state: str                  # LAV_PLAN_STATE name
    upload: str | None          # the vehicle's MISSION_ACK result name (None: no upload)
    on_vehicle: bool
    items: int
    threats: int
    cost: float
    planning_ms: float
    upload_ms: float
    age_s: float
    text: str

    @classmethod
    def of(cls, msg: Any) -> CycleInfo:
        upload = None if msg.upload == NO_UPLOAD else MISSION_RESULTS.get(msg.upload, str(msg.upload))
        return cls(KIND_NAMES[msg.kind] if msg.kind < len(KIND_NAMES) else str(msg.kind), int(msg.cycle),
                   PLAN_STATES[msg.state] if msg.state < len(PLAN_STATES) else str(msg.state), upload,
                   bool(msg.on_vehicle), int(msg.items), int(msg.threats), float(msg.cost), float(msg.planning_ms),
                   float(msg.upload_ms), float(msg.age), _str(msg.text))

    @property
    def settled_ok(self) -> bool:
        """The change is in force without a failure: a cycle whose plan the vehicle ACCEPTED, or no
        cycle needed (nothing changed, far from the route, or the bridge cannot plan yet)."""
        return (self.kind == KIND_NAMES[KIND_CYCLE] and self.on_vehicle and not self.refused) or \
            self.kind in (KIND_NAMES[KIND_NO_REPLAN], KIND_NAMES[KIND_NOT_READY])

    @property
    def refused(self) -> bool:
        """The vehicle holds the plan but its navigator refused to fly it (PX4)."""
        return self.upload == MissionResult.REFUSED.name

    def line(self) -> str:
        if self.kind != KIND_NAMES[KIND_CYCLE]:
            return f"{self.kind}: {self.text}"
        verdict = ("the vehicle REFUSED to fly the new plan" if self.refused else
                   "the vehicle ACCEPTED the new plan" if self.on_vehicle else "the vehicle did NOT take a new plan")
        return f"{self.text}: {verdict}"

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("cost", "planning_ms", "upload_ms"):
            d[k] = _nan(d[k])
        return d


@dataclass(frozen=True)
class ThreatInfo:
    threat_id: int
    source: str                 # "lav", "adsb", "fence"
    source_system: int
    lat_deg: float
    lon_deg: float
    radius_m: float
    degree: float
    vel_north_mps: float
    vel_east_mps: float
    age_s: float                # NaN: unknown (fence)
    expires_in_s: float         # NaN: never

    @classmethod
    def of(cls, msg: Any) -> ThreatInfo:
        source = SOURCE_NAMES[msg.source] if msg.source < len(SOURCE_NAMES) else str(msg.source)
        return cls(int(msg.threat_id), source, int(msg.source_system), msg.lat / 1e7, msg.lon / 1e7,
                   float(msg.radius), float(msg.degree), float(msg.vel_north), float(msg.vel_east),
                   float(msg.age), float(msg.expires_in))

    @property
    def key(self) -> str:
        if self.source == "lav":
            return f"lav:{self.source_system}:{self.threat_id}"
        if self.source == "adsb":
            return f"adsb:{self.threat_id:06X}"
        return f"{self.source}:{self.threat_id}"

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["key"] = self.key
        d["age_s"], d["expires_in_s"] = _nan(self.age_s), _nan(self.expires_in_s)
        return d


@dataclass(frozen=True)
class CounterInfo:
    group: str
    name: str
    value: int


@dataclass(frozen=True)
class StatusInfo:
    """The bridge's LAV_STATUS with the recent cycles, the counters and the threat picture."""

    fields: dict[str, Any]
    cycles: tuple[CycleInfo, ...]
    counters: tuple[CounterInfo, ...]
    threats: tuple[ThreatInfo, ...] | None
    vehicles: tuple[VehicleInfo, ...] = ()      # one per vehicle of the bridge (none from version-3 bridges)

    @classmethod
    def of(cls, msg: Any, cycles: list[CycleInfo], counters: list[CounterInfo],
           threats: list[ThreatInfo] | None, vehicles: list[VehicleInfo] | None = None) -> StatusInfo:
        f = {name: getattr(msg, name) for name in msg.get_fieldnames()
             if name not in ("target_system", "target_component", "request_id")}
        return cls(f, tuple(cycles), tuple(counters), None if threats is None else tuple(threats),
                   tuple(vehicles or ()))


def vehicle_json(f: dict[str, Any]) -> dict[str, Any]:
    """One vehicle's part of ``lavlink status --json`` (its link, position, target and plan), from the
    fields of its LAV_STATUS."""
    pos_ok, target_ok = bool(f["position_valid"]), bool(f["target_valid"])
    saved = bool(f.get("saved_target_unused", 0))
    return {
        "links": {"vehicle_signed": bool(f["vehicle_signed"]), "vehicle_lost": bool(f["vehicle_lost"]),
                  "heartbeat_age_s": _nan(float(f["heartbeat_age"]))},
        "vehicle": {"autopilot": AUTOPILOTS.get(int(f["autopilot"]), str(f["autopilot"])),
                    "custom_mode": int(f["custom_mode"]),
                    "lat_deg": f["lat"] / 1e7 if pos_ok else None, "lon_deg": f["lon"] / 1e7 if pos_ok else None,
                    "rel_alt_m": float(f["rel_alt"]) if pos_ok else None,
                    "position_age_s": _nan(float(f["position_age"])),
                    "mission_current": int(f["mission_current"]) if int(f["mission_current"]) >= 0 else None},
        "target": ({"lat_deg": f["target_lat"] / 1e7, "lon_deg": f["target_lon"] / 1e7,
                    "origin": ORIGIN_NAMES.get(int(f.get("target_origin", 0)), "") or None,
                    "saved_not_used": ({"lat_deg": f["saved_target_lat"] / 1e7, "lon_deg": f["saved_target_lon"] / 1e7}
                                       if saved else None)}
                   if target_ok else None),
        "plan": ({"cycle": int(f["plan_cycle"]), "items": int(f["plan_items"]), "cost": _nan(float(f["plan_cost"]))}
                 if int(f["plan_cycle"]) else None),
    }


def status_json(info: StatusInfo, connect: str) -> dict[str, Any]:
    """The ``lavlink status --json`` object (its fields are documented in docs/operator.md)."""
    f = info.fields
    state = int(f["state"])
    one = vehicle_json(f)
    return {
        "bridge": {"connect": connect, "uptime_s": round(float(f["uptime"]), 3),
                   "state": PLAN_STATES[state] if state < len(PLAN_STATES) else str(state),
                   "fence_mirror": bool(f["fence_mirror"])},
        "links": {"listen_signed": bool(f["listen_signed"]), **one["links"]},
        "vehicle": one["vehicle"],
        "target": one["target"],
        "plan": one["plan"],
        "counts": {k: int(f[k]) for k in ("cycles", "uploads_accepted", "uploads_failed", "infeasible", "errors",
                                          "holds", "mission_restores", "rejected", "dropped", "signing_rejected")},
        "threats": [t.to_json() for t in info.threats] if info.threats is not None else None,
        "recent_cycles": [c.to_json() for c in info.cycles],
        "counters": {g: {c.name: c.value for c in info.counters if c.group == g} for g in GROUP_NAMES},
        "vehicles": [v.to_json() for v in sorted(info.vehicles, key=lambda v: v.system)],
    }


# --- exchanges -----------------------------------------------------------------------------------

@dataclass
class Step:
    """What an exchange wants now: messages to send (built with the dialect module), and whether it
    is settled."""

    send: list[Any] = field(default_factory=list)
    done: bool = False


class CommandExchange:
    """One command: its LAV_ACK, then its LAV_CYCLE."""

    def __init__(self, command: Command, mav: Any, *, resend_s: float = RESEND_S,
                 on_ack: Callable[[AckInfo], None] | None = None) -> None:
        self.command = command
        self.mav = mav
        self.resend_s = resend_s
        self.on_ack = on_ack
        self.ack: AckInfo | None = None
        self.report: CycleInfo | None = None
        self.sent = 0
        self._next_send = -math.inf
        self._fallback: CycleInfo | None = None    # a resend's "nothing changed", held back for a while
        self._fallback_at = math.inf

    @property
    def done(self) -> bool:
        return (self.ack is not None and not self.ack.accepted) or self.report is not None

    @property
    def ok(self) -> bool:
        """Accepted, and its cycle put the plan on the vehicle (or no cycle was needed)."""
        return self.ack is not None and self.ack.accepted and self.report is not None and self.report.settled_ok

    @property
    def deadline(self) -> float:
        return self._next_send if self.ack is None else self._fallback_at

    def poll(self, now: float) -> Step:
        if self._fallback is not None and self.report is None and now >= self._fallback_at:
            self.report = self._fallback
        if self.done or self.ack is not None or now < self._next_send:
            return Step(done=self.done)
        self.sent += 1
        self._next_send = now + self.resend_s
        return Step([self.command.message(self.mav)])

    def receive(self, msg: Any, now: float) -> Step:
        kind = msg.get_type()
        if kind == "LAV_ACK" and self.ack is None and self.command.matches(msg.command, msg.threat_id, msg.action):
            self.ack = AckInfo.of(msg)
            if self.on_ack is not None:
                self.on_ack(self.ack)
        elif kind == "LAV_CYCLE" and msg.request_id == 0 and self.report is None and self.ack is not None \
                and self.ack.accepted and self.command.matches(msg.command, msg.threat_id, _action(self.command)):
            report = CycleInfo.of(msg)
            if self.sent > 1 and report.kind == KIND_NAMES[KIND_NO_REPLAN] and self._fallback is None:
                # sent more than once: this may be a resend finding its own change in force, while the
                # first frame's cycle is still to be reported; wait a little for that one
                self._fallback, self._fallback_at = report, now + 3 * self.resend_s
            else:
                self.report = report
        return Step(done=self.done)


def _action(command: Command) -> int:
    return command.action if isinstance(command, ThreatCommand) else 0


class PartsExchange:
    """A request answered in parts (one message per item, each with ``index`` and ``count``): the
    request again every ``resend_s``, with a new request_id, until every part of one answer arrived
    (a lost part: the whole answer again; parts of an older one are dropped). Subclasses name the
    answer's message (:attr:`answer`), build the request and read a part."""

    answer = ""

    def __init__(self, mav: Any, *, target: tuple[int, int] = (0, 0), resend_s: float = RESEND_S) -> None:
        self.mav, self.target, self.resend_s = mav, target, resend_s
        self.request_id = next(_request_ids) % 65535 + 1
        self._items: dict[int, Any] = {}
        self._count: int | None = None
        self._next_send = -math.inf

    @property
    def done(self) -> bool:
        return self._count is not None and len(self._items) >= self._count

    @property
    def deadline(self) -> float:
        return math.inf if self.done else self._next_send

    def items(self) -> list[Any]:
        """The parts of the answer, in order."""
        return [self._items[i] for i in sorted(self._items)]

    def request(self) -> Any:
        raise NotImplementedError

    def take(self, msg: Any) -> Any:
        return msg

    def poll(self, now: float) -> Step:
        if self.done or now < self._next_send:
            return Step(done=self.done)
        self._next_send = now + self.resend_s
        self.request_id = next(_request_ids) % 65535 + 1
        self._items, self._count = {}, None
        return Step([self.request()])

    def receive(self, msg: Any, now: float) -> Step:
        if msg.get_type() == self.answer and msg.request_id == self.request_id:
            self._count = int(msg.count)
            if msg.count:
                self._items[int(msg.index)] = self.take(msg)
        return Step(done=self.done)


class ListExchange(PartsExchange):
    """The threat picture: LAV_THREAT_LIST_REQUEST, then every LAV_THREAT_ITEM of one answer."""

    answer = "LAV_THREAT_ITEM"

    @property
    def threats(self) -> list[ThreatInfo]:
        return self.items()

    def request(self) -> Any:
        return self.mav.MAVLink_lav_threat_list_request_message(*self.target, self.request_id)

    def take(self, msg: Any) -> ThreatInfo:
        return ThreatInfo.of(msg)


class PlanExchange(PartsExchange):
    """Each vehicle's route (LAV_PLAN_REQUEST, then every LAV_PLAN_POINT of one answer): what a map
    draws, one line per vehicle. ``vehicle`` 0 asks for every vehicle."""

    answer = "LAV_PLAN_POINT"

    def __init__(self, mav: Any, vehicle: int = 0, *, target: tuple[int, int] = (0, 0),
                 resend_s: float = RESEND_S) -> None:
        super().__init__(mav, target=target, resend_s=resend_s)
        self.vehicle = vehicle

    @property
    def routes(self) -> dict[int, tuple[int, list[tuple[float, float]]]]:
        """(cycle, [(lat, lon), ...]) by vehicle system id, once done."""
        out: dict[int, tuple[int, list[tuple[float, float]]]] = {}
        for vehicle, cycle, lat, lon in self.items():
            out.setdefault(vehicle, (cycle, []))[1].append((lat, lon))
        return out

    def request(self) -> Any:
        return self.mav.MAVLink_lav_plan_request_message(*self.target, self.request_id, self.vehicle)

    def take(self, msg: Any) -> tuple[int, int, float, float]:
        return int(msg.vehicle), int(msg.cycle), msg.lat / 1e7, msg.lon / 1e7


class StatusExchange:
    """LAV_STATUS, its LAV_CYCLEs and LAV_COUNTERs, and (``with_threats``) the threat picture."""

    def __init__(self, mav: Any, *, target: tuple[int, int] = (0, 0), resend_s: float = RESEND_S,
                 with_threats: bool = True) -> None:
        self.mav, self.target, self.resend_s = mav, target, resend_s
        self.request_id = 0
        self.threat_list = ListExchange(mav, target=target, resend_s=resend_s) if with_threats else None
        self._status: Any = None
        self._cycles: dict[int, CycleInfo] = {}
        self._counters: dict[int, CounterInfo] = {}
        self._vehicles: dict[int, VehicleInfo] = {}
        self._next_send = -math.inf

    @property
    def _mine_done(self) -> bool:
        s = self._status
        return (s is not None and len(self._cycles) >= s.cycles_sent and len(self._counters) >= s.counters_sent
                and len(self._vehicles) >= int(getattr(s, "vehicles_sent", 0) or 0))

    @property
    def done(self) -> bool:
        return self._mine_done and (self.threat_list is None or self.threat_list.done)

    @property
    def deadline(self) -> float:
        mine = math.inf if self._mine_done else self._next_send
        return min(mine, self.threat_list.deadline if self.threat_list is not None else math.inf)

    @property
    def info(self) -> StatusInfo | None:
        if not self.done:
            return None
        return StatusInfo.of(self._status, [self._cycles[i] for i in sorted(self._cycles)],
                             [self._counters[i] for i in sorted(self._counters)],
                             self.threat_list.threats if self.threat_list is not None else None,
                             [self._vehicles[i] for i in sorted(self._vehicles)])

    def poll(self, now: float) -> Step:
        step = self.threat_list.poll(now) if self.threat_list is not None else Step()
        if not self._mine_done and now >= self._next_send:
            self._next_send = now + self.resend_s
            self.request_id = next(_request_ids) % 65535 + 1
            self._status, self._cycles, self._counters, self._vehicles = None, {}, {}, {}
            step.send.append(self.mav.MAVLink_lav_status_request_message(*self.target, self.request_id))
        step.done = self.done
        return step

    def receive(self, msg: Any, now: float) -> Step:
        if self.threat_list is not None:
            self.threat_list.receive(msg, now)
        kind = msg.get_type()
        if getattr(msg, "request_id", None) == self.request_id and self.request_id:
            if kind == "LAV_STATUS":
                self._status = msg
            elif kind == "LAV_CYCLE":
                self._cycles[int(msg.index)] = CycleInfo.of(msg)
            elif kind == "LAV_VEHICLE_STATUS":
                self._vehicles[int(msg.index)] = VehicleInfo.of(msg)
            elif kind == "LAV_COUNTER":
                self._counters[int(msg.index)] = CounterInfo(GROUP_NAMES[msg.group] if msg.group < len(GROUP_NAMES)
                                                             else str(msg.group), _str(msg.name), int(msg.value))
        return Step(done=self.done)


Exchange = CommandExchange | ListExchange | StatusExchange | PlanExchange
