"""Fleet replay outputs: ``fleet.md`` (per method, per log, unreadable logs), ``fleet.json``,
``replans.jsonl`` (every replan of every log, tagged with its log) and the figure ``fleet.png``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lavlink.bench.report import markdown_table  # noqa: E402
from lavlink.replay.fleet import FleetReplay, log_rows, method_rows, overall  # noqa: E402
from lavlink.replay.replans import COST_LABEL  # noqa: E402

METHOD_COLUMNS = ["method", "logs", "replans", "identical_to_live", "nearly_identical", "different_from_live",
                  "not_compared", "feasible_rate", "cost_p5", "cost_median", "cost_p95", "cost_diff_median",
                  "cost_diff_max", "planning_ms_median", "planning_ms_p95", "planning_ms_max"]
LOG_COLUMNS = ["log", "method", "frames", "span_s", "aligned", "replans", "identical_to_live", "nearly_identical",
               "different_from_live", "not_compared", "cost_median", "planning_ms_median", "corrupt", "unknown",
               "garbage_b", "truncated_b", "rejected"]
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")


def _finite(value: Any) -> Any:
    """JSON has no NaN: None instead."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def write_fleet_report(out: Path, fleet: FleetReplay) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = {"report": out / "fleet.md", "json": out / "fleet.json", "replans": out / "replans.jsonl",
             "figure": out / "fleet.png"}
    with paths["replans"].open("w") as fh:
        for lr in fleet.logs:
            for m in lr.methods:
                for row in m.replans:
                    fh.write(json.dumps({"log": lr.name, **row}) + "\n")
    summary = overall(fleet)
    methods = method_rows(fleet)
    logs = log_rows(fleet)
    paths["json"].write_text(json.dumps(
        {"overall": summary, "methods": [{k: _finite(v) for k, v in r.items()} for r in methods],
         "logs": [{k: _finite(v) for k, v in r.items()} for r in logs]}, indent=1) + "\n")
    bad = [lr for lr in fleet.logs if not lr.ok]
    lines = [
        f"# Fleet replay: {summary['logs']} logs, {summary['replayed']} replayed, {summary['unreadable']} unreadable",
        "",
        f"- methods: {', '.join(fleet.methods)}; engine: {fleet.engine} ({summary['processes']} processes "
        f"replayed logs); wall time {summary['wall_s']:.1f} s for {summary['task_s_sum']:.1f} s of tasks",
        f"- logs: {summary['bytes'] / 1e6:.1f} MB, {summary['frames']} frames, {summary['log_hours']:.2f} h of "
        f"log time; {summary['aligned_logs']} written by a bridge (replayed on its job marks), "
        f"{summary['replayed'] - summary['aligned_logs']} by other programs (replayed on log time)",
        f"- damage found: {summary['damaged_logs']} logs damaged; {summary['corrupt_frames']} corrupt frames, "
        f"{summary['unknown_frames']} unknown message ids, {summary['garbage_bytes']} garbage bytes skipped, "
        f"{summary['truncated_bytes']} bytes of truncated last frames; {summary['rejected']} messages "
        f"rejected by ingestion",
        f"- replans: {summary['replans']} over all methods", "",
        "## Per method, all logs", "",
        "Costs in map units (km); `cost_diff` = replayed minus live cost of the same job "
        "(bridge logs only); `nearly_identical` = the live mission but for coordinates 1e-7° (about 1 cm) "
        "apart, from a moving threat predicted to the time of the job mark; `not_compared` = no live plan "
        "(a log not written by the bridge), no complete live mission in the log, or no replayed mission "
        "(infeasible).", "",
        markdown_table(methods, METHOD_COLUMNS), "",
        "## Per log", "",
        markdown_table([r for r in logs if "error" not in r], LOG_COLUMNS), "",
    ]
    if bad:
        lines += ["## Logs that could not be replayed", "",
                  markdown_table([{"log": lr.name, "bytes": lr.bytes, "reason": lr.error} for lr in bad],
                                 ["log", "bytes", "reason"]), ""]
    lines += ["![fleet](fleet.png)", ""]
    paths["report"].write_text("\n".join(lines))
    figure(fleet, paths["figure"])
    return paths


def figure(fleet: FleetReplay, out: Path) -> None:
    """Cost and planning-time distributions per method; per log, agreement with live and damage."""
    fig, axes = plt.subplots(2, 2, figsize=(15, 10))
    (cost_ax, ms_ax), (live_ax, dmg_ax) = axes
    per_method = {m: [r for lr in fleet.logs for mr in lr.methods if mr.method == m for r in mr.replans]
                  for m in fleet.methods}
    labels = list(per_method)
    costs = [[r["cost"] for r in rows if r["cost"] is not None] or [np.nan] for rows in per_method.values()]
    times = [[r["planning_ms"] for r in rows] or [np.nan] for rows in per_method.values()]
    cost_ax.boxplot(costs, showfliers=True)
    cost_ax.set_xticks(range(1, len(labels) + 1), labels)
    cost_ax.set_ylabel(COST_LABEL)
    cost_ax.set_title(f"cost of every replan, {sum(len(c) for c in costs)} plans")
    ms_ax.boxplot(times, showfliers=True)
    ms_ax.set_xticks(range(1, len(labels) + 1), labels)
    if any(t > 0 for ts in times for t in ts):      # a fleet without a single replan has no scale to log
        ms_ax.set_yscale("log")
    ms_ax.set_ylabel("planning time (ms)")
    ms_ax.set_title("planning time per replan")
    names = [lr.name for lr in fleet.logs]
    x = np.arange(len(names))
    first = fleet.methods[0] if fleet.methods else ""
    stacks: dict[str, list[int]] = {"identical": [], "nearly identical": [], "different": [], "not compared": []}
    for lr in fleet.logs:
        rows = next((m.replans for m in lr.methods if m.method == first), ())
        kinds = [r["live_match"] for r in rows]
        for kind in ("identical", "nearly identical", "different"):
            stacks[kind].append(kinds.count(kind))
        compared = sum(stacks[k][-1] for k in ("identical", "nearly identical", "different"))
        stacks["not compared"].append(len(kinds) - compared)
    bottom = np.zeros(len(names))
    for (label, values), color in zip(stacks.items(), ("tab:green", "yellowgreen", "tab:orange", "tab:gray")):
        live_ax.bar(x, values, bottom=bottom, color=color, label=label)
        bottom += np.array(values, dtype=float)
    for i, lr in enumerate(fleet.logs):
        if not lr.ok:
            live_ax.annotate("unreadable", (i, 0), rotation=90, ha="center", va="bottom", fontsize=7,
                             color="darkred")
    live_ax.set_title(f"{first} replans per log, compared with the live plan")
    live_ax.set_ylabel("replans")
    # beside the axes, never over a bar: and "best" costs seconds on a fleet of many logs
    live_ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    width = 0.27
    for k, (key, label) in enumerate((("corrupt_frames", "corrupt frames"), ("unknown_frames", "unknown ids"),
                                      ("garbage_bytes", "garbage bytes"))):
        dmg_ax.bar(x + (k - 1) * width, [lr.damage.get(key, 0) for lr in fleet.logs], width,
                   color=COLORS[k], label=label)
    dmg_ax.set_yscale("symlog", linthresh=1)
    dmg_ax.set_ylim(bottom=0)
    if not any(any(lr.damage.values()) for lr in fleet.logs):
        dmg_ax.set_ylim(0, 1)
        dmg_ax.text(0.5, 0.5, "no damage in any log", transform=dmg_ax.transAxes, ha="center")
    dmg_ax.set_title("damage found per log")
    dmg_ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    for ax in (live_ax, dmg_ax):
        ax.set_xticks(x, names, rotation=90, fontsize=7)
        ax.grid(alpha=0.3, axis="y")
    for ax in (cost_ax, ms_ax):
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"fleet replay: {len(fleet.logs)} logs, {fleet.engine}")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
