"""Planning one vehicle of a round, given way as the fleet's order says; and the planner's watchdog.

A **round** is every job that was due at one turn of the world thread, planned in the fleet's order
(:meth:`lavlink.bridge.fleet.FleetCore.ordered`). Each vehicle's plan keeps clear of the vehicles
before it: those planned earlier in the round fly their new plans, the others their plans in force
(:mod:`lavlink.bridge.intent`). :func:`plan_vehicle` is that step, pure but for the CPU it takes;
the live bridge runs it on its planner thread, the replay in its loop, alike.

A plan whose path avoids every threat but cannot keep the separation (every way round comes too
close) is still the best the planner found, and it is flown rather than a plan in force that is
worse; the shortfall is reported with it (its certificate says "SHORT"). Where giving way and the
threats cannot both be had, the vehicle is planned round the threats alone: threats come first. A
plan that enters a threat is never flown.

:class:`Watchdog` runs a planning call on a daemon thread and abandons it after
``planner.watchdog_s``: a planner that never returns must not stop the bridge.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.core import Job, job_mission, plan_job
from lavlink.bridge.intent import Intent, Separation, certificate, deconfliction, planned_intent
from lavlink.bridge.problem import PlanningProblem
from lavlink.mission.route import Mission
from lavlink.plan import PlanResult

TICK_S = 0.05

Planner = Callable[..., tuple[Any, Any]]


class PlannerTimeout(RuntimeError):
    """The planner did not return within ``planner.watchdog_s``."""


class PlannerBusy(RuntimeError):
    """The planner thread of an abandoned (timed-out) cycle is still running: no new cycle can plan."""


class Stopping(Exception):
    """The bridge is stopping: the cycle under way ends where it is."""


@dataclass(frozen=True, eq=False)
class Planned:
    """One job planned: the problem (or why there is none), the plan, its mission and trajectory."""

    job: Job
    problem: PlanningProblem | str
    result: PlanResult | None
    mission: Mission | None = None          # None: nothing to fly (no problem, or no threat-free path)
    intent: Intent | None = None            # the mission as the other vehicles will see it flown
    separation: tuple[Separation, ...] = ()  # its closest predicted approach to every other vehicle
    planning_ms: float = 0.0
    threat_free: bool = False               # the plan enters no threat (it may still be short of separation)
    gave_way_to: tuple[int, ...] = ()       # the vehicles its path kept clear of

    @property
    def short_of(self) -> tuple[Separation, ...]:
        """The vehicles it gave way to and still comes too close to (no way round keeps clear)."""
        return tuple(s for s in self.separation if not s.kept and s.system in self.gave_way_to)


def plan_vehicle(job: Job, config: BridgeConfig, give_way_to: Sequence[Intent], everyone: Mapping[int, Intent],
                 planner: Planner = plan_job) -> Planned:
    """Plan ``job`` keeping clear of ``give_way_to``; certify it against ``everyone`` else.

    ``config`` is the vehicle's (:func:`lavlink.bridge.fleet.vehicle_settings`). The moment of
    planning is the job's, so that a replay predicts every trajectory alike."""
    now = job.queued_s
    started = time.perf_counter()

    def traffic(problem: PlanningProblem) -> Any:
        return deconfliction(problem, config.mission.altitude_m, give_way_to, config, now,
                             job.world.target.loiter_radius_m if job.world.target else config.mission.loiter_radius_m)

    problem, result = planner(job, config, now, traffic)
    planning_ms = 1000 * (time.perf_counter() - started)
    if isinstance(problem, str) or result is None:
        return Planned(job, str(problem), None, planning_ms=planning_ms)
    d = problem.scenario.deconfliction
    gave_way = tuple(int(tr.name) for tr in d.traffic) if d is not None else ()
    threat_free = result.feasible or _threat_free(problem, result)
    if not threat_free and d is not None:
        # no way round the traffic that also avoids the threats: the threats come first
        problem, result = planner(job, config, now, None)
        planning_ms = 1000 * (time.perf_counter() - started)
        if isinstance(problem, str) or result is None:
            return Planned(job, str(problem), None, planning_ms=planning_ms)
        threat_free = result.feasible
    if not threat_free:
        return Planned(job, problem, result, planning_ms=planning_ms, gave_way_to=gave_way)
    mission = job_mission(job, problem, result, config)
    intent = planned_intent(job.system, job.world, problem, mission, config, now)
    others = [i for s, i in everyone.items() if s != job.system]
    assert job.world.home is not None
    return Planned(job, problem, result, mission, intent, certificate(intent, others, config, job.world.home, now),
                   planning_ms, True, gave_way)


def _threat_free(problem: PlanningProblem, result: PlanResult) -> bool:
    """Whether an infeasible plan is infeasible only for the separation (it enters no threat)."""
    if problem.scenario.deconfliction is None:
        return False
    from lavlink.plan.objective import PathObjective

    s = problem.scenario
    objective = PathObjective.build(s.start, s.target, s.threats, result.n, result.k)
    return bool(objective.parts(result.ordinates[None, :]).feasible[0])


class Watchdog:
    """Runs one planning call at a time on a daemon thread, abandoning it after ``limit_s``."""

    def __init__(self, limit_s: float) -> None:
        self.limit_s = limit_s
        self._abandoned: threading.Thread | None = None

    def run(self, fn: Callable[[], Any], name: str, stopping: threading.Event) -> Any:
        if self._abandoned is not None:
            if self._abandoned.is_alive():
                raise PlannerBusy("the planner is still busy with an abandoned cycle")
            self._abandoned = None
        box: dict[str, Any] = {}
        done = threading.Event()

        def call() -> None:
            try:
                box["result"] = fn()
            except BaseException as exc:  # handed to the caller, which reports it
                box["error"] = exc
            finally:
                done.set()

        # a daemon thread: a planner that never returns must not keep the process alive
        thread = threading.Thread(target=call, name=name, daemon=True)
        thread.start()
        deadline = time.monotonic() + self.limit_s
        while not done.wait(min(TICK_S, max(deadline - time.monotonic(), 0.0))):
            if stopping.is_set():
                raise Stopping()
            if time.monotonic() >= deadline:
                self._abandoned = thread
                raise PlannerTimeout(f"the planner did not return within {self.limit_s:g} s (planner.watchdog_s)")
        if "error" in box:
            raise box["error"]
        return box["result"]
