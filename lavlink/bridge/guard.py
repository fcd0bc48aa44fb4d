"""When an upload must hold the vehicle first, and when a failed one must secure it.

ArduPilot writes an upload into its stored mission item by item while it flies, in AUTO, a cached
copy of its current item; when it finishes that item it reads the next one from the storage, which
during the write is part new plan, part old (or truncated: then the mission ends and ArduPlane
goes RTL). So an in-place write is safe as long as the vehicle cannot finish its item before the
write is confirmed. :func:`cycle_plan` estimates that time from the vehicle's position, speed and
current item; below ``mission.hold_guard_s`` it holds the vehicle for the write. Otherwise the
write is watched, and the vehicle held the moment it moves on (:mod:`lavlink.bridge.cycle`).

A failed cycle secures the vehicle (hold mode) when what it may fly next is unsafe: on an in-place
autopilot the storage may be partial; on an atomic one the plan in force may no longer clear the
threats of the current world (:func:`lavlink.bridge.problem.route_clear`).
"""

from __future__ import annotations

import math

import numpy as np

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.cycle import CyclePlan
from lavlink.bridge.problem import PlanningProblem, build_problem, ground_speed, route_clear, start_en_m
from lavlink.bridge.world import World
from lavlink.mavlink.autopilot import Autopilot
from lavlink.mission.landing import route_items
from lavlink.mission.route import Mission


def time_to_finish_item_s(world: World, in_force: Mission | None, config: BridgeConfig) -> float | None:
    """Seconds until the vehicle reaches the item it flies (inf: it flies none; None: unknown —
    it flies a mission that is not the bridge's, or it has not said which item)."""
    if not world.mission_total:
        return math.inf
    if in_force is None or world.mission_current is None or world.home is None or world.vehicle is None:
        return None
    seq = world.mission_current
    nav = list(route_items(in_force))     # a landing after the target loiter is not flown from there
    item = next((it for it in nav if it.seq == seq), None)
    if item is None:
        return None
    if item is nav[-1]:
        return math.inf            # the loiter at the target: flown for ever
    here = world.home.point_en(world.vehicle.lat_deg, world.vehicle.lon_deg)
    there = world.home.point_en(item.lat_deg, item.lon_deg)
    return float(np.hypot(*(there - here))) / ground_speed(world, config.replan.speed_mps)


def cycle_plan(mission: Mission, current_seq: int, world: World, problem: PlanningProblem,
               in_force: Mission | None, autopilot: Autopilot, config: BridgeConfig, *,
               holding: bool) -> CyclePlan:
    """How to put ``mission`` (planned on ``problem``, the current world) on the vehicle;
    ``in_force`` is the bridge's plan on the vehicle, ``holding`` that the bridge holds it already."""
    m = config.mission
    in_auto = world.vehicle_mode == autopilot.auto.custom_mode
    hold_first = False
    if autopilot.writes_in_place and in_auto and not holding:
        t = time_to_finish_item_s(world, in_force, config)
        hold_first = t is None or t < m.hold_guard_s
    if autopilot.writes_in_place:
        secure = True                  # a failed write may leave a partial mission
    else:
        # the old plan stays in force: is it still safe? (a mission not the bridge's: unknown, so no)
        secure = (bool(autopilot.mission_total(world.mission_total)) if in_force is None else
                  not route_clear(problem, np.vstack([start_en_m(problem), in_force.route_en_m])))
    return CyclePlan(items=mission.items, current_seq=current_seq, autopilot=autopilot, hold_first=hold_first,
                     watch_advance=autopilot.writes_in_place and in_auto and not hold_first and not holding,
                     resume=holding, secure_on_failure=secure, attempts=m.upload_retries + 1,
                     backoff_s=m.retry_backoff_s, current_attempts=1)


def clears_newer_world(mission: Mission, problem: PlanningProblem, newer: World, config: BridgeConfig,
                       now_s: float) -> bool:
    """Whether ``mission``, planned for ``problem``, still clears the newer world as the planner
    would see it (``margin_m`` added, moving threats where the vehicle will meet them): then it may
    be uploaded although a newer cycle waits."""
    newer_problem = build_problem(newer, config, now_s)
    if isinstance(newer_problem, str) or newer_problem.home != problem.home:
        return False
    return route_clear(newer_problem, np.vstack([start_en_m(newer_problem), mission.route_en_m]))
