"""The Enhanced Fireworks Algorithm (Zheng, Janecek, Tan 2013) as SPEC §3 states it.

``efwa(objective, bounds, options, rng)`` minimises a vectorised objective over a box. Each of the
five EFWA operators is a function of its own so that it can be tested alone; one generation evaluates
all its sparks in a single objective call.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lavlink.plan.geometry import Array
from lavlink.plan.optimize import Objective, OptimizeResult, as_bounds, map_to_bounds

EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class EFWAOptions:
    """EFWA parameters (SPEC §3 defaults) and the stopping budget."""

    fireworks: int = 5
    sparks: int = 50
    a: float = 0.04
    b: float = 0.8
    gaussian_sparks: int = 5
    amplitude_frac: float = 0.2
    amplitude_init_frac: float = 0.02
    amplitude_final_frac: float = 0.001
    max_evaluations: int = 10_000
    max_seconds: float | None = None
    stall_generations: int | None = None
    stall_tol: float = 0.0


def spark_counts(fitness: Array, m: int, a: float, b: float) -> NDArray[np.int_]:
    """Explosion sparks per firework: better fireworks get more, bounded to [round(a m), round(b m)]."""
    worst = fitness.max()
    s = m * (worst - fitness + EPS) / ((worst - fitness).sum() + EPS)
    # Clipping to [a m, b m] before rounding is the bounded rule: round(a m) below, round(b m) above.
    return np.rint(np.clip(s, a * m, b * m)).astype(int)


def amplitudes(fitness: Array, amplitude_max: Array) -> Array:
    """Explosion amplitude per firework and dimension: better fireworks search closer, (N, D)."""
    best = fitness.min()
    share = (fitness - best + EPS) / ((fitness - best).sum() + EPS)
    return share[:, None] * amplitude_max[None, :]


def minimal_amplitude(evaluations: int, budget: int, a_init: Array, a_final: Array) -> Array:
    """EFWA's non-linearly decreasing amplitude floor ``A_min(t)`` per dimension."""
    t = min(evaluations, budget)
    return a_init - (a_init - a_final) / budget * math.sqrt((2 * budget - t) * t)


def _random_dimension_masks(count: int, dims: int, rng: np.random.Generator) -> Array:
    """``count`` boolean rows, each choosing ``z = round(D U)`` (at least one) distinct dimensions."""
    z = np.maximum(1, np.rint(dims * rng.random(count))).astype(int)
    keys = rng.random((count, dims))
    # The z smallest keys of a row are a uniformly random z-subset of its dimensions.
    threshold = np.sort(keys, axis=1)[np.arange(count), z - 1]
    return keys <= threshold[:, None]


def explosion_sparks(fireworks: Array, counts: NDArray[np.int_], amps: Array, rng: np.random.Generator,
                     mask: Array | None = None) -> Array:
    """Sparks around each firework: an independent offset ``A_i,d U(-1, 1)`` on z random dimensions.

    ``mask`` (sparks, D) may bring the dimension choices, drawn with those of other sparks.
    """
    owner = np.repeat(np.arange(len(fireworks)), counts)
    dims = fireworks.shape[1]
    if mask is None:
        mask = _random_dimension_masks(len(owner), dims, rng)
    offsets = amps[owner] * rng.uniform(-1.0, 1.0, size=(len(owner), dims))
    return fireworks[owner] + offsets * mask


def gaussian_sparks(fireworks: Array, best: Array, count: int, rng: np.random.Generator,
                    mask: Array | None = None) -> Array:
    """``count`` sparks pulled towards (or past) the best: ``x_d + (best_d - x_d) e``, ``e ~ N(0, 1)``."""
    dims = fireworks.shape[1]
    base = fireworks[rng.integers(0, len(fireworks), size=count)]
    if mask is None:
        mask = _random_dimension_masks(count, dims, rng)
    e = rng.standard_normal(count)[:, None]
    return base + (best[None, :] - base) * e * mask


def _distinct(n: int, k: int, rng: np.random.Generator) -> Array:
    """``k`` distinct integers drawn uniformly from [0, n) (Floyd's algorithm: k draws, no shuffle)."""
    chosen: list[int] = []
    for j in range(n - k, n):
        v = int(rng.integers(0, j + 1))
        chosen.append(j if v in chosen else v)
    return np.array(chosen, dtype=np.intp)


def select(candidates: Array, fitness: Array, keep: int, rng: np.random.Generator) -> tuple[Array, Array]:
    """Elitism-random selection: the best candidate, then ``keep - 1`` others drawn uniformly."""
    best = int(np.argmin(fitness))
    chosen = _distinct(len(fitness) - 1, min(keep - 1, len(fitness) - 1), rng)
    chosen[chosen >= best] += 1           # draw among the others: skip over the best's index
    idx = np.concatenate([[best], chosen])
    return candidates[idx], fitness[idx]


def efwa(objective: Objective, bounds: ArrayLike, options: EFWAOptions | None = None,
         rng: np.random.Generator | int | None = None, x0: ArrayLike | None = None) -> OptimizeResult:
    """Minimise ``objective`` over ``bounds`` with EFWA.

    ``x0`` (k, D) are placed among the initial fireworks (the prior-knowledge mid-seed, or a warm start);
    the rest are drawn uniformly. Stops at the evaluation budget (never exceeded), the time budget, or
    after ``stall_generations`` without an improvement larger than ``stall_tol``.
    """
    opts = options or EFWAOptions()
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lo, hi = as_bounds(bounds)
    dims = lo.size
    width = hi - lo
    a_hat = opts.amplitude_frac * width
    a_init, a_final = opts.amplitude_init_frac * width, opts.amplitude_final_frac * width
    budget = opts.max_evaluations
    started = time.perf_counter()

    fireworks = lo + gen.random((opts.fireworks, dims)) * width
    if x0 is not None:
        seeds = np.clip(np.atleast_2d(np.asarray(x0, dtype=float)), lo, hi)[: opts.fireworks]
        fireworks[: len(seeds)] = seeds
    fireworks = fireworks[: min(opts.fireworks, budget)]
    fit = np.asarray(objective(fireworks), dtype=float)
    nfev = len(fireworks)
    best_i = int(np.argmin(fit))
    best_x, best_f = fireworks[best_i].copy(), float(fit[best_i])
    history, history_nfev, history_seconds = [best_f], [nfev], [time.perf_counter() - started]
    nit, reason, stall = 0, "evaluations", 0

    while nfev < budget:
        if opts.max_seconds is not None and time.perf_counter() - started >= opts.max_seconds:
            reason = "time"
            break
        counts = spark_counts(fit, opts.sparks, opts.a, opts.b)
        amps = np.maximum(amplitudes(fit, a_hat), minimal_amplitude(nfev, budget, a_init, a_final))
        # one draw of dimension choices for the whole generation (it is per-call overhead)
        masks = _random_dimension_masks(int(counts.sum()) + opts.gaussian_sparks, dims, gen)
        sparks = explosion_sparks(fireworks, counts, amps, gen, masks[: counts.sum()])
        gauss = gaussian_sparks(fireworks, best_x, opts.gaussian_sparks, gen, masks[counts.sum():])
        new = map_to_bounds(np.vstack([sparks, gauss])[: budget - nfev], lo, hi, gen)
        new_fit = np.asarray(objective(new), dtype=float)
        nfev += len(new)
        nit += 1
        fireworks, fit = select(np.vstack([fireworks, new]), np.concatenate([fit, new_fit]),
                                opts.fireworks, gen)
        improved = best_f - float(fit[0])
        if improved > 0:
            best_x, best_f = fireworks[0].copy(), float(fit[0])
        history.append(best_f)
        history_nfev.append(nfev)
        history_seconds.append(time.perf_counter() - started)
        stall = 0 if improved > opts.stall_tol else stall + 1
        if opts.stall_generations is not None and stall >= opts.stall_generations:
            reason = "stall"
            break

    return OptimizeResult(x=best_x, fun=best_f, nfev=nfev, nit=nit, history=np.array(history),
                          history_nfev=np.array(history_nfev), history_seconds=np.array(history_seconds),
                          reason=reason,
                          seconds=time.perf_counter() - started)
