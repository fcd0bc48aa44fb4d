"""The bridge runtime: two links, one world thread, one mission thread, one tlog.

- The **links** (:class:`lavlink.mavlink.link.MavLink`) own the sockets and reader threads: one to
  the autopilot (``--vehicle``), one where threat sources, target updates and GCSs connect
  (``--listen``). Both feed one inbox.
- The **world thread** runs the sans-IO :class:`~lavlink.bridge.core.BridgeCore`: it ingests every
  message, decides when to replan (debounced) and hands the mission thread a job. It writes every
  received message to the tlog in the order it processes them, and marks each job there with a
  LAV_PLAN_STATUS(planning), so that a replay of the log sees exactly what each plan saw.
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

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.core import (
    HOUSEKEEPING_S,
    BridgeCore,
    CycleOutcome,
    Job,
    PlanState,
    job_mission,
    plan_job,
)
from lavlink.bridge.ingest import fence_threats
from lavlink.bridge.world import World
from lavlink.mavlink.items import MissionType
from lavlink.mavlink.link import Heartbeat, MavLink, MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.tlog import TlogWriter
from lavlink.mavlink.worker import Worker

log = logging.getLogger(__name__)

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_SEVERITY_WARNING, MAV_SEVERITY_NOTICE, MAV_SEVERITY_INFO = 4, 5, 6
MAV_CMD_REQUEST_MESSAGE = 512
MSG_ID_HOME_POSITION = 242
STATUSTEXT_CHUNK = 50
TICK_S = 0.05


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

    def put(self, job: Job) -> None:
        with self._cond:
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
        # received frames are logged by the world thread, in processing order; sent ones by the links
        self.tlog = TlogWriter(tlog) if tlog else None
        self.vehicle_link = MavLink(vehicle_url, source_system=ids.system, source_component=ids.component,
                                    heartbeat=hb, tlog=self.tlog, tlog_received=False, name="vehicle")
        self.listen_link = MavLink(listen_url, source_system=ids.system, source_component=ids.component,
                                   heartbeat=hb, tlog=self.tlog, tlog_received=False, name="listen")
        self.missions = MissionLink(self.vehicle_link, ids.vehicle_system, ids.vehicle_component)
        self.core = BridgeCore(config, target)
        self._inbox: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=10_000)
        self._mailbox = _Mailbox()
        self._lock = threading.Lock()
        self.stats = BridgeStats()
        self._last_good: CycleOutcome | None = None
        self._text_id = itertools.count(1)
        self._world_worker = Worker(self._world_loop, "bridge-world")
        self._mission_worker = Worker(self._mission_loop, "bridge-mission")
        self._subs: list[Any] = []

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
        if self.tlog is not None:
            self.tlog.close()

    def __enter__(self) -> Bridge:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def world(self) -> World:
        """The latest world snapshot (immutable; the world thread replaces it)."""
        return self.core.world

    @property
    def ingestor(self) -> Any:
        return self.core.ingestor

    def snapshot(self) -> BridgeStats:
        """A copy of the counters and outcomes, safe to read from any thread."""
        with self._lock:
            s = self.stats
            return replace(s, outcomes=list(s.outcomes), rejected=dict(self.core.ingestor.rejected),
                           vehicle_lost=self.core.vehicle_lost, link_losses=self.core.link_losses,
                           resyncs=self.core.resyncs)

    @property
    def last_good(self) -> CycleOutcome | None:
        with self._lock:
            return self._last_good

    # --- the world thread ----------------------------------------------------------------------------

    def _world_loop(self, stopping: threading.Event) -> None:
        core = self.core
        self._request_home()
        self._fetch_fence_async()
        next_housekeeping = self.clock()
        while not stopping.is_set():
            try:
                tag, item = self._inbox.get(timeout=min(TICK_S, core.wake_in(self.clock())))
            except queue.Empty:
                tag, item = "", None
            now = self.clock()
            if tag in ("vehicle", "listen"):
                if self.tlog is not None:
                    self.tlog.write_message(item)
                core.on_message(item, now)
            elif tag == "outcome":
                core.on_outcome(item)
            elif tag == "fence":
                core.on_update(item)
            if now >= next_housekeeping:
                next_housekeeping = now + HOUSEKEEPING_S
                for todo in core.housekeeping(now):
                    if todo == "request home":
                        self._request_home()
                    elif todo == "link lost":
                        self.listen_link.send_all(statustext_chunks(
                            self.listen_link.mav, MAV_SEVERITY_WARNING, "lavlink: vehicle link lost", 0))
            job = core.poll(now)
            if job is not None:
                if job.resync:
                    self._request_home()
                # the marker that ties this job to the messages before it in the tlog
                self._send_status(job.cycle, PlanState.PLANNING, math.nan, 0.0, 0, False)
                self._mailbox.put(job)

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
        self._set_state(PlanState.PLANNING)
        started = time.perf_counter()
        problem, result = plan_job(job, self.config, self.clock())
        planning_ms = 1000 * (time.perf_counter() - started)
        if isinstance(problem, str) or result is None:
            return CycleOutcome(job=job, state=PlanState.IDLE, note=str(problem))
        if self._mailbox.pending():
            return CycleOutcome(job=job, state=PlanState.SUPERSEDED, problem=problem, result=result,
                                planning_ms=planning_ms, note="superseded by a newer world")
        if not result.feasible:
            return CycleOutcome(job=job, state=PlanState.INFEASIBLE, problem=problem, result=result,
                                planning_ms=planning_ms, note="no feasible path; last plan kept")
        mission = job_mission(job, problem, result, self.config)
        self._set_state(PlanState.UPLOADING)
        m = self.config.mission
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
            if outcome.state == PlanState.SUPERSEDED:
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
        if outcome.state == PlanState.SUPERSEDED:
            return
        self._inbox.put(("outcome", outcome))
        self._report(outcome)

    # --- reporting -----------------------------------------------------------------------------------

    def _send_both(self, msgs: list[Any]) -> None:
        self.vehicle_link.send_all(msgs)
        self.listen_link.send_all(msgs)

    def _set_state(self, state: int) -> None:
        with self._lock:
            self.stats.state = state

    def _send_status(self, cycle: int, state: int, cost: float, planning_ms: float, items: int,
                     feasible: bool) -> None:
        mav = self.vehicle_link.mav
        self._send_both([mav.MAVLink_lav_plan_status_message(cycle, state, float(cost), float(planning_ms),
                                                             items, int(feasible))])

    def _report(self, outcome: CycleOutcome) -> None:
        good = self.last_good
        r = outcome.result
        cost = r.cost if r is not None else (good.result.cost if good is not None and good.result else math.nan)
        items = len(good.mission.items) if good is not None and good.mission is not None else 0
        self._send_status(outcome.job.cycle, outcome.state, cost, outcome.planning_ms, items,
                          bool(r is not None and r.feasible))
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
        text += f" ({', '.join(outcome.job.reasons)})"
        log.info("%s", text)
        mav = self.vehicle_link.mav
        self._send_both(statustext_chunks(mav, severity, text, next(self._text_id) % 65535 + 1))
