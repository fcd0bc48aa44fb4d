"""``lavlink bench zones``: planning round polygon no-fly zones inside an operating area.

Worlds of 10, 50 and 200 polygon zones (``configs/random-zones.toml``, its held-out reporting
seeds: no planner setting was chosen on them), n = 20, the bridge's budget of 4000 evaluations.
Per zone count:

- **feasible**: efwa-pk's plans that enter no zone and stay in the area, where dp (the exact
  reference, on the same world) found a feasible path; how many plans were infeasible although a
  free path exists (``infeasible_but_free``);
- **gap to dp**: median, p95 and worst of efwa-pk's cost above dp's optimum (both feasible);
- **gap to the bound**: how far above the certificate's lower bound (the shortest path round the
  zones, by the visibility graph of their inflated corners) efwa-pk and dp lie;
- **plan time**: efwa-pk's median and p95 wall time. The machine is shared, so every world's plan
  is timed back to back with a reference plan (paper-table1, n = 20, 4000 evaluations, a world
  without zones) and the ratio is reported too: ``ms / reference ms`` says what a quiet machine
  would show, given the reference's quiet time.

Each plan is checked against the zones segment by segment with the reference geometry
(:func:`lavlink.plan.zones.route_blocked_by`), independently of the planner's own feasibility.
dp runs on worker processes (``--workers``); the timed plans run one at a time in this process.
The figure shows one world of each size with its plan, dp's and the certificate's free path.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lavlink.bench import BenchOptions  # noqa: E402
from lavlink.bench.common import CONFIGS, PAPER, gap_pct  # noqa: E402
from lavlink.bench.report import markdown_table, write_results  # noqa: E402
from lavlink.foundations.parallel import map_tasks  # noqa: E402
from lavlink.foundations.progress import Progress  # noqa: E402
from lavlink.plan import PlanResult, plan  # noqa: E402
from lavlink.plan.figures import draw_plan, draw_zones, finish_axes  # noqa: E402
from lavlink.plan.random_zones import (  # noqa: E402
    DrawnZoneWorld,
    ZoneWorldSettings,
    draw_zone_world,
    load_zone_generator,
    reporting_seeds,
)
from lavlink.plan.scenario import Scenario, load_scenario  # noqa: E402
from lavlink.plan.zones import route_blocked_by  # noqa: E402

RANDOM_ZONES = CONFIGS / "random-zones.toml"
N = 20
BUDGET = 4000
COLUMNS = ["zones", "worlds", "dp_feasible", "feasible_where_dp", "infeasible_but_free", "zone_violations",
           "gap_median_pct", "gap_p95_pct", "gap_max_pct", "bound_gap_median_pct", "dp_bound_gap_median_pct",
           "ms_median", "ms_p95", "reference_ms_median", "time_ratio_median", "dp_s_median"]


def run(options: BenchOptions) -> list[dict[str, Any]]:
    settings = load_zone_generator(RANDOM_ZONES)
    count = options.seeds or (10 if options.quick else settings.scenarios)
    budget = options.evaluations or BUDGET
    rows, examples = measure(settings, reporting_seeds(settings, count), budget, options)
    first = settings.first_seed
    title = (f"## zones: {count} held-out worlds per zone count (seeds {first}-{first + count - 1}, "
             f"configs/random-zones.toml), n = {N}, {budget} evaluations; feasible = enters no zone and stays "
             f"in the operating area, checked segment by segment; gaps to dp where both are feasible; "
             f"bound gap = above the certificate's lower bound; ms timed back to back with the reference plan "
             f"(paper-table1, n = {N}, no zones)\n\n")
    table = markdown_table(rows, COLUMNS)
    print(title + table)
    write_results(options.out, rows, title + table)
    _figure(examples, options.out / "zones.png")
    return rows


def measure(settings: ZoneWorldSettings, seeds: list[int], budget: int, options: BenchOptions
            ) -> tuple[list[dict[str, Any]], list[tuple[Scenario, PlanResult, PlanResult]]]:
    """The table's rows for ``seeds`` (each zone count), and one example world per count."""
    worlds = [draw_zone_world(settings, c, s) for c in settings.counts for s in seeds]
    dps = map_tasks(plan_dp, worlds, workers=options.workers, scheduler=options.scheduler,
                    progress=Progress("zones: dp", len(worlds)).step)
    reference = load_scenario(PAPER)
    plan(reference, n=N, seed=0, evaluations=budget)              # loads every kernel before timing
    plan(worlds[-1].scenario, n=N, seed=0, evaluations=budget)
    progress = Progress("zones: efwa-pk", len(worlds))
    timed = []
    for w in worlds:
        timed.append(plan_timed(w, reference, budget))
        progress.step()
    rows, examples = [], []
    for c in settings.counts:
        sel = [(w, d, t) for w, d, t in zip(worlds, dps, timed) if w.count == c]
        rows.append(summarise(c, sel))
        w, d, (r, _, _, _) = sel[0]
        examples.append((w.scenario, r, d))
    return rows, examples


def plan_dp(world: DrawnZoneWorld) -> PlanResult:
    """dp, the exact reference (one task; run on workers)."""
    return plan(world.scenario, n=N, method="dp")


def plan_timed(world: DrawnZoneWorld, reference: Scenario, budget: int
               ) -> tuple[PlanResult, float, float, bool]:
    """efwa-pk on the world, timed, right after the reference plan (the same load for both), and
    the reference geometry's verdict on the plan (True: it enters a zone)."""
    t0 = time.perf_counter()
    plan(reference, n=N, seed=world.seed, evaluations=budget)
    t1 = time.perf_counter()
    result = plan(world.scenario, n=N, seed=world.seed, evaluations=budget)
    t2 = time.perf_counter()
    violates = route_blocked_by(world.scenario.zones, result.waypoints) is not None
    return result, 1000 * (t2 - t1), 1000 * (t1 - t0), violates


def summarise(count: int, sel: list[tuple[DrawnZoneWorld, PlanResult, tuple[PlanResult, float, float, bool]]]
              ) -> dict[str, Any]:
    dp_ok = np.array([d.feasible for _, d, _ in sel])
    feasible = np.array([t[0].feasible and not t[3] for _, _, t in sel])
    both = dp_ok & feasible
    gaps = np.array([gap_pct(t[0].cost, d.cost) for _, d, t in sel])
    ms = np.array([t[1] for _, _, t in sel])
    ref = np.array([t[2] for _, _, t in sel])
    bound = [t[0].gap_to_bound_pct for _, _, t in sel if t[0].feasible and np.isfinite(t[0].gap_to_bound_pct)]
    dp_bound = [d.gap_to_bound_pct for _, d, _ in sel if d.feasible and np.isfinite(d.gap_to_bound_pct)]

    def stat(values: np.ndarray | list[float], fn: Any) -> float:
        return float(fn(values)) if len(values) else float("nan")

    return {
        "experiment": "zones", "zones": count, "worlds": len(sel), "dp_feasible": int(dp_ok.sum()),
        "feasible_where_dp": float(feasible[dp_ok].mean()) if dp_ok.any() else float("nan"),
        "infeasible_but_free": int(sum(t[0].infeasible_but_free_path_exists for _, _, t in sel)),
        "zone_violations": int(sum(t[3] for _, _, t in sel)),
        "gap_median_pct": stat(gaps[both], np.median), "gap_p95_pct": stat(gaps[both], lambda v: np.percentile(v, 95)),
        "gap_max_pct": stat(gaps[both], np.max), "bound_gap_median_pct": stat(bound, np.median),
        "dp_bound_gap_median_pct": stat(dp_bound, np.median),
        "ms_median": float(np.median(ms)), "ms_p95": float(np.percentile(ms, 95)),
        "reference_ms_median": float(np.median(ref)), "time_ratio_median": float(np.median(ms / ref)),
        "dp_s_median": float(np.median([d.seconds for _, d, _ in sel])),
        "seeds": [w.seed for w, _, _ in sel],
        "gaps_pct": gaps.tolist(), "ms": ms.tolist(), "reference_ms": ref.tolist(),
    }


def _figure(examples: list[tuple[Scenario, PlanResult, PlanResult]], out: Path) -> None:
    fig, axes = plt.subplots(1, len(examples), figsize=(6.5 * len(examples), 6.5))
    for ax, (scenario, result, optimum) in zip(np.atleast_1d(axes), examples):
        draw_zones(ax, scenario.zones)
        draw_plan(ax, scenario, result, band=True, color="tab:blue")
        draw_plan(ax, scenario, optimum, band=False, color="tab:purple")
        finish_axes(ax, scenario, f"{scenario.name}: {len(scenario.zones) - 1} zones, n = {result.n}")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80, bbox_inches="tight")
    plt.close(fig)
