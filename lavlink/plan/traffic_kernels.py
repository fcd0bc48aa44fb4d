"""Compiled (numba) kernels of the separation check of :mod:`lavlink.plan.traffic`.

Apart from :mod:`lavlink.plan.kernels` so that a fleet's deconfliction and the threat objective can
change without recompiling each other; the same ``cache=True`` keeps the machine code on disk.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def pair_walk(ot: np.ndarray, oa: np.ndarray, oc: np.ndarray, t0: int, t1: int, tt: np.ndarray,
              ta: np.ndarray, tc: np.ndarray, tail: float, own_tail: float, sep: float, growth: float,
              horizon: float, cap: float) -> tuple[float, float, float, float]:
    """The own trajectory (knots ot/oa/oc) against traffic knots [t0, t1): (the smallest margin
    (distance minus required, the requirement taken at each interval's end), the time of the
    closest approach, the distance then, the separation required then). The buffer grows by
    ``growth`` per second of look-ahead, up to ``cap``."""
    n_own = ot.size
    i = 0
    j = t0
    last_j = t1 - 1
    t = 0.0
    worst = np.inf
    best_t = 0.0
    best_d = np.inf
    best_req = 0.0
    for _ in range(n_own + (t1 - t0) + 2):
        if t >= horizon:
            break
        while i + 1 < n_own and ot[i + 1] <= t:
            i += 1
        while j + 1 <= last_j and tt[j + 1] <= t:
            j += 1
        # the next breakpoint: a knot of either ahead (a first knot still ahead starts its motion)
        tn = horizon
        if ot[i] > t and ot[i] < tn:
            tn = ot[i]
        elif i + 1 < n_own and ot[i + 1] < tn:
            tn = ot[i + 1]
        if tt[j] > t and tt[j] < tn:
            tn = tt[j]
        elif j + 1 <= last_j and tt[j + 1] < tn:
            tn = tt[j + 1]
        if tn <= t:
            tn = t + 1e-9 if tn < horizon else horizon
        # positions at both ends of [t, tn]: the own vehicle, then the traffic
        pa_a, pa_c, pb_a, pb_c = oa[i], oc[i], oa[i], oc[i]
        if i + 1 < n_own:
            span = ot[i + 1] - ot[i]
            fa = 0.0 if span <= 0 else min(max((t - ot[i]) / span, 0.0), 1.0)
            fb = 0.0 if span <= 0 else min(max((tn - ot[i]) / span, 0.0), 1.0)
            pa_a = oa[i] + fa * (oa[i + 1] - oa[i])
            pa_c = oc[i] + fa * (oc[i + 1] - oc[i])
            pb_a = oa[i] + fb * (oa[i + 1] - oa[i])
            pb_c = oc[i] + fb * (oc[i + 1] - oc[i])
        qa_a, qa_c, qb_a, qb_c = ta[j], tc[j], ta[j], tc[j]
        if j + 1 <= last_j:
            span = tt[j + 1] - tt[j]
            fa = 0.0 if span <= 0 else min(max((t - tt[j]) / span, 0.0), 1.0)
            fb = 0.0 if span <= 0 else min(max((tn - tt[j]) / span, 0.0), 1.0)
            qa_a = ta[j] + fa * (ta[j + 1] - ta[j])
            qa_c = tc[j] + fa * (tc[j + 1] - tc[j])
            qb_a = ta[j] + fb * (ta[j + 1] - ta[j])
            qb_c = tc[j] + fb * (tc[j + 1] - tc[j])
        da_a = pa_a - qa_a
        da_c = pa_c - qa_c
        dd_a = (pb_a - qb_a) - da_a
        dd_c = (pb_c - qb_c) - da_c
        dd2 = dd_a * dd_a + dd_c * dd_c
        s = 0.0
        if dd2 > 1e-18:
            s = min(max(-(da_a * dd_a + da_c * dd_c) / dd2, 0.0), 1.0)
        ex = da_a + s * dd_a
        ey = da_c + s * dd_c
        dist = np.sqrt(ex * ex + ey * ey)
        at = t + s * (tn - t)
        req = sep + min(growth * tn, cap)
        if i + 1 >= n_own and t >= ot[n_own - 1]:
            req += own_tail                 # arrived: it loiters round its last point
        if j + 1 > last_j and t >= tt[last_j]:
            req += tail
        if dist - req < worst:
            worst = dist - req
        if dist < best_d:
            best_t = at
            best_d = dist
            best_req = req - min(growth * tn, cap) + min(growth * at, cap)
        t = tn
    return worst, best_t, best_d, best_req


@njit(cache=True)
def _own_knots(y: np.ndarray, xs: np.ndarray, speed: float, delay: float,
               ot: np.ndarray, oa: np.ndarray, oc: np.ndarray) -> None:
    """The own trajectory's knots (time, along, cross) for ordinates ``y`` (start and target at 0)."""
    n = y.size
    ot[0] = delay
    oa[0] = xs[0]
    oc[0] = 0.0
    for j in range(1, n + 2):
        yj = y[j - 1] if j <= n else 0.0
        oa[j] = xs[j]
        oc[j] = yj
        dx = oa[j] - oa[j - 1]
        dy = oc[j] - oc[j - 1]
        ot[j] = ot[j - 1] + np.sqrt(dx * dx + dy * dy) / speed


@njit(cache=True)
def population_violation(y: np.ndarray, xs: np.ndarray, ptr: np.ndarray, tt: np.ndarray, ta: np.ndarray,
                         tc: np.ndarray, tail: np.ndarray, speed: float, sep: float, growth: float,
                         horizon: float, cap: float, delay: float, own_tail: float, out: np.ndarray) -> None:
    """For each path of the (P, n) population: the sum over traffic of the deepest shortfall of
    separation (map units; 0 for a separated path) into ``out``."""
    p_count, n = y.shape
    ot = np.empty(n + 2)
    oa = np.empty(n + 2)
    oc = np.empty(n + 2)
    for p in range(p_count):
        _own_knots(y[p], xs, speed, delay, ot, oa, oc)
        total = 0.0
        for k in range(ptr.size - 1):
            margin, _, _, _ = pair_walk(ot, oa, oc, ptr[k], ptr[k + 1], tt, ta, tc, tail[k], own_tail, sep,
                                         growth, horizon, cap)
            if margin < 0.0:
                total -= margin
        out[p] = total
