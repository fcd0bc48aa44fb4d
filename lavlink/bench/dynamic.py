"""``lavlink bench dynamic``: moving threats, warm-started replans against cold ones, paired;
and the bridge's first replan in a fresh process (cold start of the compiled kernels).

Two parts, each seed giving the paper's threats random constant velocities:

- **paper §4.3**: 20 steps, n = 20 shrinking by one dimension a step, 3000 evaluations a replan.
- **bridge**: what the bridge does on every world change: n stays 20, 4000 evaluations.

The vehicle flies the warm plans; at every step the same world is also planned cold, the two back
to back in alternating order (:func:`lavlink.plan.dynamic.replan_paired`), and each is checked
against the dp optimum of that world. An earlier version flew warm and cold as separate tasks on
separate paths; with 3 seeds (``--quick``) a burst of load from another process during one task
moved a variant's median (15.6 against 11.9 ms) although re-runs and paired runs showed no
difference: pairing on one world and alternating the order removes both the load and the world
from the comparison. Every task also plans once before timing anything (the first call in a
process loads the compiled kernels).

**Cold start**: a fresh Python process imports lavlink and makes one plan (n = 20, 4000
evaluations), with numba's cache already on disk and with an empty one (``NUMBA_CACHE_DIR`` a new
directory: everything compiles); import and first-plan seconds are measured inside the process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lavlink.bench import BenchOptions  # noqa: E402
from lavlink.bench.common import PAPER, gap_pct  # noqa: E402
from lavlink.bench.report import markdown_table, write_results  # noqa: E402
from lavlink.foundations.parallel import map_tasks  # noqa: E402
from lavlink.foundations.progress import Progress  # noqa: E402
from lavlink.plan import PlanResult, plan, warm_up  # noqa: E402
from lavlink.plan.dynamic import (  # noqa: E402
    WARM_COLD,
    PairedStep,
    Variants,
    replan_paired,
    with_random_velocities,
)
from lavlink.plan.planner import WARM_REPLAN  # noqa: E402
from lavlink.plan.figures import draw_plan, draw_threats, finish_axes  # noqa: E402
from lavlink.plan.scenario import load_scenario  # noqa: E402

STEPS, N = 20, 20
#: part -> (evaluations per replan, dimensions shrink by one a step, variants; the first is flown)
PARTS: dict[str, tuple[int, bool, Variants]] = {
    "paper §4.3": (3000, True, WARM_COLD),
    "bridge": (4000, False, {"warm": (True, None), "cold": (False, None),
                             "warm, stall 10": (True, WARM_REPLAN)}),
}
MAX_SPEED = 1.0   # map units per step
#: The paper's Table 3 (seconds per step, MATLAB, Pentium 4).
PAPER_STEP_SECONDS = (3.0, 2.7, 2.9, 2.7, 2.6, 2.3, 2.1, 1.9, 1.8, 1.7,
                      1.5, 1.4, 1.3, 1.6, 1.4, 1.4, 1.0, 0.8, 0.6, 0.5)
COLUMNS = ["part", "variant", "seeds", "replans", "feasible_rate", "dp_feasible_rate", "infeasible_but_free",
           "gap_median_pct", "gap_p95_pct", "seconds_median", "seconds_p95", "nfev_median"]
PAIRED_COLUMNS = ["part", "variant", "replans", "warm_minus_cold_ms_median", "warm_faster_rate",
                  "warm_minus_cold_gap_median_pct", "warm_better_rate", "warm_worse_by_over_0.1pct"]
STEP_COLUMNS = ["step", "dims", "warm_ms_median", "cold_ms_median", "warm_gap_median_pct",
                "cold_gap_median_pct", "paper_seconds"]


def fly_task(task: tuple[str, int, int, int]) -> tuple[list[PairedStep], list[PlanResult]]:
    """One task: ``(part, seed, steps, evaluations)`` flown with paired warm/cold replans, and
    the dp optimum of every step's world."""
    part, seed, steps_count, budget = task
    _, shrink, variants = PARTS[part]
    scenario = with_random_velocities(load_scenario(PAPER), seed, MAX_SPEED)
    warm_up()                # nothing timed pays for loading the compiled kernels
    steps = replan_paired(scenario, steps_count, N, seed=seed, evaluations=budget, shrink=shrink,
                          variants=variants)
    return steps, [plan(s.scenario, n=s.warm.n, method="dp") for s in steps]


_COLD_START = """
import json, time
t0 = time.perf_counter()
from lavlink.plan import plan
from lavlink.plan.scenario import load_scenario
t1 = time.perf_counter()
scenario = load_scenario({paper!r})
t2 = time.perf_counter()
plan(scenario, n=20, evaluations=4000, seed=0)
t3 = time.perf_counter()
plan(scenario, n=20, evaluations=4000, seed=1)
t4 = time.perf_counter()
print(json.dumps({{"import_s": t1 - t0, "first_plan_s": t3 - t2, "second_plan_s": t4 - t3}}))
"""
COLD_COLUMNS = ["cache", "runs", "import_s_median", "first_plan_s_median", "second_plan_s_median"]


def cold_start_task(task: tuple[str, int]) -> dict[str, Any]:
    """One fresh process: ``(cache, repeat)``. "on disk": numba's own cache, filled first by an
    untimed run (``repeat`` < 0: trust that it is filled, as after any plan on this machine);
    "empty": a new NUMBA_CACHE_DIR, so every kernel compiles."""
    cache, repeat = task
    code = _COLD_START.format(paper=str(PAPER))
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ)
        if cache == "empty":
            env["NUMBA_CACHE_DIR"] = tmp
        elif repeat >= 0:
            subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
        done = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                              text=True)
    out: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    out["cache"] = cache
    return out


def run(options: BenchOptions) -> list[dict[str, Any]]:
    seeds = options.seeds or (3 if options.quick else 10)
    steps_count = min(options.steps or STEPS, N)
    tasks = [(part, seed, steps_count, options.evaluations or budget)
             for seed in range(seeds) for part, (budget, _, _) in PARTS.items()]
    progress = Progress("dynamic", len(tasks))
    done = map_tasks(fly_task, tasks, workers=options.workers, scheduler=options.scheduler,
                     progress=progress.step)
    rows: list[dict[str, Any]] = []
    paired_rows: list[dict[str, Any]] = []
    per_step: list[dict[str, Any]] = []
    first_paper_run: list[PairedStep] = []
    for part in PARTS:
        runs = [(steps, optima) for (p, _, _, _), (steps, optima) in zip(tasks, done) if p == part]
        if part == "paper §4.3" and runs:
            first_paper_run = runs[0][0]
        steps = [s for run_, _ in runs for s in run_]
        optima = [o for _, run_ in runs for o in run_]
        names = list(PARTS[part][2])
        gaps = {v: np.array([gap_pct(s.results[v].cost, o.cost) for s, o in zip(steps, optima)])
                for v in names}
        for variant in names:
            results = [s.results[variant] for s in steps]
            seconds = np.array([r.seconds for r in results])
            rows.append({
                "experiment": "dynamic", "part": part, "method": "efwa-pk", "variant": variant, "n": N,
                "seeds": seeds, "replans": len(results),
                "feasible_rate": float(np.mean([r.feasible for r in results])),
                "dp_feasible_rate": float(np.mean([o.feasible for o in optima])),
                "infeasible_but_free": int(sum(r.infeasible_but_free_path_exists for r in results)),
                "gap_median_pct": float(np.median(gaps[variant])),
                "gap_p95_pct": float(np.percentile(gaps[variant], 95)),
                "cost_median": float(np.median([r.cost for r in results])),
                "seconds_median": float(np.median(seconds)), "seconds_p95": float(np.percentile(seconds, 95)),
                "nfev_median": float(np.median([r.nfev for r in results])),
            })
        for variant in (v for v in names if v != "cold"):
            dt = np.array([s.results[variant].seconds - s.cold.seconds for s in steps])
            dgap = gaps[variant] - gaps["cold"]
            paired_rows.append({
                "experiment": "dynamic", "part": part, "variant": f"{variant} - cold", "replans": len(steps),
                "warm_minus_cold_ms_median": 1000 * float(np.median(dt)),
                "warm_faster_rate": float(np.mean(dt < 0)),
                "warm_minus_cold_gap_median_pct": float(np.median(dgap)),
                "warm_better_rate": float(np.mean(dgap < 0)),
                "warm_worse_by_over_0.1pct": int(np.sum(dgap > 0.1)),
            })
        if part == "paper §4.3":
            for i in range(steps_count):
                at = [(s, o) for run_, opt in runs for s, o in zip(run_, opt) if s.step == i + 1]
                if not at:
                    continue
                per_step.append({
                    "step": i + 1, "dims": N - i,
                    "warm_ms_median": 1000 * float(np.median([s.warm.seconds for s, _ in at])),
                    "cold_ms_median": 1000 * float(np.median([s.cold.seconds for s, _ in at])),
                    "warm_gap_median_pct": float(np.median([gap_pct(s.warm.cost, o.cost) for s, o in at])),
                    "cold_gap_median_pct": float(np.median([gap_pct(s.cold.cost, o.cost) for s, o in at])),
                    "paper_seconds": PAPER_STEP_SECONDS[i],
                })
    # --quick (the smoke test): one run with the cache on disk; compiling everything takes seconds
    caches = ("on disk",) if options.quick else ("on disk", "empty")
    cold_tasks = [("on disk", -1)] if options.quick else [(c, i) for i in range(5) for c in caches]
    cold = map_tasks(cold_start_task, cold_tasks, workers=options.workers, scheduler=options.scheduler,
                     progress=Progress("dynamic: cold start", len(cold_tasks)).step)
    cold_rows = []
    for cache in caches:
        sel = [c for c in cold if c["cache"] == cache]
        cold_rows.append({"experiment": "dynamic", "part": "cold start", "variant": f"cache {cache}",
                          "cache": cache, "runs": len(sel),
                          **{f"{k}_median": float(np.median([c[k] for c in sel]))
                             for k in ("import_s", "first_plan_s", "second_plan_s")}})
    title = (f"## dynamic: moving threats, {seeds} seeds x {steps_count} steps, n = {N}; paper §4.3 "
             f"(dimensions shrink, {PARTS['paper §4.3'][0]} evaluations) and bridge replans (n stays "
             f"{N}, {PARTS['bridge'][0]} evaluations); threat speeds U[0, {MAX_SPEED}] units/step; every "
             f"variant planned on the same world back to back (rotating order), the first one flown; "
             f"gaps to the dp optimum of each world\n\n")
    md = (title + markdown_table(rows, COLUMNS) + "\n\nPaired (warm - cold, same world):\n\n"
          + markdown_table(paired_rows, PAIRED_COLUMNS) + "\n\nPer step, paper §4.3 (Table 3 shape):\n\n"
          + markdown_table(per_step, STEP_COLUMNS)
          + "\n\nCold start: a fresh process imports lavlink and plans twice (n = 20, 4000 "
          "evaluations), numba's cache on disk or empty:\n\n" + markdown_table(cold_rows, COLD_COLUMNS))
    print(md)
    write_results(options.out, rows + paired_rows + cold_rows, md)
    if first_paper_run:
        _figure(first_paper_run, options.out / "dynamic-steps.png")
    return rows + paired_rows + cold_rows


def _figure(steps: list[PairedStep], out) -> None:  # type: ignore[no-untyped-def]
    fig, axes = plt.subplots(1, 4, figsize=(20, 5.4))
    flown = np.array([s.scenario.start for s in steps])
    for ax, index in zip(axes, [i for i in (0, 5, 10, 15) if i < len(steps)] or [0]):
        s = steps[index]
        draw_threats(ax, s.scenario.threats)
        for t in s.scenario.threats:
            ax.arrow(*t.position, *(3 * np.array(t.velocity)), head_width=1.2, color="darkred")
        draw_plan(ax, s.scenario, s.warm, band=True)
        ax.plot(flown[: index + 1, 0], flown[: index + 1, 1], "k-", lw=2, label="flown")
        finish_axes(ax, s.scenario, f"step {s.step}: {s.warm.n} dims, {1000 * s.warm.seconds:.1f} ms")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=85, bbox_inches="tight")
    plt.close(fig)
