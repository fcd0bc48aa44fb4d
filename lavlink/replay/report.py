"""Replay outputs: ``replans.jsonl``, ``summary.md`` and a figure of routes and timelines.

``summary.md`` reports the two kinds of a replay's time apart: reading and filtering the log's
frames (with the frames per second of that), and the planning cycles themselves. matplotlib is
imported when the figure is drawn, after the replay: a replay does not carry it. A fleet log's
report also groups the replans by vehicle (:mod:`lavlink.replay.vehicles_report`: ``vehicles.json``,
a *Vehicles* section, every vehicle in the figure).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lavlink.bench.report import markdown_table
from lavlink.replay.replay import ReplayRun
from lavlink.replay.replans import COST_LABEL

TABLE_ROWS = 500        # replans listed one by one in summary.md (all of them are in replans.jsonl)
FIGURE_ROUTES = 300     # routes drawn per method
# above this many replans a timeline is drawn as points: a line zig-zagging through thousands of
# them costs Agg's rasteriser tens of MB (70 MB for 12 000), more than the whole replay holds
TIMELINE_LINES = 500


@dataclass
class _Digest:
    """What the summary and the figure need of one run's replans, gathered in one pass (a long
    replay's replans are read back from a file)."""

    times: list[float] = field(default_factory=list)
    costs: list[float] = field(default_factory=list)          # NaN without a result
    planning_ms: list[float] = field(default_factory=list)
    matches: list[str] = field(default_factory=list)
    feasible: list[bool] = field(default_factory=list)        # of the replans with a result
    routes: list[np.ndarray] = field(default_factory=list)    # an even sample of the waypoints


def _digest(run: ReplayRun) -> _Digest:
    d = _Digest()
    step = max(1, math.ceil(len(run.replans) / FIGURE_ROUTES))
    for i, rp in enumerate(run.replans):
        r = rp.result
        d.times.append(rp.log_time_s)
        d.costs.append(r.cost if r is not None else math.nan)
        d.planning_ms.append(rp.planning_ms)
        d.matches.append(rp.live_match)
        if r is not None:
            d.feasible.append(bool(r.feasible))
            if i % step == 0:
                # a long log's thousands of routes would cost the figure far more memory than the
                # replay: an even sample of them shows the same spread
                d.routes.append(r.waypoints)
    return d


def summary_rows(runs: Sequence[ReplayRun], digests: Sequence[_Digest] | None = None) -> list[dict[str, object]]:
    rows = []
    for run, d in zip(runs, digests if digests is not None else [_digest(r) for r in runs]):
        costs = [c for c in d.costs if not math.isnan(c)]
        t = run.timing
        rows.append({
            "method": run.method, "seed": run.seed, "replans": len(run.replans),
            "identical_to_live": d.matches.count("identical"),
            "nearly_identical": d.matches.count("nearly identical"),
            "different_from_live": d.matches.count("different"),
            "feasible_rate": float(np.mean(d.feasible)) if d.feasible else math.nan,
            "cost_median": float(np.median(costs)) if costs else math.nan,
            "planning_ms_median": float(np.median(d.planning_ms)) if d.planning_ms else math.nan,
            "replay_s": run.seconds, "speed_x": run.speed,
            "reading_s": t.reading_s if t is not None else math.nan,
            "frames_per_s": run.frames_per_s,
            "planning_s": t.planning_s if t is not None else math.nan,
        })
    return rows


def time_rows(runs: Sequence[ReplayRun]) -> list[dict[str, object]]:
    """A replay's two kinds of time, per method: reading and filtering the frames, and the planning
    cycles; decoding and ingestion within the first when the replay was profiled."""
    rows: list[dict[str, object]] = []
    for run in runs:
        t = run.timing
        if t is None:
            continue
        frames = run.stats.frames
        rows.append({"method": run.method, "what": "reading and filtering frames", "seconds": t.reading_s,
                     "count": frames, "per_s": frames / t.reading_s if t.reading_s > 0 else math.nan})
        if not math.isnan(t.decode_s):
            rows.append({"method": run.method, "what": "… of which decoding (pymavlink and fast path)",
                         "seconds": t.decode_s, "count": run.stats.decoded + run.stats.corrupt,
                         "per_s": (run.stats.decoded + run.stats.corrupt) / t.decode_s if t.decode_s > 0 else math.nan})
            rows.append({"method": run.method, "what": "… of which the core's ingestion and polls",
                         "seconds": t.ingest_s, "count": None, "per_s": None})
        rows.append({"method": run.method, "what": "planning cycles", "seconds": t.planning_s, "count": t.cycles,
                     "per_s": t.cycles / t.planning_s if t.planning_s > 0 else math.nan})
        rows.append({"method": run.method, "what": "in all", "seconds": t.total_s, "count": None, "per_s": None})
    return rows


def comparison_rows(runs: Sequence[ReplayRun], limit: int | None = None) -> list[dict[str, object]]:
    """One row per replan index (the first ``limit`` of them): each method's cost and planning time
    side by side."""
    rows = []
    count = max((len(r.replans) for r in runs), default=0)
    iters = [iter(run.replans) for run in runs]
    for i in range(count if limit is None else min(count, limit)):
        row: dict[str, object] = {}
        for run, it in zip(runs, iters):
            if i < len(run.replans):
                rp = next(it)
                row.setdefault("replan", rp.index)
                row.setdefault("log_time_s", round(rp.log_time_s, 2))
                row.setdefault("trigger", ", ".join(rp.reasons))
                row[f"{run.method} cost"] = rp.result.cost if rp.result else None
                row[f"{run.method} above bound"] = (f"{rp.result.gap_to_bound_pct:.2f} %" if rp.result
                                                    and math.isfinite(rp.result.gap_to_bound_pct) else None)
                row[f"{run.method} ms"] = rp.planning_ms
                row[f"{run.method} live"] = rp.live_match
        rows.append(row)
    return rows


def write_report(out: Path, log_path: Path, runs: Sequence[ReplayRun]) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = {"replans": out / "replans.jsonl", "summary": out / "summary.md", "figure": out / "replay.png"}
    with paths["replans"].open("w") as fh:
        for run in runs:
            for rp in run.replans:
                fh.write(json.dumps(rp.to_json()) + "\n")
    digests = [_digest(r) for r in runs]
    first = runs[0]
    st = first.stats
    summary = summary_rows(runs, digests)
    lines = [f"# Replay of {log_path.name}", "",
             f"- log: {st.frames} frames over {first.log_span_s:.1f} s; "
             f"{'aligned on the bridge’s job marks' if first.aligned else 'no bridge marks: replanned on log time'}",
             f"- damage: {st.corrupt} corrupt frames, {st.unknown} unknown message ids, "
             f"{st.garbage_bytes} garbage bytes skipped, {st.truncated_bytes} bytes of a truncated last frame",
             f"- rejected by ingestion: {first.rejected or 'none'}", "",
             "## Methods", "", markdown_table(summary, list(summary[0].keys())), ""]
    times = time_rows(runs)
    if times:
        lines += ["## Time", "",
                  "Reading and filtering the frames (both passes over the log: decoding, the core's ingestion "
                  "and housekeeping, the live-cycle bookkeeping) and the planning cycles themselves "
                  "(plan_job and job_mission), apart.", "",
                  markdown_table(times, ["method", "what", "seconds", "count", "per_s"]), ""]
    count = max(len(r.replans) for r in runs)
    comp = comparison_rows(runs, limit=TABLE_ROWS)
    if comp:
        cols = list(dict.fromkeys(k for row in comp for k in row))
        lines += ["## Replan by replan", "", markdown_table(comp, cols), ""]
        if count > TABLE_ROWS:
            lines += [f"… and {count - TABLE_ROWS} more replans, every one in {paths['replans'].name}.", ""]
    if first.fleet:
        from lavlink.replay.vehicles_report import fleet_figure, vehicles_markdown, write_vehicles

        lines += vehicles_markdown(runs, TABLE_ROWS)
        paths["vehicles"] = write_vehicles(out, runs)
    paths["summary"].write_text("\n".join(lines))
    if first.fleet:
        fleet_figure(runs, paths["figure"])
    else:
        _figure(runs, digests, paths["figure"])
    return paths


def _figure(runs: Sequence[ReplayRun], digests: Sequence[_Digest], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    fig, (ax, tl) = plt.subplots(1, 2, figsize=(15, 6.5), gridspec_kw={"width_ratios": [1.1, 1]})
    first = runs[0]
    for _, e, n, r in first.threats_seen:
        ax.add_patch(Circle((e / 1000, n / 1000), r / 1000, facecolor="tab:red", alpha=0.2, edgecolor="darkred"))
    for run, d, color in zip(runs, digests, ["tab:blue", "tab:orange", "tab:green", "tab:purple"]):
        for i, wp in enumerate(d.routes):
            ax.plot(wp[:, 0], wp[:, 1], color=color, alpha=0.5, lw=0.9, label=run.method if i == 0 else None)
        dense = len(d.times) > TIMELINE_LINES
        tl.plot(d.times, d.costs, "." if dense else "o-", ms=3 if dense else 6, color=color, label=f"{run.method} cost")
    if first.track_en_m:
        track = np.array(first.track_en_m)
        ax.plot(track[:, 1] / 1000, track[:, 2] / 1000, "k-", lw=2, label="flown track")
    ax.set_aspect("equal")
    ax.set_xlabel("east of home (km)")
    ax.set_ylabel("north of home (km)")
    ax.set_title("replanned routes over the threats")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    tl.set_xlabel("log time (s)")
    tl.set_ylabel(COST_LABEL)
    tl.grid(alpha=0.3)
    ms = tl.twinx()
    for run, d, color in zip(runs, digests, ["tab:blue", "tab:orange", "tab:green", "tab:purple"]):
        dense = len(d.times) > TIMELINE_LINES
        ms.plot(d.times, d.planning_ms, "x" if dense else "x:", ms=3 if dense else 6, color=color,
                label=f"{run.method} ms")
    ms.set_ylabel("planning time (ms)")
    tl.legend(loc="upper left", fontsize=8)
    ms.legend(loc="upper right", fontsize=8)
    tl.set_title("cost and planning time per replan")
    fig.savefig(out, dpi=95, bbox_inches="tight")
    plt.close(fig)
