"""The bridge runtime: the links, one world thread, one planner thread, a thread per vehicle, one tlog.

- The **links** (:mod:`lavlink.bridge.links`) own the sockets and reader threads: one per
  ``--vehicle`` URL (each may carry several autopilots, behind MAVProxy or mavlink-router), one where
  threat sources, target updates and GCSs connect (``--listen``). All feed one inbox.
- The **world thread** runs the sans-IO :class:`~lavlink.bridge.fleet.FleetCore`: it ingests every
  message, decides when each vehicle must replan (debounced), re-checks the fleet's predicted
  separation, and hands the planner a round of jobs. It writes every received message to the tlog
  in the order it processes them, and marks each job there with a LAV_PLAN_STATUS(planning) naming
  its vehicle, so that a replay of the log sees exactly what each plan saw.
- The **planner thread** plans a round in the fleet's order (:mod:`lavlink.bridge.planning`): each
  vehicle gives way to the ones before it. Each plan goes straight to its vehicle's thread.
- Each **vehicle thread** (:mod:`lavlink.bridge.vehicle`) uploads its vehicle's plans, sets the
  current item and reports; it also watches the vehicle's mission and reads its geofence. Outcomes
  go back to the world thread through the inbox.

Limits: on the listen link's reader thread, before anything is queued, frames that claim a vehicle's
ids are dropped and each source system is rate-limited; the inbox is bounded; each drop is counted in
:attr:`BridgeStats.dropped` and logged (rate-limited). Planning runs under a watchdog
(``planner.watchdog_s``): a call still running after it is abandoned (ERROR, last plan kept), and
while it still runs further cycles fail fast ("planner busy").
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.core import HOUSEKEEPING_S, CycleOutcome, Job, PlanState, plan_job
from lavlink.bridge.desk_fleet import VehicleView
from lavlink.bridge.desk_runtime import DeskRuntime
from lavlink.bridge.fleet import FleetCore, FleetVehicle
from lavlink.bridge.ingest import SourceRateLimiter
from lavlink.bridge.intent import Intent
from lavlink.bridge.links import bridge_links
from lavlink.bridge.persist import COALESCE_S, TargetChoice, WorldFile, choose_target, kept, legacy_state
from lavlink.bridge.planning import PlannerBusy, PlannerTimeout, Stopping, Watchdog, plan_vehicle
from lavlink.bridge.reports import PlanStatus
from lavlink.bridge.texts import restart_lines, shutdown_summary
from lavlink.mavlink.lav_codes import ORIGIN_RESTORED
from lavlink.bridge.vehicle import BridgeStats, VehicleHooks, VehicleRuntime
from lavlink.bridge.world import World
from lavlink.foundations.ratelog import CountingLog
from lavlink.mavlink.dialects.lavlink_v20 import MAV_SEVERITY_WARNING
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.statustext import statustext_chunks
from lavlink.mavlink.tlog import TlogWriter
from lavlink.mavlink.worker import Worker
from lavlink.plan import warm_up

log = logging.getLogger(__name__)

TICK_S = 0.05
__all__ = ["Bridge", "BridgeStats", "PlanState"]


class _Rounds:
    """Jobs waiting for the planner, one per vehicle: a newer job replaces its vehicle's older one
    (keeping a waiting resynchronisation); the planner takes them all at once, with the fleet's
    intents and order as of the newest."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._jobs: dict[int, Job] = {}
        self._intents: dict[int, Intent] = {}
        self._order: tuple[int, ...] = ()
        self._known: dict[int, int] = {}
        self._stuck: frozenset[int] = frozenset()
        self._yields: dict[int, frozenset[int]] = {}

    def put(self, jobs: Sequence[Job], intents: dict[int, Intent], order: tuple[int, ...],
            known: dict[int, int], stuck: frozenset[int], yields: dict[int, frozenset[int]]) -> None:
        """``known``: per vehicle, the newest cycle whose plan the world thread knew of when it
        predicted ``intents`` (a plan made since is newer than its intent there); ``stuck``: the
        vehicles that cannot give way, whom every plan keeps clear of; ``yields``: per vehicle, later
        ones it keeps clear of all the same."""
        with self._cond:
            for job in jobs:
                old = self._jobs.get(job.system)
                if old is not None and old.resync and not job.resync:
                    job = replace(job, resync=True, reasons=tuple(dict.fromkeys(old.reasons + job.reasons)))
                self._jobs[job.system] = job
            self._intents, self._order, self._known, self._stuck, self._yields = intents, order, known, stuck, yields
            self._cond.notify()

    def take(self, timeout_s: float) -> tuple[list[Job], dict[int, Intent], tuple[int, ...], dict[int, int],
                                              frozenset[int], dict[int, frozenset[int]]] | None:
        with self._cond:
            if not self._jobs:
                self._cond.wait(timeout_s)
            if not self._jobs:
                return None
            rank = {s: i for i, s in enumerate(self._order)}
            jobs = sorted(self._jobs.values(), key=lambda j: rank.get(j.system, len(rank)))
            self._jobs = {}
            return jobs, self._intents, self._order, self._known, self._stuck, self._yields

    def waiting(self, system: int) -> Job | None:
        with self._cond:
            return self._jobs.get(system)

    def pending(self) -> bool:
        with self._cond:
            return bool(self._jobs)


class Bridge:
    """The companion process' core. ``start()``, then ``stop()``; or use it as a context manager.

    ``vehicle_url`` is one link URL or several (one link per URL)."""

    def __init__(self, config: BridgeConfig, vehicle_url: str | Sequence[str], listen_url: str, *,
                 target: TargetConfig | None = None, tlog: Path | str | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.clock = clock
        urls = [vehicle_url] if isinstance(vehicle_url, str) else list(vehicle_url)
        # the log's stamps on the bridge's clock (the epoch's seconds at 1x): a replay sees the
        # times the bridge planned with, also beside a sped-up SITL
        wall0, clock0 = time.time(), clock()
        self.tlog = TlogWriter(tlog, clock=lambda: wall0 + (clock() - clock0)) if tlog else None
        self.vehicle_links, self.listen_link = bridge_links(config, urls, listen_url, self.tlog)
        self.fleet = FleetCore(config, target, links=[link.url for link in self.vehicle_links])
        # --target names the target of every vehicle without one of its own in the config
        self._from_command_line = frozenset(v.system for v in self.fleet.vehicles.values()
                                            if target is not None and not v.declared.target)
        lim = config.limits
        self._inbox: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=lim.inbox)
        self._limiter = SourceRateLimiter(lim.source_rate_hz, lim.source_burst)
        self._drops = CountingLog(log)
        self._vehicle_ids = frozenset((v.system, v.declared.component) for v in self.fleet.vehicles.values())
        self._runtimes: dict[int, VehicleRuntime] = {}
        self._runtimes_lock = threading.Lock()
        self._rounds = _Rounds()
        self._watchdog = Watchdog(config.planner.watchdog_s)
        self._quiet_waiters: list[threading.Event] = []   # sync(cycles=True) callers (world thread)
        self._world_file = self._open_world_file()      # and self._kept: the picture on disk
        self._saved_at = -math.inf
        self._world_worker = Worker(self._world_loop, "bridge-world")
        self._planner_worker = Worker(self._planner_loop, "bridge-planner")
        self._subs: list[Any] = []
        self._started = False
        self.desk = DeskRuntime(self)       # answers to operator tools, the local listen link
        self.desk.desk.note_target(self._target_choices[self.fleet.primary.system])

    # --- lifetime ------------------------------------------------------------------------------------

    def _open_world_file(self) -> WorldFile | None:
        """The threat picture file in ``security.state_dir`` (or beside the key), restored now. Each
        vehicle's target: ``--target`` > the last run's saved target > the config's (``[target]``,
        ``[[vehicle]] target``). What was restored is logged by start(), once the links are up: not
        before a busy port fails."""
        sec = self.config.security
        folder = sec.state_dir or (str(Path(sec.key_file).expanduser().parent) if sec.key_file else "")
        world_file = WorldFile(Path(folder).expanduser() / "world.json") if folder else None
        restored = world_file.load(self.clock(), time.time(), self.config.adsb.stale_s,
                                   self.config.threats.max_count) if world_file is not None else None
        saved = restored.targets if restored is not None else {}
        self._target_choices: dict[int, TargetChoice] = {}
        targets = {}
        for v in self.fleet.ordered():
            given = v.core.world.target
            explicit = v.system in self._from_command_line
            choice = choose_target(given if explicit else None, None if explicit else given,
                                   saved.get(v.system, saved.get(0)))
            self._target_choices[v.system] = choice
            if choice.origin == ORIGIN_RESTORED:
                targets[v.system] = choice.target
        if restored is not None:
            self.fleet.restore(restored.threats, targets, restored.zones)
        # what the file holds: a picture that differs already (--target won) is written at the first chance
        self._kept = kept(World(threats=restored.threats, zones=restored.zones), restored.targets) \
            if restored is not None else self._picture()
        primary = self._target_choices[self.fleet.primary.system]
        self._restart_lines = restart_lines(folder, world_file.path if world_file is not None else None, restored,
                                            primary, legacy_state(sec, folder), self._target_choices)
        return world_file

    def _picture(self) -> Any:
        return kept(self.fleet.picture, {v.system: v.core.world.target for v in self.fleet.vehicles.values()})

    def _save_world(self, now: float, *, force: bool = False) -> None:
        """Write the threat picture if it changed (coalesced; ``force`` before a job goes out)."""
        if self._world_file is None:
            return
        picture = self._picture()
        if picture == self._kept or (not force and now - self._saved_at < COALESCE_S):
            return
        try:
            self._world_file.save(self.fleet.picture, {v.system: v.core.world.target
                                                       for v in self.fleet.vehicles.values()}, now, time.time())
        except OSError as exc:
            self._count("threat picture not saved", f"threat picture not saved to {self._world_file.path}: {exc}")
            return
        self._kept, self._saved_at = picture, now

    def start(self) -> Bridge:
        warm_up()                     # the planner's compiled kernels, before the first replan needs them
        opened = []
        try:
            for link in (*self.vehicle_links, self.listen_link):
                link.start()
                opened.append(link)
            self.desk.start()               # its local link, if any, and the fence mirror
        except BaseException:               # a port in use, a bad device: nothing left open behind the error
            for link in opened:
                link.close()
            raise
        for level, line in self._restart_lines:
            log.log(level, "%s", line)
        self._subs = [link.subscribe(into=self._inbox, tag=f"vehicle:{i}") for i, link in enumerate(self.vehicle_links)]
        self._subs.append(self.inbox_subscription(self.listen_link, "listen"))
        self._started = True
        for vehicle in list(self.fleet.vehicles.values()):
            self._runtime_for(vehicle)
        self._world_worker.start()
        self._planner_worker.start()
        return self

    def stop(self) -> None:
        self._planner_worker.stop()
        for rt in self.runtimes():
            rt.stop()
        self._world_worker.stop()
        self.desk.stop()
        self._save_world(self.clock(), force=True)
        log.info("bridge stopped: %s", shutdown_summary(self.snapshot(), len(self.fleet.vehicles)))
        for sub in self._subs:
            sub.close()
        for link in (self.listen_link, *self.vehicle_links):
            link.close()
        if self.tlog is not None:
            self.tlog.close()

    def __enter__(self) -> Bridge:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- what the bridge holds (any thread) ------------------------------------------------------------

    def runtimes(self) -> list[VehicleRuntime]:
        with self._runtimes_lock:
            return list(self._runtimes.values())

    def vehicle(self, system: int) -> VehicleRuntime | None:
        """The running vehicle of that system id (None: not heard yet, or not in the fleet)."""
        with self._runtimes_lock:
            return self._runtimes.get(system)

    def _primary(self) -> VehicleRuntime | None:
        return self.vehicle(self.fleet.primary.system)

    @property
    def world(self) -> World:
        """The first vehicle's latest world (immutable; the world thread replaces it)."""
        return self.fleet.primary.core.world

    @property
    def ingestor(self) -> Any:
        """What ingestion accepted and rejected, by message type and by reason, over the fleet."""
        parts = [self.fleet.shared, *(v.core.ingestor for v in list(self.fleet.vehicles.values()))]
        return SimpleNamespace(accepted=sum((Counter(p.accepted) for p in parts), Counter()),
                               rejected=sum((Counter(p.rejected) for p in parts), Counter()))

    @property
    def vehicle_link(self) -> Any:
        return self.vehicle_links[0]

    @property
    def missions(self) -> MissionLink | None:
        """The first vehicle's mission operations (None until it is heard)."""
        rt = self._primary()
        return rt.missions if rt is not None else None

    @property
    def last_good(self) -> CycleOutcome | None:
        """What the first vehicle holds of the bridge's plans: the last ACCEPTED cycle."""
        rt = self._primary()
        return rt.last_good if rt is not None else None

    def snapshot(self, system: int | None = None) -> BridgeStats:
        """A copy of the counters and outcomes (of one vehicle, or summed over the fleet), safe to read
        from any thread."""
        rts = [rt for rt in self.runtimes() if system is None or rt.system == system]
        snaps = [rt.snapshot() for rt in rts]
        total = BridgeStats()
        for s in snaps:
            for name in ("cycles", "uploads_accepted", "uploads_failed", "infeasible", "errors", "superseded",
                         "planner_timeouts", "mission_checks", "mission_restores", "holds"):
                setattr(total, name, getattr(total, name) + getattr(s, name))
            total.outcomes += s.outcomes
        total.outcomes.sort(key=lambda o: o.job.cycle)
        del total.outcomes[:-self.config.limits.outcomes_kept]
        vehicles = [v for v in self.fleet.vehicles.values() if system is None or v.system == system]
        total.state = snaps[0].state if len(snaps) == 1 else (self._primary().stats.state if self._primary() else 0)
        total.vehicle_lost = any(v.core.vehicle_lost for v in vehicles)
        total.link_losses = sum(v.core.link_losses for v in vehicles)
        total.resyncs = sum(v.core.resyncs for v in vehicles)
        rejected: dict[str, int] = dict(self.fleet.shared.rejected)
        for v in vehicles:
            for reason, n in v.core.ingestor.rejected.items():
                rejected[reason] = rejected.get(reason, 0) + n
        for reason, n in self.fleet.refusals().items():
            rejected[reason] = rejected.get(reason, 0) + n
        total.rejected = rejected
        dropped = dict(self._drops.counts())
        full = sum(sub.dropped for sub in self._subs)
        if full:
            dropped["inbox full"] = full
        total.dropped = dropped
        total.signing = {link.name: st for link in (self.listen_link, *self.vehicle_links)
                         if (st := link.signing_stats()) is not None}
        return total

    def vehicle_views(self, now: float) -> tuple[VehicleView, ...]:
        """Every vehicle as a status answer reports it (world thread)."""
        out = []
        for v in self.fleet.ordered():
            rt = self.vehicle(v.system)
            out.append(VehicleView(v.system, v.link, v.core.world, rt.snapshot() if rt else BridgeStats(),
                                   rt.last_good if rt else None, v.core.vehicle_lost, v.declared.priority,
                                   v.config.mission.altitude_m, v.predicted, v.predicted_s))
        return tuple(out)

    # --- the listen link's reader thread -------------------------------------------------------------

    def listen_filter(self, msg: Any) -> bool:
        """Keep spoofed vehicle frames and floods out of the inbox (runs on a reader thread)."""
        src = msg.get_srcSystem()
        if (src, msg.get_srcComponent()) in self._vehicle_ids:
            return self._drop("listen link: frame with the vehicle's ids", msg)
        if not self._limiter.allow(src, time.monotonic()):
            return self._drop(f"rate limit (source {src})", msg)
        return True

    def _drop(self, reason: str, msg: Any) -> bool:
        self._count(reason, f"dropped {msg.get_type()} from {msg.get_srcSystem()}/{msg.get_srcComponent()}: "
                            f"{reason}")
        return False

    def _count(self, reason: str, text: str, exc_info: bool = False) -> None:
        """Count one dropped input under ``reason``; log it rate-limited."""
        self._drops.count(reason, time.monotonic(), text, exc_info=exc_info)

    def inbox_subscription(self, link: Any, tag: str) -> Any:
        """``link``'s frames into the world thread's inbox, through the listen filter (a listen link)."""
        return link.subscribe(into=self._inbox, tag=tag, accept=self.listen_filter)

    def post(self, tag: str, item: Any) -> None:
        """Into the world thread's inbox (a vehicle thread's outcome, a fence, a replan request)."""
        self._inbox.put((tag, item))

    def sync(self, timeout_s: float = 10.0, *, cycles: bool = False) -> bool:
        """Wait until the world thread has taken in every message queued before this call; with
        ``cycles``, also until no planning cycle is in flight, queued or waiting out its debounce
        (what was taken in has been planned, and its upload has ended). False if that did not
        happen within ``timeout_s``."""
        taken = threading.Event()
        try:
            self._inbox.put(("sync", (taken, cycles)), timeout=timeout_s)
        except queue.Full:
            return False
        return taken.wait(timeout_s)

    # --- the world thread ----------------------------------------------------------------------------

    def _runtime_for(self, vehicle: FleetVehicle) -> VehicleRuntime | None:
        """The vehicle's runtime, started the first time its link is known."""
        with self._runtimes_lock:
            rt = self._runtimes.get(vehicle.system)
        if rt is not None or vehicle.link is None or not self._started:
            return rt
        system = vehicle.system
        hooks = VehicleHooks(world=lambda: self.fleet.vehicles[system].core.world, post=self.post,
                             report=self._report, newer_job=lambda: self._rounds.waiting(system),
                             label=lambda: f"vehicle {system}: " if len(self.fleet.vehicles) > 1 else "",
                             clock=self.clock)
        rt = VehicleRuntime(system, vehicle.config, self.vehicle_links[vehicle.link], hooks)
        with self._runtimes_lock:
            self._runtimes[system] = rt
        self._vehicle_ids = frozenset((v.system, v.declared.component) for v in self.fleet.vehicles.values())
        rt.start()
        return rt

    def _world_loop(self, stopping: threading.Event) -> None:
        fleet = self.fleet
        next_housekeeping = next_separation = self.clock()
        while not stopping.is_set():
            try:
                tag, item = self._inbox.get(timeout=min(TICK_S, fleet.wake_in(self.clock())))
            except queue.Empty:
                tag, item = "", None
            now = self.clock()
            jobs: list[Job] = []
            try:
                self._world_input(tag, item, now)
                if now >= next_housekeeping:
                    next_housekeeping = now + HOUSEKEEPING_S
                    self._housekeeping(now)
                if now >= next_separation:
                    next_separation = now + self.config.fleet.check_interval_s
                    self._check_separation(now)
                jobs = fleet.poll(now)
                self._save_world(now, force=bool(jobs))     # no plan the file does not cover
            except Exception as exc:   # one bad input must not stop the world thread: drop it, count it
                self._count("world thread error", f"world thread: {tag or 'timer'} input dropped: {exc!r}",
                            exc_info=True)
                continue
            if jobs:
                self._queue_round(jobs)
            if self._quiet_waiters and fleet.quiet() and not self._rounds.pending():
                for waiter in self._quiet_waiters:
                    waiter.set()
                self._quiet_waiters.clear()

    def _queue_round(self, jobs: list[Job]) -> None:
        for job in jobs:
            rt = self.vehicle(job.system)
            if rt is None:
                continue
            if job.resync:
                rt.request_home()
            rt.set_state(PlanState.PLANNING)
            # the marker that ties this job to the messages before it in the tlog
            # (and when the job was queued: the moment its plan is for, which a replay must plan at)
            mark = PlanStatus(job.cycle, PlanState.PLANNING, math.nan, 0.0, 0, False, vehicle=job.system,
                              queued_age_s=self.clock() - job.queued_s)
            self._send_on(rt, [mark.message(self.listen_link.mav)])
        vehicles = self.fleet.ordered()
        intents = self.fleet.intents()
        stuck = self.fleet.stuck_systems(intents) - {job.system for job in jobs}
        self._rounds.put(jobs, intents, tuple(v.system for v in vehicles),
                         {v.system: v.planned_cycle for v in vehicles}, stuck, self.fleet.yields())

    def _housekeeping(self, now: float) -> None:
        for system, todo in self.fleet.housekeeping(now):
            rt = self.vehicle(system)
            if todo == "request home" and rt is not None:
                rt.request_home()
            elif todo == "link lost":
                who = f"vehicle {system}" if len(self.fleet.vehicles) > 1 else "vehicle"
                self.listen_link.send_all(statustext_chunks(
                    self.listen_link.mav, MAV_SEVERITY_WARNING, f"lavlink: {who} link lost", 0))
        for vehicle in self.fleet.vehicles.values():
            rt = self.vehicle(vehicle.system)
            if rt is not None:
                core = vehicle.core
                rt.housekeeping(now, core.in_flight is not None, lambda reason, c=core: c.demand(reason, now))

    def _check_separation(self, now: float) -> None:
        for gives_way, to, s in self.fleet.separation_check(now):
            self._count(f"separation from vehicle {to} broke", f"vehicle {gives_way} predicted {s.distance_m:.0f} m from "
                        f"vehicle {to} at +{s.at_s:.0f} s (required {s.required_m:.0f} m): it gives way")

    def _world_input(self, tag: str, item: Any, now: float) -> None:
        fleet = self.fleet
        self.desk.tick(now)                 # after the last poll
        if tag.startswith("vehicle:") or tag in ("listen", "local"):
            if self.tlog is not None:
                self.tlog.write_message(item)
            before = fleet.world_for(item)
            link = int(tag[8:]) if tag.startswith("vehicle:") else None
            ingested = fleet.on_message(item, now, link)
            self.desk.message(tag, item, ingested, before, now)
            if link is not None:
                vehicle = fleet.vehicles.get(item.get_srcSystem())
                if vehicle is not None and vehicle.link == link:
                    rt = self._runtime_for(vehicle)
                    if rt is not None:
                        rt.on_vehicle_message(item, now, vehicle.core.in_flight is not None)
        elif tag == "sync":
            taken, cycles = item
            if cycles:
                self._quiet_waiters.append(taken)   # set by the loop once no cycle is in flight or due
            else:
                taken.set()
        elif tag == "outcome":
            fleet.on_outcome(item)
            self.desk.outcome(item, now)
        elif tag == "fence":
            fleet.on_update(self.desk.fence_in(item))     # never the fence mirror's own circles
        elif tag == "replan":
            system, reason = item
            fleet.demand(system, reason, now)
        elif tag == "planned":
            fleet.on_planned(*item)

    # --- the planner thread --------------------------------------------------------------------------

    def _planner_loop(self, stopping: threading.Event) -> None:
        made: dict[int, tuple[int, Intent]] = {}     # per vehicle, the last plan made here: (cycle, intent)
        while not stopping.is_set():
            got = self._rounds.take(TICK_S)
            if got is None:
                continue
            jobs, intents, order, known, stuck, yields = got
            # a plan made after the world thread predicted the round is what that vehicle will fly
            fresh = {s: i for s, (cycle, i) in made.items() if cycle > known.get(s, 0)}
            for job in jobs:
                if stopping.is_set():
                    return
                rt = self.vehicle(job.system)
                if rt is None:
                    continue
                ahead = order[:order.index(job.system)] if job.system in order else ()
                extra = stuck | yields.get(job.system, frozenset())
                keep_clear = [*ahead, *(s for s in order if s in extra and s not in ahead and s != job.system)]
                give_way_to = [i for s in keep_clear if (i := fresh.get(s) or intents.get(s)) is not None]
                everyone = {**intents, **fresh}
                try:
                    planned = self._watchdog.run(
                        lambda j=job, r=rt: plan_vehicle(j, r.config, give_way_to, everyone,
                                                         planner=lambda *a: plan_job(*a)),   # looked up at call time (tests patch it)
                        f"bridge-planner-{job.cycle}", stopping)
                except Stopping:
                    return
                except (PlannerTimeout, PlannerBusy) as exc:
                    log.error("cycle %d: %s; last plan kept", job.cycle, exc)
                    if isinstance(exc, PlannerTimeout):      # a busy planner is the same timeout, counted once
                        rt.count_timeout()
                    rt.record(CycleOutcome(job=job, state=PlanState.ERROR, note=f"error: {exc}"))
                    continue
                except Exception as exc:  # the planner failed: keep the last plan
                    log.exception("cycle %d failed", job.cycle)
                    rt.record(CycleOutcome(job=job, state=PlanState.ERROR, note=f"error: {exc}"))
                    continue
                if planned.intent is not None:
                    fresh[job.system] = planned.intent
                    made[job.system] = (job.cycle, planned.intent)
                if planned.mission is not None:
                    self.post("planned", (job.system, job.cycle, planned.mission, planned.intent))
                rt.give(planned)

    # --- reporting -----------------------------------------------------------------------------------

    def _report(self, msgs: list[Any]) -> None:
        """A vehicle's reports to the listen links (its own link has them already)."""
        self.listen_link.send_all(msgs)
        self.desk.send_local(msgs)

    def _send_on(self, rt: VehicleRuntime, msgs: list[Any]) -> None:
        rt.link.send_all(msgs)
        self._report(msgs)
