"""Plan results as JSON objects and as a text table, for the CLI and the benchmarks.

Every plan carries its certificate (``lower_bound``, ``gap_to_bound_pct``, ``free_path_exists``,
``infeasible_but_free_path_exists``); JSON writes a missing bound as null.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from lavlink.plan import PlanResult
from lavlink.plan.facpso import LABEL as FACPSO_LABEL
from lavlink.plan.scenario import Scenario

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
        # the certificate (SPEC §2.1): every feasible path costs at least lower_bound
        "lower_bound": _finite_or_none(result.lower_bound),
        "gap_to_bound_pct": _finite_or_none(result.gap_to_bound_pct),
        "free_path_exists": result.free_path_exists,
        "free_path_length": _finite_or_none(result.free_path_length),
        "infeasible_but_free_path_exists": result.infeasible_but_free_path_exists,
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


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN or inf: a missing bound is null."""
    return value if math.isfinite(value) else None


def plan_table(scenario: Scenario, results: Sequence[PlanResult]) -> str:
    """A fixed-width table, one line per result."""
    head = f"{'scenario':<16} {'method':<8} {'n':>3} {'seed':>5} {'cost':>9} {'threat':>8} {'fuel':>9} " \
           f"{'feasible':>8} {'bound':>9} {'gap%':>7} {'nfev':>6} {'nit':>5} {'ms':>8}"
    lines = [head, "-" * len(head)]
    for r in results:
        bound = f"{r.lower_bound:>9.3f}" if math.isfinite(r.lower_bound) else f"{'-':>9}"
        gap = f"{r.gap_to_bound_pct:>7.3f}" if math.isfinite(r.gap_to_bound_pct) else f"{'-':>7}"
        lines.append(f"{scenario.name:<16} {r.method:<8} {r.n:>3} {r.seed:>5} {r.cost:>9.3f} "
                     f"{r.threat_cost:>8.3f} {r.fuel_cost:>9.3f} {str(r.feasible):>8} {bound} {gap} "
                     f"{r.nfev:>6} {r.nit:>5} {1000 * r.seconds:>8.1f}")
        if r.infeasible_but_free_path_exists:
            lines.append(f"  warning: the best plan found enters a threat although a threat-free path "
                         f"exists (length {r.free_path_length:.3f})")
    if any(r.method == "facpso" for r in results):
        lines.append(f"facpso: {FACPSO_LABEL}")
    return "\n".join(lines)
