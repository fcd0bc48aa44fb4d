"""``lavlink demo --vehicles N``: one bridge flying a fleet through a common centre, with threats.

N SITL vehicles (the ardupilot profile, simulated time sped up) start evenly on a 3 km circle, each
bound for the point opposite its home: their straight routes all meet in the centre at the same
moment. One bridge serves them all (a link each), with a signed listen link and a scripted feed:
threats on the routes from the start, and one that pops up on the first vehicle's route in flight.
The bridge plans in priority order, each vehicle giving way to those before it, and re-checks the
predicted separation every second. ``OUT`` receives the bridge's tlog, ``fleet.png`` (the flown
tracks, the threats, the closest two vehicles came, annotated) and ``fleet-summary.json``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from lavlink_sim.feed import ThreatFeed  # noqa: E402
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from lavlink.bridge.bridge import Bridge  # noqa: E402
from lavlink.bridge.config import BridgeConfig, VehicleConfig  # noqa: E402
from lavlink.foundations.geo import LocalFrame  # noqa: E402
from lavlink.foundations.polling import wait_until  # noqa: E402
from lavlink.foundations.progress import StatusLine  # noqa: E402
from lavlink.mavlink.signing import SigningConfig, generate_key, load_key  # noqa: E402
from lavlink.replay.flown import Closest, Track, closest_flown, distance_to, flown_tracks  # noqa: E402

CENTRE = LocalFrame(47.397742, 8.545594, 488.0)
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


@dataclass(frozen=True)
class FleetDemoOptions:
    vehicles: int = 3
    radius_m: float = 1500.0
    speed_mps: float = 25.0
    speedup: float = 8.0
    separation_m: float = 300.0
    popup_at_s: float = 20.0          # simulated seconds after every vehicle took its first plan
    wall_timeout_s: float = 120.0
    seed: int = 0


def layout(n: int, radius_m: float) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """(homes, targets), east/north metres of CENTRE: evenly on the circle, each bound opposite."""
    angles = [90.0 + 360.0 * i / n for i in range(n)]
    homes = [(radius_m * math.cos(math.radians(a)), radius_m * math.sin(math.radians(a))) for a in angles]
    return homes, [(-e, -n_) for e, n_ in homes]


def _geo(e: float, n: float) -> tuple[float, float]:
    lat, lon = CENTRE.to_geodetic(e, n)
    return float(lat), float(lon)


def _clock(speedup: float) -> Any:
    """The bridge's clock runs as fast as the vehicles' simulated time, so that its predictions of
    who is where when match what the vehicles fly."""
    t0 = time.monotonic()
    return lambda: t0 + (time.monotonic() - t0) * speedup


def run_fleet_demo(out: Path, options: FleetDemoOptions | None = None) -> int:
    o = options or FleetDemoOptions()
    out.mkdir(parents=True, exist_ok=True)
    homes, targets = layout(o.vehicles, o.radius_m)
    key_path = out / "bridge.key"
    generate_key(key_path, force=True)
    base = BridgeConfig()
    config = replace(base, planner=replace(base.planner, seed=o.seed),
                     security=replace(base.security, key_file=str(key_path), state_dir=str(out / "fleet-state")),
                     fleet=replace(base.fleet, separation_m=o.separation_m),
                     vehicle=tuple(VehicleConfig(system=i + 1, link=i + 1, target=_geo(*targets[i]))
                                   for i in range(o.vehicles)))
    tlog = out / "fleet.tlog"
    tlog.unlink(missing_ok=True)
    (out / "fleet-state" / "world.json").unlink(missing_ok=True)
    threats = [(1, 350.0, -700.0, 250.0), (2, -900.0, 350.0, 200.0)]
    vehicles = [SitlVehicle(VehicleOptions(home=(*_geo(*h), CENTRE.alt_m), sysid=i + 1, speed_mps=o.speed_mps,
                                           speedup=o.speedup)).start() for i, h in enumerate(homes)]
    bridge = Bridge(config, [v.url for v in vehicles], "udpin:127.0.0.1:0", tlog=tlog, clock=_clock(o.speedup)).start()
    host, port = bridge.listen_link.local_address
    feed = ThreatFeed(f"udpout:{host}:{port}",
                      signing=SigningConfig(load_key(key_path), state_file=out / "fleet-feed.signing")).start()
    started = time.monotonic()
    events: list[tuple[float, str]] = []
    try:
        for tid, e, n, r in threats:
            feed.threat(tid, *_geo(e, n), r)
        systems = list(range(1, o.vehicles + 1))
        if not wait_until(lambda: all((rt := bridge.vehicle(s)) is not None and rt.last_good is not None
                                      for s in systems), 30.0):
            print("demo: not every vehicle took a plan within 30 s")
            return 1
        t0 = min(v.sim_time_s for v in vehicles)
        events.append((t0, "every vehicle took its first plan"))
        popped = False
        status = StatusLine(every_s=5.0)
        while time.monotonic() - started < o.wall_timeout_s:
            t = min(v.sim_time_s for v in vehicles)
            if not popped and t - t0 >= o.popup_at_s:
                popped = True
                feed.threat(3, *_geo(-350.0, 350.0), 200.0)
                threats.append((3, -350.0, 350.0, 200.0))
                events.append((t, "threat 3 pops up"))
            snap = bridge.snapshot()
            status.show(f"[fleet demo] sim {t:5.0f} s  {o.vehicles} vehicles  replans {snap.cycles:3d}  "
                        f"accepted {snap.uploads_accepted:3d}")
            if popped and all(_at_target(v, targets[i]) for i, v in enumerate(vehicles)):
                events.append((t, "every vehicle loiters at its target"))
                break
            time.sleep(0.2)  # the demo's own pace: watching, not synchronisation
        status.close()
        snap = bridge.snapshot()
    finally:
        feed.stop()
        bridge.stop()
        for v in vehicles:
            v.stop()
    tracks = flown_tracks(tlog, CENTRE)
    closest = closest_flown(tracks)
    summary = _summary(snap, tracks, closest, threats, targets, events, o, time.monotonic() - started)
    (out / "fleet-summary.json").write_text(json.dumps(summary, indent=1))
    _figure(tracks, closest, threats, homes, targets, o, out / "fleet.png")
    print(json.dumps({k: summary[k] for k in ("vehicles", "arrived", "replans", "uploads_accepted",
                                               "closest_flown_m", "closest_pair", "min_threat_clearance_m")}, indent=1))
    print(f"demo-out: {tlog}, {out / 'fleet.png'}, {out / 'fleet-summary.json'}")
    ok = summary["arrived"] and summary["min_threat_clearance_m"] >= 0 and closest is not None \
        and closest.distance_m >= 0.9 * o.separation_m
    return 0 if ok else 1


def _at_target(vehicle: SitlVehicle, target: tuple[float, float]) -> bool:
    lat, lon, _ = vehicle.position()
    e, n = CENTRE.to_enu(lat, lon)
    return math.hypot(float(e) - target[0], float(n) - target[1]) < 400.0


def _summary(snap: Any, tracks: dict[int, Track], closest: Closest | None, threats: list[tuple[int, float, float, float]],
             targets: list[tuple[float, float]], events: list[tuple[float, str]], o: FleetDemoOptions,
             wall_s: float) -> dict[str, Any]:
    clearance = min((float(np.min(np.hypot(*(tr.en_m - np.array([e, n])).T))) - r
                     for tr in tracks.values() for _, e, n, r in threats), default=math.inf)
    arrived = {s: distance_to(tr, targets[s - 1]) < 400.0 for s, tr in tracks.items()}
    accepted = [x for x in snap.outcomes if x.on_vehicle and x.uploaded]
    return {
        "vehicles": o.vehicles, "speedup": o.speedup, "separation_m": o.separation_m, "vehicle_profile": "ardupilot",
        "wall_s": wall_s, "arrived": len(arrived) == o.vehicles and all(arrived.values()),
        "replans": snap.cycles, "uploads_accepted": snap.uploads_accepted, "errors": snap.errors,
        "closest_flown_m": closest.distance_m if closest else None,
        "closest_pair": [closest.a, closest.b] if closest else None,
        "min_threat_clearance_m": clearance,
        "cycles": [{"cycle": x.job.cycle, "vehicle": x.job.system, "reasons": list(x.job.reasons), "state": x.state,
                    "planning_ms": x.planning_ms, "upload_ms": x.upload_ms,
                    "separation": [{"vehicle": s.system, "distance_m": s.distance_m, "at_s": s.at_s,
                                    "required_m": s.required_m} for s in x.separation]} for x in accepted],
        "events": [{"sim_s": t, "event": text} for t, text in events],
    }


def _figure(tracks: dict[int, Track], closest: Closest | None, threats: list[tuple[int, float, float, float]],
            homes: list[tuple[float, float]], targets: list[tuple[float, float]], o: FleetDemoOptions, out: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 8))
    for tid, e, n, r in threats:
        ax.add_patch(Circle((e, n), r, facecolor="tab:red", alpha=0.25, edgecolor="darkred"))
        ax.annotate(f"threat {tid}", (e, n), ha="center", va="center", fontsize=7, color="darkred")
    for s, tr in sorted(tracks.items()):
        c = COLOURS[(s - 1) % len(COLOURS)]
        ax.plot(tr.en_m[:, 0], tr.en_m[:, 1], color=c, lw=1.8, label=f"vehicle {s} (flown)")
        h, g = homes[s - 1], targets[s - 1]
        ax.plot(*h, "^", color=c, ms=8)
        ax.plot(*g, "*", color=c, ms=12)
        ax.plot([h[0], g[0]], [h[1], g[1]], ":", color=c, lw=0.8)
    if closest is not None:
        a, b = tracks[closest.a].at(np.array([closest.t_s]))[0], tracks[closest.b].at(np.array([closest.t_s]))[0]
        ax.plot([a[0], b[0]], [a[1], b[1]], "k-", lw=1.2)
        ax.plot([a[0], b[0]], [a[1], b[1]], "ko", ms=4)
        ax.annotate(f"closest: {closest.distance_m:.0f} m\n(vehicles {closest.a} and {closest.b})",
                    ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2), xytext=(12, 12), textcoords="offset points", fontsize=9,
                    bbox={"boxstyle": "round", "fc": "white", "alpha": 0.85})
    ax.plot([], [], "k^", label="home")
    ax.plot([], [], "k*", label="target")
    ax.plot([], [], "k:", label="straight route (all meet in the centre)")
    ax.set_aspect("equal")
    ax.set_xlabel("east of the centre (m)")
    ax.set_ylabel("north of the centre (m)")
    ax.set_title(f"lavlink fleet demo: {o.vehicles} vehicles, one bridge, separation {o.separation_m:.0f} m "
                 f"(ardupilot profile, {o.speedup:g}x)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
