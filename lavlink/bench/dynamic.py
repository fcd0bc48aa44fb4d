"""``lavlink bench dynamic``: paper §4.3, moving threats, 20 steps, n = 20.

Each seed gives the paper's threats random constant velocities; the vehicle replans at every step
(warm-started from the previous plan, and cold for comparison), each plan checked against the
threats where they are at its own step and compared with the dp optimum of that step.
"""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lavlink.bench import BenchOptions  # noqa: E402
from lavlink.bench.common import PAPER, gap_pct  # noqa: E402
from lavlink.bench.report import markdown_table, write_results  # noqa: E402
from lavlink.parallel import map_tasks  # noqa: E402
from lavlink.progress import Progress  # noqa: E402
from lavlink.plan import PlanResult, plan  # noqa: E402
from lavlink.plan.dynamic import DynamicStep, replan_dynamic, with_random_velocities  # noqa: E402
from lavlink.plot import draw_plan, draw_threats, finish_axes  # noqa: E402
from lavlink.scenario import load_scenario  # noqa: E402

STEPS, N = 20, 20
EVALUATIONS = 3000
MAX_SPEED = 1.0   # map units per step
#: The paper's Table 3 (seconds per step, MATLAB, Pentium 4).
PAPER_STEP_SECONDS = (3.0, 2.7, 2.9, 2.7, 2.6, 2.3, 2.1, 1.9, 1.8, 1.7,
                      1.5, 1.4, 1.3, 1.6, 1.4, 1.4, 1.0, 0.8, 0.6, 0.5)
COLUMNS = ["variant", "seeds", "steps", "feasible_rate", "dp_feasible_rate", "gap_median_pct",
           "gap_p95_pct", "seconds_median", "seconds_p95", "nfev_median"]
STEP_COLUMNS = ["step", "dims", "warm_ms_median", "cold_ms_median", "warm_gap_median_pct",
                "cold_gap_median_pct", "paper_seconds"]


def fly_task(task: tuple[int, str, int, int]) -> tuple[list[DynamicStep], list[PlanResult]]:
    """One task of the experiment: ``(seed, variant, steps, evaluations)`` flown, and the dp
    optimum of every step's world (the worlds differ: each variant flies its own path)."""
    seed, variant, steps_count, budget = task
    scenario = with_random_velocities(load_scenario(PAPER), seed, MAX_SPEED)
    steps = replan_dynamic(scenario, steps_count, N, seed=seed, evaluations=budget, warm=variant == "warm")
    return steps, [plan(s.scenario, n=s.result.n, method="dp") for s in steps]


def run(options: BenchOptions) -> list[dict[str, Any]]:
    seeds = options.seeds or (3 if options.quick else 10)
    steps_count = min(options.steps or STEPS, N)
    budget = options.evaluations or EVALUATIONS
    tasks = [(seed, variant, steps_count, budget) for seed in range(seeds) for variant in ("warm", "cold")]
    progress = Progress("dynamic", len(tasks))
    done = map_tasks(fly_task, tasks, workers=options.workers, scheduler=options.scheduler,
                     progress=progress.step)
    runs: dict[str, list[list[DynamicStep]]] = {"warm": [], "cold": []}
    optimum: dict[str, list[PlanResult]] = {"warm": [], "cold": []}
    for (_, variant, _, _), (steps, optima) in zip(tasks, done):
        runs[variant].append(steps)
        optimum[variant].extend(optima)
    rows: list[dict[str, Any]] = []
    for variant, all_steps in runs.items():
        steps = [s for run_ in all_steps for s in run_]
        gaps = [gap_pct(s.result.cost, o.cost) for s, o in zip(steps, optimum[variant])]
        seconds = np.array([s.result.seconds for s in steps])
        rows.append({
            "experiment": "dynamic", "method": "efwa-pk", "variant": variant, "n": N, "seeds": seeds,
            "steps": steps_count, "feasible_rate": float(np.mean([s.result.feasible for s in steps])),
            "dp_feasible_rate": float(np.mean([o.feasible for o in optimum[variant]])),
            "gap_median_pct": float(np.median(gaps)), "gap_p95_pct": float(np.percentile(gaps, 95)),
            "cost_median": float(np.median([s.result.cost for s in steps])),
            "gap_by_step": [float(np.median(gaps[i::steps_count])) for i in range(steps_count)],
            "seconds_median": float(np.median(seconds)), "seconds_p95": float(np.percentile(seconds, 95)),
            "nfev_median": float(np.median([s.result.nfev for s in steps])),
        })
    per_step = []
    for i in range(steps_count):
        per_step.append({
            "step": i + 1, "dims": N - i,
            "warm_ms_median": 1000 * float(np.median([r[i].result.seconds for r in runs["warm"]])),
            "cold_ms_median": 1000 * float(np.median([r[i].result.seconds for r in runs["cold"]])),
            "warm_gap_median_pct": rows[0]["gap_by_step"][i],
            "cold_gap_median_pct": rows[1]["gap_by_step"][i],
            "paper_seconds": PAPER_STEP_SECONDS[i],
        })
    title = (f"## dynamic: paper §4.3, {seeds} seeds x {steps_count} steps, n = {N}, {budget} "
             f"evaluations per replan, threat speeds U[0, {MAX_SPEED}] units/step; gaps to the dp "
             f"optimum of each step\n\n")
    md = title + markdown_table(rows, COLUMNS) + "\n\nPer step (Table 3 shape):\n\n" + \
        markdown_table(per_step, STEP_COLUMNS)
    print(md)
    write_results(options.out, rows, md)
    _figure(runs["warm"][0], options.out / "dynamic-steps.png")
    return rows


def _figure(steps: list[DynamicStep], out) -> None:  # type: ignore[no-untyped-def]
    fig, axes = plt.subplots(1, 4, figsize=(20, 5.4))
    flown = np.array([s.scenario.start for s in steps])
    for ax, index in zip(axes, [i for i in (0, 5, 10, 15) if i < len(steps)] or [0]):
        s = steps[index]
        draw_threats(ax, s.scenario.threats)
        for t in s.scenario.threats:
            ax.arrow(*t.position, *(3 * np.array(t.velocity)), head_width=1.2, color="darkred")
        draw_plan(ax, s.scenario, s.result, band=True)
        ax.plot(flown[: index + 1, 0], flown[: index + 1, 1], "k-", lw=2, label="flown")
        finish_axes(ax, s.scenario, f"step {s.step}: {s.result.n} dims, {1000 * s.result.seconds:.0f} ms")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=85, bbox_inches="tight")
    plt.close(fig)
