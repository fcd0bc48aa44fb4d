"""``lavlink bench tune``: the measurements behind every efwa-pk setting, on tuning seeds only.

Reproduces the figures of ``docs/planner-decisions.md``. Tuning worlds are the random §4.2 worlds
of ``configs/random-static.toml``'s *tuning* seeds (disjoint from the seeds ``bench static``
reports on; :func:`lavlink.plan.random_scenarios.tuning_seeds` refuses an overlap) and paper-table1 with
run seeds 1000+ (``bench table2`` reports seeds 0-19).

Two parts, both through :func:`lavlink.foundations.parallel.map_tasks` (one task per world and n):

- **bands** (D2): how much worse the best path inside a band is than the global optimum (dp over
  the naive box), for the paper's candidate spaces (chosen by mid-seed, best by in-band optimum,
  chosen and widened by 2 ΔL), for the band round the shortest threat-free path (±0.5, 1, 2 ΔL),
  round the free path of circles grown by a step's sagitta, and for the planner's choice.
- **settings** (D3): efwa-pk with each candidate setting, one factor at a time round the default,
  at the bridge's budget of 4000 evaluations: median and p95 gap to the optimum, feasible rate,
  and the evaluations needed to come within 0.1 % (feasible).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from lavlink.bench import BenchOptions
from lavlink.bench.common import PAPER, RANDOM_STATIC, WITHIN, gap_pct, reach
from lavlink.bench.report import markdown_table, write_results
from lavlink.foundations.parallel import map_tasks
from lavlink.plan import PlanResult, PriorOptions, plan
from lavlink.plan.dp import DPOptions, dp
from lavlink.plan.efwa import EFWAOptions
from lavlink.plan.objective import PathObjective
from lavlink.plan.planner import (
    PATH_EFWA,
    PRIOR,
    efwa_pk_space,
    certificate,
    free_path,
    naive_bounds,
    threats_in_frame,
)
from lavlink.plan.prior import free_path_space, prior_space
from lavlink.foundations.progress import Progress
from lavlink.plan.scenario import Scenario, load_scenario
from lavlink.plan.random_scenarios import draw_scenario, load_generator, tuning_seeds

SIZES = (20, 30)
BUDGET = 4000
PAPER_RUN_SEEDS = range(1000, 1016)
IN_BAND = DPOptions(grid=41)

BAND_VARIANTS = ("paper: cheapest mid-seed", "paper: best in-band optimum", "paper: mid-seed, +-2 dL",
                 "free path +-0.5 dL", "free path +-1 dL", "free path +-2 dL",
                 "free path, grown circles, +-1 dL", "planner: ranked free-path bands")


@dataclass(frozen=True)
class Setting:
    """One candidate efwa-pk setting."""

    name: str
    prior: PriorOptions
    efwa: EFWAOptions


#: The first planner: the paper's candidate spaces, 3 fireworks, A_init 15 %.
BEFORE = Setting("before (paper bands, 3 fw, A_init 15 %)",
                 PriorOptions(band="paper", seed_grid=0), EFWAOptions(fireworks=3, amplitude_init_frac=0.15))
DEFAULT = Setting("default", PRIOR, PATH_EFWA)
SETTINGS: tuple[Setting, ...] = (
    BEFORE,
    DEFAULT,
    Setting("the first EFWA (3 fw, A_init 15 %)", PRIOR,
            replace(PATH_EFWA, fireworks=3, amplitude_init_frac=0.15)),
    Setting("fireworks 2", PRIOR, replace(PATH_EFWA, fireworks=2)),
    Setting("fireworks 3", PRIOR, replace(PATH_EFWA, fireworks=3)),
    Setting("fireworks 8", PRIOR, replace(PATH_EFWA, fireworks=8)),
    Setting("A_init 1 %", PRIOR, replace(PATH_EFWA, amplitude_init_frac=0.01)),
    Setting("A_init 5 %", PRIOR, replace(PATH_EFWA, amplitude_init_frac=0.05)),
    Setting("A_init 15 %", PRIOR, replace(PATH_EFWA, amplitude_init_frac=0.15)),
    Setting("band +-0.5 dL", replace(PRIOR, band_steps=0.5), PATH_EFWA),
    Setting("band +-2 dL", replace(PRIOR, band_steps=2.0), PATH_EFWA),
    Setting("no grown-circle band", replace(PRIOR, grow=False), PATH_EFWA),
    Setting("no certificate check", replace(PRIOR, suspect_gap_pct=None), PATH_EFWA),
    Setting("no in-band seed (first free-path band)", replace(PRIOR, seed_grid=0), PATH_EFWA),
    Setting("in-band seed grid 9", replace(PRIOR, seed_grid=9), PATH_EFWA),
    Setting("in-band seed grid 25", replace(PRIOR, seed_grid=25), PATH_EFWA),
)

BAND_COLUMNS = ["band", "n", "worlds", "loss_median_pct", "loss_p95_pct", "loss_max_pct",
                "worlds_losing_over_0.01pct", "no_feasible_in_band"]
SETTING_COLUMNS = ["setting", "group", "runs", "gap_median_pct", "gap_p95_pct", "gap_max_pct",
                   "feasible_rate", "reach_rate", "reach_nfev_median", "seconds_median"]


def _world(seed: int | None) -> Scenario:
    if seed is None:
        return load_scenario(PAPER)
    return draw_scenario(load_generator(RANDOM_STATIC), seed).scenario


def band_task(task: tuple[int, int]) -> dict[str, Any]:
    """One world and n: the global optimum and the loss of each band variant (dp inside it)."""
    seed, n = task
    scenario = _world(seed)
    objective = PathObjective.build(scenario.start, scenario.target, scenario.threats, n)
    length = objective.frame.length
    delta = length / (n + 1)
    best = dp(objective, naive_bounds(length, n))
    threats = threats_in_frame(objective)
    chosen, candidates, mids = prior_space(threats, length, n, objective)

    def in_band(bounds: np.ndarray) -> tuple[float, bool]:
        r = dp(objective, bounds, IN_BAND)
        return r.fun, r.feasible

    bands: dict[str, np.ndarray | None] = {
        "paper: cheapest mid-seed": chosen.bounds,
        "paper: mid-seed, +-2 dL": chosen.bounds + np.array([-2 * delta, 2 * delta]),
    }
    path = free_path(scenario)
    along, cross = objective.frame.to_frame(path.points) if path.exists else (np.zeros(0), np.zeros(0))
    for w in (0.5, 1, 2):
        space = free_path_space(along, cross, length, n, w) if path.exists else None
        bands[f"free path +-{w:g} dL"] = None if space is None else space.bounds
    grown = free_path(scenario, n)
    space = None
    if grown.exists:
        space = free_path_space(*objective.frame.to_frame(grown.points), length, n, PRIOR.band_steps)
    bands["free path, grown circles, +-1 dL"] = None if space is None else space.bounds
    cert = certificate(scenario, objective.k)
    chosen_band, _, _ = efwa_pk_space(scenario, objective, cert, PRIOR)
    bands["planner: ranked free-path bands"] = chosen_band.bounds
    # would the certificate check fire (the free-path bands' best grid path > 1 % above the bound)?
    _, unchecked, _ = efwa_pk_space(scenario, objective, cert, replace(PRIOR, suspect_gap_pct=None))
    seed_cost, seed_bad = objective.evaluate(unchecked[:1])
    suspect = bool(cert.free_path_exists and PRIOR.suspect_gap_pct is not None and not seed_bad[0]
                   and seed_cost[0] > cert.lower_bound * (1 + PRIOR.suspect_gap_pct / 100))
    losses: dict[str, tuple[float, bool]] = {}
    for name, bounds in bands.items():
        losses[name] = in_band(bounds) if bounds is not None else (np.inf, False)
    # the best paper candidate by its own in-band optimum (feasibility first)
    results = [in_band(c.bounds) for c in candidates]
    feasible = [f for f, ok in results if ok]
    losses["paper: best in-band optimum"] = (min(feasible), True) if feasible else (np.inf, False)
    deviation = float("nan")
    if path.exists:
        centre = np.interp(objective.frame.abscissae(n), along, cross)
        deviation = float(np.abs(best.x - centre).max() / delta)
    return {"seed": seed, "n": n, "optimum": best.fun, "optimum_feasible": best.feasible,
            "deviation_steps": deviation, "suspect": suspect,
            "bands": {k: (float(v[0]), bool(v[1])) for k, v in losses.items()}}


def settings_task(task: tuple[int | None, int, float, tuple[int, ...], int]) -> list[dict[str, Any]]:
    """One world and n: every setting, run seeds interleaved, against the known optimum."""
    seed, n, optimum, run_seeds, budget = task
    scenario = _world(seed)
    out = []
    for run_seed in run_seeds:
        for i, setting in enumerate(SETTINGS):
            r = plan(scenario, n=n, method="efwa-pk", seed=run_seed, evaluations=budget,
                     options=setting.efwa, prior=setting.prior)
            out.append({"setting": i, "seed": seed, "n": n, "gap": gap_pct(r.cost, optimum),
                        "feasible": r.feasible, "reach": _reach_nfev(r, optimum * (1 + WITHIN)),
                        "seconds": r.seconds})
    return out


def _reach_nfev(result: PlanResult, target: float) -> float:
    nfev = reach(result, target)[1]
    return nfev if np.isfinite(nfev) else float("inf")


def run(options: BenchOptions) -> list[dict[str, Any]]:
    settings = load_generator(RANDOM_STATIC)
    seeds = tuning_seeds(settings, options.seeds or (12 if options.quick else None))
    budget = options.evaluations or BUDGET
    band_tasks = [(s, n) for s in seeds for n in SIZES]
    progress = Progress("tune: bands", len(band_tasks))
    bands = map_tasks(band_task, band_tasks, workers=options.workers, scheduler=options.scheduler,
                      progress=progress.step)
    rows: list[dict[str, Any]] = []
    for n in SIZES:
        worlds = [b for b in bands if b["n"] == n and b["optimum_feasible"]]
        for name in BAND_VARIANTS:
            loss = np.array([gap_pct(b["bands"][name][0], b["optimum"]) if b["bands"][name][1] else np.inf
                             for b in worlds])
            finite = loss[np.isfinite(loss)]
            rows.append({"experiment": "tune", "part": "bands", "band": name, "n": n, "worlds": len(worlds),
                         "loss_median_pct": float(np.median(loss)),
                         "loss_p95_pct": float(np.percentile(loss, 95)),
                         "loss_max_pct": float(finite.max()) if finite.size else float("nan"),
                         "worlds_losing_over_0.01pct": int(np.sum(loss > 0.01)),
                         "no_feasible_in_band": int(np.sum(~np.isfinite(loss)))})

    for n in SIZES:
        dev = np.array([b["deviation_steps"] for b in bands if b["n"] == n and b["optimum_feasible"]])
        rows.append({"experiment": "tune", "part": "deviation", "n": n, "worlds": len(dev),
                     "median_dl": float(np.nanmedian(dev)), "p95_dl": float(np.nanpercentile(dev, 95)),
                     "max_dl": float(np.nanmax(dev)),
                     "certificate_check_fires": int(sum(b["suspect"] for b in bands if b["n"] == n))})
    run_seeds = tuple(range(2 if options.quick else 3))
    paper = load_scenario(PAPER)
    paper_opt = dp(PathObjective.build(paper.start, paper.target, paper.threats, 20),
                   naive_bounds(paper.length, 20)).fun
    paper_seeds = tuple(PAPER_RUN_SEEDS)[: 4 if options.quick else None]
    tasks = [(None, 20, paper_opt, paper_seeds, budget)]
    tasks += [(b["seed"], b["n"], b["optimum"], run_seeds, budget) for b in bands if b["optimum_feasible"]]
    progress = Progress("tune: settings", len(tasks))
    done = map_tasks(settings_task, tasks, workers=options.workers, scheduler=options.scheduler,
                     progress=progress.step)
    runs = [r for task_rows in done for r in task_rows]
    for group, pick in (("paper-table1 n=20", lambda r: r["seed"] is None),
                        ("random n=20", lambda r: r["seed"] is not None and r["n"] == 20),
                        ("random n=30", lambda r: r["seed"] is not None and r["n"] == 30)):
        for i, setting in enumerate(SETTINGS):
            sel = [r for r in runs if r["setting"] == i and pick(r)]
            if not sel:
                continue
            gaps = np.array([r["gap"] for r in sel])
            reach = np.array([r["reach"] for r in sel])
            reach_med = float(np.median(reach))
            rows.append({"experiment": "tune", "part": "settings", "setting": setting.name, "group": group,
                         "runs": len(sel), "gap_median_pct": float(np.median(gaps)),
                         "gap_p95_pct": float(np.percentile(gaps, 95)), "gap_max_pct": float(gaps.max()),
                         "feasible_rate": float(np.mean([r["feasible"] for r in sel])),
                         "reach_rate": float(np.mean(np.isfinite(reach))),
                         "reach_nfev_median": reach_med if np.isfinite(reach_med) else float("nan"),
                         "seconds_median": float(np.median([r["seconds"] for r in sel]))})
    title = (f"## tune: efwa-pk's settings on tuning seeds {seeds[0]}-{seeds[-1]} (random §4.2, n = 20 "
             f"and 30) and paper-table1 run seeds {paper_seeds[0]}-{paper_seeds[-1]}; budget {budget}; "
             f"gaps to dp over the naive box; reach = feasible and within {100 * WITHIN:g} %\n\n")
    md = (title + "Band loss (best path inside the band vs the optimum):\n\n"
          + markdown_table([r for r in rows if r["part"] == "bands"], BAND_COLUMNS)
          + "\n\nHow far the optimum's ordinates lie from the free path's, in ΔL (largest over the "
          "dimensions of a world), and in how many worlds the certificate check fires:\n\n"
          + markdown_table([r for r in rows if r["part"] == "deviation"],
                           ["n", "worlds", "median_dl", "p95_dl", "max_dl", "certificate_check_fires"])
          + "\n\nSettings, one factor at a time round the default "
          f"({_describe(DEFAULT)}):\n\n"
          + markdown_table([r for r in rows if r["part"] == "settings"], SETTING_COLUMNS))
    print(md)
    write_results(options.out, rows, md)
    return rows


def _describe(setting: Setting) -> str:
    p, e = setting.prior, setting.efwa
    return (f"{p.band} band +-{p.band_steps:g} dL, in-band seed grid {p.seed_grid}, {e.fireworks} fireworks, "
            f"A_init {100 * e.amplitude_init_frac:g} %")
