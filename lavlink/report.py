"""Plan results as JSON objects and as a text table, for the CLI and the benchmarks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from lavlink.plan import PlanResult
from lavlink.plan.facpso import LABEL as FACPSO_LABEL
from lavlink.scenario import Scenario

METHOD_LABELS = {
    "efwa-pk": "EFWA on prior knowledge",
    "efwa": "EFWA in the naive box (ablation)",
    "facpso": FACPSO_LABEL,
    "dp": "exact dynamic programming on an ordinate grid (reference)",
}


def plan_to_json(result: PlanResult, scenario: Scenario | None = None) -> dict[str, Any]:
    """One JSON-ready object: the figures, the waypoints (start and target included) and the bounds."""
    out: dict[str, Any] = {
        "method": result.method,
        "method_label": METHOD_LABELS.get(result.method, result.method),
        "n": result.n,
        "seed": result.seed,
        "k": result.k,
        "cost": result.cost,
        "threat_cost": result.threat_cost,
        "fuel_cost": result.fuel_cost,
        "feasible": result.feasible,
        "nfev": result.nfev,
        "nit": result.nit,
        "seconds": result.seconds,
        "reason": result.reason,
        "waypoints": result.waypoints.tolist(),
        "ordinates": result.ordinates.tolist(),
        "bounds": result.bounds.tolist(),
    }
    if result.space is not None:
        out["space"] = {"sides": list(result.space.sides), "splits": list(result.space.splits)}
    if scenario is not None:
        out["scenario"] = scenario.name
    return out


def plan_table(scenario: Scenario, results: Sequence[PlanResult]) -> str:
    """A fixed-width table, one line per result."""
    head = f"{'scenario':<16} {'method':<8} {'n':>3} {'seed':>5} {'cost':>9} {'threat':>8} {'fuel':>9} " \
           f"{'feasible':>8} {'nfev':>6} {'nit':>5} {'ms':>8}"
    lines = [head, "-" * len(head)]
    for r in results:
        lines.append(f"{scenario.name:<16} {r.method:<8} {r.n:>3} {r.seed:>5} {r.cost:>9.3f} "
                     f"{r.threat_cost:>8.3f} {r.fuel_cost:>9.3f} {str(r.feasible):>8} {r.nfev:>6} "
                     f"{r.nit:>5} {1000 * r.seconds:>8.1f}")
    if any(r.method == "facpso" for r in results):
        lines.append(f"facpso: {FACPSO_LABEL}")
    return "\n".join(lines)
