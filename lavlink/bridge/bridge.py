"""The bridge runtime: two links, one world-model thread, one mission thread.

- The **links** (:class:`lavlink.mavlink.link.MavLink`) own the sockets and reader threads: one to
  the autopilot (``--vehicle``), one where threat sources, target updates and GCSs connect
  (``--listen``). Both feed one inbox.
- The **world thread** owns the :class:`~lavlink.bridge.world.World`: it ingests every message,
  decides when to replan (debounced) and hands the mission thread a snapshot.
- The **mission thread** plans, uploads, sets the current item and reports. It takes only the latest
  job (a newer world supersedes an older one) and never touches the world; its outcomes go back to
  the world thread through the inbox.

The plan in force changes only when an upload is ACCEPTED; an infeasible or failed cycle keeps it.
"""

from __future__ import annotations

import itertools
import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.ingest import Ingestor, Rejected, fence_threats
from lavlink.bridge.problem import PlanningProblem, build_problem, route_en_m
from lavlink.bridge.triggers import PlanBasis, replan_reasons
from lavlink.bridge.world import HeartbeatSeen, Target, TargetSet, World, apply, expire
from lavlink.mavlink.items import MissionType
from lavlink.mavlink.link import Heartbeat, MavLink, MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.worker import Worker
from lavlink.missionize import Mission, mission_from_route
from lavlink.plan import PlanResult, plan
from lavlink.plan.planner import PATH_EFWA

log = logging.getLogger(__name__)

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_SEVERITY_WARNING, MAV_SEVERITY_NOTICE, MAV_SEVERITY_INFO = 4, 5, 6
MAV_CMD_REQUEST_MESSAGE = 512
MSG_ID_HOME_POSITION = 242
STATUSTEXT_CHUNK = 50
TICK_S = 0.05
HOUSEKEEPING_S = 1.0
LINK_TIMEOUT_S = 5.0            # about five missed 1 Hz heartbeats


class PlanState:
    IDLE, PLANNING, UPLOADING, ACTIVE, INFEASIBLE, ERROR = range(6)
    NAMES = ("idle", "planning", "uploading", "active", "infeasible", "error")


@dataclass(frozen=True)
class Job:
    cycle: int
    world: World
    reasons: tuple[str, ...]
    queued_s: float
    resync: bool = False        # the vehicle link came back: check the vehicle's mission first


@dataclass(frozen=True, eq=False)
class CycleOutcome:
    """What one planning cycle did (posted from the mission thread to the world thread)."""

    job: Job
    state: int
    problem: PlanningProblem | None = None
    result: PlanResult | None = None
    mission: Mission | None = None
    upload: MissionResult | None = None
    planning_ms: float = float("nan")
    upload_ms: float = float("nan")
    accepted_s: float | None = None      # the vehicle ACKed the upload (bridge clock)
    current_s: float | None = None       # ... and confirmed the new current item
    uploaded: bool = False       # this cycle sent a mission (a resync that found it intact did not)
    note: str = ""


@dataclass
class BridgeStats:
    """Counters and the recent cycles, read by the CLI, the demo and the tests (under a lock)."""

    cycles: int = 0
    uploads_accepted: int = 0
    uploads_failed: int = 0
    infeasible: int = 0
    errors: int = 0
    superseded: int = 0
    link_losses: int = 0
    resyncs: int = 0
    vehicle_lost: bool = False
    outcomes: list[CycleOutcome] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)
    state: int = PlanState.IDLE


class _Mailbox:
    """A one-slot queue: ``put`` replaces what was waiting (the newest world wins)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: Job | None = None
        self.replaced = 0

    def put(self, job: Job) -> None:
        with self._cond:
            if self._item is not None:
                self.replaced += 1
            self._item = job
            self._cond.notify()

    def take(self, timeout_s: float) -> Job | None:
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout_s)
            job, self._item = self._item, None
            return job

    def pending(self) -> bool:
        with self._cond:
            return self._item is not None


def statustext_chunks(mav: Any, severity: int, text: str, ident: int) -> list[Any]:
    """STATUSTEXT messages carrying ``text``, chunked at 50 characters as MAVLink 2 allows."""
    data = text.encode("ascii", "replace")
    if len(data) <= STATUSTEXT_CHUNK:
        return [mav.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i:i + STATUSTEXT_CHUNK] for i in range(0, len(data), STATUSTEXT_CHUNK)]
    if len(chunks[-1]) == STATUSTEXT_CHUNK:
        chunks.append(b"")      # the receiver knows a text is complete by a chunk shorter than 50
    return [mav.MAVLink_statustext_message(severity, c, ident, i) for i, c in enumerate(chunks)]


class Bridge:
    """The companion process' core. ``start()``, then ``stop()``; or use it as a context manager."""

    def __init__(self, config: BridgeConfig, vehicle_url: str, listen_url: str, *,
                 target: TargetConfig | None = None, tlog: Path | str | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.clock = clock
        ids = config.ids
        hb = Heartbeat(type=MAV_TYPE_ONBOARD_CONTROLLER, autopilot=MAV_AUTOPILOT_INVALID,
                       system_status=MAV_STATE_ACTIVE)
        self.vehicle_link = MavLink(vehicle_url, source_system=ids.system, source_component=ids.component,
                                    heartbeat=hb, tlog=tlog, name="vehicle")
        self.listen_link = MavLink(listen_url, source_system=ids.system, source_component=ids.component,
                                   heartbeat=hb, name="listen")
        self.missions = MissionLink(self.vehicle_link, ids.vehicle_system, ids.vehicle_component)
        self.ingestor = Ingestor(config)
        initial = target or config.target
        self._world = World()
        if initial is not None:
            self._world = apply(self._world, TargetSet(Target(initial.lat, initial.lon, initial.alt_m,
                                                              initial.loiter_radius_m)))
        self._inbox: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=10_000)
        self._mailbox = _Mailbox()
        self._lock = threading.Lock()
        self.stats = BridgeStats()
        self._basis: PlanBasis | None = None
        self._last_good: CycleOutcome | None = None
        self._cycle = itertools.count(1)
        self._text_id = itertools.count(1)
        self._world_worker = Worker(self._world_loop, "bridge-world")
        self._mission_worker = Worker(self._mission_loop, "bridge-mission")
        self._subs: list[Any] = []
        self._pending_reasons: tuple[str, ...] = ()
        self._in_flight: Job | None = None       # submitted, no outcome yet (world thread only)

    # --- lifetime ------------------------------------------------------------------------------------

    def start(self) -> Bridge:
        self.vehicle_link.start()
        self.listen_link.start()
        self._subs = [self.vehicle_link.subscribe(into=self._inbox, tag="vehicle"),
                      self.listen_link.subscribe(into=self._inbox, tag="listen")]
        self._world_worker.start()
        self._mission_worker.start()
        return self

    def stop(self) -> None:
        self._mission_worker.stop()
        self._world_worker.stop()
        for sub in self._subs:
            sub.close()
        self.listen_link.close()
        self.vehicle_link.close()

    def __enter__(self) -> Bridge:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def world(self) -> World:
        with self._lock:
            return self._world

    def snapshot(self) -> BridgeStats:
        """A copy of the counters and outcomes, safe to read from any thread."""
        with self._lock:
            s = self.stats
            return replace(s, outcomes=list(s.outcomes), rejected=dict(self.ingestor.rejected))

    @property
    def last_good(self) -> CycleOutcome | None:
        with self._lock:
            return self._last_good

    # --- the world thread ----------------------------------------------------------------------------

    def _world_loop(self, stopping: threading.Event) -> None:
        self._request_home()
        self._fetch_fence_async()
        pending_since: float | None = None
        last_change = next_housekeeping = self.clock()
        checked_version, checked_fix, checked_at = -1, None, 0.0
        while not stopping.is_set():
            wait = TICK_S
            if pending_since is not None:      # wake up exactly when the debounce expires
                wait = max(0.0, min(wait, last_change + self.config.replan.debounce_s - self.clock()))
            try:
                tag, item = self._inbox.get(timeout=wait)
            except queue.Empty:
                tag, item = "", None
            now = self.clock()
            if tag in ("vehicle", "listen"):
                self._on_message(item, now)
            elif tag == "outcome":
                self._on_outcome(item)
            elif tag == "fence":
                self._set_world(apply(self.world, item))
            if now >= next_housekeeping:
                next_housekeeping = now + HOUSEKEEPING_S
                self._set_world(expire(self.world, now, self.config.adsb.stale_s))
                if self.world.home is None:
                    self._request_home()
                self._check_link(now)
            world = self.world
            fix = world.vehicle.stamp_s if world.vehicle else None
            # threats, target and home bump the version; a new vehicle fix matters at once while
            # nothing is planned yet, and about once a second after that (has it left its route?)
            if world.version != checked_version or (fix != checked_fix and (
                    self._basis is None or now - checked_at >= HOUSEKEEPING_S)):
                checked_version, checked_fix, checked_at = world.version, fix, now
                busy = self._in_flight is not None and self._in_flight.world.version == world.version
                reasons = [] if busy else replan_reasons(self._basis, world, self.config, now)
                if reasons:
                    pending_since = pending_since or now
                    last_change = now
                    self._pending_reasons = tuple(reasons)
            if pending_since is not None and (now - last_change >= self.config.replan.debounce_s
                                              or now - pending_since >= 10 * self.config.replan.debounce_s):
                job = Job(next(self._cycle), self.world, self._pending_reasons, now)
                self._in_flight = job
                self._mailbox.put(job)
                pending_since = None

    def _check_link(self, now: float) -> None:
        seen = self.world.heartbeat_s
        with self._lock:
            lost = self.stats.vehicle_lost
        if not lost and seen is not None and now - seen > LINK_TIMEOUT_S:
            with self._lock:
                self.stats.vehicle_lost = True
                self.stats.link_losses += 1
            log.warning("vehicle link lost: no heartbeat for %.1f s", now - seen)
            self.listen_link.send_all(statustext_chunks(self.listen_link.mav, MAV_SEVERITY_WARNING,
                                                        "lavlink: vehicle link lost", 0))

    def _link_restored(self, now: float) -> None:
        with self._lock:
            self.stats.vehicle_lost = False
            self.stats.resyncs += 1
        log.warning("vehicle link restored: checking the vehicle's mission")
        self._request_home()
        job = Job(next(self._cycle), self.world, ("link restored",), now, resync=True)
        self._in_flight = job
        self._mailbox.put(job)

    def _set_world(self, world: World) -> None:
        with self._lock:
            self._world = world

    def _on_message(self, msg: Any, now: float) -> None:
        outcome = self.ingestor.ingest(msg, self.world, now)
        if outcome is None or isinstance(outcome, Rejected):
            return
        self._set_world(apply(self.world, outcome))
        if isinstance(outcome, HeartbeatSeen) and self.stats.vehicle_lost:
            self._link_restored(now)

    def _on_outcome(self, outcome: CycleOutcome) -> None:
        if self._in_flight is not None and outcome.job.cycle >= self._in_flight.cycle:
            self._in_flight = None
        if outcome.state == PlanState.ACTIVE and outcome.problem is not None and outcome.result is not None:
            w = outcome.job.world
            start = np.array(outcome.problem.scenario.start) * outcome.problem.unit_m
            route = np.vstack([start, route_en_m(outcome.problem, outcome.result)])
            assert w.home is not None and w.target is not None
            self._basis = PlanBasis(home=w.home, target=w.target, threats=w.threats, route_en_m=route)
        elif self._basis is None and outcome.state in (PlanState.INFEASIBLE, PlanState.ERROR):
            # nothing in force yet: remember the world that failed, so that only a change replans
            w = outcome.job.world
            if w.home is not None and w.target is not None and w.vehicle is not None:
                e, n = w.home.to_enu(w.vehicle.lat_deg, w.vehicle.lon_deg)
                te, tn = w.home.to_enu(w.target.lat_deg, w.target.lon_deg)
                self._basis = PlanBasis(home=w.home, target=w.target, threats=w.threats,
                                        route_en_m=np.array([[float(e), float(n)], [float(te), float(tn)]]))

    def _request_home(self) -> None:
        ids = self.config.ids
        mav = self.vehicle_link.mav
        self.vehicle_link.send(mav.MAVLink_command_long_message(
            ids.vehicle_system, ids.vehicle_component, MAV_CMD_REQUEST_MESSAGE, 0,
            MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))

    def _fetch_fence_async(self) -> None:
        if not self.config.fence.enabled:
            return

        def fetch() -> None:
            done = self.missions.download(MissionType.FENCE)
            if done.result == MissionResult.ACCEPTED:
                self._inbox.put(("fence", fence_threats(done.items, self.clock(),
                                                        self.config.threats.max_radius_m)))
            else:
                log.info("fence download: %s", done.result.name)

        # a one-shot transfer at start; MissionLink serialises it with the uploads
        threading.Thread(target=fetch, name="bridge-fence", daemon=True).start()

    # --- the mission thread --------------------------------------------------------------------------

    def _mission_loop(self, stopping: threading.Event) -> None:
        while not stopping.is_set():
            job = self._mailbox.take(TICK_S)
            if job is None:
                continue
            try:
                outcome = self._cycle_once(job, stopping)
            except Exception as exc:  # the planner or the mission layer failed: keep the last plan
                log.exception("cycle %d failed", job.cycle)
                outcome = CycleOutcome(job=job, state=PlanState.ERROR, note=f"error: {exc}")
            self._record(outcome)

    def _cycle_once(self, job: Job, stopping: threading.Event) -> CycleOutcome:
        if job.resync:
            good = self.last_good
            done = self.missions.download(MissionType.MISSION)
            if (good is not None and good.mission is not None and done.result == MissionResult.ACCEPTED
                    and done.items == good.mission.items):
                return CycleOutcome(job=job, state=PlanState.ACTIVE, problem=good.problem, result=good.result,
                                    mission=good.mission, upload=MissionResult.ACCEPTED,
                                    note="resynchronised: the vehicle still flies the last plan")
            log.warning("resync: the vehicle's mission (%s, %d items) is not the last plan: replanning",
                        done.result.name, len(done.items))
        self._status(PlanState.PLANNING, job.cycle)
        problem = build_problem(job.world, self.config, self.clock())
        if isinstance(problem, str):
            return CycleOutcome(job=job, state=PlanState.IDLE, note=problem)
        p = self.config.planner
        started = time.perf_counter()
        result = plan(problem.scenario, n=p.n, method=p.method, evaluations=p.evaluations, seed=p.seed,
                      k=p.k, options=replace(PATH_EFWA, max_seconds=p.timeout_s))
        planning_ms = 1000 * (time.perf_counter() - started)
        if self._mailbox.pending():
            return CycleOutcome(job=job, state=-1, problem=problem, result=result, planning_ms=planning_ms,
                                note="superseded by a newer world")
        if not result.feasible:
            return CycleOutcome(job=job, state=PlanState.INFEASIBLE, problem=problem, result=result,
                                planning_ms=planning_ms, note="no feasible path; last plan kept")
        target = job.world.target
        assert target is not None
        m = self.config.mission
        mission = mission_from_route(problem.home, route_en_m(problem, result), altitude_m=m.altitude_m,
                                     loiter_radius_m=target.loiter_radius_m, target_alt_m=target.alt_m,
                                     acceptance_radius_m=m.acceptance_radius_m, autopilot=m.autopilot)
        self._status(PlanState.UPLOADING, job.cycle)
        started = time.perf_counter()
        upload = MissionResult.ERROR
        accepted_s = None
        for attempt in range(m.upload_retries + 1):
            if stopping.is_set():
                break
            upload = self.missions.upload(mission.items).result
            if upload == MissionResult.ACCEPTED:
                accepted_s = self.clock()
                upload = self.missions.set_current(mission.first_seq).result
                if upload == MissionResult.ACCEPTED:
                    break
            log.warning("cycle %d: upload attempt %d: %s", job.cycle, attempt + 1, upload.name)
            if stopping.wait(m.retry_backoff_s * 2**attempt):
                break
        upload_ms = 1000 * (time.perf_counter() - started)
        state = PlanState.ACTIVE if upload == MissionResult.ACCEPTED else PlanState.ERROR
        return CycleOutcome(job=job, state=state, problem=problem, result=result, mission=mission,
                            upload=upload, planning_ms=planning_ms, upload_ms=upload_ms,
                            accepted_s=accepted_s, current_s=self.clock() if state == PlanState.ACTIVE else None,
                            uploaded=True)

    def _record(self, outcome: CycleOutcome) -> None:
        with self._lock:
            s = self.stats
            s.cycles += 1
            if outcome.state == -1:
                s.superseded += 1
            elif outcome.state == PlanState.ACTIVE:
                s.uploads_accepted += int(outcome.uploaded)
                self._last_good = outcome
            elif outcome.state == PlanState.INFEASIBLE:
                s.infeasible += 1
            elif outcome.state == PlanState.ERROR:
                s.errors += 1
                if outcome.upload is not None:
                    s.uploads_failed += 1
            if outcome.state >= 0:
                s.state = outcome.state
            s.outcomes.append(outcome)
            del s.outcomes[:-1000]   # bounded: the last thousand cycles
        if outcome.state == -1:
            return
        self._inbox.put(("outcome", outcome))
        self._report(outcome)

    # --- reporting -----------------------------------------------------------------------------------

    def _send_both(self, msgs: list[Any]) -> None:
        self.vehicle_link.send_all(msgs)
        self.listen_link.send_all(msgs)

    def _status(self, state: int, cycle: int) -> None:
        with self._lock:
            self.stats.state = state

    def _report(self, outcome: CycleOutcome) -> None:
        mav = self.vehicle_link.mav
        good = self.last_good
        cost = good.result.cost if good is not None and good.result is not None else math.nan
        items = len(good.mission.items) if good is not None and good.mission is not None else 0
        r = outcome.result
        self._send_both([mav.MAVLink_lav_plan_status_message(
            outcome.job.cycle, outcome.state, float(r.cost if r is not None else cost),
            float(outcome.planning_ms), items, int(bool(r is not None and r.feasible)))])
        threats = len(outcome.job.world.threats)
        if outcome.state == PlanState.ACTIVE and r is not None and outcome.mission is not None:
            text = (f"replan {outcome.job.cycle}: {threats} threats, cost {r.cost:.1f}, "
                    f"{outcome.planning_ms:.0f} ms, {len(outcome.mission.items)} items ACCEPTED")
            severity = MAV_SEVERITY_INFO
        elif outcome.state == PlanState.INFEASIBLE:
            text = f"replan {outcome.job.cycle}: {threats} threats, INFEASIBLE, last plan kept"
            severity = MAV_SEVERITY_WARNING
        elif outcome.state == PlanState.ERROR:
            what = outcome.upload.name if outcome.upload is not None else outcome.note
            text = f"replan {outcome.job.cycle}: upload {what}, last plan kept"
            severity = MAV_SEVERITY_WARNING
        else:
            text = f"replan {outcome.job.cycle}: {outcome.note}"
            severity = MAV_SEVERITY_NOTICE
        log.info("%s (%s)", text, ", ".join(outcome.job.reasons))
        self._send_both(statustext_chunks(mav, severity, text, next(self._text_id) % 65535 + 1))
