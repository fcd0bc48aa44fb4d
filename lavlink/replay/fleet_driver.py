"""The core-driving half of a replay for a fleet bridge's log: one driver per vehicle, one fleet.

A fleet bridge (:mod:`lavlink.bridge.bridge`) runs a :class:`~lavlink.bridge.fleet.FleetCore` on its
world thread and plans **rounds** on its planner thread: every job due at one turn of the world
thread, in the fleet's order, each vehicle giving way to the vehicles before it
(:func:`~lavlink.bridge.planning.plan_vehicle`). :class:`FleetDriver` is that, on log time:

- one :class:`~lavlink.bridge.fleet.FleetCore` ingests the log's frames: a vehicle's (by source
  system) into that vehicle's core, threats and targets into the shared picture; its housekeeping
  and separation re-check tick on log time as the world thread's do;
- one :class:`VehicleDriver` per vehicle (a :class:`~lavlink.replay.core_driver.CoreDriver` whose
  core is the fleet's vehicle core) keeps that vehicle's job marks, live cycles (LAV_PLAN_STATUS
  by ``vehicle``, uploads by MISSION_ITEM_INT ``target_system``, STATUSTEXT "replan N: vehicle S")
  and replans;
- a **round** of the log is a run of job marks with no received frame between them: the world
  thread writes every frame it takes in to the log and sends a round's marks in one go. Each mark
  polls its vehicle's core (forced where the core would not have made a job: the log says the
  bridge did). When the round ends (the next received frame, a second mark of a vehicle already in
  it, a housekeeping tick, the end of the log) it is planned in the fleet's order with the inputs
  the live world thread handed its planner at that moment: every vehicle's intent, who is stuck,
  who yields to whom. A plan made joins the fleet's intents at once (``on_planned``), as the live
  planner's own plans do, until the log's outcome of that cycle says what the vehicle holds.
- the bridge's messages that come while a round is open (another vehicle's outcome, sent by its
  thread meanwhile) are booked after the round is planned: the live world thread had not taken
  them in when it predicted the round.
- **a busy planner**: a round put while the live planner is still planning the one before waits,
  and the planner takes it together with every round put after it, a vehicle's newer job replacing
  its older one, with the inputs of the newest put (``bridge._Rounds``). The log does not say when
  the planner took a round, but it shows when it was done with each job: the job's first upload
  (MISSION_COUNT to its vehicle) or, if there was none, its outcome. Until every job of the rounds
  being planned has shown one, a round that ends waits and merges as live; a job whose vehicle was
  still uploading an earlier plan counts as done at once (its upload would only say when that one
  ended). A job replaced within a merged wait was never planned live, and is not replayed.
- **when a job was queued**: the world thread reads its clock at the top of a turn, takes in one
  input (a received frame is written to the log then), polls, and writes the round's marks. The
  job's time is that clock reading: the replay takes the stamp of the last received frame before
  the mark (within :data:`QUEUED_WITHIN_S`), else the mark's own.

Limits: while the live planner is busy it holds the interpreter's lock in stretches of up to the
switch interval (5 ms, 40 ms of a SITL log's 8x clock), and the world thread's clock reading can
then precede even the frame written after it. The log holds no closer time: such a job is planned
with its traffic's times a few tens of ms off, and its plan may differ in the fifth digit of its
cost (:attr:`~lavlink.replay.replans.Replan.queued_busy` marks these replans). A mark carrying
``job.queued_s`` would remove that.

The busy planner's sign is a bound, not the moment: a job planned just before a round was put but whose
upload began only after it reads as planned after it, and the replay merges a round the live
planner took alone. Where the merged and the separate inputs differ (a vehicle's intent moved, or
it stopped being stuck), so do the plans.
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.core import HOUSEKEEPING_S, Job, PlanState
from lavlink.bridge.fleet import FleetCore, FleetVehicle, declared_vehicles
from lavlink.bridge.intent import Intent
from lavlink.bridge.planning import plan_vehicle
from lavlink.bridge.problem import PlanningProblem
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_AUTOPILOT_INVALID,
    MAV_MISSION_TYPE_MISSION,
)
from lavlink.mavlink.statustext import StatusTextAssembler
from lavlink.mission.route import Mission
from lavlink.replay.core_driver import CoreDriver, Track, queued_at
from lavlink.replay.replans import Replan, ReplanStore

log = logging.getLogger(__name__)

QUEUED_WITHIN_S = 0.5
#: a mark this soon (log time) after the log last showed the planner done, or took it to be done at
#: once, may have found the live planner still busy: whether its round merged is a guess (flagged)
MERGE_UNSURE_S = 0.25
_REPLAN = re.compile(r"^replan (\d+): ")


@dataclass(frozen=True)
class RoundInputs:
    """What the live world thread handed its planner with a round (``bridge._Rounds.put``)."""

    intents: dict[int, Intent]
    order: tuple[int, ...]
    stuck: frozenset[int]
    yields: dict[int, frozenset[int]]


class VehicleDriver(CoreDriver):
    """One vehicle of a fleet replay: its live cycles and replans; its core is the fleet's, its
    plans give way as the round says (:meth:`FleetDriver.plan_round`)."""

    def __init__(self, fleet: FleetDriver, vehicle: FleetVehicle) -> None:
        super().__init__(vehicle.config, None, aligned=fleet.aligned, on_replan=fleet.on_replan,
                         profile=fleet.profile, core=vehicle.core, replans=fleet.replans)
        self.fleet = fleet
        self.vehicle = vehicle.system
        self.track = Track()
        self._round_inputs: tuple[list[Intent], dict[int, Intent]] = ([], {})

    def _plan(self, job: Job, now: float) -> tuple[PlanningProblem | str, Any, Mission | None, tuple[Any, ...]]:
        give_way_to, everyone = self._round_inputs
        planned = plan_vehicle(job, self.config, give_way_to, everyone)
        self.fleet.made(job, planned.mission, planned.intent)
        return planned.problem, planned.result, planned.mission, planned.separation

    def plan(self, job: Job, now: float, live_cycle: int | None, started: tuple[float, float] | None,
             give_way_to: list[Intent], everyone: dict[int, Intent]) -> None:
        """Plan ``job`` keeping clear of ``give_way_to``, certified against ``everyone``."""
        self._round_inputs = (give_way_to, everyone)
        self.queued_busy = live_cycle is not None and live_cycle in self.fleet.busy_marks
        try:
            self._run(job, now, live_cycle, started)
        finally:
            self._round_inputs, self.queued_busy = ([], {}), False

    def _hand_outcome(self, outcome: Any) -> None:
        self.fleet.core.on_outcome(outcome)

    def _next_index(self) -> int:
        self.count += 1
        return self.fleet.next_index()

    def _origin(self, job: Job) -> tuple[float, float] | None:
        frame, home = self.fleet.frame, job.world.home
        if frame is None or home is None:
            return None
        e, n = frame.to_enu(home.lat_deg, home.lon_deg)
        return float(e), float(n)

    def planned_started(self, started: tuple[float, float]) -> None:
        self._planned(started)

    def booked(self, count: int) -> bool:
        return count in self._live

    def add_reasons(self, count: int, reasons: tuple[str, ...]) -> None:
        if count in self._live:
            self._live[count].reasons = reasons


class FleetDriver:
    """Every vehicle of a fleet bridge's log driven by one :class:`FleetCore` (see the module
    docstring). The reading half (:func:`lavlink.replay.replay.replay_log`) talks to it as to a
    :class:`~lavlink.replay.core_driver.CoreDriver`, and tells it of every received frame
    (:meth:`received`): one ends a round."""

    def __init__(self, config: BridgeConfig, target: TargetConfig | None, *, aligned: bool,
                 on_replan: Callable[[Replan], None] | None = None, profile: bool = False) -> None:
        self.config = config
        self.aligned = aligned
        self.on_replan = on_replan
        self.profile = profile
        links = max((v.link for v in declared_vehicles(config)), default=1) or 1
        self.core = FleetCore(config, target, links=[f"vehicle{i + 1}" for i in range(links)])
        self.own = (config.ids.system, config.ids.component)
        self.replans = ReplanStore()
        self.frame: LocalFrame | None = None     # the figure's frame: the first home any vehicle knew
        self.drivers: dict[int, VehicleDriver] = {}
        self.first_t: float | None = None
        self.next_housekeeping_s = math.inf
        self.next_separation_s = math.inf
        self.ingest_s = 0.0
        self._index = 0
        self._round: list[tuple[VehicleDriver, Job, int, tuple[float, float]]] = []
        # the rounds waiting for a busy planner (one job per vehicle) and the inputs of the newest put
        self._waiting: dict[int, tuple[VehicleDriver, Job, int, tuple[float, float]]] = {}
        self._waiting_inputs: RoundInputs | None = None
        self._planning: dict[int, int] = {}      # vehicle -> live cycle the planner has not shown done with
        self._uploading: set[int] = set()        # vehicles whose upload has begun and not ended
        self.superseded = 0                      # live jobs replaced in a wait, never planned
        self.busy_marks: set[int] = set()        # live cycles marked while the planner was (maybe) busy
        self._now_t = -math.inf                  # the log time of the frame being read
        self._idle_t = -math.inf                 # when the planner was last taken to be done
        self._deferred: list[tuple[Any, float]] = []
        self._fresh: dict[int, Intent] = {}      # the round's plans made so far
        self._texts = StatusTextAssembler()
        self._received_t: float | None = None
        self._adopt()

    # --- the vehicles --------------------------------------------------------------------------------

    def _adopt(self) -> None:
        """A driver for every vehicle the fleet knows (declared, or found from its HEARTBEAT)."""
        for system, vehicle in self.core.vehicles.items():
            if system not in self.drivers:
                d = self.drivers[system] = VehicleDriver(self, vehicle)
                if self.first_t is not None:
                    d.start(self.first_t)

    def driver(self, system: int) -> VehicleDriver | None:
        if system == 0:          # a log of a dialect before LAV_PLAN_STATUS.vehicle: the first vehicle
            system = self.core.primary.system
        return self.drivers.get(system)

    @property
    def count(self) -> int:
        return self._index

    @property
    def planning_s(self) -> float:
        return sum(d.planning_s for d in self.drivers.values())

    @property
    def planning_cpu_s(self) -> float:
        return sum(d.planning_cpu_s for d in self.drivers.values())

    def next_index(self) -> int:
        self._index += 1
        return self._index

    def made(self, job: Job, mission: Mission | None, intent: Intent | None) -> None:
        """A plan of the round: the vehicles after it see it (as the live planner's own ``fresh``),
        and so does every later round until its outcome (``on_planned``, as the world thread's)."""
        if intent is not None:
            self._fresh[job.system] = intent
        if mission is not None:
            self.core.on_planned(job.system, job.cycle, mission, intent)

    # --- the log's clock -----------------------------------------------------------------------------

    def start(self, t: float) -> None:
        self.first_t = t
        self.next_housekeeping_s = self.next_separation_s = t
        for d in self.drivers.values():
            d.start(t)

    def housekeeping(self, t: float) -> None:
        """The world thread's once-a-second housekeeping and its separation re-check, up to ``t``."""
        if self._round:
            self.close_round()        # the world thread ticks between rounds, never within one
        while t >= min(self.next_housekeeping_s, self.next_separation_s):
            if self.next_housekeeping_s <= self.next_separation_s:
                self.core.housekeeping(self.next_housekeeping_s)
                self.next_housekeeping_s += HOUSEKEEPING_S
            else:
                self.core.separation_check(self.next_separation_s)
                self.next_separation_s += max(self.config.fleet.check_interval_s, 1e-3)
        if not self.aligned:
            self._poll_round(t)

    def wake(self, t: float) -> None:
        if not self.aligned and math.isfinite(self.core.wake_in(t)):
            self._poll_round(t)

    def telemetry_matters(self) -> bool:
        """As :meth:`CoreDriver.telemetry_matters`, for any vehicle of the fleet."""
        if self.aligned:
            return False
        return any(d.telemetry_matters() for d in self.drivers.values()) or not self.drivers

    def needs_world(self, msg: Any) -> bool:
        return self.aligned and msg._type == "LAV_PLAN_STATUS" and msg.state == PlanState.PLANNING

    # --- messages ------------------------------------------------------------------------------------

    def received(self, t: float) -> None:
        """A frame the bridge received: the world thread took it in, so the round before it is over."""
        self._received_t = t
        if self._round:
            self.close_round()

    def ingest(self, msg: Any, t: float) -> None:
        """A message from outside the bridge: a vehicle's (by source system), a feed's, a GCS's."""
        if self._round:
            self.close_round()
        if self.profile:
            t0, planning_before = time.perf_counter(), self.planning_s
        fleet = self.core
        system = msg.get_srcSystem()
        vehicle = fleet.vehicles.get(system)
        if vehicle is not None:
            link: int | None = vehicle.link if vehicle.link is not None else 0
        elif msg._type == "HEARTBEAT" and msg.autopilot != MAV_AUTOPILOT_INVALID:
            link = 0             # an autopilot heard: found on a vehicle link (if discovery is on)
        else:
            link = None          # a feed or a GCS: only threats and targets are taken
        fleet.on_message(msg, t, link)
        if vehicle is None and system in fleet.vehicles:
            self._adopt()
            vehicle = fleet.vehicles[system]
        if vehicle is not None and msg._type == "GLOBAL_POSITION_INT":
            world = vehicle.core.world
            if world.home is not None and self.frame is None:
                self.frame = world.home
            d = self.drivers[system]
            if world.vehicle is not None and self.frame is not None and d.track.wants(t):
                d.track.add_geodetic(t, world.vehicle.lat_deg, world.vehicle.lon_deg, self.frame)
        if not self.aligned:
            self._poll_round(t)
        if self.profile:
            self.ingest_s += time.perf_counter() - t0 - (self.planning_s - planning_before)

    def from_bridge(self, msg: Any, t: float) -> None:
        """One of the bridge's messages, routed to its vehicle's driver."""
        kind = msg._type
        self._now_t = t
        if kind == "LAV_PLAN_STATUS" and msg.state == PlanState.PLANNING:
            if self.aligned:
                self._mark(msg, t)
            return
        if self._round:
            # sent by a vehicle's thread while the world thread was putting the round: it had not
            # taken it in yet
            self._deferred.append((msg, t))
            return
        if kind == "LAV_PLAN_STATUS":
            d = self.driver(int(getattr(msg, "vehicle", 0) or 0))
            if d is not None:
                self._uploading.discard(d.vehicle)
                self._planned_sign(d.vehicle, int(msg.replan_count))
                d.from_bridge(msg, t)
        elif kind == "STATUSTEXT":
            # every vehicle's thread numbers its texts alike: they are put together here, once
            text = self._texts.add(msg)
            if text and (m := _REPLAN.match(text)):
                count = int(m.group(1))
                for d in self.drivers.values():
                    if d.booked(count):
                        reasons = re.match(r"^.*\(([^()]*)\)$", text)
                        if reasons:
                            d.add_reasons(count, tuple(r.strip() for r in reasons.group(1).split(",") if r.strip()))
                        break
        elif kind in ("MISSION_COUNT", "MISSION_ITEM_INT") and msg.mission_type == MAV_MISSION_TYPE_MISSION:
            d = self.drivers.get(int(msg.target_system))
            if d is not None:
                if kind == "MISSION_COUNT":
                    self._uploading.add(d.vehicle)
                    self._planned_sign(d.vehicle, None)
                d.from_bridge(msg, t)

    def _mark(self, msg: Any, t: float) -> None:
        """The bridge began job ``replan_count`` of vehicle ``vehicle`` here: it joins the round."""
        d = self.driver(int(getattr(msg, "vehicle", 0) or 0))
        count = int(msg.replan_count)
        if d is None:
            log.warning("live replan %d at %.3f s: vehicle %s is not in the fleet (declare it, or set "
                        "fleet.discover)", count, t - (self.first_t or t), getattr(msg, "vehicle", "?"))
            return
        if d.repeated_mark(count, t):
            return                   # the same mark, sent on the other link too
        if any(r[0] is d for r in self._round) or (self._round and count <= self._round[-1][2]):
            self.close_round()       # a round has one job per vehicle, in cycle order
        if not d.open_mark(count, t):
            return
        if self._planning or t - self._idle_t < MERGE_UNSURE_S:
            self.busy_marks.add(count)
        started = (time.perf_counter(), time.process_time())
        at = queued_at(msg, t)           # the mark says when its job was queued (logs of dialect 4)
        if at is None:                   # older logs: the world thread's turn began with the last frame
            at = self._received_t if self._received_t is not None and t - self._received_t < QUEUED_WITHIN_S else t
        job = d.core.poll(at)
        if job is None:
            job = d.core.poll(at, force=True)
        if job is None:
            d.planned_started(started)
            log.warning("live replan %d (vehicle %d) at %.3f s: the replay saw no trigger", count, d.vehicle,
                        t - (self.first_t or t))
            return
        self._round.append((d, job, count, started))

    # --- rounds --------------------------------------------------------------------------------------

    def round_inputs(self, jobs: list[Job]) -> RoundInputs:
        """The world thread's view when it puts ``jobs`` to the planner (``Bridge._queue_round``)."""
        fleet = self.core
        intents = fleet.intents()
        stuck = fleet.stuck_systems(intents) - {j.system for j in jobs}
        return RoundInputs(intents, tuple(v.system for v in fleet.ordered()), stuck, fleet.yields())

    def close_round(self) -> None:
        """The open round is put to the planner: planned now if the planner is idle, else it waits
        (merged with the rounds waiting already); then what the bridge said meanwhile is booked."""
        entries, self._round = self._round, []
        if entries:
            inputs = self.round_inputs([job for _, job, _, _ in entries])
            for d, job, count, started in entries:
                old = self._waiting.get(job.system)
                if old is not None:
                    self.superseded += 1
                    old[0].planned_started(old[3])
                    log.info("live replan %d (vehicle %d) was replaced by %d before the planner took it",
                             old[2], job.system, count)
                    if old[1].resync and not job.resync:    # a waiting resynchronisation is kept
                        job = replace(job, resync=True, reasons=tuple(dict.fromkeys(old[1].reasons + job.reasons)))
                self._waiting[job.system] = (d, job, count, started)
            self._waiting_inputs = inputs
            if not self._planning:
                self._take()
        deferred, self._deferred = self._deferred, []
        for msg, t in deferred:
            self.from_bridge(msg, t)

    def _take(self) -> None:
        """The planner takes every waiting job, with the newest put's inputs, and plans them."""
        entries, inputs = list(self._waiting.values()), self._waiting_inputs
        self._waiting, self._waiting_inputs = {}, None
        if not entries or inputs is None:
            return
        self.plan_round(entries, inputs)
        # the planner is busy until the log shows it done with each job (see the module docstring)
        self._planning = {job.system: count for _, job, count, _ in entries if job.system not in self._uploading}
        if not self._planning:
            self._idle_t = self._now_t       # taken to be done at once: a guess

    def _planned_sign(self, system: int, cycle: int | None) -> None:
        """The log shows the live planner done with vehicle ``system``'s job (its upload began:
        ``cycle`` None; or its cycle ``cycle`` ended)."""
        if system in self._planning and (cycle is None or cycle >= self._planning[system]):
            del self._planning[system]
            if not self._planning:
                self._idle_t = self._now_t
                self._take()

    def plan_round(self, entries: list[tuple[VehicleDriver, Job, int | None, tuple[float, float] | None]],
                   inputs: RoundInputs) -> None:
        """Each job in the fleet's order, as ``Bridge._planner_loop`` plans a round."""
        order = inputs.order
        rank = {s: i for i, s in enumerate(order)}
        self._fresh = {}
        for d, job, count, started in sorted(entries, key=lambda e: rank.get(e[1].system, len(rank))):
            ahead = order[:order.index(job.system)] if job.system in order else ()
            extra = inputs.stuck | inputs.yields.get(job.system, frozenset())
            keep_clear = [*ahead, *(s for s in order if s in extra and s not in ahead and s != job.system)]
            give_way_to = [i for s in keep_clear if (i := self._fresh.get(s) or inputs.intents.get(s)) is not None]
            everyone = {**inputs.intents, **self._fresh}
            d.plan(job, job.queued_s, count, started, give_way_to, everyone)
        self._fresh = {}

    def _poll_round(self, t: float) -> None:
        """A log without job marks: the jobs the fleet makes now, planned as a round at once."""
        jobs = self.core.poll(t)
        if jobs:
            inputs = self.round_inputs(jobs)
            self.plan_round([(self.drivers[j.system], j, None, None) for j in jobs if j.system in self.drivers],
                            inputs)

    # --- the end -------------------------------------------------------------------------------------

    def finish(self) -> ReplanStore:
        """The log has ended: the open round and the waiting ones planned, every replan settled."""
        self.close_round()
        self._planning = {}
        self._take()
        for d in self.drivers.values():
            d.finish()
        return self.replans

    def threats_seen(self) -> tuple[tuple[str, float, float, float], ...]:
        """(key, east, north, radius) of every threat of the shared picture, in the figure's frame."""
        if self.frame is None:
            return ()
        seen = []
        for t_ in self.core.picture.threats:
            e, n = self.frame.to_enu(t_.lat_deg, t_.lon_deg)
            seen.append((t_.key, float(e), float(n), t_.radius_m))
        return tuple(seen)

    def tracks(self) -> dict[int, tuple[tuple[float, float, float], ...]]:
        """Each vehicle's flown (t, east, north), in the figure's frame."""
        return {s: d.track.en_points() for s, d in sorted(self.drivers.items())}

    def rejected(self) -> dict[str, int]:
        """What ingestion rejected over the fleet, by reason (the vehicles refused too)."""
        out: dict[str, int] = dict(self.core.shared.rejected)
        for v in self.core.vehicles.values():
            for reason, n in v.core.ingestor.rejected.items():
                out[reason] = out.get(reason, 0) + n
        for reason, n in self.core.refusals().items():
            out[reason] = out.get(reason, 0) + n
        return out
