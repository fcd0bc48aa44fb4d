"""One vehicle's decisions, sans-IO: messages, outcomes and the time in; planning jobs out.

:class:`BridgeCore` owns one vehicle's world model and decides when to replan it: it ingests
messages, applies the triggers, debounces them, and hands out :class:`Job` snapshots. It never
touches a socket, a thread or a clock, so the live bridge (one world thread) and the offline replay
(a tlog read in timestamp order) run the very same code and fire the same replans. A fleet
(:mod:`lavlink.bridge.fleet`) holds one per vehicle, each with the vehicle's own settings (its ids,
altitude, loiter radius: :func:`lavlink.bridge.fleet.vehicle_settings`) and one shared cycle count.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, replace
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.ingest import Ingestor, Outcome, Rejected
from lavlink.bridge.problem import PlanningProblem, build_problem, route_clear, route_en_m, start_en_m
from lavlink.bridge.px4_rules import mission_for_vehicle
from lavlink.bridge.triggers import PlanBasis, replan_reasons
from lavlink.bridge.world import (
    HeartbeatSeen,
    Target,
    TargetSet,
    ThreatTrack,
    ThreatUpsert,
    Update,
    World,
    ZoneTrack,
    ZoneUpsert,
    apply,
    expire,
)
from lavlink.mission.route import Mission, mission_from_route, simplify_route
from lavlink.mavlink.autopilot import AUTOPILOTS, Autopilot, detect
from lavlink.mavlink.dialects.lavlink_v20 import (
    LAV_PLAN_STATE_ACTIVE,
    LAV_PLAN_STATE_ERROR,
    LAV_PLAN_STATE_HOLDING,
    LAV_PLAN_STATE_IDLE,
    LAV_PLAN_STATE_INFEASIBLE,
    LAV_PLAN_STATE_PLANNING,
    LAV_PLAN_STATE_UPLOADING,
)
from lavlink.mavlink.result import MissionResult

if TYPE_CHECKING:
    from lavlink.plan import PlanResult
    from lavlink.plan.traffic import Deconfliction

log = logging.getLogger(__name__)

HOUSEKEEPING_S = 1.0
LINK_TIMEOUT_S = 5.0            # about five missed 1 Hz heartbeats
MAX_DELAY_DEBOUNCES = 10        # a stream of changes still plans after 10 debounce periods


class PlanState:
    """LAV_PLAN_STATE values; SUPERSEDED never goes on the wire.

    Plain ints, not an IntEnum: in an enum, :meth:`name` would replace every member's ``.name``."""

    IDLE = LAV_PLAN_STATE_IDLE
    PLANNING = LAV_PLAN_STATE_PLANNING
    UPLOADING = LAV_PLAN_STATE_UPLOADING
    ACTIVE = LAV_PLAN_STATE_ACTIVE
    INFEASIBLE = LAV_PLAN_STATE_INFEASIBLE
    ERROR = LAV_PLAN_STATE_ERROR
    HOLDING = LAV_PLAN_STATE_HOLDING
    SUPERSEDED = -1
    NAMES = ("idle", "planning", "uploading", "active", "infeasible", "error", "holding")

    @classmethod
    def name(cls, state: int) -> str:
        return "superseded" if state == cls.SUPERSEDED else cls.NAMES[state]


@dataclass(frozen=True)
class Job:
    """One planning cycle to run: the world it plans for and why."""

    cycle: int
    world: World
    reasons: tuple[str, ...]
    queued_s: float
    resync: bool = False        # the vehicle link came back: check the vehicle's mission first
    previous: PlanResult | None = None   # the plan in force, in this world's map frame: a warm start
    system: int = 0             # the vehicle it plans for (its system id)


@dataclass(frozen=True, eq=False)
class CycleOutcome:
    """What one planning cycle did."""

    job: Job
    state: int
    problem: PlanningProblem | None = None
    result: PlanResult | None = None
    mission: Mission | None = None
    upload: MissionResult | None = None
    planning_ms: float = math.nan
    upload_ms: float = math.nan
    accepted_s: float | None = None      # the vehicle ACKed the upload
    current_s: float | None = None       # ... and confirmed the new current item
    uploaded: bool = False               # this cycle sent a mission (a resync that found it intact did not)
    on_vehicle: bool = False             # the vehicle holds this cycle's mission (ACCEPTED), current or not
    held: bool = False                   # the vehicle is in its hold mode, put there by the bridge
    note: str = ""
    separation: tuple[Any, ...] = ()     # the plan's closest predicted approach to each other vehicle (intent.Separation)


class BridgeCore:
    """World model, triggers and debounce for one bridge. Single-threaded: its owner calls it."""

    def __init__(self, config: BridgeConfig, target: TargetConfig | None = None,
                 cycles: Iterator[int] | None = None) -> None:
        self.config = config
        self.system = config.ids.vehicle_system
        self.ingestor = Ingestor(config)
        self.world = World()
        initial = target or config.target
        if initial is not None:
            self.world = apply(self.world, TargetSet(Target(initial.lat, initial.lon, initial.alt_m,
                                                            initial.loiter_radius_m)))
        self.basis: PlanBasis | None = None
        self.in_flight: Job | None = None
        self.vehicle_lost = False
        self.link_losses = 0
        self.resyncs = 0
        self._cycles = cycles if cycles is not None else itertools.count(1)
        self.plan_in_force: Mission | None = None     # the bridge's plan the vehicle holds (ACCEPTED)
        self._pending_since: float | None = None
        self._last_change = 0.0
        self._reasons: tuple[str, ...] = ()
        self._resync_due = False
        self._checked: tuple[int, float | None] = (-1, None)
        self._checked_at = -math.inf
        self._previous: tuple[PlanningProblem, PlanResult] | None = None

    # --- inputs --------------------------------------------------------------------------------------

    def on_message(self, msg: Any, now: float) -> Outcome:
        """Ingest one message; returns what ingestion made of it."""
        outcome = self.ingestor.ingest(msg, self.world, now)
        if outcome is None or isinstance(outcome, Rejected):
            return outcome
        self.world = apply(self.world, outcome)
        if isinstance(outcome, HeartbeatSeen) and self.vehicle_lost:
            self.vehicle_lost = False
            self.resyncs += 1
            self._resync_due = True
            log.warning("vehicle link restored: checking the vehicle's mission")
        return outcome

    def restore(self, threats: tuple[ThreatTrack, ...], target: Target | None, zones: tuple[ZoneTrack, ...] = ()
                ) -> None:
        """The threat picture of an earlier run (see :mod:`lavlink.bridge.persist`)."""
        for track in threats:
            self.world = apply(self.world, ThreatUpsert(track))
        for zone in zones:
            self.world = apply(self.world, ZoneUpsert(zone))
        if target is not None:
            self.world = apply(self.world, TargetSet(target))

    def on_update(self, update: Update) -> None:
        """A world update that did not come from a message (the downloaded geofence)."""
        self.world = apply(self.world, update)

    def on_outcome(self, outcome: CycleOutcome) -> None:
        """A cycle ended: an accepted plan becomes the basis the triggers compare against."""
        if self.in_flight is not None and outcome.job.cycle >= self.in_flight.cycle:
            self.in_flight = None
        w = outcome.job.world
        if w.home is None or w.target is None or w.vehicle is None:
            return
        if outcome.on_vehicle and outcome.mission is not None:
            self.plan_in_force = outcome.mission
        if outcome.on_vehicle and outcome.problem is not None and outcome.mission is not None:
            route = np.vstack([start_en_m(outcome.problem), outcome.mission.route_en_m])
            self.basis = PlanBasis(home=w.home, target=w.target, threats=w.threats, route_en_m=route, zones=w.zones)
            self._previous = (outcome.problem, outcome.result) if outcome.result is not None else None
        elif self.basis is None and (outcome.state in (PlanState.INFEASIBLE, PlanState.ERROR)
                                     or (outcome.state == PlanState.IDLE and outcome.problem is None)):
            # nothing in force yet: remember the world that failed (no feasible path, or no problem
            # at all: the target beyond the planning area, ...), so that only a change replans;
            # else every vehicle fix would start another cycle, and another STATUSTEXT
            route = np.vstack([w.home.point_en(w.vehicle.lat_deg, w.vehicle.lon_deg),
                               w.home.point_en(w.target.lat_deg, w.target.lon_deg)])
            self.basis = PlanBasis(home=w.home, target=w.target, threats=w.threats, route_en_m=route, zones=w.zones)

    def busy(self) -> bool:
        """A cycle is in flight or waiting out its debounce."""
        return self.in_flight is not None or self._pending_since is not None or self._resync_due

    def demand(self, reason: str, now: float) -> None:
        """Plan again now for ``reason``, whatever the triggers say (the vehicle's mission was
        replaced and the plan in force no longer clears the threats; another vehicle's plan came
        too close)."""
        self._pending_since = now if self._pending_since is None else self._pending_since
        self._last_change = now
        self._reasons = (reason,)

    def housekeeping(self, now: float) -> list[str]:
        """Once a second: expire stale tracks, watch the vehicle link. Returns what to do about it
        ("request home", "link lost")."""
        self.world = expire(self.world, now, self.config.adsb.stale_s)
        todo = ["request home"] if self.world.home is None else []
        seen = self.world.heartbeat_s
        if not self.vehicle_lost and seen is not None and now - seen > LINK_TIMEOUT_S:
            self.vehicle_lost = True
            self.link_losses += 1
            log.warning("vehicle link lost: no heartbeat for %.1f s", now - seen)
            todo.append("link lost")
        return todo

    # --- outputs -------------------------------------------------------------------------------------

    def quiet(self) -> bool:
        """No cycle in flight, and none due: no change waiting out its debounce, no resync."""
        return self.in_flight is None and self._pending_since is None and not self._resync_due

    def wake_in(self, now: float) -> float:
        """Seconds until :meth:`poll` has something to do that no input will announce."""
        if self._pending_since is None:
            return math.inf
        return max(0.0, self._last_change + self.config.replan.debounce_s - now)

    def poll(self, now: float, force: bool = False) -> Job | None:
        """The job to run now, if any (the debounce has expired, or a resync is due).

        ``force`` plans now if any trigger holds, whatever the debounce: a replay does so where the
        live bridge's log marks a job.
        """
        if self._resync_due:
            self._resync_due = False
            self._pending_since = None
            return self._submit(Job(next(self._cycles), self.world, ("link restored",), now, resync=True,
                                    system=self.system))
        world = self.world
        if vehicle_autopilot(world, self.config) is None:
            return None          # missions cannot be built before the vehicle says what it is
        fix = world.vehicle.stamp_s if world.vehicle else None
        if force:
            self._checked, self._checked_at, self._pending_since = (world.version, fix), now, None
            reasons = replan_reasons(self.basis, world, self.config, now)
            return self._submit(Job(next(self._cycles), world, tuple(reasons), now, system=self.system)) if reasons else None
        # threats, target and home bump the version; a new vehicle fix matters at once while
        # nothing is planned yet, and about once a second after that (has it left its route?)
        if (world.version, fix) != self._checked and (
                world.version != self._checked[0] or self.basis is None
                or now - self._checked_at >= HOUSEKEEPING_S):
            self._checked, self._checked_at = (world.version, fix), now
            busy = self.in_flight is not None and self.in_flight.world.version == world.version
            reasons = [] if busy else replan_reasons(self.basis, world, self.config, now)
            if reasons:
                self._pending_since = self._pending_since if self._pending_since is not None else now
                self._last_change = now
                self._reasons = tuple(reasons)
        debounce = self.config.replan.debounce_s
        if self._pending_since is not None and (now - self._last_change >= debounce
                                                or now - self._pending_since >= MAX_DELAY_DEBOUNCES * debounce):
            self._pending_since = None
            return self._submit(Job(next(self._cycles), world, self._reasons, now, system=self.system))
        return None

    def _submit(self, job: Job) -> Job:
        prev = self._previous
        if prev is not None and prev[0].home == job.world.home and prev[0].unit_m == self.config.planner.unit_m:
            job = replace(job, previous=prev[1])       # the same map frame: its waypoints can seed the next
        self.in_flight = job
        return job


# --- planning a job: shared by the live bridge and the replay -----------------------------------------

def vehicle_autopilot(world: World, config: BridgeConfig) -> Autopilot | None:
    """The autopilot flavour the missions are built for: the config's, or the one the vehicle's
    HEARTBEAT names (None until a heartbeat of a known autopilot arrived)."""
    forced = config.mission.autopilot
    if forced != "auto":
        return AUTOPILOTS[forced]
    return detect(world.vehicle_autopilot) if world.vehicle_autopilot is not None else None


def plan_job(job: Job, config: BridgeConfig, now: float,
             traffic: Callable[[PlanningProblem], Deconfliction | None] | None = None
             ) -> tuple[PlanningProblem | str, PlanResult | None]:
    """Plan the job's world (the configured method, seed and budget); a str says why it cannot.
    ``traffic`` says what the problem's path must keep clear of in time (a fleet's other vehicles)."""
    # the planner (numba, scipy: 2 s and 100 MB) loads with the first plan, so that a replay of a
    # log with nothing to plan never pays for it
    from lavlink.plan import plan
    from lavlink.plan.planner import PATH_EFWA, WARM_REPLAN

    if vehicle_autopilot(job.world, config) is None:
        return "no HEARTBEAT of a known autopilot yet (mission.autopilot = auto)", None
    problem = build_problem(job.world, config, now)
    if isinstance(problem, str):
        return problem, None
    if traffic is not None and (d := traffic(problem)) is not None:
        problem = replace(problem, scenario=replace(problem.scenario, deconfliction=d))
    p = config.planner
    warm = job.previous
    options = replace(WARM_REPLAN if warm is not None else PATH_EFWA, max_seconds=p.timeout_s)
    result = plan(problem.scenario, n=p.n, method=p.method, evaluations=p.evaluations, seed=p.seed, k=p.k,
                  options=options, warm_start=None if warm is None else warm.waypoints)
    return problem, result


def job_mission(job: Job, problem: PlanningProblem, result: PlanResult, config: BridgeConfig) -> Mission:
    """The mission a plan becomes: the coded waypoints that a clear straight leg cannot replace
    (``mission.simplify_m``; in a fleet, only where the straighter route still keeps the
    separation), at the cruise altitude, and the loiter at the target."""
    target = job.world.target
    autopilot = vehicle_autopilot(job.world, config)
    assert target is not None and autopilot is not None
    m = config.mission
    points = np.vstack([start_en_m(problem), route_en_m(problem, result)])
    d = problem.scenario.deconfliction
    for tolerance_m in (m.simplify_m, m.simplify_m / 2, m.simplify_m / 4, 0.0):
        route = simplify_route(points, lambda a, b: route_clear(problem, np.vstack([a, b])), tolerance_m)[1:]
        # in a fleet, straighter legs change when the vehicle is where: they must still keep the
        # separation (where the coded path keeps it)
        if d is None or len(route) == len(points) - 1 or _separated(np.vstack([points[0], route]), problem, d) \
                or not _separated(points, problem, d):
            break
    mission = mission_from_route(problem.home, route, altitude_m=m.altitude_m,
                                 loiter_radius_m=target.loiter_radius_m, target_alt_m=target.alt_m,
                                 acceptance_radius_m=m.acceptance_radius_m, autopilot=autopilot.name,
                                 coded_points=len(points) - 1)
    return mission_for_vehicle(mission, job.world, config, autopilot)   # PX4: the landing it demands


def _separated(points_en_m: np.ndarray, problem: PlanningProblem, d: Deconfliction) -> bool:
    """Whether the route through ``points_en_m`` (the vehicle first) keeps the separation of ``d``."""
    from lavlink.plan.traffic import encounters

    flown = replace(d, start_delay_s=0.0)
    return all(e.separated for e in encounters(points_en_m / problem.unit_m, flown))
