"""``lavlink bench mission``: how long a mission upload takes, and how it fares under loss.

Against the in-process SITL vehicle on 127.0.0.1 in a realistic profile (``--autopilot``, ArduPilot by
default) at real-time pacing (speedup 1: ArduPilot handles one item per 20 ms main-loop tick), with
the protocol's default timeouts: the median upload time of a 22-item mission and of a reduced one (the
size the bridge's simplified missions have), on plain loopback, then success rate and median time
through the seeded lossy proxy at 10 %, 20 % and 30 % loss each way. Every upload changes the plan;
"success" means ACCEPTED *and* the vehicle holds that plan (by meaning, read in the simulator). Each
upload is followed by a download, not timed, as on an external vehicle (below): the same traffic. ``partial`` counts uploads
after which the vehicle's storage was a partial write (ArduPilot writes in place: a failed upload
leaves one; the bridge holds the vehicle when that happens, see ``bench bridge``).

``--vehicle URL`` measures an external vehicle instead, so that our SITL profile's figures stand
beside the real ones, each upload checked by a download afterwards (not timed; ``unverified`` counts
checks that never completed, and those trials are failures). Over TCP (a real ArduPlane SITL's
``tcp:127.0.0.1:5762``) the loopback rows only. When the vehicle sends to a UDP port instead
(ArduPlane started with ``--serial1 udpclient:127.0.0.1:14570``, measured with ``--vehicle
udpin:127.0.0.1:14570``) the loss rows too: the lossy proxy takes that port, with the seeds the SITL
rows use.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from typing import Any

from lavlink.bench import BenchOptions
from lavlink.bench.report import markdown_table, write_results
from lavlink.mavlink.autopilot import Autopilot, detect
from lavlink.mavlink.items import MissionItem, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import TransferConfig
from lavlink.mavlink.transport import parse_url
from lavlink.foundations.polling import wait_until
from lavlink.foundations.progress import Progress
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
        gcs.wait_settled()                # the pause after the last check is not the upload's time
        t0 = time.perf_counter()
        result = gcs.upload(plan).result
        seconds = time.perf_counter() - t0
        held = vehicle.mission()
        # the download the external rows check with (not timed): the same traffic on the link, which
        # matters where a download left open changes the answer to the next count (PX4: ERROR, busy)
        _held(gcs)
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


#: a check download may be lost on a lossy link, or DENIED while an abandoned upload is still open
#: on the vehicle (ArduPilot gives up on it after 8 s): retry it for this long (not timed)
CHECK_S = 30.0
EXTERNAL_COLUMNS = [*COLUMNS, "unverified"]
Held = list[tuple[MissionItem, ...]]     # what _held found: [items], or [] when no check completed


def _held(gcs: MissionLink) -> Held:
    """The vehicle's mission by download: ``[items]``, or ``[]`` if no download completed in CHECK_S."""
    def attempt() -> Held:
        down = gcs.download()
        return [tuple(down.items)] if down.result is MissionResult.ACCEPTED else []
    return wait_until(attempt, CHECK_S, 0.5)


def _external_trials(gcs: MissionLink, home: tuple[float, float, float], home_seq0: bool, n: int, first: int,
                     items: int, progress: Progress, note: str, before: Held
                     ) -> tuple[list[tuple[MissionResult, float, bool, bool]], int, Held]:
    """Timed uploads, each checked by a download afterwards, starting from the vehicle holding
    ``before``; returns the trials, how many checks never completed, and what the vehicle holds.

    ``partial``: the vehicle holds neither the new plan nor the one it held before (an in-place write
    cut short); a trial whose check did not complete counts as a failure, never as partial."""
    out, unverified = [], 0
    for k in range(first, first + n):
        plan = mission(k, home, items, home_seq0)
        gcs.wait_settled()                # the pause after the last check is not the upload's time
        t0 = time.perf_counter()
        result = gcs.upload(plan).result
        seconds = time.perf_counter() - t0
        after = _held(gcs)
        unverified += not after
        in_force = bool(after) and same_mission(after[0], plan, home_at_seq0=home_seq0)
        intact = not after or in_force or (bool(before) and same_mission(after[0], before[0], home_at_seq0=home_seq0))
        out.append((result, seconds, result is MissionResult.ACCEPTED and in_force, intact))
        before = after
        progress.step(note)
    return out, unverified, before


def _meet(link: MavLink, url: str) -> tuple[int, int, Autopilot]:
    """The autopilot on ``link``: (sysid, compid, flavour)."""
    peer = link.wait_heartbeat(30.0)
    if peer is None:
        raise RuntimeError(f"no autopilot HEARTBEAT from {url} within 30 s")
    flavour = detect(int(link.heartbeat_of(*peer).autopilot))
    if flavour is None:
        raise RuntimeError(f"{url}: an autopilot lavlink does not know")
    return peer[0], peer[1], flavour


def run_external(options: BenchOptions, losses: Sequence[float] = LOSSES[1:]) -> list[dict[str, Any]]:
    """The rows against the vehicle at ``options.vehicle``: loopback, and when the vehicle sends to a
    UDP port (``udpin:HOST:PORT``, e.g. ArduPilot's ``--serial1 udpclient:127.0.0.1:14570``) a row per
    loss level too, with the seeded lossy proxy taking that port."""
    assert options.vehicle is not None
    url = options.vehicle
    address = parse_url(url)
    back = (address.host, address.port) if address.scheme == "udpin" and address.port else None
    n = options.seeds or (10 if options.quick else 50)
    n_loss = options.seeds or (10 if options.quick else 30)
    config = TransferConfig()
    progress = Progress("mission", 2 * n + (2 * n_loss * len(losses) if back else 0))
    rows: list[dict[str, Any]] = []
    with MavLink(url) as link, link.subscribe() as sub:
        sysid, compid, flavour = _meet(link, url)
        fix = sub.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.lat != 0, 30.0)
        if fix is None:
            raise RuntimeError(f"{url}: no position within 30 s")
        home = (fix.lat / 1e7, fix.lon / 1e7, fix.alt / 1000.0)
        label = f"{flavour.name} at {url}"
        gcs = MissionLink(link, sysid, compid, config)
        held = _held(gcs)
        for size in (FULL, REDUCED):
            trials, unverified, held = _external_trials(gcs, home, flavour.home_at_seq0, n, 0, size, progress,
                                                        "loopback", held)
            rows.append(_row(label, "loopback", 0.0, size, trials) | {"unverified": unverified})
    if back is not None:
        for loss in losses:
            i = round(loss * 10)        # the SITL rows' seeds: 10 % -> 1, 20 % -> 2, 30 % -> 3
            for size in (FULL, REDUCED):
                # the same seeds as the SITL rows: the n-th datagram each way meets the same fate
                with LossyProxy(None, LossConfig(drop=loss), seed=1000 + i, back=back) as proxy, \
                        MavLink(proxy.url) as link:
                    _meet(link, url)
                    trials, unverified, held = _external_trials(MissionLink(link, sysid, compid, config), home,
                                                                flavour.home_at_seq0, n_loss, 1000 * i, size,
                                                                progress, f"loss {loss:.0%}", held)
                    rows.append(_row(label, f"loss {loss:.0%} each way", loss, size, trials) | {"unverified": unverified})
    return _report(options, rows, f"uploads to the external vehicle {url} ({flavour.name})", config, EXTERNAL_COLUMNS)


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


def _report(options: BenchOptions, rows: list[dict[str, Any]], what: str, config: TransferConfig,
            columns: list[str] = COLUMNS) -> list[dict[str, Any]]:
    title = (f"## mission: {what}, default timeouts ({config.timeout_s} s, {config.item_timeout_s} s/item, "
             f"{config.retries} retries)\n\n")
    table = markdown_table(rows, columns)
    print(title + table)
    write_results(options.out, rows, title + table)
    return rows
