"""``lavlink bench static``: paper §4.2, random static threats, n = 20 and 30, on held-out seeds.

Scenarios come from ``configs/random-static.toml``'s reporting seeds (``first_seed``…; no planner
setting was tuned on them, see ``bench tune``); redraws are counted. Per method and n: feasible
rate, feasible rate where dp found a feasible path, median, 95th-percentile and worst gap to dp,
how many plans were infeasible although a threat-free path exists, the median gap to the
certificate's lower bound, median time. ``efwa-pk (paper bands)`` is the first planner (the
paper's candidate spaces) for comparison. The figure shows six scenarios as the paper's Fig. 11.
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
from lavlink.foundations.parallel import map_tasks  # noqa: E402
from lavlink.foundations.progress import Progress  # noqa: E402
from lavlink.plan import PlanResult, PriorOptions, plan  # noqa: E402
from lavlink.plan.efwa import EFWAOptions  # noqa: E402
from lavlink.plan.figures import draw_plan, draw_threats, finish_axes  # noqa: E402
from lavlink.bench.common import PAPER  # noqa: E402
from lavlink.plan.scenario import Scenario, load_scenario  # noqa: E402
from lavlink.plan.random_scenarios import (  # noqa: E402
    DrawnScenario,
    draw_scenarios,
    load_generator,
    transformed_variants,
)

SIZES = (20, 30)
METHODS = ("efwa-pk", "efwa-pk (paper bands)", "efwa", "facpso")
PAPER_BANDS = PriorOptions(band="paper", seed_grid=0)
#: the first planner's EFWA settings, which went with the paper bands
PAPER_BANDS_EFWA = EFWAOptions(fireworks=3, amplitude_init_frac=0.15)
VARIANT_COLUMNS = ["world", "n", "runs", "dp_cost", "lower_bound", "feasible_rate", "gap_median_pct",
                   "gap_max_pct"]
COLUMNS = ["method", "n", "seeds", "feasible_rate", "feasible_where_dp_rate", "infeasible_but_free",
           "gap_median_pct", "gap_p95_pct", "gap_max_pct", "bound_gap_median_pct", "cost_median",
           "seconds_median", "nfev_median"]


def run(options: BenchOptions) -> list[dict[str, Any]]:
    settings = load_generator(RANDOM_STATIC)
    count = options.seeds or (20 if options.quick else settings.scenarios)
    drawn = draw_scenarios(settings, count)
    tasks = [(d, n, options.evaluations) for d in drawn for n in SIZES]
    progress = Progress("static", len(tasks))
    per_task = map_tasks(plan_scenario, tasks, workers=options.workers, scheduler=options.scheduler,
                         progress=progress.step)
    rows: list[dict[str, Any]] = []
    figure_results: dict[str, list[PlanResult]] = {}
    for n in SIZES:
        per_scenario = [r for (_, size, _), r in zip(tasks, per_task) if size == n]
        results: dict[str, list[PlanResult]] = {m: [r[m] for r in per_scenario] for m in (*METHODS, "dp")}
        if n == SIZES[-1]:
            figure_results = results
        dp_cost = np.array([r.cost for r in results["dp"]])
        dp_ok = np.array([r.feasible for r in results["dp"]])
        for method in (*METHODS, "dp"):
            rs = results[method]
            gaps = np.array([gap_pct(r.cost, c) for r, c in zip(rs, dp_cost)])
            feasible = np.array([r.feasible for r in rs])
            bound_gaps = [r.gap_to_bound_pct for r in rs if r.feasible and np.isfinite(r.gap_to_bound_pct)]
            # gaps where both are feasible (an infeasible plan's cost says nothing about quality)
            both = feasible & dp_ok
            rows.append({
                "experiment": "static", "method": method, "n": n, "seeds": count,
                "first_seed": drawn[0].seed, "redraws": int(sum(d.redraws for d in drawn)),
                "dp_feasible_rate": float(dp_ok.mean()),
                "feasible_rate": float(feasible.mean()),
                "feasible_where_dp_rate": float(feasible[dp_ok].mean()) if dp_ok.any() else float("nan"),
                "infeasible_but_free": int(sum(r.infeasible_but_free_path_exists for r in rs)),
                "gap_median_pct": float(np.median(gaps[both])) if both.any() else float("nan"),
                "gap_p95_pct": float(np.percentile(gaps[both], 95)) if both.any() else float("nan"),
                "gap_max_pct": float(gaps[both].max()) if both.any() else float("nan"),
                "bound_gap_median_pct": float(np.median(bound_gaps)) if bound_gaps else float("nan"),
                "cost_median": float(np.median([r.cost for r in rs])),
                "seconds_median": float(np.median([r.seconds for r in rs])),
                "nfev_median": float(np.median([r.nfev for r in rs])),
            })
    # paper-table1 and hand-made variants of it (mirrored, reversed, rotated): the same optimum
    # whatever the frame, which a planner tuned on one orientation might miss
    paper = load_scenario(PAPER)
    variant_tasks = [(v, n, options.evaluations, seed) for v in (paper, *transformed_variants(paper))
                     for n in SIZES for seed in range(2 if options.quick else 5)]
    variant_runs = map_tasks(plan_variant, variant_tasks, workers=options.workers,
                             scheduler=options.scheduler, progress=Progress("static: variants",
                                                                            len(variant_tasks)).step)
    variant_rows: list[dict[str, Any]] = []
    for v in (paper, *transformed_variants(paper)):
        for n in SIZES:
            sel = [r for (sc, size, _, _), r in zip(variant_tasks, variant_runs) if sc.name == v.name and size == n]
            v_gaps = [gap_pct(r["efwa-pk"].cost, r["dp"].cost) for r in sel]
            variant_rows.append({"experiment": "static", "part": "variants", "world": v.name, "n": n,
                                 "runs": len(sel), "dp_cost": sel[0]["dp"].cost,
                                 "feasible_rate": float(np.mean([r["efwa-pk"].feasible for r in sel])),
                                 "gap_median_pct": float(np.median(v_gaps)),
                                 "gap_max_pct": float(np.max(v_gaps)),
                                 "lower_bound": sel[0]["dp"].lower_bound})
    dp_rows = [r for r in rows if r["method"] == "dp"]
    title = (f"## static: {count} held-out random scenarios (paper §4.2, seeds {drawn[0].seed}-"
             f"{drawn[-1].seed}), n = {' and '.join(map(str, SIZES))}; dp found a feasible path in "
             f"{', '.join(str(round(r['dp_feasible_rate'] * count)) for r in dp_rows)}; "
             f"{rows[0]['redraws']} draws redrawn (start or target inside a threat); gaps to dp where "
             f"both are feasible; bound gap = above the certificate's lower bound\n\n")
    table = (markdown_table(rows, COLUMNS) + "\n\nefwa-pk on paper-table1 and hand-made variants of it "
             "(seeds 0-4; gaps to dp):\n\n" + markdown_table(variant_rows, VARIANT_COLUMNS))
    print(title + table)
    write_results(options.out, rows + variant_rows, title + table)
    _figure(drawn[:6], figure_results, options.out / "static-scenarios.png")
    return rows


def plan_variant(task: tuple[Scenario, int, int | None, int]) -> dict[str, PlanResult]:
    """One hand-made world at one n and seed: efwa-pk and dp."""
    scenario, n, evaluations, seed = task
    return {"dp": plan(scenario, n=n, method="dp"),
            "efwa-pk": plan(scenario, n=n, seed=seed, evaluations=evaluations)}


def plan_scenario(task: tuple[DrawnScenario, int, int | None]) -> dict[str, PlanResult]:
    """One drawn scenario at one n, planned by dp and by every method (one task of the experiment)."""
    d, n, evaluations = task
    out = {"dp": plan(d.scenario, n=n, method="dp")}
    for method in METHODS:
        if method == "efwa-pk (paper bands)":
            out[method] = plan(d.scenario, n=n, method="efwa-pk", seed=d.seed, evaluations=evaluations,
                               prior=PAPER_BANDS, options=PAPER_BANDS_EFWA)
        else:
            out[method] = plan(d.scenario, n=n, method=method, seed=d.seed, evaluations=evaluations)
    return out


def _figure(drawn: list[DrawnScenario], results: dict[str, list[PlanResult]], out) -> None:  # type: ignore[no-untyped-def]
    fig, axes = plt.subplots(2, 3, figsize=(16, 10.5))
    for i, (ax, d) in enumerate(zip(axes.flat, drawn)):
        draw_threats(ax, d.scenario.threats)
        draw_plan(ax, d.scenario, results["efwa-pk"][i], band=True, color="tab:blue")
        draw_plan(ax, d.scenario, results["dp"][i], band=False, color="tab:purple")
        finish_axes(ax, d.scenario, f"{d.scenario.name}, n = {results['dp'][i].n}")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
