"""Recording a fleet of flight logs for replays: ``python -m lavlink.replay.record OUT --logs 20``.

Each log is one short seeded flight through the real parts, as ``lavlink demo`` runs them: the SITL
vehicle (:class:`lavlink_sim.vehicle.SitlVehicle`, simulated time sped up), the bridge
(:class:`lavlink.bridge.bridge.Bridge`, writing the tlog) and a scripted threat feed on the bridge's
signed listen link. Per seed, a home, a target 25-40 km away on a random bearing, two to four
threats near the straight route, then a pop-up threat ahead on the route in force, a moved threat
and a removed one; every change is followed by a bounded wait for the bridge's next plan. The
bridge runs the default planner settings, so ``lavlink replay OUT`` with the default config is the
same-seed replay.

``OUT/manifest.json`` lists every log with its seed, scenario, the live cycles and the vehicle
profile it was flown with (the SITL model and its options): the logs themselves are not committed
(they are re-made in a minute or two), the manifest says what they were. The flights depend on
wall-clock scheduling (when the feed's messages reach the bridge relative to its replans), so two
recordings of one seed are alike but not byte-identical; each log's same-seed replay is exact.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from lavlink.foundations.polling import wait_until

log = logging.getLogger(__name__)

BASE_HOME = (47.397742, 8.545594, 488.0)
FEED_SYSTEM = 250        # sim.feed.ThreatFeed's system id: the bridge keys its threats "lav:250:<id>"
POPUP_ID = 9


@dataclass(frozen=True)
class RecordOptions:
    """How the fleet is flown."""

    count: int = 20
    seed: int = 0                    # log i is flown with seed ``seed + i``
    speedup: float = 40.0            # simulated seconds per wall second
    speed_mps: float = 30.0
    autopilot: str = "ardupilot"     # the SITL profile (and the bridge's mission convention)
    wait_s: float = 15.0             # bound on every wait for the bridge's next plan
    fly_s: float = 40.0              # simulated seconds flown between two changes of the threats
    quiet_s: float = 1.5             # a change seen by the bridge and no cycle begun after this: none needed


@dataclass(frozen=True)
class FlightScript:
    """The seeded scenario of one log, in metres east/north of its home."""

    seed: int
    home: tuple[float, float, float]
    target_en: tuple[float, float]
    threats: tuple[tuple[int, float, float, float, float, float], ...]   # (id, e, n, r, v_north, v_east)
    move_id: int
    move_by_m: tuple[float, float]
    remove_id: int
    popup_ahead_m: float
    popup_radius_m: float


@dataclass(frozen=True)
class RecordedLog:
    """One recorded log and what its flight did live."""

    path: str
    seed: int
    script: dict[str, Any]
    cycles: int
    accepted: int
    states: tuple[str, ...]
    complete: bool               # the log holds the outcome of every live cycle
    wall_s: float
    sim_s: float
    bytes: int
    waits_timed_out: tuple[str, ...] = field(default_factory=tuple)
    no_replan: tuple[str, ...] = field(default_factory=tuple)     # changes the bridge planned nothing for
    link_losses: int = 0         # times the bridge lost the vehicle's heartbeat (a starved machine, mostly)


def flight_script(seed: int) -> FlightScript:
    """The scenario flown for ``seed`` (pure: the same seed, the same script)."""
    rng = np.random.default_rng(seed)
    home = (BASE_HOME[0] + float(rng.uniform(-0.5, 0.5)), BASE_HOME[1] + float(rng.uniform(-0.5, 0.5)),
            BASE_HOME[2])
    dist = float(rng.uniform(25_000.0, 40_000.0))
    bearing = float(rng.uniform(0.0, 2 * math.pi))
    along = np.array([math.sin(bearing), math.cos(bearing)])
    across = np.array([-along[1], along[0]])
    threats = []
    for tid in range(1, int(rng.integers(2, 5)) + 1):
        p = along * dist * float(rng.uniform(0.25, 0.8)) + across * float(rng.uniform(-2500.0, 2500.0))
        moving = tid == 1 and rng.uniform() < 0.35     # some flights carry a moving threat
        vn, ve = (float(v) for v in (rng.uniform(-8.0, 8.0, size=2) if moving else (0.0, 0.0)))
        threats.append((tid, float(p[0]), float(p[1]), float(rng.uniform(1200.0, 3500.0)), vn, ve))
    move = across * float(rng.uniform(1000.0, 3000.0)) * float(rng.choice([-1.0, 1.0]))
    return FlightScript(seed=seed, home=home, target_en=(float(along[0] * dist), float(along[1] * dist)),
                        threats=tuple(threats), move_id=int(rng.integers(1, len(threats) + 1)),
                        move_by_m=(float(move[0]), float(move[1])),
                        remove_id=len(threats), popup_ahead_m=float(rng.uniform(6000.0, 10_000.0)),
                        popup_radius_m=float(rng.uniform(1000.0, 2000.0)))


def _logged_outcomes(path: Path, system: int, component: int) -> set[int]:
    """The cycles whose outcome (a LAV_PLAN_STATUS other than planning) the log holds."""
    from lavlink.bridge.core import PlanState
    from lavlink.replay.tlog_reader import TlogReader

    reader = TlogReader(path)
    status = reader.ids(["LAV_PLAN_STATUS"])
    out = set()
    for frame in reader.frames():
        if frame.msg_id in status and frame.source == (system, component):
            msg = reader.decode(frame)
            if msg is not None and msg.state != PlanState.PLANNING:
                out.add(int(msg.replan_count))
    return out


def record_one(path: Path, seed: int, options: RecordOptions, key_dir: Path) -> RecordedLog:
    """Fly the script of ``seed`` with the SITL vehicle and the bridge; the bridge writes ``path``."""
    from lavlink_sim.feed import ThreatFeed
    from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

    from lavlink.bridge.bridge import Bridge, PlanState
    from lavlink.bridge.config import BridgeConfig
    from lavlink.bridge.triggers import point_ahead
    from lavlink.foundations.geo import LocalFrame
    from lavlink.mavlink.signing import SigningConfig, generate_key, load_key

    script = flight_script(seed)
    frame = LocalFrame(*script.home)
    key = key_dir / f"seed{seed}.key"
    generate_key(key, force=True)
    base = BridgeConfig()
    config = replace(base, mission=replace(base.mission, autopilot=options.autopilot),
                     security=replace(base.security, key_file=str(key), state_dir=str(key_dir)))
    timed_out: list[str] = []
    no_replan: list[str] = []
    busy = (PlanState.PLANNING, PlanState.UPLOADING)      # a cycle under way

    def geo(e: float, n: float) -> tuple[float, float]:
        lat, lon = frame.to_geodetic(e, n)
        return float(lat), float(lon)

    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    started = time.monotonic()
    vehicle = SitlVehicle(VehicleOptions(home=script.home, speed_mps=options.speed_mps, speedup=options.speedup,
                                         autopilot=options.autopilot)).start()
    bridge = Bridge(config, vehicle.url, "udpin:127.0.0.1:0", tlog=path).start()
    host, port = bridge.listen_link.local_address
    feed = ThreatFeed(f"udpout:{host}:{port}",
                      signing=SigningConfig(load_key(key), state_file=key_dir / f"seed{seed}.feed.signing")).start()

    def after(what: str, change: Callable[[], None], seen: Callable[[], bool]) -> None:
        """Make a change, wait (bounded) for the bridge's world to hold it, then for its next cycle.

        The bridge's triggers decide whether a change needs a plan (a removed threat far from the
        route needs none): a cycle not begun within ``quiet_s`` of the change being seen is none.
        """
        before = bridge.snapshot().cycles
        change()
        if not wait_until(seen, options.wait_s):
            timed_out.append(what)
            log.warning("seed %d: the bridge did not see %s within %.0f s", seed, what, options.wait_s)
            return
        # a cycle may pass through planning between two looks (a starved machine): uploading counts too
        if not wait_until(lambda: bridge.snapshot().cycles > before or bridge.snapshot().state in busy,
                          options.quiet_s):
            no_replan.append(what)
            return
        if not wait_until(lambda: bridge.snapshot().cycles > before, options.wait_s):
            timed_out.append(what)
            log.warning("seed %d: no plan within %.0f s after %s", seed, options.wait_s, what)

    def has(tid: int, at: tuple[float, float] | None) -> Callable[[], bool]:
        """The bridge's world holds threat ``tid`` at ``at`` (lat, lon); with ``at`` None: holds it not."""
        def check() -> bool:
            threat = bridge.world.threat(f"lav:{FEED_SYSTEM}:{tid}")
            if at is None or threat is None:
                return at is None and threat is None
            return abs(threat.lat_deg - at[0]) < 1e-5 and abs(threat.lon_deg - at[1]) < 1e-5
        return check

    def fly(sim_s: float) -> None:
        """Let the vehicle fly on (bounded in wall time by the speed-up)."""
        until = vehicle.sim_time_s + sim_s
        wait_until(lambda: vehicle.sim_time_s >= until, 2.0 + 2.0 * sim_s / options.speedup)

    try:
        after("target", lambda: feed.target(*geo(*script.target_en), 120.0, 300.0),
              lambda: bridge.world.target is not None)
        for tid, e, n, r, vn, ve in script.threats:
            after(f"threat {tid}", lambda: feed.threat(tid, *geo(e, n), r, vel_north_mps=vn, vel_east_mps=ve),
                  has(tid, geo(e, n)))
        fly(options.fly_s)
        good = bridge.last_good
        world = bridge.world
        if good is not None and good.problem is not None and good.result is not None and \
                world.home is not None and world.vehicle is not None:
            here = world.home.point_en(world.vehicle.lat_deg, world.vehicle.lon_deg)
            route = np.asarray(good.result.waypoints, dtype=float) * good.problem.unit_m
            popup = point_ahead(route, here, script.popup_ahead_m)
            at = geo(float(popup[0]), float(popup[1]))
            after("pop-up", lambda: feed.threat(POPUP_ID, *at, script.popup_radius_m), has(POPUP_ID, at))
        fly(options.fly_s)
        tid, e, n, r, vn, ve = next(t for t in script.threats if t[0] == script.move_id)
        moved = geo(e + script.move_by_m[0], n + script.move_by_m[1])
        after(f"move {tid}", lambda: feed.threat(tid, *moved, r, vel_north_mps=vn, vel_east_mps=ve),
              has(tid, moved))
        fly(options.fly_s)
        after(f"remove {script.remove_id}", lambda: feed.remove(script.remove_id), has(script.remove_id, None))
        # the cycle counted may be the one before the last change's: the log ends when none is under way
        if not wait_until(lambda: bridge.snapshot().state not in busy, options.wait_s):
            timed_out.append("the last cycle")
        # the last outcome's status reaches the log just after the cycle is counted: wait for it there
        snap = bridge.snapshot()
        wanted = {o.job.cycle for o in snap.outcomes if o.state != PlanState.SUPERSEDED}
        writer = bridge.tlog       # the bridge was given a tlog path, so it has a writer

        def logged() -> bool:
            if writer is not None:
                writer.flush()
            return wanted <= _logged_outcomes(path, config.ids.system, config.ids.component)

        complete = wait_until(logged, 3.0, poll_s=0.1)
        snap = bridge.snapshot()
        sim_s = vehicle.sim_time_s
    finally:
        feed.stop()
        bridge.stop()
        vehicle.stop()
    return RecordedLog(path=path.name, seed=seed, script=asdict(script), cycles=snap.cycles,
                       accepted=snap.uploads_accepted, states=tuple(PlanState.name(o.state) for o in snap.outcomes),
                       complete=complete, wall_s=round(time.monotonic() - started, 2), sim_s=round(sim_s, 1),
                       bytes=path.stat().st_size, waits_timed_out=tuple(timed_out),
                       no_replan=tuple(no_replan), link_losses=snap.link_losses)


def damaged_copy(src: Path, dst: Path, seed: int) -> dict[str, Any]:
    """``src`` as radio noise and a crash leave a log: flipped bytes, junk between frames, the last
    frame cut. Returns what was done (for the manifest)."""
    data = bytearray(src.read_bytes())
    rng = np.random.default_rng(seed)
    flips = rng.integers(0, len(data), size=max(1, len(data) // 4000))
    for at in flips:
        data[at] ^= int(rng.integers(1, 256))
    junk_at = int(rng.integers(0, len(data)))
    junk = rng.integers(0, 256, size=int(rng.integers(50, 500)), dtype=np.uint8).tobytes()
    data[junk_at:junk_at] = junk
    cut = int(rng.integers(5, 40))
    dst.write_bytes(bytes(data[:-cut]))
    return {"path": dst.name, "from": src.name, "seed": seed, "flipped_bytes": len(flips),
            "junk_bytes": len(junk), "cut_bytes": cut}


def vehicle_profile(options: RecordOptions) -> dict[str, Any]:
    """What flew the logs: the SITL model and the options it ran with (for the manifest)."""
    from lavlink_sim.vehicle import VehicleOptions

    from lavlink.bridge.config import BridgeConfig

    v = VehicleOptions(speed_mps=options.speed_mps, speedup=options.speedup, autopilot=options.autopilot)
    return {"vehicle": "lavlink_sim.vehicle.SitlVehicle", "autopilot": v.autopilot, "speed_mps": v.speed_mps,
            "speedup": v.speedup, "position_rate_hz": v.position_rate_hz, "bank_deg": v.bank_deg,
            "bridge_planner": asdict(BridgeConfig().planner)}


def record_fleet(out: Path, options: RecordOptions | None = None,
                 progress: Callable[[str], Any] | None = None, damaged: int = 0) -> list[RecordedLog]:
    """Record ``options.count`` logs into ``out`` (``fleet-SEED.tlog``) and ``out/manifest.json``;
    with ``damaged``, that many damaged copies of the first logs too (``damaged-SEED.tlog``)."""
    opts = options or RecordOptions()
    out.mkdir(parents=True, exist_ok=True)
    logs: list[RecordedLog] = []
    with tempfile.TemporaryDirectory(prefix="lavlink-record-") as keys:   # keys of one run, never kept
        for i in range(opts.count):
            seed = opts.seed + i
            logs.append(record_one(out / f"fleet-{seed:03d}.tlog", seed, opts, Path(keys)))
            if progress is not None:
                progress(f"seed {seed}: {logs[-1].cycles} cycles")
    copies = [damaged_copy(out / logs[i].path, out / f"damaged-{logs[i].seed:03d}.tlog", logs[i].seed)
              for i in range(min(damaged, len(logs)))]
    manifest = {"recorded_with": vehicle_profile(opts), "options": asdict(opts),
                "logs": [asdict(r) for r in logs], "damaged_copies": copies}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return logs


def main(argv: Sequence[str] | None = None) -> int:
    from lavlink.foundations.progress import Progress

    p = argparse.ArgumentParser(prog="python -m lavlink.replay.record", description=__doc__.split("\n\n")[0])
    p.add_argument("out", type=Path, help="folder for the logs and manifest.json")
    p.add_argument("--logs", type=int, default=RecordOptions.count)
    p.add_argument("--seed", type=int, default=RecordOptions.seed)
    p.add_argument("--speedup", type=float, default=RecordOptions.speedup)
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default=RecordOptions.autopilot)
    p.add_argument("--damaged", type=int, default=0, help="also write damaged copies of the first N logs")
    args = p.parse_args(argv)
    if args.logs < 1 or args.seed < 0 or not args.speedup > 0 or args.damaged < 0:
        p.error("--logs must be >= 1, --seed >= 0, --speedup > 0 and --damaged >= 0")
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    bar = Progress("record", args.logs)
    logs = record_fleet(args.out, RecordOptions(count=args.logs, seed=args.seed, speedup=args.speedup,
                                                autopilot=args.autopilot), progress=bar.step,
                        damaged=args.damaged)
    incomplete = [r.path for r in logs if not r.complete or r.waits_timed_out]
    print(f"recorded {len(logs)} logs in {args.out} ({sum(r.bytes for r in logs) / 1e6:.1f} MB, "
          f"{sum(r.cycles for r in logs)} live cycles); manifest {args.out / 'manifest.json'}")
    if incomplete:
        print(f"incomplete or with a timed-out wait: {', '.join(incomplete)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
