"""What every lavlink optimiser returns, and the small pieces they share (scipy.optimize's face).

Feasibility first (SPEC §2.1, Deb's rules): every optimiser ranks any feasible point above any
infeasible one, and compares infeasible points by their objective (the threat term already grows
with the intrusion). An objective tells feasibility through an ``evaluate(x) -> (cost, infeasible)``
method (:class:`lavlink.plan.objective.PathObjective` has one); a plain callable is taken as
unconstrained. The objective value itself is never changed.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lavlink.plan.geometry import Array

#: A vectorised objective: (P, D) candidates -> (P,) costs.
Objective = Callable[[Array], Array]


def evaluate(objective: Objective, x: Array) -> tuple[Array, NDArray[np.bool_]]:
    """(cost, infeasible) of a population, in one call of the objective."""
    method = getattr(objective, "evaluate", None)
    if method is not None:
        cost, infeasible = method(x)
        return np.asarray(cost, dtype=float), np.asarray(infeasible, dtype=bool)
    cost = np.asarray(objective(x), dtype=float)
    return cost, np.zeros(cost.shape, dtype=bool)


def better(f_a: float, infeasible_a: bool, f_b: float, infeasible_b: bool) -> bool:
    """Deb's rule: is (f_a, infeasible_a) strictly better than (f_b, infeasible_b)?"""
    if infeasible_a != infeasible_b:
        return not infeasible_a
    return f_a < f_b


def best_index(fitness: Array, infeasible: NDArray[np.bool_]) -> int:
    """Index of the best point under Deb's rule (the first of equals)."""
    feasible = ~infeasible
    if feasible.any():
        idx = np.nonzero(feasible)[0]
        return int(idx[np.argmin(fitness[idx])])
    return int(np.argmin(fitness))


def feasibility_ranked(fitness: Array, infeasible: NDArray[np.bool_]) -> Array:
    """Fitness values in Deb's order for operators that use their size, not just their order.

    Feasible values are kept; infeasible ones are shifted to lie above the worst feasible one
    (Powell and Skolnick's transform), keeping their spacing. EFWA's spark counts and amplitudes
    are cardinal, so they need numbers, and these numbers order exactly as Deb's rule does.
    """
    if not infeasible.any() or infeasible.all():
        return fitness
    worst_feasible = float(fitness[~infeasible].max())
    best_infeasible = float(fitness[infeasible].min())
    # strictly above the worst feasible, whatever the scale
    shift = worst_feasible - best_infeasible + max(abs(worst_feasible), 1.0) * 1e-9
    return np.where(infeasible, fitness + max(shift, 0.0), fitness)


class StopReason(enum.StrEnum):
    """Why a search stopped (a str, so reports and JSON carry the word)."""

    EVALUATIONS = "evaluations"        # the evaluation budget is spent
    TIME = "time"                      # options.max_seconds passed
    STALL = "stall"                    # stall_generations without improvement
    GRID = "grid"                      # an exhaustive grid search ran to its end
    GRID_NO_FEASIBLE = "grid (no feasible grid path)"


@dataclass(frozen=True, eq=False)
class SearchResult:
    """The best point found and how the search got there.

    ``history`` holds the best cost after each generation (index 0 = the initial population),
    ``history_nfev`` the evaluations and ``history_seconds`` the time spent by then; ``reason`` says
    why the search stopped. "Best" is Deb's: ``feasible`` says whether ``x`` is, and
    ``history_feasible`` whether each history entry was (an infeasible entry may cost less than a
    later feasible one).
    """

    x: Array
    fun: float
    nfev: int
    nit: int
    history: Array
    history_nfev: Array
    history_seconds: Array
    reason: StopReason
    seconds: float
    feasible: bool = True
    history_feasible: NDArray[np.bool_] | None = None


def as_bounds(bounds: ArrayLike | Sequence[tuple[float, float]]) -> tuple[Array, Array]:
    """(lo, hi) arrays from a (D, 2) array-like, or from anything with ``lb``/``ub`` (scipy Bounds)."""
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):
        lo = np.asarray(bounds.lb, dtype=float)  # type: ignore[union-attr]
        hi = np.asarray(bounds.ub, dtype=float)  # type: ignore[union-attr]
    else:
        b = np.asarray(bounds, dtype=float)
        if b.ndim != 2 or b.shape[1] != 2:
            raise ValueError(f"bounds must be (D, 2), got shape {b.shape}")
        lo, hi = b[:, 0].copy(), b[:, 1].copy()
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
        raise ValueError("bounds must be finite with lo <= hi")
    return lo, hi


def map_to_bounds(x: Array, lo: Array, hi: Array, rng: np.random.Generator) -> Array:
    """EFWA's mapping operator: a coordinate outside [lo, hi] is redrawn uniformly inside (in place)."""
    out = (x < lo) | (x > hi)
    if out.any():
        redraw = lo + rng.random(x.shape) * (hi - lo)
        x[out] = redraw[out]
    return x
