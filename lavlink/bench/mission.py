"""``lavlink bench mission``: how long a mission upload takes, and how it fares under loss.

Against the in-process SITL vehicle on 127.0.0.1 in a realistic profile (``--autopilot``, ArduPilot by
default) at real-time pacing (speedup 1: ArduPilot handles one item per 20 ms main-loop tick), with
the protocol's default timeouts: the median upload time of a 22-item mission and of a reduced one (the
size the bridge's simplified missions have), on plain loopback, then success rate and median time
through the seeded lossy proxy at 10 %, 20 % and 30 % loss each way. Every upload changes the plan;
"success" means ACCEPTED *and* the vehicle holds that plan (by meaning). ``partial`` counts uploads
after which the vehicle's storage was a partial write (ArduPilot writes in place: a failed upload
leaves one; the bridge holds the vehicle when that happens, see ``bench bridge``).

``--vehicle URL`` measures an external vehicle instead, e.g. a real ArduPlane SITL
(``tcp:127.0.0.1:5762``): the loopback rows only (the lossy proxy is UDP), each upload checked by a
download afterwards (not timed), so that our SITL profile's figures stand beside the real ones.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from lavlink.bench import BenchOptions
from lavlink.bench.report import markdown_table, write_results
from lavlink.mavlink.items import MissionItem, same_mission
from lavlink.mavlink.link import MavLink, MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import TransferConfig
from lavlink.progress import Progress
from lavlink_sim.lossy import LossConfig, LossyProxy
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

FULL, REDUCED = 22, 7
LOSSES = (0.0, 0.10, 0.20, 0.30)
COLUMNS = ["autopilot", "condition", "items", "trials", "success_rate", "median_s", "p90_s", "timeouts",
           "other_failures", "partial"]


def mission(trial: int, home: tuple[float, float, float], items: int, home_seq0: bool) -> list[MissionItem]:
    """Home at seq 0 (ArduPilot), waypoints, a loiter at the end: different for each trial."""
    lat, lon, _ = home
    out = [MissionItem.waypoint(0, lat, lon, 0.0)] if home_seq0 else []
    while len(out) < items - 1:
        i = len(out)
        out.append(MissionItem.waypoint(i, lat + 0.001 * (i + 1), lon + 0.0005 * ((i + trial) % 5), 100.0 + trial % 7))
    out.append(MissionItem.loiter(len(out), lat + 0.02, lon, 100.0, 120.0))
    return out


def _trials(gcs: MissionLink, vehicle: SitlVehicle, n: int, first: int, items: int, progress: Progress,
            note: str) -> list[tuple[MissionResult, float, bool, bool]]:
    out = []
    seq0 = vehicle.options.home_seq0
    for k in range(first, first + n):
        plan = mission(k, vehicle.options.home, items, seq0)
        t0 = time.perf_counter()
        result = gcs.upload(plan).result
        seconds = time.perf_counter() - t0
        held = vehicle.mission()
        in_force = same_mission(held, plan, home_at_seq0=seq0)
        out.append((result, seconds, result is MissionResult.ACCEPTED and in_force, vehicle.mission_complete()))
        progress.step(note)
    return out


def _row(autopilot: str, condition: str, loss: float, items: int,
         trials: list[tuple[MissionResult, float, bool, bool]]) -> dict[str, Any]:
    ok_times = sorted(s for _, s, ok, _ in trials if ok)
    return {
        "experiment": "mission", "autopilot": autopilot, "condition": condition, "loss": loss, "items": items,
        "trials": len(trials),
        "success_rate": sum(ok for *_, ok, _ in trials) / len(trials),
        "median_s": statistics.median(ok_times) if ok_times else float("nan"),
        "p90_s": ok_times[min(len(ok_times) - 1, int(0.9 * len(ok_times)))] if ok_times else float("nan"),
        "timeouts": sum(r is MissionResult.TIMEOUT for r, *_ in trials),
        "other_failures": sum(r not in (MissionResult.ACCEPTED, MissionResult.TIMEOUT) for r, *_ in trials),
        "partial": sum(not complete for *_, complete in trials),
    }


def _external_trials(gcs: MissionLink, home: tuple[float, float, float], home_seq0: bool, n: int, items: int,
                     progress: Progress) -> list[tuple[MissionResult, float, bool, bool]]:
    out = []
    for k in range(n):
        plan = mission(k, home, items, home_seq0)
        t0 = time.perf_counter()
        result = gcs.upload(plan).result
        seconds = time.perf_counter() - t0
        down = gcs.download()
        held = down.items if down.result is MissionResult.ACCEPTED else ()
        in_force = same_mission(held, plan, home_at_seq0=home_seq0)
        out.append((result, seconds, result is MissionResult.ACCEPTED and in_force, in_force))
        progress.step("external vehicle")
    return out


def run_external(options: BenchOptions) -> list[dict[str, Any]]:
    """The loopback rows against the vehicle at ``options.vehicle``."""
    from lavlink.mavlink.autopilot import detect

    assert options.vehicle is not None
    n = options.seeds or (10 if options.quick else 50)
    config = TransferConfig()
    progress = Progress("mission", 2 * n)
    with MavLink(options.vehicle) as link, link.subscribe() as sub:
        peer = link.wait_heartbeat(30.0)
        if peer is None:
            raise RuntimeError(f"no autopilot HEARTBEAT from {options.vehicle} within 30 s")
        flavour = detect(int(link.heartbeat_of(*peer).autopilot))
        fix = sub.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.lat != 0, 30.0)
        if fix is None or flavour is None:
            raise RuntimeError(f"{options.vehicle}: no position, or an autopilot lavlink does not know")
        home = (fix.lat / 1e7, fix.lon / 1e7, fix.alt / 1000.0)
        gcs = MissionLink(link, peer[0], peer[1], config)
        label = f"{flavour.name} at {options.vehicle}"
        rows = [_row(label, "loopback", 0.0, size, _external_trials(gcs, home, flavour.home_at_seq0, n, size, progress))
                for size in (FULL, REDUCED)]
    return _report(options, rows, f"uploads to the external vehicle {options.vehicle} ({flavour.name})", config)


def run(options: BenchOptions) -> list[dict[str, Any]]:
    if options.vehicle is not None:
        return run_external(options)
    n_loopback = 10 if options.quick else 50
    n_loss = options.seeds or (10 if options.quick else 30)
    config = TransferConfig()  # the protocol defaults: what a real link gets
    progress = Progress("mission", 2 * n_loopback + 2 * n_loss * (len(LOSSES) - 1))
    rows: list[dict[str, Any]] = []
    ap = options.autopilot
    with SitlVehicle(VehicleOptions(speedup=1.0, transfer=config, autopilot=ap)) as vehicle:
        host, port = vehicle.link.local_address
        with MavLink(vehicle.url) as link:
            link.wait_heartbeat(5.0)
            for size in (FULL, REDUCED):
                trials = _trials(MissionLink(link, 1, 1, config), vehicle, n_loopback, 0, size, progress, "loopback")
                rows.append(_row(ap, "loopback", 0.0, size, trials))
        for i, loss in enumerate(LOSSES[1:], start=1):
            for size in (FULL, REDUCED):
                # a fresh proxy and client per loss level, seeded by the level: reproducible losses
                with LossyProxy((host, port), LossConfig(drop=loss), seed=1000 + i) as proxy, MavLink(proxy.url) as link:
                    link.wait_heartbeat(10.0)
                    trials = _trials(MissionLink(link, 1, 1, config), vehicle, n_loss, 1000 * i, size, progress,
                                     f"loss {loss:.0%}")
                    rows.append(_row(ap, f"loss {loss:.0%} each way", loss, size, trials))
    return _report(options, rows, f"uploads to the SITL vehicle, {ap} profile at real-time pacing", config)


def _report(options: BenchOptions, rows: list[dict[str, Any]], what: str, config: TransferConfig
            ) -> list[dict[str, Any]]:
    title = (f"## mission: {what}, default timeouts ({config.timeout_s} s, {config.item_timeout_s} s/item, "
             f"{config.retries} retries)\n\n")
    table = markdown_table(rows, COLUMNS)
    print(title + table)
    write_results(options.out, rows, title + table)
    return rows
