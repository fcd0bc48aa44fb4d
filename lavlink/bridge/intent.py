"""Each vehicle's plan as a trajectory in time, and what the others must keep clear of.

A vehicle's **intent** is where it will be, when: from its last position fix it flies the rest of
its mission (the items from the one it flies now) at its ground speed, then loiters at the last
item. A vehicle that flies no plan of the bridge's (holding, another mode, no mission yet) is taken
to circle where it is, within ``fleet.hold_radius_m``. Intents are geodetic, so that vehicles with
different homes (different planning frames) can be compared; :func:`deconfliction` turns the
intents of the vehicles a plan must give way to into the planner's :class:`Traffic`, in the frame
of the vehicle being planned.

Every intent is predicted afresh from the latest fix each time it is used: a vehicle that runs ahead
of or behind the schedule its plan had is predicted from where it really is. The separation buffer
(``fleet.speed_uncertainty`` of both speeds, times the look-ahead) covers the drift between two
predictions; :func:`predicted_conflicts` re-checks every pair on fresh intents, which is what makes
a vehicle give way again when the drift has eaten the buffer.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.problem import PlanningProblem, ground_speed, start_en_m
from lavlink.bridge.world import World
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.autopilot import Autopilot
from lavlink.mission.route import Mission
from lavlink.plan.traffic import Deconfliction, Traffic, closest_encounter

HOLD_RADIUS_M = 150.0        # a holding fixed-wing circles within this of where it was (ArduPlane WP_LOITER_RAD 60 m + the turn in)


@dataclass(frozen=True, eq=False)
class Intent:
    """Vehicle ``system`` at ``lat_deg[i], lon_deg[i]`` at ``times_s[i]`` (the bridge's clock),
    linear between, loitering within ``tail_radius_m`` of the last point after."""

    system: int
    times_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    tail_radius_m: float
    altitude_m: float
    speed_mps: float
    flying_plan: bool            # False: holding or flying something that is not the bridge's

    _seen: dict[Any, Traffic] = field(default_factory=dict, repr=False)   # in_frame's answers: a round asks often

    def in_frame(self, home: LocalFrame, unit_m: float, now_s: float) -> Traffic:
        """This intent as the planner's traffic: map units of ``home``'s frame, seconds from ``now_s``."""
        key = (home, unit_m, now_s)
        if (done := self._seen.get(key)) is not None:
            return done
        east, north = home.to_enu(self.lat_deg, self.lon_deg)
        points = tuple((float(e) / unit_m, float(n) / unit_m) for e, n in zip(np.atleast_1d(east), np.atleast_1d(north)))
        times = tuple(float(t - now_s) for t in self.times_s)
        traffic = Traffic(str(self.system), times, points, self.tail_radius_m / unit_m)
        if len(self._seen) < 64:
            self._seen[key] = traffic
        return traffic


def _route_intent(system: int, world: World, lat: Sequence[float], lon: Sequence[float], tail_m: float,
                  altitude_m: float, speed_mps: float, start_s: float) -> Intent:
    assert world.home is not None
    east, north = world.home.to_enu(np.asarray(lat, dtype=float), np.asarray(lon, dtype=float))
    steps = np.hypot(np.diff(east), np.diff(north)) if len(lat) > 1 else np.zeros(0)
    times = start_s + np.concatenate([[0.0], np.cumsum(steps)]) / speed_mps
    return Intent(system, times, np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), tail_m, altitude_m,
                  speed_mps, True)


def intent_of(system: int, world: World, mission: Mission | None, autopilot: Autopilot | None,
              config: BridgeConfig, *, from_first: bool = False) -> Intent | None:
    """Where vehicle ``system`` will be (None before its first position fix).

    ``mission`` is the bridge's plan on the vehicle (or about to be: ``from_first`` flies it from
    its first item). It is flown from the item the vehicle reports current while the vehicle is in
    its autopilot's AUTO mode; otherwise the vehicle circles where it is."""
    v = world.vehicle
    if v is None or world.home is None:
        return None
    speed = ground_speed(world, config.replan.speed_mps)
    altitude = config.mission.altitude_m
    in_auto = autopilot is not None and world.vehicle_mode == autopilot.auto.custom_mode
    if mission is not None and (from_first or in_auto):
        current = mission.first_seq if from_first or world.mission_current is None else world.mission_current
        nav = [it for it in mission.items if it.seq >= max(current, mission.first_seq)]
        if nav:
            tail = abs(nav[-1].param3) or config.mission.loiter_radius_m
            return _route_intent(system, world, [v.lat_deg] + [it.lat_deg for it in nav],
                                 [v.lon_deg] + [it.lon_deg for it in nav], tail, altitude, speed, v.stamp_s)
    return Intent(system, np.array([v.stamp_s]), np.array([v.lat_deg]), np.array([v.lon_deg]), HOLD_RADIUS_M,
                  altitude, speed, False)


def planned_intent(system: int, world: World, problem: PlanningProblem, mission: Mission, config: BridgeConfig,
                   now_s: float) -> Intent:
    """A plan just made, as it will be flown: from the start it was planned from, now."""
    assert world.home is not None
    start = start_en_m(problem)
    lat0, lon0 = world.home.to_geodetic(start[0], start[1])
    nav = [it for it in mission.items if it.seq >= mission.first_seq]    # the items hold the route's points
    tail = abs(mission.items[-1].param3) or config.mission.loiter_radius_m
    return _route_intent(system, world, [float(lat0)] + [it.lat_deg for it in nav],
                         [float(lon0)] + [it.lon_deg for it in nav], tail, config.mission.altitude_m,
                         problem.speed_mps, now_s)


def separated_vertically(a: Intent, b: Intent, config: BridgeConfig) -> bool:
    return abs(a.altitude_m - b.altitude_m) >= config.fleet.vertical_separation_m


def growth_per_s(config: BridgeConfig, speed_a_mps: float, speed_b_mps: float) -> float:
    """The buffer's growth for a pair: a speed error of ±ε on each moves them apart in time by up to
    ε (v_a + v_b) per second of look-ahead (none while deconfliction is off)."""
    if config.fleet.separation_m <= 0:
        return 0.0
    return config.fleet.speed_uncertainty * (speed_a_mps + speed_b_mps)


def deconfliction(problem: PlanningProblem, own_altitude_m: float, others: Iterable[Intent], config: BridgeConfig,
                  now_s: float, loiter_radius_m: float) -> Deconfliction | None:
    """What the plan of ``problem`` must keep clear of: the intents of ``others`` within the
    vertical separation of ``own_altitude_m`` (None: nothing to keep clear of). Plans keep
    ``fleet.plan_margin_m`` more than the separation the re-check asks for, so that a vehicle that
    just gave way is not found short by the next prediction, a second later."""
    unit = problem.unit_m
    near = [o for o in others if abs(o.altitude_m - own_altitude_m) < config.fleet.vertical_separation_m]
    if not near or config.fleet.separation_m <= 0:
        return None
    speed = problem.speed_mps
    fastest = max(o.speed_mps for o in near)
    delay = 0.0
    if problem.escaping:
        delay = float(np.hypot(*(np.asarray(problem.scenario.start) * unit - start_en_m(problem)))) / speed
    return Deconfliction(traffic=tuple(o.in_frame(problem.home, unit, now_s) for o in near), speed=speed / unit,
                         separation=(config.fleet.separation_m + config.fleet.plan_margin_m) / unit,
                         growth_per_s=growth_per_s(config, speed, fastest) / unit,
                         buffer_max=config.fleet.buffer_max_m / unit, horizon_s=config.replan.horizon_s, start_delay_s=delay,
                         loiter_radius=loiter_radius_m / unit)


@dataclass(frozen=True)
class Separation:
    """The closest predicted approach of one plan to another vehicle (the separation certificate)."""

    system: int
    distance_m: float        # at the closest approach
    at_s: float              # seconds after the plan was made
    required_m: float        # the separation required then
    margin_m: float = math.inf   # the tightest distance-minus-required over the horizon

    @property
    def kept(self) -> bool:
        return self.margin_m >= 0.0


def closest(a: Intent, b: Intent, config: BridgeConfig, frame: LocalFrame, now_s: float) -> Separation:
    """Where ``a`` and ``b`` come closest within the horizon, and what separation is due then
    (loitering or holding vehicles count their radius). Vertically separated pairs are kept."""
    if separated_vertically(a, b, config):
        return Separation(b.system, math.inf, 0.0, 0.0)
    ta, tb = a.in_frame(frame, 1.0, now_s), b.in_frame(frame, 1.0, now_s)
    if config.fleet.separation_m <= 0:      # deconfliction off: the distance alone, nothing required
        ta, tb = replace(ta, tail_radius=0.0), replace(tb, tail_radius=0.0)
    e = closest_encounter(ta, tb, config.fleet.separation_m, growth_per_s(config, a.speed_mps, b.speed_mps),
                          config.replan.horizon_s, config.fleet.buffer_max_m)
    return Separation(b.system, e.distance, e.at_s, e.required, e.margin)


def reach_box(intent: Intent, frame: LocalFrame, now_s: float, config: BridgeConfig) -> tuple[float, float, float, float]:
    """The east/north box (metres in ``frame``) that an intent's trajectory, grown by half the most
    separation any pair could need, never leaves: two vehicles whose boxes do not meet are kept."""
    tr = intent.in_frame(frame, 1.0, now_s)
    pts = np.asarray(tr.points)
    grow = intent.tail_radius_m + (config.fleet.separation_m + config.fleet.buffer_max_m) / 2 + HOLD_RADIUS_M
    return (float(pts[:, 0].min()) - grow, float(pts[:, 0].max()) + grow,
            float(pts[:, 1].min()) - grow, float(pts[:, 1].max()) + grow)


def boxes_meet(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    return a[0] <= b[1] and b[0] <= a[1] and a[2] <= b[3] and b[2] <= a[3]


def certificate(own: Intent, others: Iterable[Intent], config: BridgeConfig, frame: LocalFrame,
                now_s: float) -> tuple[Separation, ...]:
    """The plan's closest predicted approach to every other vehicle, nearest first."""
    found = [closest(own, o, config, frame, now_s) for o in others if o.system != own.system]
    return tuple(sorted(found, key=lambda s: s.margin_m))


def predicted_conflicts(intents: Sequence[Intent], config: BridgeConfig, frame: LocalFrame, now_s: float
                        ) -> list[tuple[Intent, Intent, Separation]]:
    """Every pair whose fresh intents break the separation within the horizon."""
    out = []
    for i, a in enumerate(intents):
        for b in intents[i + 1:]:
            s = closest(a, b, config, frame, now_s)
            if not s.kept:
                out.append((a, b, s))
    return out
