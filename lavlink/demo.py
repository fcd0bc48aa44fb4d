"""``lavlink demo``: the main job, end to end.

Until the bridge exists this plans the paper's scenario with EFWA on prior knowledge and with plain
EFWA for n = 10, 15, 20, prints the result table, and writes the plot and a mission file.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from lavlink.plan import plan
from lavlink.plot import plot_plan
from lavlink.report import plan_table, plan_to_json
from lavlink.scenario import load_scenario
from lavlink.wpl import write_wpl

log = logging.getLogger(__name__)

PAPER_SCENARIO = Path(__file__).resolve().parent.parent / "configs" / "paper-table1.toml"


def run_demo(out: Path, scenario_path: Path = PAPER_SCENARIO) -> int:
    scenario = load_scenario(scenario_path)
    out.mkdir(parents=True, exist_ok=True)
    results = [plan(scenario, n=n, method=m, seed=scenario.planner.seed)
               for n in (10, 15, 20) for m in ("efwa-pk", "efwa")]
    print(plan_table(scenario, results))
    best20 = next(r for r in results if r.n == 20 and r.method == "efwa-pk")
    naive20 = next(r for r in results if r.n == 20 and r.method == "efwa")
    plot = plot_plan(scenario, [best20, naive20], out / "plan.png")
    wpl = write_wpl(out / "plan.waypoints", scenario, best20.waypoints)
    (out / "plans.json").write_text(json.dumps([plan_to_json(r, scenario) for r in results], indent=1))
    print(f"\nplot: {plot}\nmission: {wpl}\nresults: {out / 'plans.json'}")
    return 0
