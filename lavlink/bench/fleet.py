"""``lavlink bench fleet``: one bridge serving N = 1, 3, 10, 30 vehicles of the ardupilot profile, in real time.

For each N, the vehicles (in a process of their own, :mod:`sim.fleet_host`) start evenly on a circle
and fly chords of it, so that routes cross; one bridge serves them all, a link each. Once every
vehicle flies its first plan, threats pop up one at a time on the route of one vehicle after another.
Reported per N:

- **threat -> ACCEPTED**: from the LAV_THREAT leaving the feed to the last MISSION_ACK of the
  vehicles that replanned for it (p50, p90 over the threats; "affected" the vehicles whose first cycle
  after it planned it);
- **planning per round**: the planner thread's time for one round (every job due at one turn of the
  world thread, planned in priority order), for the rounds the threats caused, and for the first
  round, which plans every vehicle at once;
- **smallest flown separation**: the closest two vehicles came on their GLOBAL_POSITION_INTs;
- **CPU per vehicle**: the bridge process' CPU time (the vehicles run elsewhere) per vehicle, in %
  of one core.
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from lavlink.bench import BenchOptions
from lavlink.bench.report import markdown_table, write_results
from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, VehicleConfig, unsigned_config
from lavlink.bridge.triggers import point_ahead
from lavlink.foundations.geo import LocalFrame
from lavlink.foundations.polling import wait_until
from lavlink.foundations.progress import Progress
from lavlink.replay.flown import closest_flown, flown_tracks

CENTRE = LocalFrame(47.397742, 8.545594, 488.0)
SIZES = (1, 3, 10, 30)
QUICK_SIZES = (1, 3)
SPACING_M = 1300.0                # between neighbours: room for two loiters (300 m) and the separation
CHORD_DEG = 135.0                 # each flies to the point this far round the circle: routes cross
THREAT_RADIUS_M = 250.0
COLUMNS = ["vehicles", "threats", "affected_mean", "accepted_p50_ms", "accepted_p90_ms", "round_p50_ms",
           "round_p90_ms", "first_round_ms", "closest_flown_m", "short_plans", "cpu_per_vehicle_pct"]


def layout(n: int) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """(homes, targets) east/north of CENTRE: n vehicles SPACING_M apart on a circle of at least
    1.5 km, each bound for the point CHORD_DEG further round."""
    radius = max(1500.0, SPACING_M * n / (2 * math.pi))
    angles = [90.0 + 360.0 * i / n for i in range(n)]
    at = lambda a: (radius * math.cos(math.radians(a)), radius * math.sin(math.radians(a)))  # noqa: E731
    return [at(a) for a in angles], [at(a + CHORD_DEG) for a in angles]


def _geo(e: float, n: float) -> tuple[float, float]:
    lat, lon = CENTRE.to_geodetic(e, n)
    return float(lat), float(lon)


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _session(n: int, threats: int, out: Path) -> dict[str, Any]:
    homes, targets = layout(n)
    base = unsigned_config(BridgeConfig())
    config = replace(base, vehicle=tuple(VehicleConfig(system=i + 1, link=i + 1, target=_geo(*targets[i]))
                                         for i in range(n)),
                     fleet=replace(base.fleet, max_vehicles=max(16, n)))
    args = [sys.executable, "-m", "lavlink_sim.fleet_host"]
    for e, nn in homes:
        args += ["--home", "{},{},{}".format(*_geo(e, nn), CENTRE.alt_m)]
    host = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    tlog = out / f"fleet-{n}.tlog"
    try:
        assert host.stdout is not None
        urls = json.loads(host.stdout.readline())["urls"]
        with Bridge(config, urls, "udpin:127.0.0.1:0", tlog=tlog) as bridge:
            from lavlink_sim.feed import ThreatFeed

            lh, lp = bridge.listen_link.local_address
            with ThreatFeed(f"udpout:{lh}:{lp}") as feed:
                return _measure(bridge, feed, n, threats, tlog)
    finally:
        if host.stdin is not None:
            host.stdin.close()
        try:
            host.wait(10)
        except subprocess.TimeoutExpired:
            host.kill()
            host.wait(5)


def _measure(bridge: Bridge, feed: Any, n: int, threats: int, tlog: Path) -> dict[str, Any]:
    systems = list(range(1, n + 1))
    if not wait_until(lambda: all((rt := bridge.vehicle(s)) is not None and rt.last_good is not None
                                  for s in systems), 30.0 + n):
        raise RuntimeError(f"not every one of {n} vehicles took a first plan")
    first = bridge.snapshot().outcomes
    cpu0, wall0 = _cpu_s(), time.monotonic()
    latencies, affected_counts, rounds = [], [], []
    for k in range(threats):
        system = systems[k % n]
        rt = bridge.vehicle(system)
        world = bridge.fleet.vehicles[system].core.world
        good = rt.last_good if rt is not None else None
        if good is None or good.mission is None or world.vehicle is None or world.home is None:
            continue
        here = world.home.point_en(world.vehicle.lat_deg, world.vehicle.lon_deg)
        p = point_ahead(np.vstack([here, good.mission.route_en_m]), here, 700.0)
        lat, lon = world.home.to_geodetic(float(p[0]), float(p[1]))
        key = f"lav:{feed.link.source_system}:{100 + k}"
        sent = time.monotonic()
        feed.threat(100 + k, float(lat), float(lon), THREAT_RADIUS_M)

        def planned_it() -> list[Any]:
            return [o for o in bridge.snapshot().outcomes if o.job.world.threat(key) is not None
                    and "threat added" in o.job.reasons]

        # settle: every vehicle that replans for it has ended its cycle, and nothing is in flight
        wait_until(lambda: bool(planned_it()) and bridge.sync(2.0, cycles=True), 15.0)
        mine = planned_it()
        done = [o.accepted_s for o in mine if o.on_vehicle and o.accepted_s is not None]
        if mine and len(done) == len({o.job.system for o in mine}):
            latencies.append(max(done) - sent)
        affected_counts.append(len({o.job.system for o in mine}))
        by_round: dict[float, float] = {}
        for o in mine:
            by_round[o.job.queued_s] = by_round.get(o.job.queued_s, 0.0) + o.planning_ms
        rounds += list(by_round.values())
        time.sleep(1.0)          # the feed's pace between threats: not synchronisation
    cpu, wall = _cpu_s() - cpu0, time.monotonic() - wall0
    snap = bridge.snapshot()
    first_round: dict[float, float] = {}
    for o in first:
        if "initial" in o.job.reasons and math.isfinite(o.planning_ms):
            first_round[o.job.queued_s] = first_round.get(o.job.queued_s, 0.0) + o.planning_ms
    closest = closest_flown(flown_tracks(tlog, CENTRE))
    short = sum(1 for o in snap.outcomes if o.on_vehicle and any(not s.kept for s in o.separation
                                                                if s.system < o.job.system))

    def pct(values: list[float], q: float, scale: float = 1.0) -> float:
        return float(np.percentile(values, q)) * scale if values else math.nan

    return {"experiment": "fleet", "vehicles": n, "threats": len(affected_counts),
            "affected_mean": float(np.mean(affected_counts)) if affected_counts else math.nan,
            "accepted_p50_ms": pct(latencies, 50, 1000.0), "accepted_p90_ms": pct(latencies, 90, 1000.0),
            "round_p50_ms": pct(rounds, 50), "round_p90_ms": pct(rounds, 90),
            "first_round_ms": max(first_round.values()) if first_round else math.nan,
            "closest_flown_m": closest.distance_m if closest else math.nan, "short_plans": short,
            "cpu_per_vehicle_pct": 100.0 * cpu / wall / n, "vehicle_profile": "ardupilot", "speedup": 1.0}


def run(options: BenchOptions) -> list[dict[str, Any]]:
    sizes = QUICK_SIZES if options.quick else SIZES
    threats = options.seeds or (3 if options.quick else 8)
    out = options.out / "fleet"
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    progress = Progress("bench fleet", len(sizes))
    for n in sizes:
        rows.append(_session(n, threats, out))
        progress.step(f"{n} vehicles: threat -> ACCEPTED p50 {rows[-1]['accepted_p50_ms']:.0f} ms")
    md = (f"## fleet: one bridge, N vehicles of the ardupilot profile at 1x, {threats} threats each "
          f"(separation {BridgeConfig().fleet.separation_m:.0f} m)\n\n" + markdown_table(rows, COLUMNS))
    write_results(options.out, rows, md)
    print(md)
    return rows
