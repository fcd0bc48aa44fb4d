"""``lavlink bench static``: paper §4.2, random static threats, n = 30.

Scenarios come from ``configs/random-static.toml`` (seeded; redraws counted). Per method: feasible
rate, feasible rate where dp found a feasible path, median and 95th-percentile gap to dp, median
time. The figure shows six scenarios as the paper's Fig. 11 does.
"""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lavlink.bench import BenchOptions  # noqa: E402
from lavlink.bench.common import RANDOM_STATIC, gap_pct  # noqa: E402
from lavlink.bench.report import markdown_table, write_results  # noqa: E402
from lavlink.parallel import map_tasks  # noqa: E402
from lavlink.progress import Progress  # noqa: E402
from lavlink.plan import PlanResult, plan  # noqa: E402
from lavlink.plot import draw_plan, draw_threats, finish_axes  # noqa: E402
from lavlink.scenario_gen import DrawnScenario, draw_scenarios, load_generator  # noqa: E402

METHODS = ("efwa-pk", "efwa", "facpso")
COLUMNS = ["method", "n", "seeds", "feasible_rate", "feasible_where_dp_rate", "gap_median_pct",
           "gap_p95_pct", "cost_median", "seconds_median", "nfev_median"]


def run(options: BenchOptions) -> list[dict[str, Any]]:
    settings = load_generator(RANDOM_STATIC)
    count = options.seeds or (20 if options.quick else settings.scenarios)
    n = settings.planner.n
    drawn = draw_scenarios(settings, count)
    progress = Progress("static", count)
    per_scenario = map_tasks(plan_scenario, [(d, n, options.evaluations) for d in drawn],
                             workers=options.workers, scheduler=options.scheduler, progress=progress.step)
    results: dict[str, list[PlanResult]] = {m: [r[m] for r in per_scenario] for m in (*METHODS, "dp")}
    dp_cost = np.array([r.cost for r in results["dp"]])
    dp_ok = np.array([r.feasible for r in results["dp"]])
    rows = []
    for method in (*METHODS, "dp"):
        rs = results[method]
        gaps = np.array([gap_pct(r.cost, c) for r, c in zip(rs, dp_cost)])
        feasible = np.array([r.feasible for r in rs])
        rows.append({
            "experiment": "static", "method": method, "n": n, "seeds": count,
            "redraws": int(sum(d.redraws for d in drawn)),
            "dp_feasible_rate": float(dp_ok.mean()),
            "feasible_rate": float(feasible.mean()),
            "feasible_where_dp_rate": float(feasible[dp_ok].mean()) if dp_ok.any() else float("nan"),
            "gap_median_pct": float(np.median(gaps)), "gap_p95_pct": float(np.percentile(gaps, 95)),
            "cost_median": float(np.median([r.cost for r in rs])),
            "seconds_median": float(np.median([r.seconds for r in rs])),
            "nfev_median": float(np.median([r.nfev for r in rs])),
        })
    title = (f"## static: {count} random scenarios (paper §4.2), n = {n}; dp found a feasible path in "
             f"{int(dp_ok.sum())}; {rows[0]['redraws']} draws redrawn (start or target inside a "
             f"threat); gaps to dp\n\n")
    table = markdown_table(rows, COLUMNS)
    print(title + table)
    write_results(options.out, rows, title + table)
    _figure(drawn[:6], results, options.out / "static-scenarios.png")
    return rows


def plan_scenario(task: tuple[DrawnScenario, int, int | None]) -> dict[str, PlanResult]:
    """One drawn scenario planned by dp and by every method (one task of the experiment)."""
    d, n, evaluations = task
    out = {"dp": plan(d.scenario, n=n, method="dp")}
    for method in METHODS:
        out[method] = plan(d.scenario, n=n, method=method, seed=d.seed, evaluations=evaluations)
    return out


def _figure(drawn: list[DrawnScenario], results: dict[str, list[PlanResult]], out) -> None:  # type: ignore[no-untyped-def]
    fig, axes = plt.subplots(2, 3, figsize=(16, 10.5))
    for i, (ax, d) in enumerate(zip(axes.flat, drawn)):
        draw_threats(ax, d.scenario.threats)
        draw_plan(ax, d.scenario, results["efwa-pk"][i], band=True, color="tab:blue")
        draw_plan(ax, d.scenario, results["dp"][i], band=False, color="tab:purple")
        finish_axes(ax, d.scenario, f"{d.scenario.name}")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
