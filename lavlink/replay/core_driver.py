"""The part of a replay that drives the bridge's core: decoded messages and log times in, replans out.

:class:`CoreDriver` is to a replay what the world and mission threads are to the live bridge. It
feeds one :class:`~lavlink.bridge.core.BridgeCore` with the messages the bridge would have
ingested (:meth:`~CoreDriver.ingest`), runs its once-a-second housekeeping on log time
(:meth:`~CoreDriver.housekeeping`), polls it for jobs, plans each job with
:func:`~lavlink.bridge.core.plan_job` and :func:`~lavlink.bridge.core.job_mission` as live, and
hands it the outcome of every cycle (:meth:`~lavlink.bridge.core.BridgeCore.on_outcome`). From
the bridge's own messages in the log (:meth:`~CoreDriver.from_bridge`) it keeps the live-cycle
bookkeeping: the job marks (LAV_PLAN_STATUS planning) where an aligned replay polls, the live
outcomes, trigger reasons (STATUSTEXT) and uploaded missions (MISSION_COUNT, MISSION_ITEM_INT)
each replan is compared with, the bridge's restarts (sessions), and when a replan is settled.

It never sees a frame or a file: reading the log, choosing which frames to decode and when
(:mod:`lavlink.replay.replay`) is the other half of a replay, and its time is reported apart from
the planning cycles' (:attr:`CoreDriver.planning_s`). The reading half asks it two things:
whether the vehicle's telemetry must reach the core frame by frame right now, or only its latest
state (:meth:`~CoreDriver.telemetry_matters`), and whether one of the bridge's messages must find
the world as it was live (:meth:`~CoreDriver.needs_world`: a job mark).

A fleet replay (:mod:`lavlink.replay.fleet_driver`) holds one driver per vehicle, each with its
vehicle's core of a :class:`~lavlink.bridge.fleet.FleetCore`, its own job marks and live cycles: it
overrides how a job is planned (:meth:`CoreDriver._plan`: given way to the vehicles before it) and
where an outcome goes (:meth:`CoreDriver._hand_outcome`: through the fleet). The held-back telemetry
is kept per source.
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.core import HOUSEKEEPING_S, BridgeCore, CycleOutcome, Job, PlanState, job_mission, plan_job
from lavlink.bridge.problem import PlanningProblem
from lavlink.bridge.reports import nearest
from lavlink.bridge.world import HomeSet
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.dialects.lavlink_v20 import MAV_MISSION_TYPE_MISSION
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.statustext import StatusTextAssembler
from lavlink.mission.route import Mission
from lavlink.replay.replans import LiveCycle, Replan, ReplanStore, compact_mission, lean_result

log = logging.getLogger(__name__)

SAME_MARK_S = 1.0       # a mark repeated within this is the same one, sent on the bridge's other link
TRACK_POINTS = 4000     # the most points of the vehicle's track a replay keeps
_REASONS = re.compile(r"^replan (\d+): .*\(([^()]*)\)$")


class Track:
    """The vehicle's (t, east, north), thinned as it grows: at most ``limit`` points, evenly spread
    in log time, so a long log costs no more memory than a short one.

    :meth:`add_geodetic` keeps a fix as (t, lat, lon) with the home it is to be seen from and
    projects only the points kept, all at once, in :meth:`en_points` (a point projected alone costs
    a pymap3d call of tens of µs, and most are thinned away)."""

    def __init__(self, limit: int | None = None) -> None:
        self.limit = TRACK_POINTS if limit is None else limit
        self.points: list[tuple[Any, ...]] = []
        self.spacing_s = 0.0

    def wants(self, t: float) -> bool:
        """Whether a point at ``t`` would be kept (else :meth:`add` drops it)."""
        return not self.points or t - self.points[-1][0] >= self.spacing_s

    def add(self, t: float, e: float, n: float) -> None:
        self._keep((t, e, n))

    def add_geodetic(self, t: float, lat_deg: float, lon_deg: float, home: LocalFrame) -> None:
        self._keep((t, lat_deg, lon_deg, home))

    def _keep(self, point: tuple[Any, ...]) -> None:
        if self.points and point[0] - self.points[-1][0] < self.spacing_s:
            return
        self.points.append(point)
        if len(self.points) >= self.limit:
            del self.points[1::2]
            span = self.points[-1][0] - self.points[0][0]
            self.spacing_s = max(2 * self.spacing_s, span / len(self.points))

    def en_points(self) -> tuple[tuple[float, float, float], ...]:
        """Every point kept as (t, east_m, north_m), each from the home it was added with."""
        out: list[tuple[float, float, float]] = []
        i = 0
        while i < len(self.points):
            p = self.points[i]
            if len(p) == 3:
                out.append((float(p[0]), float(p[1]), float(p[2])))
                i += 1
                continue
            j = i
            while j < len(self.points) and len(self.points[j]) == 4 and self.points[j][3] is p[3]:
                j += 1
            run = np.array([q[:3] for q in self.points[i:j]], dtype=float)
            e, n = p[3].to_enu(run[:, 1], run[:, 2])
            out += [(float(t), float(a), float(b)) for t, a, b in zip(run[:, 0], np.atleast_1d(e), np.atleast_1d(n))]
            i = j
        return tuple(out)


#: a mark's queued_age beyond this is not believed (a damaged frame): the mark's own time is used
MAX_QUEUED_AGE_S = 5.0


def queued_at(mark: Any, t: float) -> float | None:
    """When a PLANNING mark's job was queued, on the log's clock: the mark's time ``t`` less its
    ``queued_age`` (dialect 4); None for marks without it (older logs: MAVLink 2 reads an absent
    extension as 0, and a job is never queued at the very moment of its mark)."""
    age = getattr(mark, "queued_age", None)
    if age is None or not math.isfinite(age) or not 0.0 < age <= MAX_QUEUED_AGE_S:
        return None
    return t - float(age)


class CoreDriver:
    """One bridge core driven by a log (see the module docstring).

    ``aligned``: the log was written by a lavlink bridge, whose job marks say when to plan; else
    the core decides on log time, as live. ``on_replan`` sees every replan as it is made.
    """

    def __init__(self, config: BridgeConfig, target: TargetConfig | None, *, aligned: bool,
                 on_replan: Callable[[Replan], None] | None = None, profile: bool = False,
                 core: BridgeCore | None = None, replans: ReplanStore | None = None) -> None:
        self.config = config
        self.aligned = aligned
        # a fleet replay hands in its vehicle's core and one store for every vehicle's replans
        self.core = core if core is not None else BridgeCore(config, target)
        self.on_replan = on_replan
        self.profile = profile
        self.own = (config.ids.system, config.ids.component)
        self.replans = replans if replans is not None else ReplanStore()
        self.vehicle: int | None = None   # the vehicle of a fleet replay (None: the one vehicle of a log)
        self.queued_busy = False          # a fleet's: the job being planned was marked while the live planner was busy
        self.track = Track()
        self.sessions = 1
        self.first_t: float | None = None
        self.next_housekeeping_s = math.inf
        self.planning_s = 0.0          # the planning cycles themselves: plan_job, job_mission (wall time)
        self.planning_cpu_s = 0.0      # ... and the CPU time this process spent on them
        self.ingest_s = 0.0            # core.on_message and its polls (measured with ``profile`` only)
        self.count = 0                 # replans made (settled or not)
        self._texts = StatusTextAssembler()
        self._live: dict[int, LiveCycle] = {}
        self._open: list[Replan] = []  # replans not settled yet, in order
        self._open_jobs: dict[int, tuple[Job, PlanningProblem | None, Any, Mission | None, tuple[Any, ...]]] = {}
        self._last_mark: LiveCycle | None = None
        self._upload = LiveCycle(-1, 0.0)       # the mission the bridge is uploading, until its outcome

    # --- the log's clock -------------------------------------------------------------------------

    def start(self, t: float) -> None:
        """The log's first frame is at ``t``: replans are timed from it, housekeeping ticks from it."""
        self.first_t, self.next_housekeeping_s = t, t

    def housekeeping(self, t: float) -> None:
        """The core's once-a-second housekeeping, every tick up to log time ``t``."""
        while t >= self.next_housekeeping_s:
            self.core.housekeeping(self.next_housekeeping_s)
            self.next_housekeeping_s += HOUSEKEEPING_S

    def wake(self, t: float) -> None:
        """An unaligned replay at log time ``t``: the debounce expiring between two messages, as the
        live loop's timed wake-up sees it."""
        if math.isfinite(self.core.wake_in(t)):
            job = self.core.poll(t)
            if job is not None:
                self._run(job, t, None)

    def telemetry_matters(self) -> bool:
        """Whether each of the vehicle's fixes, heartbeats and MISSION_CURRENTs must reach the core
        as it comes, or only the latest before anything else does (and every second, for
        housekeeping).

        In an aligned replay only the latest matters: decisions come from the job marks. In an
        unaligned one each may start a debounce, except while the world has no target: nothing
        can be planned then and nothing is pending (a target, once known, stays), unless the
        vehicle link is lost (its first heartbeat back starts a resync at once), or home is not
        known yet (the first fix of a log without HOME_POSITION becomes home).
        """
        if self.aligned:
            return False
        core = self.core
        world = core.world
        return world.target is not None or world.home is None or core.vehicle_lost or not core.quiet()

    def needs_world(self, msg: Any) -> bool:
        """Whether the bridge's message ``msg`` must find the world as it was live (everything held
        back before it ingested): a job mark, which plans with it. An outcome does not: it
        carries its job's own snapshot of the world."""
        return self.aligned and msg._type == "LAV_PLAN_STATUS" and msg.state == PlanState.PLANNING

    # --- messages --------------------------------------------------------------------------------

    def ingest(self, msg: Any, t: float) -> None:
        """A message from outside the bridge (the vehicle, a threat feed, a ground station)."""
        core = self.core
        if self.profile:
            t0, planning_before = time.perf_counter(), self.planning_s
        core.on_message(msg, t)
        world = core.world
        if msg._type == "GLOBAL_POSITION_INT" and world.vehicle is not None:
            if world.home is None and not self.aligned:
                # a GCS's log may hold no HOME_POSITION (the bridge asks for one; MAVProxy does not):
                # the first fix of the vehicle becomes the origin of the planning frame
                v = world.vehicle
                core.on_update(HomeSet(LocalFrame(v.lat_deg, v.lon_deg, msg.alt / 1000.0)))
                world = core.world
            if world.home is not None and self.track.wants(t):
                self.track.add_geodetic(t, world.vehicle.lat_deg, world.vehicle.lon_deg, world.home)
        if not self.aligned:
            job = core.poll(t)
            if job is not None:
                self._run(job, t, None)
        if self.profile:
            self.ingest_s += time.perf_counter() - t0 - (self.planning_s - planning_before)

    def from_bridge(self, msg: Any, t: float) -> None:
        """One of the bridge's own messages: a job mark, an outcome, a reason, an uploaded mission."""
        kind = msg._type
        if kind == "LAV_PLAN_STATUS":
            if msg.state == PlanState.PLANNING:
                if self.aligned:
                    self._mark(msg.replan_count, t, queued_at(msg, t))
            else:
                self._outcome(msg, t)
        elif kind == "STATUSTEXT":
            text = self._texts.add(msg)
            if text and (m := _REASONS.match(text)) and int(m.group(1)) in self._live:
                self._live[int(m.group(1))].reasons = tuple(r.strip() for r in m.group(2).split(",") if r.strip())
        elif kind in ("MISSION_COUNT", "MISSION_ITEM_INT") and self._live and \
                msg.mission_type == MAV_MISSION_TYPE_MISSION:
            if kind == "MISSION_COUNT":
                self._upload.start_mission(msg.count)
            else:
                self._upload.add_item(MissionItem.from_message(msg))

    def repeated_mark(self, count: int, t: float) -> bool:
        """Whether the mark of job ``count`` at ``t`` is one already seen, sent on the bridge's other link."""
        last = self._last_mark
        restarted = last is not None and (count < last.cycle or (count == last.cycle and t - last.marked_s > SAME_MARK_S))
        return not restarted and count in self._live

    def open_mark(self, count: int, t: float) -> bool:
        """Book the mark of job ``count`` (a new session if the bridge restarted); False if it is
        a repeat, sent on the other link too."""
        last = self._last_mark
        if last is not None and (count < last.cycle or (count == last.cycle and t - last.marked_s > SAME_MARK_S)):
            self._new_session(t)
        elif count in self._live:
            return False
        self._last_mark = self._live[count] = LiveCycle(count, t)
        return True

    def _mark(self, count: int, t: float, at: float | None = None) -> None:
        """The bridge began job ``count`` here (queued at ``at``, when the mark says): plan what the
        replay's world holds now."""
        if not self.open_mark(count, t):
            return
        # the cycle begins here: asking the triggers whether there is a job is part of its time
        started = (time.perf_counter(), time.process_time())
        job = self.core.poll(t if at is None else at, force=True)
        if job is not None:
            self._run(job, t, count, started)
        else:
            self._planned(started)
            log.warning("live replan %d at %.3f s: the replay saw no trigger", count, t - self._t0(t))

    def _outcome(self, msg: Any, t: float) -> None:
        """The bridge's report of how a cycle ended."""
        # the bridge's mission thread runs one cycle at a time, uploads before it reports, and
        # reports cycles in order; a new job's mark may come before that (the world thread sends
        # it), so an upload belongs to the outcome that follows it
        count = msg.replan_count
        uploaded = msg.state in (PlanState.ACTIVE, PlanState.ERROR, PlanState.HOLDING)
        cycle = self._live.get(count)
        if cycle is not None:
            cycle.state, cycle.cost = msg.state, float(msg.cost)
            if uploaded and self._upload.count is not None:
                cycle.take_upload(self._upload)
        if uploaded:
            self._upload = LiveCycle(-1, t)
        pending_job = self._open_jobs.pop(count, None)
        if cycle is not None and self.vehicle is not None:
            cycle.separation = (float(msg.separation), int(msg.separation_system), float(msg.separation_time),
                                float(msg.separation_required))
        if pending_job is not None:
            job, problem, result, built, separation = pending_job
            self._hand_outcome(CycleOutcome(job=job, state=msg.state, problem=problem, result=result,
                                            mission=built, on_vehicle=msg.state == PlanState.ACTIVE,
                                            separation=separation))
        if cycle is not None:
            # everything about the cycles before this one is in the log now
            self._settle(before=count)
            for old in [c for c in self._live if c < count]:
                del self._live[old]
            for old in [c for c in self._open_jobs if c < count]:
                del self._open_jobs[old]      # superseded live: no outcome, as live

    # --- planning cycles -----------------------------------------------------------------------------

    def _t0(self, t: float) -> float:
        return self.first_t if self.first_t is not None else t

    def _planned(self, started: tuple[float, float]) -> None:
        """A planning cycle that began at ``started`` (wall, CPU) is over."""
        self.planning_s += time.perf_counter() - started[0]
        self.planning_cpu_s += time.process_time() - started[1]

    def _hand_outcome(self, outcome: CycleOutcome) -> None:
        """A cycle's outcome to the core (a fleet's vehicle: through the fleet, which keeps its intents)."""
        self.core.on_outcome(outcome)

    def _plan(self, job: Job, now: float) -> tuple[PlanningProblem | str, Any, Mission | None, tuple[Any, ...]]:
        """(problem or why none, result, mission, separation certificate) of ``job``, as live."""
        cfg = self.config
        planned, result = plan_job(job, cfg, now)
        built = None
        if not isinstance(planned, str) and result is not None and result.feasible:
            built = job_mission(job, planned, result, cfg)
        return planned, result, built, ()

    def _next_index(self) -> int:
        """The next replan's index (a fleet numbers its vehicles' replans together)."""
        self.count += 1
        return self.count

    def _run(self, job: Job, now: float, live_cycle: int | None, started: tuple[float, float] | None = None) -> None:
        """Plan ``job`` as live; ``started`` is when its cycle began (wall, CPU; now by default)."""
        cfg = self.config
        planning = time.perf_counter()
        started = (planning, time.process_time()) if started is None else started
        planned, result, built, separation = self._plan(job, now)
        ms = 1000 * (time.perf_counter() - planning)
        problem = None if isinstance(planned, str) else planned
        mission = compact_mission(built.items) if built is not None else None
        if result is not None:
            result = lean_result(result)      # a long log keeps thousands of results
        sep = nearest(separation)
        record = Replan(method=cfg.planner.method, index=self._next_index(), log_time_s=now - self._t0(now),
                        reasons=job.reasons, threats=tuple(t.key for t in job.world.threats),
                        problem=problem, result=result, mission=mission, planning_ms=ms,
                        note=planned if isinstance(planned, str) else "",
                        live=self._live.get(live_cycle) if live_cycle is not None else None,
                        unit_m=problem.unit_m if problem is not None else None, vehicle=self.vehicle,
                        separation=(sep.distance_m, sep.system, sep.at_s, sep.required_m) if sep is not None else None,
                        origin_en_m=self._origin(job), queued_busy=self.queued_busy)
        self._open.append(record)
        self._planned(started)
        if self.on_replan is not None:
            self.on_replan(record)
        if not self.aligned:
            self._settle()                # nothing in the log will be compared with it
        if self.aligned and live_cycle is not None:
            self._open_jobs[live_cycle] = (job, problem, result, built, separation)   # its outcome comes with the live one
        else:
            state = (PlanState.IDLE if problem is None or result is None else
                     PlanState.ACTIVE if built is not None else PlanState.INFEASIBLE)
            self._hand_outcome(CycleOutcome(job=job, state=state, problem=problem, result=result, mission=built,
                                            on_vehicle=state == PlanState.ACTIVE, separation=separation))

    def _origin(self, job: Job) -> tuple[float, float] | None:
        """Where the job's planning frame lies in a fleet figure's frame (None: one vehicle, one frame)."""
        return None

    def _settle(self, before: int | None = None) -> None:
        """The replans whose live cycle is over are final: those of the cycles before ``before``
        (all of them when None). Replans come in cycle order, so these are a prefix."""
        i = 0
        while i < len(self._open):
            live = self._open[i].live
            if before is not None and live is not None and live.cycle >= before:
                break
            self.replans.append(self._open[i].settled())
            i += 1
        del self._open[:i]

    def _new_session(self, t: float) -> None:
        """The bridge restarted (its cycle count began again): the cycles of the last session are
        over. The replay's world carries on: a log shows a restart only at the new session's first
        job mark, after that session's first messages were ingested."""
        self._settle()
        self._live, self._open_jobs, self._upload = {}, {}, LiveCycle(-1, t)
        self.sessions += 1
        log.info("bridge session %d begins at %.1f s of the log", self.sessions, t - self._t0(t))

    def finish(self) -> ReplanStore:
        """The log has ended: every replan is settled. Returns them all, in order."""
        last = self._last_mark
        if last is not None and last.mission is None and self._upload.mission is not None:
            last.take_upload(self._upload)       # the log ends between an upload and its outcome
        self._settle()
        return self.replans

    def threats_seen(self) -> tuple[tuple[str, float, float, float], ...]:
        """(key, east, north, radius) of every threat the world holds now."""
        world = self.core.world
        seen = []
        if world.home is not None:
            for t_ in world.threats:
                e, n = world.home.to_enu(t_.lat_deg, t_.lon_deg)
                seen.append((t_.key, float(e), float(n), t_.radius_m))
        return tuple(seen)
