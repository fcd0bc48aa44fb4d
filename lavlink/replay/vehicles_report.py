"""A fleet log's replay report, vehicle by vehicle: ``vehicles.json``, the *Vehicles* section of
``summary.md``, and the figure (every vehicle's track and replanned routes in one frame).

Per vehicle and method: how many replans were made, how many planned the live mission (identical,
or nearly: a coordinate 1e-7° apart), how many the live cost (within
:data:`~lavlink.replay.replans.COST_TOLERANCE`), how many the live separation certificate (the same
nearest vehicle, the distance within :data:`~lavlink.replay.replans.SEPARATION_TOLERANCE_M`); then
each replan's certificate, replayed beside live.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lavlink.bench.report import markdown_table
from lavlink.replay.replans import COST_LABEL, Replan
from lavlink.replay.replay import ReplayRun

SAME_MISSION = ("identical", "nearly identical")
COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]


def _sep_text(sep: tuple[float, int, float, float] | None) -> str:
    if sep is None or not math.isfinite(sep[0]):
        return "-"
    short = "" if sep[0] >= sep[3] else f" SHORT of {sep[3]:.0f} m"
    return f"{sep[0]:.0f} m to {sep[1]} at +{sep[2]:.0f} s{short}"


def vehicle_rows(run: ReplayRun) -> list[dict[str, Any]]:
    """One row per vehicle of ``run``: its replans and how many matched the live ones."""
    rows: dict[int, dict[str, Any]] = {v: {"method": run.method, "vehicle": v, "replans": 0, "same_mission": 0,
                                           "identical": 0, "cost_within_tolerance": 0, "different": 0,
                                           "separation_matches": 0, "no_live": 0} for v in run.vehicles}
    for rp in run.replans:
        row = rows.setdefault(rp.vehicle or 0, {"method": run.method, "vehicle": rp.vehicle or 0, "replans": 0,
                                                "same_mission": 0, "identical": 0, "cost_within_tolerance": 0,
                                                "different": 0, "separation_matches": 0, "no_live": 0})
        match = rp.live_match
        row["replans"] += 1
        row["same_mission"] += match in SAME_MISSION
        row["identical"] += match == "identical"
        row["different"] += match == "different"
        row["no_live"] += match in ("no live plan", "no live mission")
        row["cost_within_tolerance"] += rp.cost_matches()
        row["separation_matches"] += rp.separation_matches()
    return [rows[v] for v in sorted(rows)]


def replan_rows(run: ReplayRun, limit: int) -> list[dict[str, Any]]:
    """The first ``limit`` replans of ``run``, vehicle by vehicle: costs and certificates side by side."""
    out: list[dict[str, Any]] = []
    for rp in sorted(run.replans, key=lambda r: (r.vehicle or 0, r.index))[:limit]:
        live = rp.live
        out.append({"method": run.method, "vehicle": rp.vehicle, "live_cycle": live.cycle if live else None,
                    "log_time_s": round(rp.log_time_s, 2), "trigger": ", ".join(rp.reasons),
                    "cost": rp.result.cost if rp.result else None,
                    "live_cost": live.cost if live and math.isfinite(live.cost) else None,
                    "live": rp.live_match, "separation": _sep_text(rp.separation),
                    "live_separation": _sep_text(live.separation if live else None)})
    return out


def vehicles_json(runs: Sequence[ReplayRun]) -> dict[str, Any]:
    return {"methods": [{"method": run.method, "seed": run.seed, "vehicles": vehicle_rows(run)} for run in runs]}


def vehicles_markdown(runs: Sequence[ReplayRun], limit: int) -> list[str]:
    """The *Vehicles* section of ``summary.md``."""
    lines = ["## Vehicles", "",
             ("Each vehicle's replans against its own live cycles (LAV_PLAN_STATUS.vehicle, the uploads' "
              "target_system): the same mission, the cost within tolerance, the separation certificate "
              "(nearest vehicle and distance) replayed as live."), ""]
    rows = [row for run in runs for row in vehicle_rows(run)]
    if rows:
        lines += [markdown_table(rows, list(rows[0].keys())), ""]
    detail = [row for run in runs for row in replan_rows(run, limit)]
    if detail:
        lines += ["### Separation certificates, replayed and live", "",
                  markdown_table(detail, list(detail[0].keys())), ""]
    return lines


def write_vehicles(out: Path, runs: Sequence[ReplayRun]) -> Path:
    path = out / "vehicles.json"
    path.write_text(json.dumps(vehicles_json(runs), indent=2))
    return path


def _route_m(rp: Replan) -> np.ndarray | None:
    r = rp.result
    if r is None or not rp.unit_m or not len(r.waypoints):
        return None
    wp = np.asarray(r.waypoints, dtype=float) * rp.unit_m
    if rp.origin_en_m is not None:
        wp = wp + np.asarray(rp.origin_en_m)      # from the vehicle's home into the figure's frame
    return wp


def fleet_figure(runs: Sequence[ReplayRun], out: Path) -> None:
    """Left: every vehicle's flown track and replanned routes over the threats (the first run's);
    right: each vehicle's replanned cost beside the live one, over log time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    first = runs[0]
    colour = {v: COLOURS[i % len(COLOURS)] for i, v in enumerate(first.vehicles)}
    fig, (ax, tl) = plt.subplots(1, 2, figsize=(15, 6.5), gridspec_kw={"width_ratios": [1.1, 1]})
    for _, e, n, r in first.threats_seen:
        ax.add_patch(Circle((e / 1000, n / 1000), r / 1000, facecolor="tab:red", alpha=0.2, edgecolor="darkred"))
    labelled: set[int] = set()
    series: dict[int, list[tuple[float, float, float]]] = {}
    for rp in first.replans:
        v = rp.vehicle or 0
        wp = _route_m(rp)
        if wp is not None:
            ax.plot(wp[:, 0] / 1000, wp[:, 1] / 1000, color=colour.get(v, "grey"), alpha=0.5, lw=0.9,
                    label=f"vehicle {v} routes" if v not in labelled else None)
            labelled.add(v)
        live = rp.live.cost if rp.live is not None else math.nan
        series.setdefault(v, []).append((rp.log_time_s, rp.result.cost if rp.result else math.nan, live))
    for v, track in (first.tracks_en_m or {}).items():
        if track:
            pts = np.array(track)
            ax.plot(pts[:, 1] / 1000, pts[:, 2] / 1000, "-", color=colour.get(v, "k"), lw=2.2,
                    label=f"vehicle {v} flown")
    for v, pts in sorted(series.items()):
        arr = np.array(sorted(pts))
        tl.plot(arr[:, 0], arr[:, 1], "o-", color=colour.get(v, "grey"), ms=6, label=f"vehicle {v} replayed")
        tl.plot(arr[:, 0], arr[:, 2], "x", color=colour.get(v, "grey"), ms=9, label=f"vehicle {v} live")
    ax.set_aspect("equal")
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.set_title("every vehicle's replanned routes and flown track")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    tl.set_xlabel("log time (s)")
    tl.set_ylabel(COST_LABEL)
    tl.set_title(f"cost per replan, replayed ({first.method}) and live")
    tl.grid(alpha=0.3)
    tl.legend(fontsize=8)
    fig.savefig(out, dpi=95, bbox_inches="tight")
    plt.close(fig)
