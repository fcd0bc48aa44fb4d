"""Replay outputs: ``replans.jsonl``, ``summary.md`` and a figure of routes and timelines."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from lavlink.bench.report import markdown_table  # noqa: E402
from lavlink.replay.replay import ReplayRun  # noqa: E402

TABLE_ROWS = 500        # replans listed one by one in summary.md (all of them are in replans.jsonl)
FIGURE_ROUTES = 300     # routes drawn per method


def summary_rows(runs: Sequence[ReplayRun]) -> list[dict[str, object]]:
    rows = []
    for run in runs:
        results = [r.result for r in run.replans if r.result is not None]
        matches = [r.live_match for r in run.replans]
        costs = [r.cost for r in results]
        rows.append({
            "method": run.method, "seed": run.seed, "replans": len(run.replans),
            "identical_to_live": matches.count("identical"),
            "nearly_identical": matches.count("nearly identical"), "different_from_live": matches.count("different"),
            "feasible_rate": float(np.mean([r.feasible for r in results])) if results else math.nan,
            "cost_median": float(np.median(costs)) if costs else math.nan,
            "planning_ms_median": float(np.median([r.planning_ms for r in run.replans])) if run.replans else math.nan,
            "replay_s": run.seconds, "speed_x": run.speed,
        })
    return rows


def comparison_rows(runs: Sequence[ReplayRun]) -> list[dict[str, object]]:
    """One row per replan index: each method's cost and planning time side by side."""
    rows = []
    for i in range(max((len(r.replans) for r in runs), default=0)):
        row: dict[str, object] = {}
        for run in runs:
            if i < len(run.replans):
                rp = run.replans[i]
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
    first = runs[0]
    st = first.stats
    lines = [f"# Replay of {log_path.name}", "",
             f"- log: {st.frames} frames over {first.log_span_s:.1f} s; "
             f"{'aligned on the bridge’s job marks' if first.aligned else 'no bridge marks: replanned on log time'}",
             f"- damage: {st.corrupt} corrupt frames, {st.unknown} unknown message ids, "
             f"{st.garbage_bytes} garbage bytes skipped, {st.truncated_bytes} bytes of a truncated last frame",
             f"- rejected by ingestion: {first.rejected or 'none'}", "",
             "## Methods", "", markdown_table(summary_rows(runs), list(summary_rows(runs)[0].keys())), ""]
    comp = comparison_rows(runs)
    if comp:
        cols = list(dict.fromkeys(k for row in comp for k in row))
        lines += ["## Replan by replan", "", markdown_table(comp[:TABLE_ROWS], cols), ""]
        if len(comp) > TABLE_ROWS:
            lines += [f"… and {len(comp) - TABLE_ROWS} more replans, every one in {paths['replans'].name}.", ""]
    paths["summary"].write_text("\n".join(lines))
    _figure(runs, paths["figure"])
    return paths


def _figure(runs: Sequence[ReplayRun], out: Path) -> None:
    fig, (ax, tl) = plt.subplots(1, 2, figsize=(15, 6.5), gridspec_kw={"width_ratios": [1.1, 1]})
    first = runs[0]
    for _, e, n, r in first.threats_seen:
        ax.add_patch(Circle((e / 1000, n / 1000), r / 1000, facecolor="tab:red", alpha=0.2, edgecolor="darkred"))
    for run, color in zip(runs, ["tab:blue", "tab:orange", "tab:green", "tab:purple"]):
        # a long log's thousands of routes would cost the figure far more memory than the replay:
        # an even sample of them shows the same spread
        step = max(1, math.ceil(len(run.replans) / FIGURE_ROUTES))
        for i, rp in enumerate(run.replans[::step]):
            if rp.result is not None:
                wp = rp.result.waypoints
                ax.plot(wp[:, 0], wp[:, 1], color=color, alpha=0.5, lw=0.9, label=run.method if i == 0 else None)
        t = [rp.log_time_s for rp in run.replans]
        tl.plot(t, [rp.result.cost if rp.result else np.nan for rp in run.replans], "o-", color=color,
                label=f"{run.method} cost")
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
    tl.set_ylabel("plan cost (km)")
    tl.grid(alpha=0.3)
    ms = tl.twinx()
    for run, color in zip(runs, ["tab:blue", "tab:orange", "tab:green", "tab:purple"]):
        ms.plot([rp.log_time_s for rp in run.replans], [rp.planning_ms for rp in run.replans], "x:",
                color=color, label=f"{run.method} ms")
    ms.set_ylabel("planning time (ms)")
    tl.legend(loc="upper left", fontsize=8)
    ms.legend(loc="upper right", fontsize=8)
    tl.set_title("cost and planning time per replan")
    fig.savefig(out, dpi=95, bbox_inches="tight")
    plt.close(fig)
