"""Replanning against moving threats (paper §4.3, SPEC §6).

At step s (1-based) the threats have moved s - 1 steps at their constant velocities, the vehicle
stands on the first waypoint of the previous step's plan, and the planner replans from there to the
target with n - s + 1 dimensions. A warm start seeds each replan with the remainder of the previous
plan, re-expressed on the new line (one firework; ``plan(warm_start=previous.waypoints)``).

:func:`replan_paired` is the fair comparison of warm and cold: it flies the warm plans and, at
every step, also plans cold on the very same world, the two back to back in alternating order,
so that machine load and the world's difficulty hit both alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from lavlink.plan.efwa import EFWAOptions
from lavlink.plan.geometry import Array, LineFrame
from lavlink.plan.planner import PlanResult, plan
from lavlink.plan.scenario import Scenario


@dataclass(frozen=True, eq=False)
class DynamicStep:
    """One replan: the world it saw and the plan it made."""

    step: int
    scenario: Scenario          # start = the vehicle's position, threats where they are at this step
    result: PlanResult


def with_random_velocities(scenario: Scenario, seed: int, max_speed: float) -> Scenario:
    """Each threat gets a constant velocity: a uniform heading and a speed in [0, max_speed]."""
    rng = np.random.default_rng(seed)
    threats = []
    for t in scenario.threats:
        heading = rng.uniform(0, 2 * math.pi)
        speed = rng.uniform(0, max_speed)
        threats.append(replace(t, velocity=(speed * math.cos(heading), speed * math.sin(heading))))
    return replace(scenario, threats=tuple(threats))


def remainder_ordinates(previous: PlanResult, start: Array, target: Array, n: int) -> Array:
    """The previous plan after its first waypoint, as ordinates of the line ``start``→``target``."""
    frame = LineFrame.between(start, target)
    along, cross = frame.to_frame(previous.waypoints[1:])
    return np.interp(frame.abscissae(n), along, cross)


@dataclass(frozen=True, eq=False)
class PairedStep:
    """One step of :func:`replan_paired`: the world, and each variant's plan for it."""

    step: int
    scenario: Scenario
    results: dict[str, PlanResult]
    order: tuple[str, ...]      # the order the variants ran in (it rotates from step to step)

    @property
    def warm(self) -> PlanResult:
        return self.results["warm"]

    @property
    def cold(self) -> PlanResult:
        return self.results["cold"]


#: name -> (warm-started?, EFWA options or None for the planner's default)
Variants = dict[str, tuple[bool, EFWAOptions | None]]
WARM_COLD: Variants = {"warm": (True, None), "cold": (False, None)}


def replan_paired(scenario: Scenario, steps: int = 20, n: int = 20, seed: int = 0,
                  evaluations: int | None = None, shrink: bool = True, variants: Variants | None = None,
                  on_step: Callable[[PairedStep], None] | None = None) -> list[PairedStep]:
    """Fly the first variant's plans; at every step plan every variant on the same world.

    Variants run back to back with the same seed, in an order that rotates from step to step.
    A warm variant starts from its own previous plan. ``shrink`` (the paper's §4.3): step s has
    n - s + 1 dimensions; without it every replan keeps n dimensions (what the bridge does).
    """
    chosen = variants or WARM_COLD
    names = list(chosen)
    out: list[PairedStep] = []
    position = np.asarray(scenario.start, dtype=float)
    previous: dict[str, PlanResult] = {}
    for step in range(1, (min(steps, n) if shrink else steps) + 1):
        dims = n - step + 1 if shrink else n
        world = replace(scenario.moved(step - 1), start=(float(position[0]), float(position[1])))
        shift = (step - 1) % len(names)
        order = tuple(names[shift:] + names[:shift])
        results: dict[str, PlanResult] = {}
        for name in order:
            warm, options = chosen[name]
            start_from = previous[name].waypoints if warm and name in previous else None
            results[name] = plan(world, n=dims, method="efwa-pk", seed=seed + step, evaluations=evaluations,
                                 warm_start=start_from, options=options)
        record = PairedStep(step=step, scenario=world, results=results, order=order)
        out.append(record)
        if on_step is not None:
            on_step(record)
        previous = results
        position = results[names[0]].waypoints[1]
        if np.allclose(position, scenario.target):
            break
    return out


def replan_dynamic(scenario: Scenario, steps: int = 20, n: int = 20, method: str = "efwa-pk",
                   seed: int = 0, evaluations: int | None = None, warm: bool = True,
                   on_step: Callable[[DynamicStep], None] | None = None) -> list[DynamicStep]:
    """Run ``steps`` replans (at most n: one dimension is used up per step)."""
    out: list[DynamicStep] = []
    position = np.asarray(scenario.start, dtype=float)
    previous: PlanResult | None = None
    for step in range(1, min(steps, n) + 1):
        dims = n - step + 1
        world = replace(scenario.moved(step - 1), start=(float(position[0]), float(position[1])))
        warm_start = previous.waypoints if warm and previous is not None else None
        result = plan(world, n=dims, method=method, seed=seed + step, evaluations=evaluations,
                      warm_start=warm_start)
        record = DynamicStep(step=step, scenario=world, result=result)
        out.append(record)
        if on_step is not None:
            on_step(record)
        previous = result
        position = result.waypoints[1]
    return out
