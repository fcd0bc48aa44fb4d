"""``lavlink bench soak --minutes M``: the bridge under a sustained load, and uploads at 30 % loss.

Two parts, both over real UDP on 127.0.0.1:

1. **Lossy uploads**: the SITL vehicle (its ArduPilot profile: paced item requests, in-place
   writes) behind the lossy proxy (30 % of the datagrams dropped each way, seeded), and (a) single
   mission uploads straight through it with the default transfer timeouts and retries (each
   compared with the mission in the simulator's memory), and (b) the in-process bridge replanning
   for a moving threat, with its own upload retries; at the end the vehicle's mission (read from
   the simulator, then downloaded once over the lossy link) must equal the bridge's last accepted
   plan.
2. **Soak**: the bridge as a separate process (``lavlink bridge``, signing on, a fresh key), the
   SITL vehicle, a signed threat feed moving 30 threats at 20 messages/s, an ADS-B feed with 80
   tracks at 40 messages/s, and an unsigned intruder at 10 messages/s, for M minutes (default 10;
   ``--quick``: 1). The bridge's LAV_PLAN_STATUS messages give the replans, uploads and errors; its
   resident memory is sampled from ``/proc`` every 5 s and plotted (``soak-rss.png``).
"""

from __future__ import annotations

import logging
import math
import os
import random
import re
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

from lavlink_sim.lossy import LossConfig, LossyProxy
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

from lavlink.bench import BenchOptions
from lavlink.bench.report import markdown_table, write_results
from lavlink.bridge.bridge import Bridge, PlanState
from lavlink.bridge.config import BridgeConfig, TargetConfig, unsigned_config
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.dialects.lavlink_v20 import (
    ADSB_ALTITUDE_TYPE_PRESSURE_QNH,
    ADSB_EMITTER_TYPE_LIGHT,
    ADSB_FLAGS_VALID_ALTITUDE,
    ADSB_FLAGS_VALID_COORDS,
    ADSB_FLAGS_VALID_HEADING,
    ADSB_FLAGS_VALID_VELOCITY,
    LAV_THREAT_ACTION_ADD_OR_UPDATE,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    MAV_COMP_ID_MISSIONPLANNER,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
)
from lavlink.mavlink.items import MissionItem, deg_to_e7, same_mission
from lavlink.mavlink.link import Heartbeat, MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.foundations.polling import wait_until
from lavlink.foundations.progress import StatusLine
from lavlink.mavlink.signing import SigningConfig, generate_key, load_key

log = logging.getLogger(__name__)

HOME = (47.397742, 8.545594, 488.0)
FRAME = LocalFrame(*HOME)
TARGET_EN = (100_000.0, 0.0)
SAMPLE_S = 5.0
WARMUP_S = 30.0
LOSS = 0.3


def _geo(e: float, n: float) -> tuple[float, float]:
    lat, lon = FRAME.to_geodetic(e, n)
    return float(lat), float(lon)


# --- part 1: uploads at 30 % loss ------------------------------------------------------------------

def _line_mission(k: int) -> tuple[MissionItem, ...]:
    """A 14-item ArduPilot-style mission (home placeholder, 12 waypoints, loiter), different per k."""
    items = [MissionItem(0, MAV_CMD_NAV_WAYPOINT, deg_to_e7(HOME[0]), deg_to_e7(HOME[1]), 0.0)]
    for i in range(1, 13):
        lat, lon = _geo(i * 5000.0, 1000.0 * math.sin(i + k))
        items.append(MissionItem(i, MAV_CMD_NAV_WAYPOINT, deg_to_e7(lat), deg_to_e7(lon), 120.0,
                                 frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
    lat, lon = _geo(*TARGET_EN)
    items.append(MissionItem(13, MAV_CMD_NAV_LOITER_UNLIM, deg_to_e7(lat), deg_to_e7(lon), 120.0,
                             frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, param3=300.0))
    return tuple(items)


def lossy_uploads(uploads: int, replans: int, seed: int = 0) -> list[dict[str, Any]]:
    rows = []
    loss = LossConfig(drop=LOSS)
    # (a) single uploads, no retry beyond the transfer protocol's own
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0)) as vehicle, \
            LossyProxy(("127.0.0.1", vehicle.port), loss, seed=seed) as proxy, \
            MavLink(proxy.url, source_system=255, source_component=MAV_COMP_ID_MISSIONPLANNER) as gcs:
        wait_until(lambda: gcs.wait_heartbeat(0.5, system=1) is not None, 10.0)
        client = MissionLink(gcs)
        results: Counter[str] = Counter()
        verified, durations = 0, []
        for k in range(uploads):
            items = _line_mission(k)
            started = time.monotonic()
            result = client.upload(items).result
            durations.append(time.monotonic() - started)
            results[result.name] += 1
            # the ArduPilot-style SITL keeps its own home at seq 0
            if result == MissionResult.ACCEPTED and vehicle.mission()[1:] == items[1:]:
                verified += 1
        rows.append({"experiment": "soak", "part": "single uploads at 30% loss each way", "n": uploads,
                     "accepted": results["ACCEPTED"], "failed": uploads - results["ACCEPTED"],
                     "success_pct": 100.0 * results["ACCEPTED"] / uploads, "verified": verified,
                     "median_s": sorted(durations)[len(durations) // 2], "max_s": max(durations),
                     "results": dict(results), "dropped_up": proxy.up.stats.dropped,
                     "dropped_down": proxy.down.stats.dropped})
    # (b) the bridge replanning through the same impairment, with its upload retries
    base = unsigned_config(BridgeConfig())
    config = replace(base, planner=replace(base.planner, n=12, evaluations=2500))
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=5.0)) as vehicle, \
            LossyProxy(("127.0.0.1", vehicle.port), loss, seed=seed + 1) as proxy, \
            Bridge(config, proxy.url, "udpin:127.0.0.1:0", target=TargetConfig(*_geo(*TARGET_EN))) as bridge:
        host, port = bridge.listen_link.local_address
        with MavLink(f"udpout:{host}:{port}", source_system=250, source_component=MAV_COMP_ID_MISSIONPLANNER) as feed:
            wait_until(lambda: bridge.snapshot().uploads_accepted >= 1, 60.0)
            for k in range(replans):
                before = bridge.snapshot().cycles
                lat, lon = _geo(15_000.0 + 2000.0 * k, 0.0)
                feed.send(feed.mav.MAVLink_lav_threat_message(0, 1, LAV_THREAT_ACTION_ADD_OR_UPDATE, deg_to_e7(lat),
                                                              deg_to_e7(lon), 2500.0, 1.0, 0.0, 0.0))
                wait_until(lambda: bridge.snapshot().cycles > before and bridge.snapshot().state
                      in (PlanState.ACTIVE, PlanState.ERROR, PlanState.INFEASIBLE), 60.0)
            snap = bridge.snapshot()
            good = bridge.last_good
            # compared by meaning: the ArduPilot profile keeps its own home at seq 0 and reports
            # frame 3 for items uploaded with frame 6, as ArduPilot does
            home0 = vehicle.options.home_seq0
            consistent = wait_until(lambda: good is not None and good.mission is not None
                               and same_mission(vehicle.mission(), good.mission.items, home_at_seq0=home0), 20.0)
            done = MissionResult.ERROR
            for _ in range(3):
                down = bridge.missions.download()
                done = down.result
                if done == MissionResult.ACCEPTED:
                    consistent = consistent and good is not None and good.mission is not None and \
                        same_mission(down.items, good.mission.items, home_at_seq0=home0)
                    break
        uploaded = [o for o in snap.outcomes if o.uploaded or o.upload is not None]
        ok = sum(1 for o in uploaded if o.upload == MissionResult.ACCEPTED)
        rows.append({"experiment": "soak", "part": "bridge cycles at 30% loss each way (3 retries)",
                     "n": len(uploaded), "accepted": ok, "failed": len(uploaded) - ok,
                     "success_pct": 100.0 * ok / len(uploaded) if uploaded else math.nan,
                     "verified": int(consistent and done == MissionResult.ACCEPTED),
                     "median_s": sorted(o.upload_ms for o in uploaded)[len(uploaded) // 2] / 1000 if uploaded else math.nan,
                     "max_s": max((o.upload_ms for o in uploaded), default=math.nan) / 1000,
                     "dropped_up": proxy.up.stats.dropped, "dropped_down": proxy.down.stats.dropped})
    return rows


# --- part 2: the soak ------------------------------------------------------------------------------

def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rss_mib(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return math.nan


def _write_config(folder: Path) -> Path:
    key = folder / "bridge.key"
    if not key.exists():
        generate_key(key)
    path = folder / "bridge.toml"
    path.write_text('[security]\nkey_file = "bridge.key"\n')
    return path


def soak(minutes: float, out: Path, seed: int = 0) -> tuple[dict[str, Any], list[tuple[float, float]]]:
    folder = out / "soak"
    folder.mkdir(parents=True, exist_ok=True)
    cfg_path = _write_config(folder)
    key = load_key(folder / "bridge.key")
    rng = random.Random(seed)
    seconds = minutes * 60.0
    listen_port = _free_udp_port()
    statuses: Counter[str] = Counter()
    samples: list[tuple[float, float]] = []
    last_status: Any = None
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0)) as vehicle:
        lat, lon = _geo(*TARGET_EN)
        cmd = [sys.executable, "-m", "lavlink.cli", "bridge", "--config", str(cfg_path), "--vehicle", vehicle.url,
               "--listen", f"udpin:127.0.0.1:{listen_port}", "--target", f"{lat},{lon}",
               "--duration", str(seconds + 30.0)]
        with (folder / "bridge.log").open("w") as errlog:
            proc = subprocess.Popen(cmd, stdout=errlog, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        url = f"udpout:127.0.0.1:{listen_port}"
        gcs_component = MAV_COMP_ID_MISSIONPLANNER
        threats = MavLink(url, source_system=250, source_component=gcs_component, heartbeat=Heartbeat(), name="soak-threats",
                          signing=SigningConfig(key))
        adsb = MavLink(url, source_system=251, source_component=gcs_component, heartbeat=Heartbeat(), name="soak-adsb",
                       signing=SigningConfig(key))
        intruder = MavLink(url, source_system=66, source_component=gcs_component, heartbeat=None, name="soak-intruder")
        status = StatusLine(every_s=30.0)
        alive, complete = False, False
        sig: dict[str, Any] = {}
        try:
            for link in (threats, adsb, intruder):
                link.start()
            sub = threats.subscribe()
            mav = threats.mav
            base = [(rng.uniform(5_000, 90_000), rng.uniform(-15_000, 15_000), rng.uniform(800, 2500),
                     rng.uniform(-60, 60), rng.uniform(-60, 60)) for _ in range(30)]
            aircraft = [(rng.uniform(0, 100_000), rng.uniform(-20_000, 20_000), rng.uniform(0, 360)) for _ in range(80)]
            started = time.monotonic()
            next_sample = started
            tick = 0
            while (now := time.monotonic()) - started < seconds and proc.poll() is None:
                t = now - started
                tick += 1
                # 20 threat updates/s (each of 30 threats every 1.5 s, drifting), 40 ADS-B/s, 10 intruder/s
                if tick % 2 == 0:
                    tid = (tick // 2) % len(base)
                    e0, n0, r, ve, vn = base[tid]
                    tlat, tlon = _geo(e0 + ve * t, n0 + vn * t)
                    threats.send(mav.MAVLink_lav_threat_message(int(time.time() * 1e6), tid, LAV_THREAT_ACTION_ADD_OR_UPDATE,
                                                                deg_to_e7(tlat), deg_to_e7(tlon), r, 1.0, vn, ve))
                icao = tick % len(aircraft)
                e0, n0, hdg = aircraft[icao]
                alat, alon = _geo(e0 + 100 * math.sin(math.radians(hdg)) * t % 100_000,
                                  n0 + 100 * math.cos(math.radians(hdg)) * t % 20_000)
                adsb.send(mav.MAVLink_adsb_vehicle_message(0xA00000 + icao + 1000 * int(t // 60), deg_to_e7(alat),
                                                           deg_to_e7(alon), ADSB_ALTITUDE_TYPE_PRESSURE_QNH, 1_000_000,
                                                           int(hdg * 100), 10_000, 0, b"SOAK", ADSB_EMITTER_TYPE_LIGHT, 0,
                                                           ADSB_FLAGS_VALID_COORDS | ADSB_FLAGS_VALID_ALTITUDE
                                                           | ADSB_FLAGS_VALID_HEADING | ADSB_FLAGS_VALID_VELOCITY, 0))
                if tick % 4 == 0:
                    intruder.send(mav.MAVLink_lav_threat_message(0, 999, LAV_THREAT_ACTION_ADD_OR_UPDATE, deg_to_e7(lat),
                                                                 deg_to_e7(lon), 40_000.0, 1.0, 0.0, 0.0))
                for msg in sub.drain():
                    if msg.get_type() == "LAV_PLAN_STATUS" and msg.state != PlanState.PLANNING:
                        statuses[PlanState.name(msg.state)] += 1
                        last_status = msg
                if now >= next_sample:
                    next_sample += SAMPLE_S
                    samples.append((t, _rss_mib(proc.pid)))
                    status.show(f"[soak] {t:6.0f}/{seconds:.0f} s  rss {samples[-1][1]:6.1f} MiB  "
                                f"{dict(statuses)}", force=len(samples) == 1)
                time.sleep(max(0.0, started + tick / 40.0 - time.monotonic()))   # pace: 40 ticks/s
            samples.append((time.monotonic() - started, _rss_mib(proc.pid)))
            alive = proc.poll() is None
            # the final state: the vehicle flies a complete mission of the size the bridge reported last
            mission = vehicle.mission()
            complete = bool(mission) and mission[-1].command == MAV_CMD_NAV_LOITER_UNLIM and \
                last_status is not None and last_status.items == len(mission)
        finally:
            status.close()
            for link in (threats, adsb, intruder):
                link.close()
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(15.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(5.0)
    log_text = (folder / "bridge.log").read_text(errors="replace")
    status_lines = [ln for ln in log_text.splitlines() if ln.startswith("[bridge]")]
    sig["bridge status (last line)"] = status_lines[-1] if status_lines else ""
    summary = [ln for ln in log_text.splitlines() if "bridge stopped:" in ln]
    sig["bridge summary"] = summary[-1].split("bridge stopped:", 1)[1].strip() if summary else ""
    # memory after the warm-up (imports, first plans): the first WARMUP_S are start-up, not growth
    rss = [r for t, r in samples if t >= min(WARMUP_S, seconds / 4) and not math.isnan(r)]
    quarter = max(1, len(rss) // 4)
    counts = {name: int(num) for num, name in
              re.findall(r"(\d+) (cycles|uploads accepted|failed|errors|mission restores)", sig["bridge summary"])}
    row = {"experiment": "soak", "part": f"soak {minutes:g} min", "minutes": minutes,
           "replans": counts.get("cycles", -1), "uploads": counts.get("uploads accepted", -1),
           "upload_failures": counts.get("failed", -1), "errors": counts.get("errors", -1),
           "mission_restores": counts.get("mission restores", -1),
           "reported_active": statuses["active"], "reported_error": statuses["error"],
           "infeasible": statuses["infeasible"],
           "rss_start_mib": rss[0] if rss else math.nan, "rss_end_mib": rss[-1] if rss else math.nan,
           "rss_max_mib": max(rss, default=math.nan),
           "rss_first_quarter_mean_mib": sum(rss[:quarter]) / quarter if rss else math.nan,
           "rss_last_quarter_mean_mib": sum(rss[-quarter:]) / quarter if rss else math.nan,
           "bridge_alive_at_end": alive, "final_mission_complete": complete,
           "tracebacks_in_log": log_text.count("Traceback"), **sig}
    return row, samples


def _plot(samples: list[tuple[float, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot([t / 60 for t, _ in samples], [r for _, r in samples], marker=".", lw=1)
    ax.set_xlabel("minutes")
    ax.set_ylabel("bridge RSS (MiB)")
    ax.set_title("lavlink bridge resident memory during the soak")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(options: BenchOptions) -> list[dict[str, Any]]:
    minutes = options.minutes if options.minutes is not None else (1.0 if options.quick else 10.0)
    uploads = options.seeds or (10 if options.quick else 30)
    lossy = lossy_uploads(uploads, replans=3 if options.quick else 8)
    row, samples = soak(minutes, options.out)
    options.out.mkdir(parents=True, exist_ok=True)
    plot = options.out / "soak-rss.png"
    _plot(samples, plot)
    (options.out / "soak-rss.csv").write_text("seconds,rss_mib\n" + "".join(f"{t:.1f},{r:.2f}\n" for t, r in samples))
    md = ("## soak: uploads at 30 % loss each way (SITL behind the lossy proxy)\n\n"
          + markdown_table(lossy, ["part", "n", "accepted", "failed", "success_pct", "verified", "median_s", "max_s",
                                   "dropped_up", "dropped_down"])
          + f"\n\n## soak: {minutes:g} min, bridge process (signed listen link), SITL, threats 20/s, "
            "ADS-B 40/s, unsigned intruder 10/s\n\n"
          + markdown_table([row], ["replans", "uploads", "upload_failures", "errors", "infeasible", "rss_start_mib", "rss_end_mib",
                                   "rss_max_mib", "rss_first_quarter_mean_mib", "rss_last_quarter_mean_mib",
                                   "bridge_alive_at_end", "final_mission_complete", "tracebacks_in_log"])
          + f"\n\n{row['bridge status (last line)']}\n\nbridge at exit: {row['bridge summary']}\n\nRSS plot: {plot}\n")
    print(md)
    rows = [*lossy, row]
    write_results(options.out, rows, md)
    return rows
