"""``lavlink bench table2``: the paper's Table 2, measured side by side on paper-table1.

For n = 10, 15, 20, the methods efwa-pk, efwa, facpso (SPEC §5 reconstruction) and dp run in one
process, seeds interleaved. Per method: median and worst cost, gap to the dp optimum, feasible rate,
median wall time and evaluations, and the time and evaluations needed to come within 0.1 % of the dp
optimum with a feasible path (from each run's convergence history, the time spent choosing the band
included), with time ratios against efwa-pk; and the certificate: the lower bound and how far above
it the plans lie. Seeds 0-19 (``bench tune`` tunes on 1000+).
"""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lavlink.bench import BenchOptions  # noqa: E402
from lavlink.bench.common import PAPER, WITHIN, gap_pct, median_reached, reach  # noqa: E402
from lavlink.bench.report import markdown_table, write_results  # noqa: E402
from lavlink.foundations.parallel import map_tasks  # noqa: E402
from lavlink.foundations.progress import Progress  # noqa: E402
from lavlink.plan import PlanResult, plan, warm_up  # noqa: E402
from lavlink.plan.scenario import load_scenario  # noqa: E402

SIZES = (10, 15, 20)
METHODS = ("efwa-pk", "efwa", "facpso")
#: The paper's Table 2 (MATLAB, Pentium 4): average seconds; compare ratios, never seconds.
PAPER_SECONDS = {("facpso", 10): 10.2, ("facpso", 15): 11.3, ("facpso", 20): 13.7,
                 ("efwa-pk", 10): 0.8, ("efwa-pk", 15): 1.2, ("efwa-pk", 20): 1.5}

COLUMNS = ["method", "n", "seeds", "cost_median", "cost_worst", "gap_median_pct", "gap_worst_pct",
           "feasible_rate", "lower_bound", "bound_gap_median_pct", "seconds_median", "nfev_median",
           "reach_rate", "reach_seconds_median", "reach_nfev_median", "reach_ratio", "paper_seconds",
           "paper_ratio"]


def summarise(experiment: str, method: str, n: int, results: list[PlanResult], optimum: float
              ) -> dict[str, Any]:
    costs = np.array([r.cost for r in results])
    reached = [reach(r, optimum * (1 + WITHIN)) for r in results]
    return {
        "experiment": experiment, "method": method, "n": n, "seeds": len(results),
        "optimum": optimum,
        "cost_median": float(np.median(costs)), "cost_worst": float(costs.max()),
        "gap_median_pct": gap_pct(float(np.median(costs)), optimum),
        "gap_worst_pct": gap_pct(float(costs.max()), optimum),
        "feasible_rate": float(np.mean([r.feasible for r in results])),
        "lower_bound": results[0].lower_bound,
        "bound_gap_median_pct": float(np.median([r.gap_to_bound_pct for r in results])),
        "seconds_median": float(np.median([r.seconds for r in results])),
        "nfev_median": float(np.median([r.nfev for r in results])),
        "reach_rate": float(np.mean([np.isfinite(s) for s, _ in reached])),
        "reach_seconds_median": median_reached([s for s, _ in reached]),
        "reach_nfev_median": median_reached([e for _, e in reached]),
    }


def plan_task(task: tuple[int, int | None, int | None]) -> dict[str, PlanResult]:
    """One task of the experiment: ``(n, seed, evaluations)`` planned by every method (methods
    interleaved, so that machine noise hits all alike), or by dp alone when ``seed`` is None."""
    n, seed, evaluations = task
    scenario = load_scenario(PAPER)
    warm_up()                # no timed plan pays for loading the compiled kernels
    if seed is None:
        return {"dp": plan(scenario, n=n, method="dp")}
    return {m: plan(scenario, n=n, method=m, seed=seed, evaluations=evaluations) for m in METHODS}


def run(options: BenchOptions) -> list[dict[str, Any]]:
    seeds = options.seeds or (5 if options.quick else 20)
    tasks = [(n, seed, options.evaluations) for n in SIZES for seed in (None, *range(seeds))]
    progress = Progress("table2", len(tasks))
    done = map_tasks(plan_task, tasks, workers=options.workers, scheduler=options.scheduler,
                     progress=progress.step)
    rows: list[dict[str, Any]] = []
    runs: dict[tuple[str, int], list[PlanResult]] = {}
    references: dict[int, PlanResult] = {}
    for (n, seed, _), results in zip(tasks, done):
        if seed is None:
            references[n] = results["dp"]
        else:
            for method, r in results.items():
                runs.setdefault((method, n), []).append(r)
    for n in SIZES:
        reference = references[n]
        optimum = reference.cost
        base = summarise("table2", "efwa-pk", n, runs[("efwa-pk", n)], optimum)
        for method in (*METHODS, "dp"):
            row = summarise("table2", method, n, runs.get((method, n), [reference]), optimum)
            if method == "dp":
                row["seeds"] = 1
            if np.isfinite(row["reach_seconds_median"]) and np.isfinite(base["reach_seconds_median"]):
                row["reach_ratio"] = row["reach_seconds_median"] / base["reach_seconds_median"]
            elif np.isfinite(base["reach_seconds_median"]):
                # not reached: it spent its whole time without getting there, a lower bound
                row["reach_ratio"] = f">{row['seconds_median'] / base['reach_seconds_median']:.1f}"
            if (method, n) in PAPER_SECONDS:
                row["paper_seconds"] = PAPER_SECONDS[(method, n)]
                row["paper_ratio"] = PAPER_SECONDS[(method, n)] / PAPER_SECONDS[("efwa-pk", n)]
            rows.append(row)
    title = (f"## table2: paper-table1, {seeds} seeds, gap to the dp optimum; reach = feasible and within "
             f"{100 * WITHIN:g} % of it; ratios against efwa-pk (facpso = SPEC §5 reconstruction); "
             f"bound = (1 - k) x the shortest threat-free length\n\n")
    table = markdown_table(rows, COLUMNS)
    print(title + table)
    write_results(options.out, rows, title + table)
    _plot(runs, {r["n"]: r["optimum"] for r in rows}, options.out / "table2-convergence.png")
    return rows


def _plot(runs: dict[tuple[str, int], list[PlanResult]], optimum: dict[int, float], out) -> None:  # type: ignore[no-untyped-def]
    fig, axes = plt.subplots(1, len(SIZES), figsize=(15, 4.2), sharey=True)
    colors = {"efwa-pk": "tab:blue", "efwa": "tab:orange", "facpso": "tab:green"}
    for ax, n in zip(axes, SIZES):
        for method in METHODS:
            for i, r in enumerate(runs[(method, n)]):
                gap = np.maximum(100 * (r.history / optimum[n] - 1), 1e-4)
                ax.plot(1000 * r.history_seconds, gap, color=colors[method], alpha=0.35, lw=0.8,
                        label=method if i == 0 else None)
        ax.axhline(100 * WITHIN, color="k", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("wall time (ms)")
        ax.set_title(f"paper-table1, n = {n}")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("gap to the dp optimum (%)")
    axes[0].legend()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
