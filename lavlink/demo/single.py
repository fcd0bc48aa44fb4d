"""``lavlink demo`` (and ``make demo``): the main job, end to end on this machine.

It first plans the paper's scenario offline (the result table and ``plan.png``), then starts the
SITL vehicle (simulated time sped up), the bridge, and a scripted threat feed. The feed
places the paper's scenario around the vehicle's home (map units as kilometres), then pops up a
threat on the current route and moves another one; the bridge replans and the vehicle flies round
them to the target loiter. ``OUT`` receives the bridge's tlog, a figure of the flown track over the
threat circles, and a JSON summary. It ends by itself.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from lavlink_sim.feed import ThreatFeed  # noqa: E402
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from lavlink.bridge.bridge import Bridge, PlanState  # noqa: E402
from lavlink.bridge.config import BridgeConfig, TargetConfig  # noqa: E402
from lavlink.bridge.problem import start_en_m  # noqa: E402
from lavlink.bridge.triggers import point_ahead  # noqa: E402
from lavlink.foundations.geo import LocalFrame  # noqa: E402
from lavlink.plan import plan  # noqa: E402
from lavlink.plan.figures import plot_plan  # noqa: E402
from lavlink.foundations.polling import wait_until
from lavlink.foundations.progress import StatusLine  # noqa: E402
from lavlink.plan.report import plan_table  # noqa: E402
from lavlink.plan.scenario import load_scenario  # noqa: E402
from lavlink.mavlink.signing import SigningConfig, generate_key, load_key  # noqa: E402

log = logging.getLogger(__name__)

PAPER_SCENARIO = Path(__file__).resolve().parents[2] / "configs" / "paper-table1.toml"


@dataclass(frozen=True)
class DemoOptions:
    speedup: float = 60.0
    speed_mps: float = 30.0
    wall_timeout_s: float = 150.0
    popup_at_s: float = 900.0          # simulated seconds after the first plan
    move_at_s: float = 1800.0
    seed: int = 0


@dataclass
class _Timeline:
    """What happened, in simulated seconds: threat states as the feed set them, and the track."""

    threats: dict[int, list[tuple[float, float, float, float]]] = field(default_factory=dict)  # id -> (t, e, n, r)
    track: list[tuple[float, float, float]] = field(default_factory=list)                      # (t, e, n)
    events: list[tuple[float, str]] = field(default_factory=list)


def plan_table_demo(out: Path) -> None:
    """The planner on the paper's scenario: the result table and the figure of its paths."""
    scenario = load_scenario(PAPER_SCENARIO)
    results = [plan(scenario, n=n, method=m, seed=scenario.planner.seed)
               for n in (10, 15, 20) for m in ("efwa-pk", "efwa")]
    print(plan_table(scenario, results))
    best = next(r for r in results if r.n == 20 and r.method == "efwa-pk")
    naive = next(r for r in results if r.n == 20 and r.method == "efwa")
    print(f"plot: {plot_plan(scenario, [best, naive], out / 'plan.png')}\n")


def run_demo(out: Path, options: DemoOptions | None = None) -> int:
    opts = options or DemoOptions()
    out.mkdir(parents=True, exist_ok=True)
    plan_table_demo(out)
    scenario = load_scenario(PAPER_SCENARIO)
    assert scenario.origin is not None
    o = scenario.origin
    home = LocalFrame(o.lat_deg, o.lon_deg, o.alt_m)
    km = scenario.units_m
    # the listen link signs, as it does in the field: a key for this run, shared with the feed
    key_path = out / "bridge.key"
    generate_key(key_path, force=True)
    base = BridgeConfig()
    config = replace(base, planner=replace(base.planner, seed=opts.seed),
                     security=replace(base.security, key_file=str(key_path), state_dir=str(out)))
    tlog = out / "bridge.tlog"
    tlog.unlink(missing_ok=True)
    timeline = _Timeline()

    def geo(x: float, y: float) -> tuple[float, float]:
        lat, lon = home.to_geodetic(x * km, y * km)
        return float(lat), float(lon)

    vehicle = SitlVehicle(VehicleOptions(home=(o.lat_deg, o.lon_deg, o.alt_m), speed_mps=opts.speed_mps,
                                         speedup=opts.speedup, start_alt_m=scenario.altitude_m)).start()
    target_lat, target_lon = geo(*scenario.target)
    target = TargetConfig(target_lat, target_lon, scenario.altitude_m, 1500.0)
    bridge = Bridge(config, vehicle.url, "udpin:127.0.0.1:0", tlog=tlog).start()
    host, port = bridge.listen_link.local_address
    feed = ThreatFeed(f"udpout:{host}:{port}",
                      signing=SigningConfig(load_key(key_path), state_file=out / "feed.signing")).start()
    started = time.monotonic()
    try:
        # the target comes from the ground station, as LAV_TARGET: the tlog holds it for replays
        feed.target(target.lat, target.lon, target.alt_m, target.loiter_radius_m)
        def put(threat_id: int, x: float, y: float, r: float) -> None:
            lat, lon = geo(x, y)
            feed.threat(threat_id, lat, lon, r * km)
            timeline.threats.setdefault(threat_id, []).append((vehicle.sim_time_s, x * km, y * km, r * km))

        for t in scenario.threats:
            put(t.id, *t.position, t.radius)
        if not wait_until(lambda: bridge.snapshot().uploads_accepted >= 1, 30.0):
            print("demo: the bridge accepted no plan within 30 s", file=sys.stderr)
            return 1
        t0 = vehicle.sim_time_s
        timeline.events.append((t0, "first plan accepted"))
        popped = moved = False
        status = StatusLine(every_s=10.0)
        while time.monotonic() - started < opts.wall_timeout_s:
            now_sim = vehicle.sim_time_s
            lat, lon, _ = vehicle.position()
            e, n = (float(v) for v in home.to_enu(lat, lon))
            timeline.track.append((now_sim, e, n))
            if not popped and now_sim - t0 >= opts.popup_at_s:
                popped = True
                x, y = _ahead_on_route(bridge, 25_000.0)
                put(9, x / km, y / km, 6.0)
                timeline.events.append((now_sim, "threat 9 pops up on the route"))
            if not moved and now_sim - t0 >= opts.move_at_s:
                moved = True
                put(8, 74.0, 48.0, 12.0)
                timeline.events.append((now_sim, "threat 8 moves to (74, 48) km"))
            status.show(_progress_text(now_sim, e, n, len(bridge.world.threats), bridge.snapshot()))
            if _arrived(vehicle, bridge, home, target_lat, target_lon):
                timeline.events.append((now_sim, "loitering at the target"))
                break
            time.sleep(0.1)  # the demo's own pace: sampling the track, not synchronisation
        status.close()
        summary = _summary(bridge, timeline, opts, time.monotonic() - started, vehicle.profile.name)
    finally:
        feed.stop()
        bridge.stop()
        vehicle.stop()
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    routes = [np.vstack([start_en_m(o.problem), o.mission.route_en_m]) for o in bridge.snapshot().outcomes
              if o.on_vehicle and o.problem is not None and o.mission is not None]
    fig = track_figure(timeline, routes, scenario.target, km)
    fig.savefig(out / "track.png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    print(json.dumps({k: summary[k] for k in ("vehicle_profile", "arrived", "replans", "uploads_accepted", "planning_ms",
                                               "upload_ms", "items", "mission_checks", "mission_restores",
                                               "min_clearance_m")}, indent=1))
    print(f"demo-out: {tlog}, {out / 'track.png'}, {out / 'summary.json'}")
    return 0 if summary["arrived"] and summary["min_clearance_m"] >= 0 else 1


def _ahead_on_route(bridge: Bridge, distance_m: float) -> tuple[float, float]:
    """The point ``distance_m`` further along the plan in force than the vehicle is now."""
    good = bridge.last_good
    world = bridge.world
    assert good is not None and good.mission is not None
    assert world.home is not None and world.vehicle is not None
    here = world.home.point_en(world.vehicle.lat_deg, world.vehicle.lon_deg)
    p = point_ahead(np.vstack([here, good.mission.route_en_m]), here, distance_m)
    return float(p[0]), float(p[1])


def _arrived(vehicle: SitlVehicle, bridge: Bridge, home: LocalFrame, lat: float, lon: float) -> bool:
    good = bridge.last_good
    if good is None or good.mission is None:
        return False
    if vehicle.current_seq() != good.mission.items[-1].seq:
        return False
    vlat, vlon, _ = vehicle.position()
    e, n = home.to_enu(vlat, vlon)
    te, tn = home.to_enu(lat, lon)
    return math.hypot(float(e - te), float(n - tn)) < 3000.0


def _progress_text(t: float, e: float, n: float, threats: int, snap: Any) -> str:
    return (f"[demo] sim {t:6.0f} s  vehicle ({e / 1000:6.1f}, {n / 1000:6.1f}) km  threats {threats:2d}  "
            f"replans {snap.cycles:3d}  accepted {snap.uploads_accepted:3d}  {PlanState.NAMES[snap.state]}")


def _clearance(timeline: _Timeline) -> dict[str, float]:
    """Per threat, the smallest distance from the flown track to its edge while it was in force."""
    out = {}
    track = np.array(timeline.track)
    for tid, states in timeline.threats.items():
        best = math.inf
        for i, (t_from, e, n, r) in enumerate(states):
            t_to = states[i + 1][0] if i + 1 < len(states) else math.inf
            pts = track[(track[:, 0] >= t_from) & (track[:, 0] < t_to)]
            if len(pts):
                best = min(best, float(np.min(np.hypot(pts[:, 1] - e, pts[:, 2] - n)) - r))
        out[str(tid)] = best
    return out


def _summary(bridge: Bridge, timeline: _Timeline, opts: DemoOptions, wall_s: float,
             bridge_profile: str) -> dict[str, Any]:
    snap = bridge.snapshot()
    accepted = [o for o in snap.outcomes if o.on_vehicle and o.uploaded]
    planning = [o.planning_ms for o in snap.outcomes if math.isfinite(o.planning_ms)]
    upload = [o.upload_ms for o in accepted]
    clearance = _clearance(timeline)

    def stats(values: list[float]) -> dict[str, float]:
        return {"median": float(np.median(values)), "max": float(np.max(values))} if values else {}

    return {
        "arrived": any(text == "loitering at the target" for _, text in timeline.events),
        "wall_s": wall_s, "sim_s": timeline.track[-1][0] if timeline.track else 0.0,
        "speedup": opts.speedup, "vehicle_profile": bridge_profile,
        "replans": snap.cycles, "uploads_accepted": snap.uploads_accepted,
        "mission_checks": snap.mission_checks, "mission_restores": snap.mission_restores, "holds": snap.holds,
        "items": {"uploaded": [len(o.mission.items) for o in accepted],
                  "before_simplification": [o.mission.coded_points + o.mission.first_seq for o in accepted]},
        "infeasible": snap.infeasible, "errors": snap.errors, "superseded": snap.superseded,
        "planning_ms": stats(planning), "upload_ms": stats(upload),
        "cycles": [{"cycle": o.job.cycle, "reasons": list(o.job.reasons), "state": PlanState.name(o.state), "cost": o.result.cost if o.result else None,
                    "planning_ms": o.planning_ms, "upload_ms": o.upload_ms} for o in snap.outcomes],
        "events": [{"sim_s": t, "event": text} for t, text in timeline.events],
        "clearance_m": clearance,
        "min_clearance_m": min(clearance.values()) if clearance else math.inf,
        "rejected": snap.rejected,
    }


def track_figure(timeline: _Timeline, routes: list[np.ndarray], target: tuple[float, float], km: float) -> Any:
    """The flown track over the threats, with every mission the vehicle ACCEPTED (``routes``: the
    vehicle's position at upload, then the mission's waypoints, in metres east/north of home); every
    mark is in the legend. A threat that moved is drawn where it was (dashed) and where it went."""
    fig, ax = plt.subplots(figsize=(8, 8))
    labels = {"now": "threat", "before": "threat before it moved (dashed)"}
    for tid, states in timeline.threats.items():
        for i, (_, e, n, r) in enumerate(states):
            last = i == len(states) - 1
            ax.add_patch(Circle((e / km, n / km), r / km, facecolor="tab:red" if last else "none",
                                alpha=0.25 if last else 0.6, edgecolor="darkred", ls="-" if last else "--",
                                label=labels.pop("now" if last else "before", None)))
            if last:
                ax.annotate(str(tid), (e / km, n / km), ha="center", va="center", fontsize=8, color="darkred")
    for i, route in enumerate(routes):
        wp = route / km
        ax.plot(wp[:, 0], wp[:, 1], color="tab:blue", alpha=0.7, lw=1.3, marker=".", ms=4,
                label="uploaded mission (one per replan)" if i == 0 else None)
    track = np.array(timeline.track)
    if len(track):
        ax.plot(track[:, 1] / km, track[:, 2] / km, color="k", lw=2, label="flown track")
    marked = False
    for t, text in timeline.events:
        i = int(np.searchsorted(track[:, 0], t)) if len(track) else 0
        if len(track) and i < len(track):
            ax.plot(track[i, 1] / km, track[i, 2] / km, "o", color="tab:orange", ms=6, ls="none",
                    label=None if marked else "event (threat added, moved, ...)")
            marked = True
            ax.annotate(text, (track[i, 1] / km, track[i, 2] / km), fontsize=7, xytext=(5, -10),
                        textcoords="offset points")
    ax.plot(0, 0, "k^", ms=8, ls="none", label="home")
    ax.plot(*target, "k*", ms=12, ls="none", label="target")
    ax.set_aspect("equal")
    ax.set_xlabel("east of home (km)")
    ax.set_ylabel("north of home (km)")
    ax.set_title("lavlink demo: the flown track, the uploaded missions and the threats")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    return fig
