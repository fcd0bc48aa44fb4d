"""``lavlink bench mission``: how long a 22-item mission upload takes, and how it fares under loss.

Against the in-process SITL vehicle on 127.0.0.1 with the protocol's default timeouts and retries
(1.5 s, 250 ms per item, 5 retries): the median upload time on plain loopback, then success rate and
median time of the successful uploads through the seeded lossy proxy at 10 %, 20 % and 30 % loss
each way. Every upload changes the plan; "success" means ACCEPTED *and* the vehicle holds exactly
that plan; ``partial`` counts uploads after which the vehicle held anything but a whole plan
(must be 0).
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from lavlink.bench import BenchOptions
from lavlink.bench.report import markdown_table, write_results
from lavlink.progress import Progress
from lavlink.mavlink.items import MissionItem, same_mission
from lavlink.mavlink.link import MavLink, MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import TransferConfig
from sim.lossy import LossConfig, LossyProxy
from sim.vehicle import SitlVehicle, VehicleOptions

ITEMS = 22
LOSSES = (0.0, 0.10, 0.20, 0.30)
COLUMNS = ["condition", "loss", "trials", "success_rate", "median_s", "p90_s", "timeouts", "other_failures", "partial"]


def mission(trial: int, home: tuple[float, float, float]) -> list[MissionItem]:
    """Home at seq 0, 20 waypoints, a loiter at the end: 22 items, different for each trial."""
    lat, lon, _ = home
    items = [MissionItem.waypoint(0, lat, lon, 0.0)]
    for i in range(1, ITEMS - 1):
        items.append(MissionItem.waypoint(i, lat + 0.001 * i, lon + 0.0005 * ((i + trial) % 5), 100.0 + trial % 7))
    items.append(MissionItem.loiter(ITEMS - 1, lat + 0.02, lon, 100.0, 120.0))
    return items


def _trials(gcs: MissionLink, vehicle: SitlVehicle, n: int, first: int, progress: Progress, note: str) -> list[tuple[MissionResult, float, bool, bool]]:
    out = []
    seen: list[list[MissionItem]] = []
    for k in range(first, first + n):
        plan = mission(k, vehicle.options.home)
        seen.append(plan)
        t0 = time.perf_counter()
        result = gcs.upload(plan).result
        seconds = time.perf_counter() - t0
        held = vehicle.mission()
        in_force = same_mission(held[1:], plan[1:])
        whole = held == () or any(same_mission(held[1:], p[1:]) for p in seen)
        out.append((result, seconds, result is MissionResult.ACCEPTED and in_force, whole))
        progress.step(note)
    return out


def _row(condition: str, loss: float, trials: list[tuple[MissionResult, float, bool, bool]]) -> dict[str, Any]:
    ok_times = sorted(s for _, s, ok, _ in trials if ok)
    return {
        "experiment": "mission",
        "condition": condition,
        "loss": loss,
        "items": ITEMS,
        "trials": len(trials),
        "success_rate": sum(ok for *_, ok, _ in trials) / len(trials),
        "median_s": statistics.median(ok_times) if ok_times else float("nan"),
        "p90_s": ok_times[min(len(ok_times) - 1, int(0.9 * len(ok_times)))] if ok_times else float("nan"),
        "timeouts": sum(r is MissionResult.TIMEOUT for r, *_ in trials),
        "other_failures": sum(r not in (MissionResult.ACCEPTED, MissionResult.TIMEOUT) for r, *_ in trials),
        "partial": sum(not whole for *_, whole in trials),
    }


def run(options: BenchOptions) -> list[dict[str, Any]]:
    n_loopback = 10 if options.quick else 50
    n_loss = options.seeds or (10 if options.quick else 30)
    config = TransferConfig()  # the protocol defaults: what a real link gets
    progress = Progress("mission", n_loopback + n_loss * (len(LOSSES) - 1))
    rows: list[dict[str, Any]] = []
    with SitlVehicle(VehicleOptions(speedup=1.0, transfer=config)) as vehicle:
        host, port = vehicle.link.local_address
        with MavLink(vehicle.url) as link:
            link.wait_heartbeat(5.0)
            trials = _trials(MissionLink(link, 1, 1, config), vehicle, n_loopback, 0, progress, "loopback")
            rows.append(_row("loopback", 0.0, trials))
        for i, loss in enumerate(LOSSES[1:], start=1):
            # a fresh proxy and client per loss level, seeded by the level: reproducible losses
            with LossyProxy((host, port), LossConfig(drop=loss), seed=1000 + i) as proxy, MavLink(proxy.url) as link:
                link.wait_heartbeat(10.0)
                trials = _trials(MissionLink(link, 1, 1, config), vehicle, n_loss, 1000 * i, progress, f"loss {loss:.0%}")
                rows.append(_row(f"loss {loss:.0%} each way", loss, trials))
    title = f"## mission: {ITEMS}-item upload to the SITL vehicle, default timeouts ({config.timeout_s} s, {config.item_timeout_s} s/item, {config.retries} retries)\n\n"
    table = markdown_table(rows, COLUMNS)
    print(title + table)
    write_results(options.out, rows, title + table)
    return rows
