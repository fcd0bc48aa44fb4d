"""How one planning round grows with the fleet: N vehicles planned in priority order, offline.

The same layout as ``lavlink bench fleet`` (N vehicles on a circle, each flying a chord, so that
routes cross), no SITL and no sockets: each vehicle's world is made directly. The **first round**
plans every vehicle once with :func:`lavlink.bridge.planning.plan_vehicle`, each giving way to those
before it (the largest round there is, cold). Then a threat appears on the first vehicle's route, and
the **threat round** replans, warm, every vehicle whose triggers fire for it (as the bridge would).
Reported per N: both rounds' times, the time per vehicle, how many replanned for the threat, and how
many plans could not keep the separation. Medians over seeds (the planner's seed).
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
from lavlink.bridge.problem import start_en_m
from lavlink.bridge.triggers import PlanBasis, point_ahead, replan_reasons
from lavlink.bridge.world import Target, ThreatTrack, ThreatUpsert, VehicleState, World, apply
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


def _plan_round(jobs: list[tuple[Job, BridgeConfig]], fresh: dict[int, Any]) -> tuple[float, list[float], int, dict]:
    """Plan the jobs in order, each giving way to the plans before it; (round ms, per-vehicle ms,
    plans short of the separation, the plans)."""
    times, short, made = [], 0, {}
    started = time.perf_counter()
    for job, config in jobs:
        ahead = [i for s, i in fresh.items() if s < job.system]
        t0 = time.perf_counter()
        planned = plan_vehicle(job, config, ahead, fresh)
        times.append(1000 * (time.perf_counter() - t0))
        short += bool(planned.short_of) or planned.mission is None
        if planned.intent is not None:
            fresh[job.system] = planned.intent
            made[job.system] = planned
    return 1000 * (time.perf_counter() - started), times, short, made


def one_round(n: int, seed: int, centre: LocalFrame, layout: Any) -> dict[str, Any]:
    base = unsigned_config(BridgeConfig())
    base = replace(base, planner=replace(base.planner, seed=seed), fleet=replace(base.fleet, max_vehicles=max(16, n)))
    vehicles = [(declared, world, vehicle_settings(base, declared)) for declared, world in fleet_worlds(n, centre, layout)]
    fresh: dict[int, Any] = {}
    jobs = [(Job(k + 1, world, ("initial",), 0.0, system=d.system), config) for k, (d, world, config) in enumerate(vehicles)]
    first_ms, times, short, made = _plan_round(jobs, fresh)
    # a threat on the first vehicle's route, 700 m ahead: the vehicles whose triggers fire replan, warm
    first = made.get(1)
    replanned: list[tuple[Job, BridgeConfig]] = []
    if first is not None and first.mission is not None:
        d0, w0, _ = vehicles[0]
        e, nn = point_ahead(np.vstack([start_en_m(first.problem),
                                                                           first.mission.route_en_m]),
                                                                start_en_m(first.problem), 700.0)
        lat, lon = w0.home.to_geodetic(float(e), float(nn))   # type: ignore[union-attr]
        threat = ThreatTrack("lav:250:1", "lav", float(lat), float(lon), 250.0)
        for k, (d, world, config) in enumerate(vehicles):
            planned = made.get(d.system)
            if planned is None or planned.mission is None:
                continue
            route = np.vstack([start_en_m(planned.problem), planned.mission.route_en_m])
            basis = PlanBasis(home=world.home, target=world.target, threats=(), route_en_m=route)  # type: ignore[arg-type]
            after = apply(world, ThreatUpsert(threat))
            if replan_reasons(basis, after, config, 0.0):
                replanned.append((Job(n + k + 1, after, ("threat added",), 0.0, previous=planned.result,
                                      system=d.system), config))
    threat_ms, threat_times, threat_short, _ = _plan_round(replanned, dict(fresh)) if replanned else (math.nan, [], 0, {})
    return {"round_ms": first_ms, "last_ms": times[-1], "median_vehicle_ms": float(np.median(times)), "short": short,
            "threat_round_ms": threat_ms, "threat_vehicles": len(replanned),
            "threat_vehicle_ms": float(np.median(threat_times)) if threat_times else math.nan,
            "threat_short": threat_short}


def offline_rounds(sizes: tuple[int, ...], seeds: int, centre: LocalFrame, layout: Any) -> list[dict[str, Any]]:
    rows = []
    for n in sizes:
        runs = [one_round(n, seed, centre, layout) for seed in range(seeds)]
        med = lambda key: float(np.median([r[key] for r in runs]))  # noqa: E731
        rows.append({"experiment": "fleet-rounds", "vehicles": n, "seeds": seeds,
                     "first_round_ms": med("round_ms"), "first_per_vehicle_ms": med("median_vehicle_ms"),
                     "first_last_vehicle_ms": med("last_ms"), "first_short": med("short"),
                     "threat_vehicles": med("threat_vehicles"), "threat_round_ms": med("threat_round_ms"),
                     "threat_per_vehicle_ms": med("threat_vehicle_ms"), "threat_short": med("threat_short")})
    return rows
