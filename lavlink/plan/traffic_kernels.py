"""Compiled (numba) kernels of the separation check of :mod:`lavlink.plan.traffic`.

Apart from :mod:`lavlink.plan.kernels` so that a fleet's deconfliction and the threat objective can
change without recompiling each other; the same ``cache=True`` keeps the machine code on disk.

A trajectory is given by its knots (time, along, cross); between knots it moves at the constant
velocity of its segment (precomputed: no division in the walk), before its first knot it waits at
the first point, after its last it loiters at the last. The walk visits the merged breakpoints of two
trajectories; on each interval their relative motion is linear, so the closest approach has a closed
form. A population is scored path by path; a pair whose bounding boxes stay farther apart than any
separation it could need is skipped whole.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def velocities(t: np.ndarray, a: np.ndarray, c: np.ndarray, lo: int, hi: int,
               va: np.ndarray, vc: np.ndarray) -> None:
    """Segment velocities of the knots [lo, hi) into va/vc[lo:hi-1] (0 for a zero-length time span)."""
    for k in range(lo, hi - 1):
        span = t[k + 1] - t[k]
        if span > 0.0:
            va[k] = (a[k + 1] - a[k]) / span
            vc[k] = (c[k + 1] - c[k]) / span
        else:
            va[k] = 0.0
            vc[k] = 0.0


#: fast maths but for the NaN and infinity assumptions (an unbounded buffer cap is infinite)
FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True, fastmath=FAST)
def walk(ot: np.ndarray, oa: np.ndarray, oc: np.ndarray, ova: np.ndarray, ovc: np.ndarray, n_own: int,
         t0: int, t1: int, tt: np.ndarray, ta: np.ndarray, tc: np.ndarray, tva: np.ndarray, tvc: np.ndarray,
         tail: float, own_tail: float, sep: float, growth: float, horizon: float, cap: float
         ) -> tuple[float, float, float, float]:
    """The own trajectory (knots ot/oa/oc, velocities ova/ovc) against traffic knots [t0, t1):
    (the smallest margin (distance minus required, the requirement taken at each interval's end),
    the time of the closest approach, the distance then, the separation required then). The buffer
    grows by ``growth`` per second of look-ahead, up to ``cap``."""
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
        own_moving = False
        if ot[i] > t:
            tn = min(tn, ot[i])
        elif i + 1 < n_own:
            tn = min(tn, ot[i + 1])
            own_moving = True
        traffic_moving = False
        if tt[j] > t:
            tn = min(tn, tt[j])
        elif j + 1 <= last_j:
            tn = min(tn, tt[j + 1])
            traffic_moving = True
        if tn <= t:
            tn = t + 1e-9 if tn < horizon else horizon
        # both at t, and their relative velocity over [t, tn]
        pa = oa[i]
        pc = oc[i]
        wa = 0.0
        wc = 0.0
        if own_moving:
            pa += ova[i] * (t - ot[i])
            pc += ovc[i] * (t - ot[i])
            wa = ova[i]
            wc = ovc[i]
        qa = ta[j]
        qc = tc[j]
        if traffic_moving:
            qa += tva[j] * (t - tt[j])
            qc += tvc[j] * (t - tt[j])
            wa -= tva[j]
            wc -= tvc[j]
        da = pa - qa
        dc = pc - qc
        w2 = wa * wa + wc * wc
        s = 0.0
        if w2 > 1e-18:
            s = min(max(-(da * wa + dc * wc) / w2, 0.0), tn - t)
        ex = da + s * wa
        ey = dc + s * wc
        dist = np.sqrt(ex * ex + ey * ey)
        tails = 0.0
        if i + 1 >= n_own and t >= ot[n_own - 1]:
            tails += own_tail                 # arrived: it loiters round its last point
        if j + 1 > last_j and t >= tt[last_j]:
            tails += tail
        req = sep + min(growth * tn, cap) + tails
        if dist - req < worst:
            worst = dist - req
        if dist < best_d:
            best_t = t + s
            best_d = dist
            best_req = sep + min(growth * best_t, cap) + tails
        t = tn
    return worst, best_t, best_d, best_req


@njit(cache=True)
def pair_walk(ot: np.ndarray, oa: np.ndarray, oc: np.ndarray, t0: int, t1: int, tt: np.ndarray,
              ta: np.ndarray, tc: np.ndarray, tail: float, own_tail: float, sep: float, growth: float,
              horizon: float, cap: float) -> tuple[float, float, float, float]:
    """:func:`walk` for two trajectories given by their knots alone (the velocities made here)."""
    ova = np.zeros(ot.size)
    ovc = np.zeros(ot.size)
    velocities(ot, oa, oc, 0, ot.size, ova, ovc)
    tva = np.zeros(tt.size)
    tvc = np.zeros(tt.size)
    velocities(tt, ta, tc, t0, t1, tva, tvc)
    return walk(ot, oa, oc, ova, ovc, ot.size, t0, t1, tt, ta, tc, tva, tvc, tail, own_tail, sep, growth,
                horizon, cap)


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
                         tc: np.ndarray, tva: np.ndarray, tvc: np.ndarray, box: np.ndarray, tail: np.ndarray,
                         speed: float, sep: float, growth: float, horizon: float, cap: float, delay: float,
                         own_tail: float, out: np.ndarray) -> None:
    """For each path of the (P, n) population: the sum over traffic of the deepest shortfall of
    separation (map units; 0 for a separated path) into ``out``. ``box[k]`` is traffic k's bounding
    box (along min, along max, cross min, cross max) grown by the most separation it could need."""
    p_count, n = y.shape
    ot = np.empty(n + 2)
    oa = np.empty(n + 2)
    oc = np.empty(n + 2)
    ova = np.zeros(n + 2)
    ovc = np.zeros(n + 2)
    for p in range(p_count):
        _own_knots(y[p], xs, speed, delay, ot, oa, oc)
        velocities(ot, oa, oc, 0, n + 2, ova, ovc)
        c_lo = 0.0
        c_hi = 0.0
        for q in range(n):
            c_lo = min(c_lo, y[p, q])
            c_hi = max(c_hi, y[p, q])
        total = 0.0
        for k in range(ptr.size - 1):
            if xs[0] > box[k, 1] or xs[n + 1] < box[k, 0] or c_lo > box[k, 3] or c_hi < box[k, 2]:
                continue                      # never near enough to matter, at any time
            margin, _, _, _ = walk(ot, oa, oc, ova, ovc, n + 2, ptr[k], ptr[k + 1], tt, ta, tc, tva, tvc, tail[k],
                                   own_tail, sep, growth, horizon, cap)
            if margin < 0.0:
                total -= margin
        out[p] = total
