"""``lavlink bench bridge``: how fast a new threat becomes a new mission on the vehicle.

The SITL vehicle (``--autopilot``, ArduPilot by default, at real-time pacing) flies toward a target
100 km away; a feed puts a threat on the route ahead, waits for the bridge's new mission to be
ACCEPTED by the vehicle, then removes it (another replan). Each latency runs from the LAV_THREAT
leaving the feed to the vehicle's MISSION_ACK reaching the bridge, over real UDP on 127.0.0.1. The
same injections run twice: with the bridge's missions simplified (``mission.simplify_m``, the
default) and with every coded waypoint uploaded (``simplify_m = 0``), the baseline of the ratio.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from lavlink.bench import BenchOptions
from lavlink.bench.report import markdown_table, write_results
from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, TargetConfig, unsigned_config
from lavlink.bridge.triggers import point_ahead
from lavlink.foundations.geo import LocalFrame
from lavlink.foundations.progress import Progress
from lavlink_sim.feed import ThreatFeed
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

HOME = (47.397742, 8.545594, 488.0)
EVENTS = ("threat added", "threat removed")
COLUMNS = ["autopilot", "missions", "event", "samples", "p50_ms", "p90_ms", "p99_ms", "max_ms", "planning_p50_ms",
           "upload_p50_ms", "items_median", "coded_median", "holds", "p50_ratio"]


def _wait_cycle(bridge: Bridge, after: int, timeout_s: float) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        good = bridge.last_good
        if good is not None and good.job.cycle > after and good.accepted_s is not None:
            return good
        time.sleep(0.001)       # polling the bridge's state: the measured path runs on its threads
    return None


def _session(config: BridgeConfig, autopilot: str, injections: int, progress: Progress, note: str
             ) -> dict[str, list[tuple[float, Any]]]:
    """One bridge and vehicle; ``injections`` threats added and removed. Returns (latency s, outcome)."""
    frame = LocalFrame(*HOME)
    lat, lon = frame.to_geodetic(100_000.0, 0.0)
    samples: dict[str, list[tuple[float, Any]]] = {e: [] for e in EVENTS}
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=1.0, autopilot=autopilot)) as vehicle, \
            Bridge(config, vehicle.url, "udpin:127.0.0.1:0",
                   target=TargetConfig(float(lat), float(lon), 120.0, 300.0)) as bridge:
        host, port = bridge.listen_link.local_address
        with ThreatFeed(f"udpout:{host}:{port}") as feed:
            good = _wait_cycle(bridge, 0, 10.0)
            if good is None:
                raise RuntimeError("the bridge made no initial plan")
            for i in range(injections):
                for event in EVENTS:
                    world = bridge.world
                    assert world.home is not None and world.vehicle is not None
                    here = world.home.point_en(world.vehicle.lat_deg, world.vehicle.lon_deg)
                    route = np.vstack([here, good.mission.route_en_m])
                    sent = time.monotonic()
                    if event == "threat added":
                        e, n = point_ahead(route, here, 8000.0 + 300.0 * (i % 10))
                        tlat, tlon = frame.to_geodetic(float(e), float(n))
                        feed.threat(1, float(tlat), float(tlon), 1500.0)
                    else:
                        feed.remove(1)
                    new = _wait_cycle(bridge, good.job.cycle, 10.0)
                    if new is None:
                        raise RuntimeError(f"no new mission after '{event}' #{i}")
                    samples[event].append((new.accepted_s - sent, new))
                    good = new
                    progress.step(f"{note} {event}")
    return samples


def run(options: BenchOptions) -> list[dict[str, Any]]:
    injections = options.seeds or (10 if options.quick else 50)
    base = unsigned_config(BridgeConfig())     # the feed is unsigned; everything stays on 127.0.0.1
    config = replace(base, planner=replace(base.planner, evaluations=options.evaluations or
                                           base.planner.evaluations))
    variants = {"simplified": config,
                "every coded waypoint": replace(config, mission=replace(config.mission, simplify_m=0.0))}
    progress = Progress("bridge", 2 * injections * len(variants))
    runs = {name: _session(cfg, options.autopilot, injections, progress, name) for name, cfg in variants.items()}
    rows = []
    for name, samples in runs.items():
        for event, got in samples.items():
            lat_ms = np.array([1000 * s for s, _ in got])
            outs = [o for _, o in got]
            rows.append({
                "experiment": "bridge", "autopilot": options.autopilot, "missions": name, "event": event,
                "method": config.planner.method, "n": config.planner.n, "seeds": len(got), "samples": len(got),
                "p50_ms": float(np.percentile(lat_ms, 50)), "p90_ms": float(np.percentile(lat_ms, 90)),
                "p99_ms": float(np.percentile(lat_ms, 99)), "max_ms": float(lat_ms.max()),
                "planning_p50_ms": float(np.median([o.planning_ms for o in outs])),
                "upload_p50_ms": float(np.median([1000 * (o.accepted_s - o.job.queued_s) - o.planning_ms for o in outs])),
                "items_median": float(np.median([len(o.mission.items) for o in outs])),
                "coded_median": float(np.median([o.mission.coded_points + o.mission.first_seq for o in outs])),
                "holds": sum("held in" in o.note for o in outs),
                "cost_median": float(np.median([o.result.cost for o in outs])),
                "feasible_rate": float(np.mean([o.result.feasible for o in outs])),
            })
    baseline = {r["event"]: r["p50_ms"] for r in rows if r["missions"] == "every coded waypoint"}
    for r in rows:
        r["p50_ratio"] = r["p50_ms"] / baseline[r["event"]]
    title = (f"## bridge: LAV_THREAT sent -> mission ACCEPTED by the SITL vehicle ({options.autopilot} profile, "
             f"real-time pacing), {injections} injections each way, n = {config.planner.n}, "
             f"{config.planner.evaluations} evaluations, real UDP on 127.0.0.1; ratio to every coded waypoint\n\n")
    md = title + markdown_table(rows, COLUMNS)
    print(md)
    write_results(options.out, rows, md)
    return rows
