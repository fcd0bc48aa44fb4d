"""One vehicle of the running bridge: its mission thread, its upload cycles, its mission watch, its counters.

Each vehicle has a thread of its own that puts its plans on it (:mod:`lavlink.bridge.cycle`), so that
one slow link never holds up another vehicle's upload. The thread takes only the newest plan made for
its vehicle (a newer world supersedes an older one) and never touches the world; its outcomes go back
to the world thread through the bridge's inbox.

- **Mission watch**: the vehicle's mission can change behind the bridge's back (another GCS uploads,
  the autopilot reboots). A MISSION_CURRENT whose item count does not match the plan in force (twice
  in a row), or the periodic ``mission.check_interval_s``, makes the thread download the mission; if
  it is not the plan in force, the bridge re-uploads that plan, makes the waypoint nearest ahead of
  the vehicle current, reports it and counts it (``mission_restores``). If that plan no longer clears
  the threats, it asks for a replan instead.
- **Holding**: a failed upload that may leave the vehicle flying something unsafe holds it
  (:mod:`lavlink.bridge.guard`); while held, the bridge plans and uploads again every
  :data:`HOLD_RETRY_S`.
- **Geofence**: read at start and with every periodic check; its exclusion circles are threats for the
  whole fleet.

The plan in force changes only when an upload is ACCEPTED; an infeasible or failed cycle keeps it.
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.core import CycleOutcome, Job, PlanState, vehicle_autopilot
from lavlink.bridge.cycle import CycleDone, CycleResult, UploadCycle
from lavlink.bridge.guard import clears_newer_world, cycle_plan
from lavlink.bridge.ingest import fence_update
from lavlink.bridge.planning import Planned
from lavlink.bridge.problem import PlanningProblem, build_problem, route_clear, start_en_m
from lavlink.bridge.px4_rules import param_requests, refusal_before_upload, refusal_note, refused, requirement_notice
from lavlink.bridge.reports import cycle_line, plan_status
from lavlink.bridge.texts import infeasible_reason
from lavlink.bridge.world import World
from lavlink.mavlink.autopilot import Autopilot
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_HOME_POSITION
from lavlink.mavlink.items import MissionType, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.statustext import statustext_chunks
from lavlink.mavlink.transfer import TransferConfig
from lavlink.mavlink.worker import Worker
from lavlink.mission.landing import route_items
from lavlink.mission.route import Mission

log = logging.getLogger(__name__)

TICK_S = 0.05
CHECK_GRACE_S = 2.0             # MISSION_CURRENTs this soon after an upload may predate it
MISMATCHES_TO_CHECK = 2         # consecutive MISSION_CURRENTs with the wrong item count
INFEASIBLE_REPEAT_S = 10.0      # an INFEASIBLE STATUSTEXT is not repeated sooner than this
HOLD_RETRY_S = 2.0              # while the bridge holds the vehicle, it plans and uploads again this often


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
    signing: dict[str, Any] = field(default_factory=dict)          # per signed link ("listen", "vehicle")
    planner_timeouts: int = 0
    mission_checks: int = 0
    mission_restores: int = 0
    holds: int = 0                  # cycles that left the vehicle in its hold mode (a failed upload)


class _Slot:
    """A one-slot mailbox: ``put`` replaces what was waiting (the newest plan wins), but a waiting
    resynchronisation is not lost: the newer job checks the vehicle's mission first too."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: Planned | None = None

    def put(self, planned: Planned) -> None:
        with self._cond:
            old = self._item
            if old is not None and old.job.resync and not planned.job.resync:
                job = replace(planned.job, resync=True, reasons=tuple(dict.fromkeys(old.job.reasons + planned.job.reasons)))
                planned = replace(planned, job=job)
            self._item = planned
            self._cond.notify()

    def take(self, timeout_s: float) -> Planned | None:
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout_s)
            item, self._item = self._item, None
            return item

    def pending(self) -> bool:
        with self._cond:
            return self._item is not None


@dataclass(frozen=True)
class VehicleHooks:
    """What a vehicle's runtime needs of the bridge around it."""

    world: Callable[[], World]                 # the vehicle's latest world (the world thread replaces it)
    post: Callable[[str, Any], None]           # into the world thread's inbox
    report: Callable[[list[Any]], None]        # STATUSTEXT / LAV_PLAN_STATUS to the listen links
    newer_job: Callable[[], Job | None]        # a newer job for this vehicle waiting for the planner
    label: Callable[[], str]                   # "vehicle 2: " in a fleet, "" for a single vehicle
    clock: Callable[[], float] = time.monotonic


class VehicleRuntime:
    """One vehicle's threads and state (see the module docstring). ``start()``, then ``stop()``."""

    def __init__(self, system: int, config: BridgeConfig, link: MavLink, hooks: VehicleHooks) -> None:
        self.system = system
        self.config = config
        self.link = link
        self.hooks = hooks
        ids, m = config.ids, config.mission
        self.missions = MissionLink(link, ids.vehicle_system, ids.vehicle_component,
                                    TransferConfig(m.timeout_s, m.item_timeout_s, m.retries))
        self.stats = BridgeStats()
        self._lock = threading.Lock()
        self._slot = _Slot()
        self._last_good: CycleOutcome | None = None
        self._last_accepted_s = hooks.clock()
        self._holding = False           # the bridge put the vehicle in its hold mode (mission thread)
        self._infeasible_said_s = -math.inf
        self._hold_retry_s = -math.inf
        self._check_due = threading.Event()
        self._fence_due = threading.Event()
        self._check_reason = ""
        self._mismatches = 0
        self._total_trusted = True      # False once MISSION_CURRENT.total proved uninformative
        interval = m.check_interval_s
        self._next_check = hooks.clock() + interval if interval > 0 else math.inf
        self._autopilot_seen: Autopilot | None = None
        self._fence_id: int | None = None      # the vehicle's last announced MISSION_CURRENT.fence_id
        self._params_said: dict[str, float] | None = None   # the parameters last told to the operator
        self._text_id = itertools.count(1)
        self._worker = Worker(self._loop, f"bridge-vehicle-{system}")

    # --- lifetime --------------------------------------------------------------------------------------

    def start(self) -> VehicleRuntime:
        self._fence_due.set()           # read the vehicle's geofence once at start
        self.request_home()
        self._worker.start()
        return self

    def stop(self) -> None:
        self._worker.stop()

    @property
    def last_good(self) -> CycleOutcome | None:
        with self._lock:
            return self._last_good

    def snapshot(self) -> BridgeStats:
        with self._lock:
            return replace(self.stats, outcomes=list(self.stats.outcomes))

    def give(self, planned: Planned) -> None:
        """A plan for this vehicle (from the planner thread): the thread puts it on the vehicle."""
        self.set_state(PlanState.UPLOADING if planned.mission is not None else self.stats.state)
        self._slot.put(planned)

    def idle(self, in_flight: bool) -> bool:
        return not in_flight and not self._slot.pending() and not self._check_due.is_set()

    def set_state(self, state: int) -> None:
        with self._lock:
            self.stats.state = state

    # --- the world thread's side -----------------------------------------------------------------------

    def housekeeping(self, now: float, in_flight: bool, demand: Callable[[str], None]) -> None:
        if self._holding and self.idle(in_flight) and now - self._hold_retry_s >= HOLD_RETRY_S:
            # the vehicle waits in its hold mode for a plan that gets through: try again
            self._hold_retry_s = now
            demand("resume after hold")
        if now >= self._next_check:
            self._next_check = now + self.config.mission.check_interval_s
            if self.idle(in_flight):
                self._request_check("periodic check")
            # the fence has no change notification in MAVLink: read it again with the mission
            self._fence_due.set()
        self._ask_params()

    def _ask_params(self) -> None:
        """PX4: ask for the parameters that say which missions it will fly, until it answers."""
        world = self.hooks.world()
        self.link.send_all(param_requests(world, vehicle_autopilot(world, self.config), self.config, self.link.mav))

    def on_vehicle_message(self, msg: Any, now: float, in_flight: bool) -> None:
        kind = msg.get_type()
        if kind == "MISSION_CURRENT":
            self._watch_mission(msg, now, in_flight)
            fence_id = self.hooks.world().fence_id
            if fence_id not in (None, 0) and fence_id != self._fence_id:   # PX4 announced another fence
                self._fence_id = fence_id
                self._fence_due.set()
        elif kind == "HEARTBEAT":
            self._note_autopilot()
        elif kind == "PARAM_VALUE":
            world = self.hooks.world()
            params = dict(world.params)
            if params != self._params_said:       # what PX4 demands of a mission it will fly
                self._params_said = params
                self.hooks.report(requirement_notice(world, self.config, self.link.mav, next(self._text_id)))

    def _watch_mission(self, msg: Any, now: float, in_flight: bool) -> None:
        """Does the vehicle still report the plan in force? Two mismatching item counts in a row
        (outside uploads) make the mission thread check."""
        good = self.last_good
        if (good is None or good.mission is None or not self._total_trusted or not self.idle(in_flight)
                or (good.current_s is not None and now - good.current_s < CHECK_GRACE_S)):
            self._mismatches = 0
            return
        n = len(good.mission.items)
        # ArduPilot leaves its home item out of the total, PX4 counts every item
        autopilot = vehicle_autopilot(self.hooks.world(), self.config)
        expected = n - 1 if autopilot is not None and autopilot.total_excludes_home else n
        self._mismatches = 0 if int(msg.total) == expected else self._mismatches + 1
        if self._mismatches >= MISMATCHES_TO_CHECK:
            self._mismatches = 0
            self._request_check(f"vehicle reports {int(msg.total)} mission items, the plan has {n}")

    def _note_autopilot(self) -> None:
        world = self.hooks.world()
        autopilot = vehicle_autopilot(world, self.config)
        if autopilot is not None and autopilot is not self._autopilot_seen:
            how = "forced by mission.autopilot" if self.config.mission.autopilot != "auto" else \
                f"detected from HEARTBEAT.autopilot = {world.vehicle_autopilot}"
            log.info("%sautopilot: %s (%s): home at seq 0: %s, uploads written in place: %s",
                     self.hooks.label() or "vehicle ", autopilot.name, how, autopilot.home_at_seq0,
                     autopilot.writes_in_place)
            self._autopilot_seen = autopilot
            self._ask_params()

    def _request_check(self, reason: str) -> None:
        self._check_reason = reason
        self._check_due.set()

    def request_home(self) -> None:
        ids = self.config.ids
        self.link.send(self.link.mav.MAVLink_command_long_message(
            ids.vehicle_system, ids.vehicle_component, MAV_CMD_REQUEST_MESSAGE, 0,
            MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))

    # --- the mission thread ----------------------------------------------------------------------------

    def _loop(self, stopping: threading.Event) -> None:
        while not stopping.is_set():
            planned = self._slot.take(TICK_S)
            if planned is None:
                if self._fence_due.is_set() and not stopping.is_set():
                    self._fetch_fence(stopping)
                elif self._check_due.is_set() and not stopping.is_set():
                    self._check_mission(stopping)
                continue
            try:
                outcome = self._cycle(planned, stopping)
            except Exception as exc:  # the mission layer failed: keep the last plan
                log.exception("cycle %d failed", planned.job.cycle)
                outcome = CycleOutcome(job=planned.job, state=PlanState.ERROR, note=f"error: {exc}")
            if outcome is not None:
                self.record(outcome)

    def _cycle(self, planned: Planned, stopping: threading.Event) -> CycleOutcome | None:
        job = planned.job
        if job.resync:
            good = self.last_good
            done = self.missions.download(MissionType.MISSION, cancel=stopping)
            if (good is not None and good.mission is not None and done.result == MissionResult.ACCEPTED
                    and self._same_mission(done.items, good.mission.items)):
                return CycleOutcome(job=job, state=PlanState.ACTIVE, problem=good.problem, result=good.result,
                                    mission=good.mission, upload=MissionResult.ACCEPTED, on_vehicle=True,
                                    held=self._holding, separation=good.separation,
                                    note="resynchronised: the vehicle still flies the last plan")
            log.warning("resync: the vehicle's mission (%s, %d items) is not the last plan: uploading the new one",
                        done.result.name, len(done.items))
        problem, result, ms = planned.problem, planned.result, planned.planning_ms
        if isinstance(problem, str) or result is None:
            return CycleOutcome(job=job, state=PlanState.IDLE, note=str(problem), planning_ms=ms)
        mission = planned.mission
        if mission is None:
            return CycleOutcome(job=job, state=PlanState.INFEASIBLE, problem=problem, result=result,
                                planning_ms=ms, note=f"{infeasible_reason(problem, self.config.planner.margin_m)}; last plan kept")
        newer = self.hooks.newer_job()
        if newer is not None and not self._upload_overdue(mission, problem, newer):
            return CycleOutcome(job=job, state=PlanState.SUPERSEDED, problem=problem, result=result,
                                planning_ms=ms, note="superseded by a newer world")
        if len(mission.items) > self.config.limits.mission_items:
            return CycleOutcome(job=job, state=PlanState.ERROR, problem=problem, result=result,
                                planning_ms=ms, note=f"error: the plan has {len(mission.items)} items, "
                                f"more than limits.mission_items = {self.config.limits.mission_items}")
        refusal = refusal_before_upload(mission, self.hooks.world(), vehicle_autopilot(job.world, self.config))
        if refusal is not None:          # PX4 would refuse it: the vehicle keeps what it flies
            return CycleOutcome(job=job, state=PlanState.ERROR, problem=problem, result=result, mission=mission,
                                planning_ms=ms, note=refusal)
        notes = ["the vehicle is inside a threat: the mission leads straight out first"] if problem.escaping else []
        short = planned.short_of
        if short:
            notes.append(f"no way round keeps {self.config.fleet.separation_m:.0f} m from vehicle "
                         f"{short[0].system}: the least short plan is flown")
        outcome = self._put_on_vehicle(job, problem, mission, mission.first_seq, stopping, "; ".join(notes))
        return replace(outcome, result=result, planning_ms=ms, separation=planned.separation)

    def _put_on_vehicle(self, job: Job, problem: PlanningProblem, mission: Mission, current_seq: int,
                        stopping: threading.Event, note: str = "") -> CycleOutcome:
        """Run one upload cycle (:mod:`lavlink.bridge.cycle`) for ``mission`` and say what it did."""
        world = self.hooks.world()
        autopilot = vehicle_autopilot(job.world, self.config)
        assert autopilot is not None
        good = self.last_good
        in_force = good.mission if good is not None and good.on_vehicle else None
        plan = cycle_plan(mission, current_seq, world, problem, in_force, autopilot, self.config,
                          holding=self._holding_now(world, autopilot))
        self.set_state(PlanState.UPLOADING)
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
        if done.result is CycleResult.REFUSED:      # stored, but PX4's navigator will not fly it
            return CycleOutcome(**base, state=PlanState.ERROR, on_vehicle=True, note=refusal_note(done))  # type: ignore[arg-type]
        partial = " (the mission on the vehicle may be partial; it is not flown)" if autopilot.writes_in_place else ""
        if done.result is CycleResult.HELD:
            return CycleOutcome(**base, state=PlanState.HOLDING,  # type: ignore[arg-type]
                                note=f"upload {done.upload.name} after {done.attempts} attempts: vehicle set to {hold}{partial}")
        return CycleOutcome(**base, state=PlanState.ERROR,  # type: ignore[arg-type]
                            note=f"upload {done.upload.name} after {done.attempts} attempts; last plan kept")

    def _holding_now(self, world: World, autopilot: Autopilot) -> bool:
        """Whether the bridge holds the vehicle: it put it in the hold mode and nobody changed it since."""
        if self._holding and world.vehicle_mode is not None and world.vehicle_mode != autopilot.hold.custom_mode:
            log.info("%sthe vehicle left %s (the operator?): the bridge no longer holds it", self.hooks.label(),
                     autopilot.hold.name)
            self._holding = False
        return self._holding

    def _upload_overdue(self, mission: Mission, problem: PlanningProblem, newer: Job) -> bool:
        """Upload this plan although a newer world waits? Only when no plan has been accepted for
        ``replan.supersede_max_s`` (under a steady stream of changes every plan would otherwise be
        superseded) and its route still clears the newer world as the planner would see it."""
        if self.hooks.clock() - self._last_accepted_s < self.config.replan.supersede_max_s:
            return False
        return clears_newer_world(mission, problem, newer.world, self.config, self.hooks.clock())

    def record(self, outcome: CycleOutcome) -> None:
        """Count a cycle that ended, hand it to the world thread and report it."""
        with self._lock:
            s = self.stats
            s.cycles += 1
            if outcome.state == PlanState.SUPERSEDED:
                s.superseded += 1
            elif outcome.state == PlanState.INFEASIBLE:
                s.infeasible += 1
            if outcome.on_vehicle:
                s.uploads_accepted += int(outcome.uploaded and not refused(outcome))
                s.uploads_failed += int(outcome.uploaded and refused(outcome))
                self._last_good = outcome        # what the vehicle holds, current or not (refused too): never older
                if not refused(outcome):
                    self._last_accepted_s = self.hooks.clock()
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
        self.hooks.post("outcome", outcome)
        self._report(outcome)

    def count_timeout(self) -> None:
        with self._lock:
            self.stats.planner_timeouts += 1

    # --- the mission watch (mission thread side) --------------------------------------------------------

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
            log.warning("%smission check (%s): download %s; checking again later", self.hooks.label(), reason,
                        done.result.name)
            return
        if self._same_mission(done.items, good.mission.items):
            if reason.startswith("vehicle reports"):
                # the count disagreed but the mission is ours: this autopilot's total means something else
                log.info("mission check: intact although %s; no longer trusting MISSION_CURRENT.total", reason)
                self._total_trusted = False
            return
        problem = build_problem(self.hooks.world(), self.config, self.hooks.clock())
        if isinstance(problem, str) or not route_clear(problem, np.vstack([start_en_m(problem),
                                                                           good.mission.route_en_m])):
            log.warning("%smission check (%s): the vehicle flies %d other items, and the plan in force no longer "
                        "clears the threats: replanning instead of restoring it", self.hooks.label(), reason,
                        len(done.items))
            self.hooks.post("replan", (self.system, "vehicle mission replaced"))
            return
        log.warning("%smission check (%s): the vehicle flies %d other items (another GCS? a reboot?): "
                    "restoring the plan in force", self.hooks.label(), reason, len(done.items))
        self.record(self._restore(good, problem, len(done.items), stopping))

    def _restore(self, good: CycleOutcome, problem: PlanningProblem, found: int,
                 stopping: threading.Event) -> CycleOutcome:
        mission = good.mission
        assert mission is not None
        seq = self._nearest_ahead(mission)
        outcome = self._put_on_vehicle(good.job, problem, mission, seq, stopping)
        outcome = replace(outcome, separation=good.separation)
        if not outcome.on_vehicle:      # the watch notices the foreign mission again and retries
            return replace(outcome, result=good.result, note=f"restore of the plan in force failed: {outcome.note}")
        with self._lock:
            self.stats.mission_restores += 1
        return replace(outcome, result=good.result, note=f"restored the bridge's plan ({len(mission.items)} items; "
                                                         f"the vehicle had {found}), current item {seq}")

    def _same_mission(self, on_vehicle: tuple[Any, ...], planned: tuple[Any, ...]) -> bool:
        """Whether the vehicle flies ``planned``, compared by meaning (ArduPilot reports other frame
        codes, and its own home at seq 0)."""
        autopilot = vehicle_autopilot(self.hooks.world(), self.config)
        return same_mission(on_vehicle, planned, home_at_seq0=autopilot is not None and autopilot.home_at_seq0)

    def _nearest_ahead(self, mission: Mission) -> int:
        """The seq to continue from: the waypoint nearest the vehicle, or the next one if the vehicle
        is already closer to that one than the nearest is."""
        world = self.hooks.world()
        nav = list(route_items(mission))       # never into a landing appended after the target
        if world.vehicle is None or world.home is None or not nav:
            return mission.first_seq
        home, v = world.home, world.vehicle
        here = home.point_en(v.lat_deg, v.lon_deg)
        pts = [home.point_en(it.lat_deg, it.lon_deg) for it in nav]
        i = min(range(len(pts)), key=lambda k: math.dist(here, pts[k]))
        if i + 1 < len(pts) and math.dist(here, pts[i + 1]) < math.dist(pts[i], pts[i + 1]):
            i += 1
        return nav[i].seq

    def _fetch_fence(self, stopping: threading.Event) -> None:
        """Download the vehicle's geofence; its exclusion circles and polygons are kept clear of by the fleet."""
        self._fence_due.clear()
        if not self.config.fence.enabled:
            return
        done = self.missions.download(MissionType.FENCE, cancel=stopping)
        if done.result == MissionResult.ACCEPTED:
            items = done.items[: self.config.limits.mission_items]
            if len(done.items) > len(items):
                log.warning("fence download: %d items, only the first %d are used (limits.mission_items)",
                            len(done.items), len(items))
            # circles and zones
            self.hooks.post("fence", fence_update(items, self.hooks.world(), self.config, owner=self.system))
        else:
            log.info("%sfence download: %s", self.hooks.label(), done.result.name)

    # --- reporting ---------------------------------------------------------------------------------------

    def _report(self, outcome: CycleOutcome) -> None:
        status = plan_status(outcome, self.last_good, self.system)
        mav = self.link.mav
        msgs = [status.message(mav)]
        if outcome.state == PlanState.INFEASIBLE:
            now = self.hooks.clock()
            if now - self._infeasible_said_s < INFEASIBLE_REPEAT_S:
                self._send(msgs)     # said a moment ago: LAV_PLAN_STATUS still goes out every cycle
                return
            self._infeasible_said_s = now
        text, severity = cycle_line(outcome, self.hooks.label())
        log.info("%s", text)
        self._send(msgs + statustext_chunks(mav, severity, text, next(self._text_id) % 65535 + 1))

    def _send(self, msgs: list[Any]) -> None:
        self.link.send_all(msgs)
        self.hooks.report(msgs)
