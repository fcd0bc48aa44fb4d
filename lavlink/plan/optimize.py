"""What every lavlink optimiser returns, and the small pieces they share (scipy.optimize's face)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from lavlink.plan.geometry import Array

#: A vectorised objective: (P, D) candidates -> (P,) costs.
Objective = Callable[[Array], Array]


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """The best point found and how the search got there.

    ``history`` holds the best cost after each generation (index 0 = the initial population),
    ``history_nfev`` the evaluations and ``history_seconds`` the time spent by then; ``reason`` says
    why the search stopped.
    """

    x: Array
    fun: float
    nfev: int
    nit: int
    history: Array
    history_nfev: Array
    history_seconds: Array
    reason: str
    seconds: float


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
