"""How one planning round grows with the fleet: N vehicles planned in priority order, offline.

The same layout as ``lavlink bench fleet`` (N vehicles on a circle, each flying a chord, so that
routes cross), no SITL and no sockets: each vehicle's world is made directly, and a round plans
every vehicle once with :func:`lavlink.bridge.planning.plan_vehicle`, each giving way to those
before it (the first round of a fleet, the largest there is). Reported per N: the round's time, the
time of the last vehicle's plan (the one with the most traffic), and how many plans could not keep
the separation. Medians over seeds (the planner's seed).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from lavlink.bridge.config import BridgeConfig, VehicleConfig, unsigned_config
from lavlink.bridge.core import Job
from lavlink.bridge.fleet import vehicle_settings
from lavlink.bridge.planning import plan_vehicle
from lavlink.bridge.world import Target, VehicleState, World
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.autopilot import ARDUPILOT, PLANE_AUTO

SIZES = (1, 3, 10, 30, 60)
SPEED_MPS = 25.0


def fleet_worlds(n: int, centre: LocalFrame, layout: Any) -> list[tuple[VehicleConfig, World]]:
    homes, targets = layout(n)
    out = []
    for i, ((he, hn), (te, tn)) in enumerate(zip(homes, targets)):
        lat, lon = centre.to_geodetic(he, hn)
        tlat, tlon = centre.to_geodetic(te, tn)
        heading = math.atan2(te - he, tn - hn)
        state = VehicleState(float(lat), float(lon), 120.0, SPEED_MPS * math.cos(heading),
                             SPEED_MPS * math.sin(heading), 0.0)
        world = World(home=LocalFrame(float(lat), float(lon), centre.alt_m), vehicle=state,
                      target=Target(float(tlat), float(tlon), 120.0, 300.0), heartbeat_s=0.0,
                      vehicle_autopilot=ARDUPILOT.mav_autopilot, vehicle_mode=PLANE_AUTO, version=1)
        out.append((VehicleConfig(system=i + 1), world))
    return out


def one_round(n: int, seed: int, centre: LocalFrame, layout: Any) -> dict[str, Any]:
    base = unsigned_config(BridgeConfig())
    base = replace(base, planner=replace(base.planner, seed=seed), fleet=replace(base.fleet, max_vehicles=max(16, n)))
    fresh: dict[int, Any] = {}
    times, short = [], 0
    started = time.perf_counter()
    for k, (declared, world) in enumerate(fleet_worlds(n, centre, layout)):
        config = vehicle_settings(base, declared)
        job = Job(k + 1, world, ("initial",), 0.0, system=declared.system)
        t0 = time.perf_counter()
        planned = plan_vehicle(job, config, list(fresh.values()), fresh)
        times.append(1000 * (time.perf_counter() - t0))
        short += bool(planned.short_of) or planned.mission is None
        if planned.intent is not None:
            fresh[declared.system] = planned.intent
    return {"round_ms": 1000 * (time.perf_counter() - started), "last_ms": times[-1],
            "median_vehicle_ms": float(np.median(times)), "short": short}


def offline_rounds(sizes: tuple[int, ...], seeds: int, centre: LocalFrame, layout: Any) -> list[dict[str, Any]]:
    rows = []
    for n in sizes:
        runs = [one_round(n, seed, centre, layout) for seed in range(seeds)]
        rows.append({"experiment": "fleet-rounds", "vehicles": n, "seeds": seeds,
                     "round_ms": float(np.median([r["round_ms"] for r in runs])),
                     "per_vehicle_ms": float(np.median([r["round_ms"] / n for r in runs])),
                     "last_vehicle_ms": float(np.median([r["last_ms"] for r in runs])),
                     "short_plans": float(np.median([r["short"] for r in runs]))})
    return rows
