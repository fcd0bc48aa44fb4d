"""Replanning against moving threats (paper §4.3, SPEC §6).

At step s (1-based) the threats have moved s - 1 steps at their constant velocities, the vehicle
stands on the first waypoint of the previous step's plan, and the planner replans from there to the
target with n - s + 1 dimensions. A warm start seeds each replan with the remainder of the previous
plan, re-expressed on the new line (one firework).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from lavlink.plan.geometry import Array, LineFrame
from lavlink.plan.planner import PlanResult, plan
from lavlink.scenario import Scenario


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


def replan_dynamic(scenario: Scenario, steps: int = 20, n: int = 20, method: str = "efwa-pk",
                   seed: int = 0, evaluations: int | None = None, warm: bool = True,
                   on_step: Callable[[DynamicStep], None] | None = None) -> list[DynamicStep]:
    """Run ``steps`` replans (at most n: one dimension is used up per step)."""
    out: list[DynamicStep] = []
    position = np.asarray(scenario.start, dtype=float)
    target = np.asarray(scenario.target, dtype=float)
    previous: PlanResult | None = None
    for step in range(1, min(steps, n) + 1):
        dims = n - step + 1
        world = replace(scenario.moved(step - 1), start=(float(position[0]), float(position[1])))
        x0 = None
        if warm and previous is not None:
            x0 = remainder_ordinates(previous, position, target, dims)
        result = plan(world, n=dims, method=method, seed=seed + step, evaluations=evaluations, x0=x0)
        record = DynamicStep(step=step, scenario=world, result=result)
        out.append(record)
        if on_step is not None:
            on_step(record)
        previous = result
        position = result.waypoints[1]
    return out
