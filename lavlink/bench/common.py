"""What the planning experiments share: the scenario files, time-to-quality, robust medians."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lavlink.plan import PlanResult

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
PAPER = CONFIGS / "paper-table1.toml"
RANDOM_STATIC = CONFIGS / "random-static.toml"
#: "the same quality": within 0.1 % of the dp optimum
WITHIN = 0.001


def reach(result: PlanResult, target: float) -> tuple[float, float]:
    """(seconds, evaluations) at the first generation whose best is feasible and within ``target``;
    NaN if never."""
    ok = result.history <= target
    if result.history_feasible is not None:
        ok &= result.history_feasible
    hit = np.nonzero(ok)[0]
    if hit.size == 0:
        return float("nan"), float("nan")
    return float(result.history_seconds[hit[0]]), float(result.history_nfev[hit[0]])


def median_reached(values: list[float]) -> float:
    """Median with "never reached" counted as infinitely late; NaN when that median is infinite."""
    med = float(np.median([v if np.isfinite(v) else np.inf for v in values]))
    return med if np.isfinite(med) else float("nan")


def gap_pct(cost: float, optimum: float) -> float:
    return 100.0 * (cost / optimum - 1.0)
