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

Reliability and security:

- **Signing**: the listen link signs and requires MAVLink 2 signatures unless the config turns it
  off (``security.sign_listen``; a bridge without ``security.key_file`` refuses to start, naming the
  setting); the vehicle link optionally (``security.sign_vehicle``). Rejections are counted per
  link (:attr:`BridgeStats.signing`).
- **Limits**: on the listen link's reader thread, before anything is queued, frames that claim the
  vehicle's ids are dropped and each source system is rate-limited; the inbox is bounded; each drop
  is counted in :attr:`BridgeStats.dropped` and logged (rate-limited).
- **Planner watchdog**: planning runs on its own thread; a call still running after
  ``planner.watchdog_s`` is abandoned (ERROR, last plan kept). While it is still running, further
  cycles fail fast ("planner busy") instead of piling up threads.
- **Mission watch**: the vehicle's mission can change behind the bridge's back (another GCS
  uploads, the autopilot reboots). A MISSION_CURRENT whose item count does not match the plan in
  force (twice in a row), or the periodic ``mission.check_interval_s``, makes the mission thread
  download the mission; if it is not the plan in force, the bridge re-uploads that plan, makes the
  waypoint nearest ahead of the vehicle current, reports it (STATUSTEXT warning, LAV_PLAN_STATUS) and
  counts it (``mission_restores``). The triggers then replan from there as usual.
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
from lavlink.bridge.core import (
    HOUSEKEEPING_S,
    BridgeCore,
    CycleOutcome,
    Job,
    PlanState,
    job_mission,
    plan_job,
    vehicle_autopilot,
)
from lavlink.bridge.cycle import CycleDone, CycleResult, UploadCycle
from lavlink.bridge.desk_runtime import DeskRuntime
from lavlink.bridge.guard import clears_newer_world, cycle_plan
from lavlink.bridge.ingest import SourceRateLimiter, fence_update
from lavlink.bridge.persist import COALESCE_S, WorldFile, kept
from lavlink.bridge.problem import PlanningProblem, build_problem, route_clear, start_en_m
from lavlink.bridge.world import World
from lavlink.mavlink.autopilot import Autopilot
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MAV_STATE_ACTIVE,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MAVLINK_MSG_ID_HOME_POSITION,
)
from lavlink.mavlink.items import MissionType, same_mission
from lavlink.mavlink.link import Heartbeat, MavLink, MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.statustext import statustext_chunks
from lavlink.mavlink.tlog import TlogWriter
from lavlink.mavlink.transfer import TransferConfig
from lavlink.mavlink.worker import Worker
from lavlink.mission.route import Mission
from lavlink.plan import PlanResult, warm_up
from lavlink.foundations.ratelog import CountingLog
from lavlink.foundations.settings import ConfigError
from lavlink.mavlink.signing import SigningConfig, SigningKeyError, SigningStats, load_key, state_file_for

log = logging.getLogger(__name__)

TICK_S = 0.05
CHECK_GRACE_S = 2.0             # MISSION_CURRENTs this soon after an upload may predate it
MISMATCHES_TO_CHECK = 2         # consecutive MISSION_CURRENTs with the wrong item count
INFEASIBLE_REPEAT_S = 10.0      # an INFEASIBLE STATUSTEXT is not repeated sooner than this
HOLD_RETRY_S = 2.0              # while the bridge holds the vehicle, it plans and uploads again this often
LISTEN_LINK_ID, VEHICLE_LINK_ID = 1, 2


class PlannerTimeout(RuntimeError):
    """The planner did not return within ``planner.watchdog_s``."""


class PlannerBusy(RuntimeError):
    """The planner thread of an abandoned (timed-out) cycle is still running: no new cycle can plan."""


class BridgeStopping(Exception):
    """The bridge is stopping: the cycle under way ends where it is."""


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
    dropped: dict[str, int] = field(default_factory=dict)          # link-level drops, by reason
    signing: dict[str, SigningStats] = field(default_factory=dict)  # per signed link ("listen", "vehicle")
    planner_timeouts: int = 0
    mission_checks: int = 0
    mission_restores: int = 0
    holds: int = 0                  # cycles that left the vehicle in its hold mode (a failed upload)


class _Mailbox:
    """A one-slot queue: ``put`` replaces what was waiting (the newest world wins), but a waiting
    resynchronisation is not lost: the newer job checks the vehicle's mission first too."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: Job | None = None

    def put(self, job: Job) -> None:
        with self._cond:
            old = self._item
            if old is not None and old.resync and not job.resync:
                job = replace(job, resync=True, reasons=tuple(dict.fromkeys(old.reasons + job.reasons)))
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

    def peek(self) -> Job | None:
        with self._cond:
            return self._item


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
        listen_signing = self._signing_config("listen")
        vehicle_signing = self._signing_config("vehicle")
        self.tlog = TlogWriter(tlog) if tlog else None
        lim = config.limits
        self.vehicle_link = MavLink(vehicle_url, source_system=ids.system, source_component=ids.component,
                                    heartbeat=hb, tlog=self.tlog, tlog_received=False, name="vehicle",
                                    signing=vehicle_signing, max_peers=lim.peers)
        self.listen_link = MavLink(listen_url, source_system=ids.system, source_component=ids.component,
                                   heartbeat=hb, tlog=self.tlog, tlog_received=False, name="listen",
                                   signing=listen_signing, max_peers=lim.peers,
                                   answer=config.security.gcs_addresses)
        m = config.mission
        self.missions = MissionLink(self.vehicle_link, ids.vehicle_system, ids.vehicle_component,
                                    TransferConfig(m.timeout_s, m.item_timeout_s, m.retries))
        self.core = BridgeCore(config, target)
        self._world_file = self._open_world_file()
        self._kept = kept(self.core.world)
        self._saved_at = -math.inf
        self._inbox: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=lim.inbox)
        self._limiter = SourceRateLimiter(lim.source_rate_hz, lim.source_burst)
        self._drops = CountingLog(log)
        self._planner: threading.Thread | None = None
        self._check_due = threading.Event()
        self._fence_due = threading.Event()
        self._check_reason = ""
        self._mismatches = 0
        self._total_trusted = True      # False once MISSION_CURRENT.total proved uninformative
        self._next_check = math.inf
        self._mailbox = _Mailbox()
        self._quiet_waiters: list[threading.Event] = []   # sync(cycles=True) callers (world thread)
        self._lock = threading.Lock()
        self.stats = BridgeStats()
        self._last_good: CycleOutcome | None = None
        self._last_accepted_s = clock()
        self._holding = False           # the bridge put the vehicle in its hold mode (mission thread)
        self._infeasible_said_s = -math.inf
        self._hold_retry_s = -math.inf
        self._autopilot_seen: Autopilot | None = None
        self._text_id = itertools.count(1)
        self._world_worker = Worker(self._world_loop, "bridge-world")
        self._mission_worker = Worker(self._mission_loop, "bridge-mission")
        self._subs: list[Any] = []
        self.desk = DeskRuntime(self)       # answers to operator tools, the local listen link

    # --- lifetime ------------------------------------------------------------------------------------

    def _signing_config(self, which: str) -> SigningConfig | None:
        """The signing of link ``which`` ("listen" or "vehicle"), or None, announced in the log."""
        sec = self.config.security
        setting = f"security.sign_{which}"
        if not (sec.sign_listen if which == "listen" else sec.sign_vehicle):
            if which == "listen":
                log.warning("SECURITY: MAVLink signing is OFF on the listen link (%s = false): anyone who can "
                            "reach it can inject threats and targets%s. Not for flight.", setting,
                            "" if sec.sources else " from any system id")
            else:
                log.info("the vehicle link is not signed (%s = false)", setting)
            return None
        if not sec.key_file:
            raise ConfigError("bridge config", "security.key_file",
                                f"a signing key file, because {setting} is on (the listen link signs by default): "
                                "create one with `lavlink keygen FILE`, or set "
                                f"{setting} = false to run that link unsigned (not for flight)")
        path = Path(sec.key_file).expanduser()
        try:
            key = load_key(path)
        except SigningKeyError as exc:
            raise ConfigError("bridge config", "security.key_file", "a 32-byte key file of mode 0600",
                                str(exc)) from exc
        if sec.allow_unsigned:
            log.warning("SECURITY: security.allow_unsigned = true: the %s link also accepts UNSIGNED frames", which)
        return SigningConfig(key, sign_outgoing=True, allow_unsigned_ids=frozenset(sec.unsigned_ids),
                             allow_all_unsigned=sec.allow_unsigned, max_future_s=sec.max_future_s,
                             state_file=state_file_for(path, which, sec.state_dir),
                             link_id=LISTEN_LINK_ID if which == "listen" else VEHICLE_LINK_ID)

    def _open_world_file(self) -> WorldFile | None:
        """The threat picture file in ``security.state_dir`` (or beside the key), restored now."""
        sec = self.config.security
        folder = sec.state_dir or (str(Path(sec.key_file).expanduser().parent) if sec.key_file else "")
        if not folder:
            log.warning("the threat picture is not persisted: set security.state_dir (a crash would forget "
                        "every threat)")
            return None
        world_file = WorldFile(Path(folder).expanduser() / "world.json")
        restored = world_file.load(self.clock(), time.time(), self.config.adsb.stale_s,
                                   self.config.threats.max_count)
        if restored is not None:
            self.core.restore(restored.threats, restored.target, restored.zones)
            log.warning("restored the threat picture of the last run from %s: %d threats%s%s", world_file.path,
                        len(restored.threats), ", the target" if restored.target else "",
                        f" ({restored.forgotten} stale ADS-B tracks forgotten)" if restored.forgotten else "")
        return world_file

    def _save_world(self, now: float, *, force: bool = False) -> None:
        """Write the threat picture if it changed (coalesced; ``force`` before a job goes out)."""
        if self._world_file is None:
            return
        picture = kept(self.core.world)
        if picture == self._kept or (not force and now - self._saved_at < COALESCE_S):
            return
        try:
            self._world_file.save(self.core.world, now, time.time())
        except OSError as exc:
            self._count("threat picture not saved", f"threat picture not saved to {self._world_file.path}: {exc}")
            return
        self._kept, self._saved_at = picture, now

    def start(self) -> Bridge:
        warm_up()                     # the planner's compiled kernels, before the first replan needs them
        self.vehicle_link.start()
        try:
            self.listen_link.start()
            self.desk.start()               # its local link, if any, and the fence mirror
        except BaseException:               # a port in use, a bad device: nothing left open behind the error
            self.listen_link.close()
            self.vehicle_link.close()
            raise
        self._subs = [self.vehicle_link.subscribe(into=self._inbox, tag="vehicle"),
                      self.listen_link.subscribe(into=self._inbox, tag="listen", accept=self._listen_filter)]
        interval = self.config.mission.check_interval_s
        self._next_check = self.clock() + interval if interval > 0 else math.inf
        self._world_worker.start()
        self._mission_worker.start()
        return self

    def stop(self) -> None:
        self._mission_worker.stop()
        self._world_worker.stop()
        self.desk.stop()
        self._save_world(self.clock(), force=True)
        s = self.snapshot()
        log.info("bridge stopped: %d cycles, %d uploads accepted, %d failed, %d errors, %d mission restores; "
                 "rejected %s; dropped %s; signing %s", s.cycles, s.uploads_accepted, s.uploads_failed, s.errors,
                 s.mission_restores, dict(s.rejected), s.dropped,
                 {k: (f"good {v.good}, unsigned {v.unsigned_rejected}, wrong key {v.wrong_key}, "
                      f"replayed {v.replayed}, future {v.future}") for k, v in s.signing.items()})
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
            snap = replace(s, outcomes=list(s.outcomes), rejected=dict(self.core.ingestor.rejected),
                           vehicle_lost=self.core.vehicle_lost, link_losses=self.core.link_losses,
                           resyncs=self.core.resyncs)
        dropped = dict(self._drops.counts())
        full = sum(sub.dropped for sub in self._subs)
        if full:
            dropped["inbox full"] = full
        signing = {link.name: st for link in (self.listen_link, self.vehicle_link)
                   if (st := link.signing_stats()) is not None}
        return replace(snap, dropped=dropped, signing=signing)

    # --- the listen link's reader thread -------------------------------------------------------------

    def _listen_filter(self, msg: Any) -> bool:
        """Keep spoofed vehicle frames and floods out of the inbox (runs on the reader thread)."""
        ids = self.config.ids
        src = msg.get_srcSystem()
        if (src, msg.get_srcComponent()) == (ids.vehicle_system, ids.vehicle_component):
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

    @property
    def last_good(self) -> CycleOutcome | None:
        with self._lock:
            return self._last_good

    # --- the world thread ----------------------------------------------------------------------------

    def _world_loop(self, stopping: threading.Event) -> None:
        core = self.core
        self._request_home()
        self._fence_due.set()           # read the vehicle's geofence once at start
        next_housekeeping = self.clock()
        while not stopping.is_set():
            try:
                tag, item = self._inbox.get(timeout=min(TICK_S, core.wake_in(self.clock())))
            except queue.Empty:
                tag, item = "", None
            now = self.clock()
            try:
                self._world_input(tag, item, now)
                if now >= next_housekeeping:
                    next_housekeeping = now + HOUSEKEEPING_S
                    self._housekeeping(now)
                job = core.poll(now)
                self._save_world(now, force=job is not None)     # no plan the file does not cover
            except Exception as exc:   # one bad input must not stop the world thread: drop it, count it
                self._count("world thread error", f"world thread: {tag or 'timer'} input dropped: {exc!r}",
                            exc_info=True)
                continue
            if job is not None:
                if job.resync:
                    self._request_home()
                # the marker that ties this job to the messages before it in the tlog
                self._send_status(job.cycle, PlanState.PLANNING, math.nan, 0.0, 0, False)
                self._mailbox.put(job)
            if self._quiet_waiters and core.quiet() and not self._mailbox.pending():
                for waiter in self._quiet_waiters:
                    waiter.set()
                self._quiet_waiters.clear()

    def _housekeeping(self, now: float) -> None:
        if self._holding and self._idle() and now - self._hold_retry_s >= HOLD_RETRY_S:
            # the vehicle waits in its hold mode for a plan that gets through: try again
            self._hold_retry_s = now
            self.core.demand("resume after hold", now)
        if now >= self._next_check:
            self._next_check = now + self.config.mission.check_interval_s
            if self._idle():
                self._request_check("periodic check")
            # the fence has no change notification in MAVLink: read it again with the mission
            self._fence_due.set()
        for todo in self.core.housekeeping(now):
            if todo == "request home":
                self._request_home()
            elif todo == "link lost":
                self.listen_link.send_all(statustext_chunks(
                    self.listen_link.mav, MAV_SEVERITY_WARNING, "lavlink: vehicle link lost", 0))

    def _world_input(self, tag: str, item: Any, now: float) -> None:
        core = self.core
        self.desk.tick(now)                 # after the last poll
        if tag in ("vehicle", "listen", "local"):
            if self.tlog is not None:
                self.tlog.write_message(item)
            before = core.world
            ingested = core.on_message(item, now)
            self.desk.message(tag, item, ingested, before, now)
            if tag == "vehicle" and item.get_type() == "MISSION_CURRENT":
                self._watch_mission(item, now)
            elif tag == "vehicle" and item.get_type() == "HEARTBEAT":
                self._note_autopilot()
        elif tag == "sync":
            taken, cycles = item
            if cycles:
                self._quiet_waiters.append(taken)   # set by the loop once no cycle is in flight or due
            else:
                taken.set()
        elif tag == "outcome":
            core.on_outcome(item)
            self.desk.outcome(item, now)
        elif tag == "fence":
            core.on_update(self.desk.fence_in(item))     # never the fence mirror's own circles
        elif tag == "replan":
            core.demand(item, now)

    # --- the mission watch (world thread side) --------------------------------------------------------

    def _idle(self) -> bool:
        return self.core.in_flight is None and not self._mailbox.pending() and not self._check_due.is_set()

    def _watch_mission(self, msg: Any, now: float) -> None:
        """Does the vehicle still report the plan in force? Two mismatching item counts in a row
        (outside uploads) make the mission thread check."""
        ids = self.config.ids
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (ids.vehicle_system, ids.vehicle_component):
            return
        good = self.last_good
        if (good is None or good.mission is None or not self._total_trusted or not self._idle()
                or (good.current_s is not None and now - good.current_s < CHECK_GRACE_S)):
            self._mismatches = 0
            return
        n = len(good.mission.items)
        # ArduPilot leaves its home item out of the total, PX4 counts every item
        autopilot = vehicle_autopilot(self.world, self.config)
        expected = n - 1 if autopilot is not None and autopilot.total_excludes_home else n
        self._mismatches = 0 if int(msg.total) == expected else self._mismatches + 1
        if self._mismatches >= MISMATCHES_TO_CHECK:
            self._mismatches = 0
            self._request_check(f"vehicle reports {int(msg.total)} mission items, the plan has {n}")

    def _note_autopilot(self) -> None:
        autopilot = vehicle_autopilot(self.world, self.config)
        if autopilot is not None and autopilot is not self._autopilot_seen:
            how = "forced by mission.autopilot" if self.config.mission.autopilot != "auto" else \
                f"detected from HEARTBEAT.autopilot = {self.world.vehicle_autopilot}"
            log.info("vehicle autopilot: %s (%s): home at seq 0: %s, uploads written in place: %s", autopilot.name,
                     how, autopilot.home_at_seq0, autopilot.writes_in_place)
            self._autopilot_seen = autopilot

    def _request_check(self, reason: str) -> None:
        self._check_reason = reason
        self._check_due.set()

    def _request_home(self) -> None:
        ids = self.config.ids
        mav = self.vehicle_link.mav
        self.vehicle_link.send(mav.MAVLink_command_long_message(
            ids.vehicle_system, ids.vehicle_component, MAV_CMD_REQUEST_MESSAGE, 0,
            MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))

    def _fetch_fence(self, stopping: threading.Event) -> None:
        """Download the vehicle's geofence (mission thread); its exclusion circles become threats."""
        self._fence_due.clear()
        if not self.config.fence.enabled:
            return
        done = self.missions.download(MissionType.FENCE, cancel=stopping)
        if done.result == MissionResult.ACCEPTED:
            items = done.items[: self.config.limits.mission_items]
            if len(done.items) > len(items):
                log.warning("fence download: %d items, only the first %d are used (limits.mission_items)",
                            len(done.items), len(items))
            self._inbox.put(("fence", fence_update(items, self.world, self.config)))   # circles and zones
        else:
            log.info("fence download: %s", done.result.name)

    # --- the mission thread --------------------------------------------------------------------------

    def _mission_loop(self, stopping: threading.Event) -> None:
        while not stopping.is_set():
            job = self._mailbox.take(TICK_S)
            if job is None:
                if self._fence_due.is_set() and not stopping.is_set():
                    self._fetch_fence(stopping)
                elif self._check_due.is_set() and not stopping.is_set():
                    self._check_mission(stopping)
                continue
            try:
                outcome = self._cycle_once(job, stopping)
            except BridgeStopping:
                return
            except (PlannerTimeout, PlannerBusy) as exc:
                log.error("cycle %d: %s; last plan kept", job.cycle, exc)
                if isinstance(exc, PlannerTimeout):      # a busy planner is the same timeout, counted once
                    with self._lock:
                        self.stats.planner_timeouts += 1
                outcome = CycleOutcome(job=job, state=PlanState.ERROR, note=f"error: {exc}")
            except Exception as exc:  # the planner or the mission layer failed: keep the last plan
                log.exception("cycle %d failed", job.cycle)
                outcome = CycleOutcome(job=job, state=PlanState.ERROR, note=f"error: {exc}")
            self._record(outcome)

    def _plan(self, job: Job, stopping: threading.Event) -> tuple[Any, Any]:
        """``plan_job`` on a thread of its own, abandoned after ``planner.watchdog_s``."""
        if self._planner is not None and self._planner.is_alive():
            raise PlannerBusy("the planner is still busy with an abandoned cycle")
        box: dict[str, Any] = {}
        done = threading.Event()
        # the world as of the job (moving threats predicted from then): the time its tlog mark was
        # written, so that a replay predicts them alike
        now = job.queued_s

        def run() -> None:
            try:
                box["result"] = plan_job(job, self.config, now)   # looked up at call time (tests patch it)
            except BaseException as exc:  # handed to the mission thread, which reports it
                box["error"] = exc
            finally:
                done.set()

        # a daemon thread: a planner that never returns must not keep the process alive
        self._planner = threading.Thread(target=run, name=f"bridge-planner-{job.cycle}", daemon=True)
        self._planner.start()
        watchdog = self.config.planner.watchdog_s
        deadline = time.monotonic() + watchdog
        while not done.wait(min(TICK_S, max(deadline - time.monotonic(), 0.0))):
            if stopping.is_set():
                raise BridgeStopping()
            if time.monotonic() >= deadline:
                raise PlannerTimeout(f"the planner did not return within {watchdog:g} s (planner.watchdog_s)")
        if "error" in box:
            raise box["error"]
        return box["result"]

    def _upload_overdue(self, mission: Mission, problem: PlanningProblem, newer: Job) -> bool:
        """Upload this plan although a newer world waits? Only when no plan has been accepted for
        ``replan.supersede_max_s`` (under a steady stream of changes every plan would otherwise be
        superseded) and its route still clears the newer world as the planner would see it."""
        if self.clock() - self._last_accepted_s < self.config.replan.supersede_max_s:
            return False
        return clears_newer_world(mission, problem, newer.world, self.config, self.clock())

    def _cycle_once(self, job: Job, stopping: threading.Event) -> CycleOutcome:
        if job.resync:
            good = self.last_good
            done = self.missions.download(MissionType.MISSION, cancel=stopping)
            if (good is not None and good.mission is not None and done.result == MissionResult.ACCEPTED
                    and self._same_mission(done.items, good.mission.items)):
                return CycleOutcome(job=job, state=PlanState.ACTIVE, problem=good.problem, result=good.result,
                                    mission=good.mission, upload=MissionResult.ACCEPTED, on_vehicle=True,
                                    held=self._holding, note="resynchronised: the vehicle still flies the last plan")
            log.warning("resync: the vehicle's mission (%s, %d items) is not the last plan: replanning",
                        done.result.name, len(done.items))
        self._set_state(PlanState.PLANNING)
        started = time.perf_counter()
        problem, result = self._plan(job, stopping)
        planning_ms = 1000 * (time.perf_counter() - started)
        if isinstance(problem, str) or result is None:
            return CycleOutcome(job=job, state=PlanState.IDLE, note=str(problem))
        if not result.feasible:
            return CycleOutcome(job=job, state=PlanState.INFEASIBLE, problem=problem, result=result,
                                planning_ms=planning_ms, note="no feasible path; last plan kept")
        mission = job_mission(job, problem, result, self.config)
        newer = self._mailbox.peek()
        if newer is not None and not self._upload_overdue(mission, problem, newer):
            return CycleOutcome(job=job, state=PlanState.SUPERSEDED, problem=problem, result=result,
                                planning_ms=planning_ms, note="superseded by a newer world")
        if len(mission.items) > self.config.limits.mission_items:
            return CycleOutcome(job=job, state=PlanState.ERROR, problem=problem, result=result,
                                planning_ms=planning_ms, note=f"error: the plan has {len(mission.items)} items, "
                                f"more than limits.mission_items = {self.config.limits.mission_items}")
        note = "the vehicle is inside a threat: the mission leads straight out first" if problem.escaping else ""
        outcome = self._put_on_vehicle(job, problem, mission, mission.first_seq, stopping, note)
        return replace(outcome, result=result, planning_ms=planning_ms)

    def _put_on_vehicle(self, job: Job, problem: PlanningProblem, mission: Mission, current_seq: int,
                        stopping: threading.Event, note: str = "") -> CycleOutcome:
        """Run one upload cycle (:mod:`lavlink.bridge.cycle`) for ``mission`` and say what it did."""
        world = self.world
        autopilot = vehicle_autopilot(job.world, self.config)
        assert autopilot is not None
        good = self.last_good
        in_force = good.mission if good is not None and good.on_vehicle else None
        plan = cycle_plan(mission, current_seq, world, problem, in_force, autopilot, self.config,
                          holding=self._holding_now(world, autopilot))
        self._set_state(PlanState.UPLOADING)
        cycle = UploadCycle(plan, self.missions.client(), vehicle_mode=world.vehicle_mode,
                            vehicle_seq=world.mission_current)
        started = time.perf_counter()
        limit_s = plan.attempts * (self.missions.limit_s(len(mission.items)) + plan.backoff_s * 2**plan.attempts)
        done: CycleDone = self.missions.run(cycle, cycle.start, lambda e: isinstance(e, CycleDone),
                                            limit_s=limit_s, cancel=stopping)
        upload_ms = 1000 * (time.perf_counter() - started)
        self._holding = done.held
        base = dict(job=job, problem=problem, mission=mission, upload=done.upload, upload_ms=upload_ms,
                    accepted_s=done.accepted_s, held=done.held, uploaded=True)
        hold = autopilot.hold.name
        if done.result is CycleResult.CANCELLED:
            return CycleOutcome(**base, state=PlanState.IDLE, note="bridge stopping: upload abandoned")  # type: ignore[arg-type]
        if done.result is CycleResult.ACCEPTED:
            state = PlanState.HOLDING if done.held else PlanState.ACTIVE
            text = "; ".join(t for t in (note, done.note) if t)
            return CycleOutcome(**base, state=state, current_s=done.current_s, on_vehicle=True, note=text)  # type: ignore[arg-type]
        if done.result is CycleResult.ACCEPTED_NOT_CURRENT:
            what = f"vehicle set to {hold}" if done.held else "the vehicle may fly on from its old item"
            return CycleOutcome(**base, state=PlanState.HOLDING if done.held else PlanState.ERROR, on_vehicle=True,  # type: ignore[arg-type]
                                note=f"ACCEPTED but the current item could not be set: {what}")
        partial = " (the mission on the vehicle may be partial; it is not flown)" if autopilot.writes_in_place else ""
        if done.result is CycleResult.HELD:
            return CycleOutcome(**base, state=PlanState.HOLDING,  # type: ignore[arg-type]
                                note=f"upload {done.upload.name} after {done.attempts} attempts: vehicle set to {hold}{partial}")
        return CycleOutcome(**base, state=PlanState.ERROR,  # type: ignore[arg-type]
                            note=f"upload {done.upload.name} after {done.attempts} attempts; last plan kept")

    def _holding_now(self, world: World, autopilot: Autopilot) -> bool:
        """Whether the bridge holds the vehicle: it put it in the hold mode and nobody changed it since."""
        if self._holding and world.vehicle_mode is not None and world.vehicle_mode != autopilot.hold.custom_mode:
            log.info("the vehicle left %s (the operator?): the bridge no longer holds it", autopilot.hold.name)
            self._holding = False
        return self._holding

    def _record(self, outcome: CycleOutcome) -> None:
        with self._lock:
            s = self.stats
            s.cycles += 1
            if outcome.state == PlanState.SUPERSEDED:
                s.superseded += 1
            elif outcome.state == PlanState.INFEASIBLE:
                s.infeasible += 1
            if outcome.on_vehicle:
                s.uploads_accepted += int(outcome.uploaded)
                self._last_good = outcome        # what the vehicle holds, current or not: never older
                self._last_accepted_s = self.clock()
            elif outcome.uploaded and outcome.state != PlanState.IDLE:
                s.uploads_failed += 1
            if outcome.state == PlanState.ERROR:
                s.errors += 1
            if outcome.state == PlanState.HOLDING:
                s.holds += 1
            if outcome.state >= 0:
                s.state = outcome.state
            s.outcomes.append(outcome)
            del s.outcomes[:-self.config.limits.outcomes_kept]   # bounded: memory stays flat
        if outcome.state == PlanState.SUPERSEDED:
            return
        self._inbox.put(("outcome", outcome))
        self._report(outcome)

    # --- the mission watch (mission thread side) ------------------------------------------------------

    def _check_mission(self, stopping: threading.Event) -> None:
        """Download the vehicle's mission; if it is not the plan in force, restore that plan."""
        reason = self._check_reason
        self._check_due.clear()
        good = self.last_good
        if good is None or good.mission is None:
            return
        done = self.missions.download(MissionType.MISSION, cancel=stopping)
        if stopping.is_set():
            return
        with self._lock:
            self.stats.mission_checks += 1
        if done.result != MissionResult.ACCEPTED:
            # unknown, not changed: the MISSION_CURRENT watch and the periodic check will ask again
            log.warning("mission check (%s): download %s; checking again later", reason, done.result.name)
            return
        if self._same_mission(done.items, good.mission.items):
            if reason.startswith("vehicle reports"):
                # the count disagreed but the mission is ours: this autopilot's total means something else
                log.info("mission check: intact although %s; no longer trusting MISSION_CURRENT.total", reason)
                self._total_trusted = False
            return
        problem = build_problem(self.world, self.config, self.clock())
        if isinstance(problem, str) or not route_clear(problem, np.vstack([start_en_m(problem),
                                                                           good.mission.route_en_m])):
            log.warning("mission check (%s): the vehicle flies %d other items, and the plan in force no longer "
                        "clears the threats: replanning instead of restoring it", reason, len(done.items))
            self._inbox.put(("replan", "vehicle mission replaced"))
            return
        log.warning("mission check (%s): the vehicle flies %d other items (another GCS? a reboot?): "
                    "restoring the plan in force", reason, len(done.items))
        self._record(self._restore(good, problem, len(done.items), stopping))

    def _restore(self, good: CycleOutcome, problem: PlanningProblem, found: int,
                 stopping: threading.Event) -> CycleOutcome:
        mission = good.mission
        assert mission is not None
        seq = self._nearest_ahead(mission)
        outcome = self._put_on_vehicle(good.job, problem, mission, seq, stopping)
        if not outcome.on_vehicle:      # the watch notices the foreign mission again and retries
            return replace(outcome, result=good.result, note=f"restore of the plan in force failed: {outcome.note}")
        with self._lock:
            self.stats.mission_restores += 1
        return replace(outcome, result=good.result, note=f"restored the bridge's plan ({len(mission.items)} items; "
                                                         f"the vehicle had {found}), current item {seq}")

    def _same_mission(self, on_vehicle: tuple[Any, ...], planned: tuple[Any, ...]) -> bool:
        """Whether the vehicle flies ``planned``, compared by meaning (ArduPilot reports other frame
        codes, and its own home at seq 0)."""
        autopilot = vehicle_autopilot(self.world, self.config)
        return same_mission(on_vehicle, planned, home_at_seq0=autopilot is not None and autopilot.home_at_seq0)

    def _nearest_ahead(self, mission: Mission) -> int:
        """The seq to continue from: the waypoint nearest the vehicle, or the next one if the vehicle
        is already closer to that one than the nearest is."""
        world = self.world
        nav = [it for it in mission.items if it.seq >= mission.first_seq]
        if world.vehicle is None or world.home is None or not nav:
            return mission.first_seq
        home, v = world.home, world.vehicle
        here = home.point_en(v.lat_deg, v.lon_deg)
        pts = [home.point_en(it.lat_deg, it.lon_deg) for it in nav]
        i = min(range(len(pts)), key=lambda k: math.dist(here, pts[k]))
        if i + 1 < len(pts) and math.dist(here, pts[i + 1]) < math.dist(pts[i], pts[i + 1]):
            i += 1
        return nav[i].seq

    # --- reporting -----------------------------------------------------------------------------------

    def _send_both(self, msgs: list[Any]) -> None:
        self.vehicle_link.send_all(msgs)
        self.listen_link.send_all(msgs)
        self.desk.send_local(msgs)

    def _set_state(self, state: int) -> None:
        with self._lock:
            self.stats.state = state

    def _send_status(self, cycle: int, state: int, cost: float, planning_ms: float, items: int,
                     feasible: bool, result: PlanResult | None = None) -> None:
        mav = self.vehicle_link.mav
        bound = result.lower_bound if result is not None else math.nan
        gap = result.gap_to_bound_pct if result is not None else math.nan
        free = int(result.free_path_exists) if result is not None else 0
        self._send_both([mav.MAVLink_lav_plan_status_message(cycle, state, float(cost), float(planning_ms),
                                                             items, int(feasible), float(bound), float(gap), free)])

    def _report(self, outcome: CycleOutcome) -> None:
        good = self.last_good
        r = outcome.result
        cost = r.cost if r is not None else (good.result.cost if good is not None and good.result else math.nan)
        items = len(good.mission.items) if good is not None and good.mission is not None else 0
        self._send_status(outcome.job.cycle, outcome.state, cost, outcome.planning_ms, items,
                          bool(r is not None and r.feasible), r)
        threats = len(outcome.job.world.threats)
        head = f"replan {outcome.job.cycle}:"
        if outcome.note.startswith("restored"):
            text, severity = f"vehicle mission changed: {outcome.note}", MAV_SEVERITY_WARNING
        elif outcome.state in (PlanState.ACTIVE, PlanState.HOLDING) and r is not None and outcome.mission is not None \
                and outcome.on_vehicle:
            m = outcome.mission
            bound = f" (bound +{r.gap_to_bound_pct:.1f} %)" if math.isfinite(r.gap_to_bound_pct) else ""
            text = (f"{head} {threats} threats, cost {r.cost:.1f}{bound}, {outcome.planning_ms:.0f} ms, {len(m.items)} items "
                    f"({m.coded_points + m.first_seq} coded) ACCEPTED")
            if outcome.note:
                text += f"; {outcome.note}"
            severity = MAV_SEVERITY_INFO if outcome.state == PlanState.ACTIVE else MAV_SEVERITY_WARNING
        elif outcome.state == PlanState.INFEASIBLE:
            if self.clock() - self._infeasible_said_s < INFEASIBLE_REPEAT_S:
                return           # said a moment ago (LAV_PLAN_STATUS above still goes out every cycle)
            self._infeasible_said_s = self.clock()
            text, severity = f"{head} {threats} threats, INFEASIBLE, last plan kept", MAV_SEVERITY_WARNING
            if r is not None and r.infeasible_but_free_path_exists:
                text += f"; a threat-free path exists (bound {r.lower_bound:.1f}): the planner missed it"
        elif outcome.state == PlanState.HOLDING:
            text, severity = f"{head} {outcome.note}", MAV_SEVERITY_CRITICAL
        elif outcome.state == PlanState.ERROR:
            what = outcome.note or (outcome.upload.name if outcome.upload is not None else "error")
            text, severity = f"{head} {what}", MAV_SEVERITY_WARNING
        else:
            text, severity = f"{head} {outcome.note}", MAV_SEVERITY_NOTICE
        text += f" ({', '.join(outcome.job.reasons)})"
        log.info("%s", text)
        mav = self.vehicle_link.mav
        self._send_both(statustext_chunks(mav, severity, text, next(self._text_id) % 65535 + 1))
