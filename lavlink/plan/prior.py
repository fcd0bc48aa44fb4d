"""The prior-knowledge search space of paper §3 / SPEC §4.

From the threats alone (no optimisation) it predicts on which side of the line Ps→Pf the optimal path
runs and builds per-dimension bounds ``[lo_j, hi_j]`` that hug the threats' edges on that side. The
refinement of §4.5 (paper Fig. 9) splits the line at threat-free gaps so that the path may change
sides between clusters, and keeps the candidate space whose mid-seed costs least.

Decisions beyond the SPEC, each kept small: only *interior* gaps (between two threat projections)
are split points — a gap touching Ps or Pf separates nothing; split points are placed on the nearest
coded abscissa so that the sub-lines share the main line's ΔL and frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lavlink.plan.geometry import Array

UPPER, LOWER = 1, -1
INFLUENCE_RADII = 3.0  # a threat further than 3 R from the line does not shape the space (eqs. 4-5)


@dataclass(frozen=True)
class ThreatInFrame:
    """A threat seen from the line: along-track ``x``, signed distance ``d``, radius and degree."""

    x: float
    d: float
    radius: float
    degree: float


@dataclass(frozen=True)
class LimitRow:
    """One row of B^I: ordinate limits ``[lo, hi]`` imposed at along-track position ``x``."""

    lo: float
    hi: float
    x: float


@dataclass(frozen=True, eq=False)
class SearchSpace:
    """Per-dimension bounds for the n ordinates, and how they were made."""

    lo: Array
    hi: Array
    sides: tuple[int, ...]          # P_PD of each sub-line, in order from Ps
    splits: tuple[int, ...]         # pinned dimensions (1-based), empty for the unsplit space
    rows: tuple[LimitRow, ...]      # the B^I rows of all sub-lines, x along the main line

    @property
    def bounds(self) -> Array:
        return np.column_stack([self.lo, self.hi])

    @property
    def mid_seed(self) -> Array:
        return (self.lo + self.hi) / 2


def segment_area(h: float, radius: float) -> float:
    """Area of the circular segment of a circle of ``radius`` beyond a chord at distance ``h``."""
    h = min(abs(h), radius)
    return radius**2 * math.acos(h / radius) - h * math.sqrt(radius**2 - h**2)


def effective_degree(t: ThreatInFrame) -> tuple[float, float]:
    """EDT = [D S_up / S, D S_down / S] of one threat (eqs. 4-5)."""
    r, d = t.radius, t.d
    area = math.pi * r**2
    if abs(d) < r:
        seg = segment_area(abs(d), r)
        up, down = (area - seg, seg) if d >= 0 else (seg, area - seg)
    elif abs(d) <= INFLUENCE_RADII * r:
        shadow = area * r**2 / d**2
        up, down = (shadow, 0.0) if d >= 0 else (0.0, shadow)
    else:
        up = down = 0.0
    return t.degree * up / area, t.degree * down / area


def side_of_path(threats: Sequence[ThreatInFrame]) -> int:
    """P_PD: +1 when the path should pass on the upper (left) side, -1 on the lower.

    SPEC §4.2: the less threatened side, ``sign(T_down - T_up)`` with sign(0) = +1 — the paper's
    printed ``sign(T_up - T_down)`` sends the path to the more threatened side.
    """
    t_up = sum(effective_degree(t)[0] for t in threats)
    t_down = sum(effective_degree(t)[1] for t in threats)
    return UPPER if t_down - t_up >= 0 else LOWER


def initial_limits(threats: Sequence[ThreatInFrame], length: float, delta: float,
                   side: int) -> list[LimitRow]:
    """B^I (paper Fig. 3 with its typos fixed, SPEC §4.3): one row per threat that shapes the path."""
    rows = []
    for t in threats:
        if not 0 < t.x < length:
            continue
        if abs(t.d) < t.radius:                     # crosses the line: pass round its far edge
            near = t.d + side * t.radius
            far = near + side * delta
        elif abs(t.d) <= INFLUENCE_RADII * t.radius and t.d * side > 0:  # on our side: pass inside it
            near = t.d - side * t.radius
            far = near - side * delta
        else:
            continue
        rows.append(LimitRow(lo=min(near, far), hi=max(near, far), x=t.x))
    return rows


def dimension_limits(rows: Sequence[LimitRow], n: int, length: float) -> tuple[Array, Array]:
    """B (paper Fig. 6, SPEC §4.4): rows on their nearest dimension, hulls, anchored interpolation."""
    delta = length / (n + 1)
    if not rows:
        return np.full(n, -delta), np.full(n, delta)
    at: dict[int, tuple[float, float]] = {}
    for row in sorted(rows, key=lambda r: r.x):
        j = int(np.clip(round(row.x / delta), 1, n))
        lo, hi = at.get(j, (row.lo, row.hi))
        at[j] = (min(lo, row.lo), max(hi, row.hi))
    js = np.array([0, *sorted(at), n + 1], dtype=float)
    los = np.array([0.0, *(at[j][0] for j in sorted(at)), 0.0])
    his = np.array([0.0, *(at[j][1] for j in sorted(at)), 0.0])
    grid = np.arange(1, n + 1, dtype=float)
    return np.interp(grid, js, los), np.interp(grid, js, his)


def line_space(threats: Sequence[ThreatInFrame], length: float, n: int) -> tuple[Array, Array, int,
                                                                                  list[LimitRow]]:
    """The space of one (sub-)line from its own start: bounds, chosen side and B^I rows."""
    side = side_of_path(threats)
    rows = initial_limits(threats, length, length / (n + 1), side)
    lo, hi = dimension_limits(rows, n, length)
    return lo, hi, side, rows


def threat_free_gaps(threats: Sequence[ThreatInFrame], length: float) -> list[tuple[float, float]]:
    """Interior stretches of (0, L) that no threat within 3 R of the line covers with [x-3R, x+3R]."""
    spans = sorted((t.x - INFLUENCE_RADII * t.radius, t.x + INFLUENCE_RADII * t.radius)
                   for t in threats if abs(t.d) <= INFLUENCE_RADII * t.radius)
    merged: list[list[float]] = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    gaps = []
    for (_, end), (start, _) in zip(merged, merged[1:]):
        a, b = max(end, 0.0), min(start, length)
        if b > a:
            gaps.append((a, b))
    return gaps


def split_space(threats: Sequence[ThreatInFrame], length: float, n: int,
                splits: Sequence[int]) -> SearchSpace:
    """The space with the given dimensions pinned to the line, each sub-line built on its own."""
    delta = length / (n + 1)
    lo, hi = np.zeros(n), np.zeros(n)
    sides, rows = [], []
    edges = [0, *sorted(splits), n + 1]
    for j_a, j_b in zip(edges, edges[1:]):
        sub_n = j_b - j_a - 1
        if sub_n <= 0:
            continue
        x_a = j_a * delta
        local = [ThreatInFrame(t.x - x_a, t.d, t.radius, t.degree) for t in threats]
        sub_lo, sub_hi, side, sub_rows = line_space(local, (j_b - j_a) * delta, sub_n)
        lo[j_a:j_b - 1], hi[j_a:j_b - 1] = sub_lo, sub_hi
        sides.append(side)
        rows.extend(LimitRow(r.lo, r.hi, r.x + x_a) for r in sub_rows)
    return SearchSpace(lo=lo, hi=hi, sides=tuple(sides), splits=tuple(sorted(splits)), rows=tuple(rows))


def candidate_spaces(threats: Sequence[ThreatInFrame], length: float, n: int,
                     max_splits: Sequence[int] = (0, 1, 2)) -> list[SearchSpace]:
    """B⁰ and the spaces split at the midpoints of the m longest interior gaps, m in ``max_splits``."""
    delta = length / (n + 1)
    gaps = sorted(threat_free_gaps(threats, length), key=lambda g: g[1] - g[0], reverse=True)
    spaces, seen = [], set()
    for m in max_splits:
        if m > len(gaps):
            continue
        splits = tuple(sorted({int(np.clip(round((a + b) / 2 / delta), 1, n)) for a, b in gaps[:m]}))
        if splits in seen:
            continue
        seen.add(splits)
        spaces.append(split_space(threats, length, n, splits))
    return spaces


def prior_space(threats: Sequence[ThreatInFrame], length: float, n: int,
                cost: Callable[[Array], Array],
                max_splits: Sequence[int] = (0, 1, 2)) -> tuple[SearchSpace, list[SearchSpace], Array]:
    """The refined space of §4.5: the candidate whose mid-seed ``cost`` is lowest.

    Returns the chosen space, every candidate, and the candidates' mid-seed costs (one vectorised call).
    """
    spaces = candidate_spaces(threats, length, n, max_splits)
    costs = np.asarray(cost(np.array([s.mid_seed for s in spaces])), dtype=float)
    return spaces[int(np.argmin(costs))], spaces, costs
