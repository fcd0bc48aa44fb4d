"""``lavlink bench planner``: EFWA on prior knowledge against plain EFWA on paper-table1.

For n = 10, 15, 20 and each method, over S seeds run side by side in one process: median and worst
cost, gap to the SPEC's reference optimum J*, feasible rate, median wall time and evaluations, and the
time and evaluations each run needed to come within 0.1 % of J* (from its convergence history).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lavlink.bench import BenchOptions  # noqa: E402
from lavlink.bench.report import Progress, markdown_table, write_results  # noqa: E402
from lavlink.plan import PlanResult, plan  # noqa: E402
from lavlink.scenario import load_scenario  # noqa: E402

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper-table1.toml"
#: SPEC §6: exact DP over an ordinate grid, polished (the shortest threat-free coded path).
J_STAR = {10: 73.610, 15: 73.544, 20: 73.540, 30: 73.484}
WITHIN = 0.001


def reach(result: PlanResult, target: float) -> tuple[float, float]:
    """(seconds, evaluations) at the first generation whose best is within ``target``; NaN if never."""
    hit = np.nonzero(result.history <= target)[0]
    if hit.size == 0:
        return float("nan"), float("nan")
    return float(result.history_seconds[hit[0]]), float(result.history_nfev[hit[0]])


def _median(values: list[float]) -> float:
    """Median with "never reached" counted as infinitely late; NaN when that median is infinite."""
    med = float(np.median([v if np.isfinite(v) else np.inf for v in values]))
    return med if np.isfinite(med) else float("nan")


def summarise(experiment: str, method: str, n: int, results: list[PlanResult], j_star: float
              ) -> dict[str, Any]:
    costs = np.array([r.cost for r in results])
    reached = [reach(r, j_star * (1 + WITHIN)) for r in results]
    return {
        "experiment": experiment, "method": method, "n": n, "seeds": len(results),
        "cost_median": float(np.median(costs)), "cost_worst": float(costs.max()),
        "gap_median_pct": float(100 * (np.median(costs) / j_star - 1)),
        "gap_worst_pct": float(100 * (costs.max() / j_star - 1)),
        "feasible_rate": float(np.mean([r.feasible for r in results])),
        "seconds_median": float(np.median([r.seconds for r in results])),
        "nfev_median": float(np.median([r.nfev for r in results])),
        "reach_rate": float(np.mean([np.isfinite(s) for s, _ in reached])),
        "reach_seconds_median": _median([s for s, _ in reached]),
        "reach_nfev_median": _median([e for _, e in reached]),
    }


COLUMNS = ["method", "n", "seeds", "cost_median", "cost_worst", "gap_median_pct", "feasible_rate",
           "seconds_median", "nfev_median", "reach_rate", "reach_seconds_median", "reach_nfev_median",
           "time_ratio"]


def run(options: BenchOptions) -> list[dict[str, Any]]:
    scenario = load_scenario(PAPER)
    seeds = options.seeds or (5 if options.quick else 20)
    methods = ("efwa-pk", "efwa")
    sizes = (10, 15, 20)
    rows: list[dict[str, Any]] = []
    runs: dict[tuple[str, int], list[PlanResult]] = {}
    progress = Progress("planner", len(methods) * len(sizes) * seeds)
    for n in sizes:
        for seed in range(seeds):
            for method in methods:        # interleaved, so that machine noise hits both alike
                runs.setdefault((method, n), []).append(plan(scenario, n=n, method=method, seed=seed))
                progress.step(f"n={n}")
    for n in sizes:
        base = summarise("planner", "efwa-pk", n, runs[("efwa-pk", n)], J_STAR[n])
        for method in methods:
            row = summarise("planner", method, n, runs[(method, n)], J_STAR[n])
            row["time_ratio"] = row["seconds_median"] / base["seconds_median"]
            rows.append(row)
    table = markdown_table(rows, COLUMNS)
    title = (f"## planner: paper-table1, {seeds} seeds; gap to SPEC J*; reach = within "
             f"{100 * WITHIN:g} % of J*\n\n")
    print(title + table)
    write_results(options.out, rows, title + table)
    _plot(runs, options.out / "planner-convergence.png")
    return rows


def _plot(runs: dict[tuple[str, int], list[PlanResult]], out: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), sharey=True)
    for ax, n in zip(axes, (10, 15, 20)):
        for method, color in (("efwa-pk", "tab:blue"), ("efwa", "tab:orange")):
            for i, r in enumerate(runs[(method, n)]):
                ax.plot(1000 * r.history_seconds, 100 * (r.history / J_STAR[n] - 1), color=color,
                        alpha=0.35, lw=0.8, label=method if i == 0 else None)
        ax.axhline(100 * WITHIN, color="k", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("wall time (ms)")
        ax.set_title(f"paper-table1, n = {n}")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("gap to J* (%)")
    axes[0].legend()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
