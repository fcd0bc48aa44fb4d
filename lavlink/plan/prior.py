"""The prior-knowledge search spaces: paper §3 / SPEC §4, and the band round the free path.

efwa-pk's default space is :func:`free_path_space`, the band round the shortest
threat-free path (docs/planner-decisions.md, D2); the paper's spaces below remain its fallback and
``PriorOptions(band="paper")``.

From the threats alone (no optimisation) it predicts on which side of the line Ps→Pf the optimal path
runs and builds per-dimension bounds ``[lo_j, hi_j]`` that hug the threats' edges on that side. The
refinement of §4.5 (paper Fig. 9) splits the line at threat-free gaps so that the path may change
sides between clusters, and keeps the candidate space whose mid-seed costs least.

Decisions beyond the SPEC, each with its reason:

- **Chord rows** (``rule="chord"``, the default). SPEC §4.3 gives each threat one row at its own
  along-track position ``x_i``; a circle spans several coded abscissae, and on paper-table1 the
  SPEC's space puts the mid-seed's waypoint 9 (n = 20) 13.5 units from threat 5's centre, inside its
  15-unit radius: the mid-seed is infeasible for every n. lavlink applies the same Fig. 3 rule at
  every coded abscissa ``x_j`` the circle spans, with the half-chord ``sqrt(R² - (x_j - x_i)²)`` in
  place of ``R`` (at ``x_j = x_i`` it is the SPEC's row), and where several threats bound one
  dimension it intersects their constraints instead of taking the hull (which straddles the inner
  circle again): a crossing threat's near edge is a bound the path must pass beyond, an on-side
  threat's near edge one it must stay inside of; the band runs from the outermost of the first to the
  innermost of the second (width ΔL from the one that exists when only one kind does; the crossing
  bound wins a conflict). ``rule="spec"`` keeps the SPEC's rows and hull for comparison.
- The side of a (sub-)line is judged on the threats alongside it (``0 < x < L``), the same threats
  that can impose rows; a threat behind a sub-line's start says nothing about which side it needs.
- Only *interior* gaps (between two threat projections) are split points — a gap touching Ps or Pf
  separates nothing; split points are placed on the nearest coded abscissa so that the sub-lines
  share the main line's ΔL and frame.
"""

from __future__ import annotations

import itertools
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
    crossing: bool = True   # True: pass beyond the near edge; False: stay between it and the line


@dataclass(frozen=True, eq=False)
class SearchSpace:
    """Per-dimension bounds for the n ordinates, and how they were made."""

    lo: Array
    hi: Array
    sides: tuple[int, ...]          # P_PD of each sub-line, in order from Ps
    splits: tuple[int, ...]         # pinned dimensions (1-based), empty for the unsplit space
    rows: tuple[LimitRow, ...]      # the B^I rows of all sub-lines, x along the main line
    centre: Array | None = None     # the seed when it is not the middle of the band

    @property
    def bounds(self) -> Array:
        return np.column_stack([self.lo, self.hi])

    @property
    def mid_seed(self) -> Array:
        return (self.lo + self.hi) / 2 if self.centre is None else self.centre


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
    degrees = [effective_degree(t) for t in threats]
    t_up = sum(up for up, _ in degrees)
    t_down = sum(down for _, down in degrees)
    return UPPER if t_down - t_up >= 0 else LOWER


def _limit(t: ThreatInFrame, half_chord: float, delta: float, side: int) -> tuple[float, float] | None:
    """(near, far) ordinates the path should take beside ``t`` where its half-chord is ``half_chord``."""
    if abs(t.d) < t.radius:                       # crosses the line: pass round its far edge
        near = t.d + side * half_chord
        return near, near + side * delta
    if abs(t.d) <= INFLUENCE_RADII * t.radius and t.d * side > 0:  # on our side: pass inside it
        near = t.d - side * half_chord
        return near, near - side * delta
    return None


def initial_limits(threats: Sequence[ThreatInFrame], length: float, delta: float,
                   side: int) -> list[LimitRow]:
    """B^I (paper Fig. 3 with its typos fixed, SPEC §4.3): one row per threat that shapes the path."""
    rows = []
    for t in threats:
        if 0 < t.x < length and (limit := _limit(t, t.radius, delta, side)) is not None:
            rows.append(LimitRow(lo=min(limit), hi=max(limit), x=t.x))
    return rows


def chord_limits(threats: Sequence[ThreatInFrame], length: float, n: int, side: int) -> list[LimitRow]:
    """The Fig. 3 rule at every coded abscissa a threat's circle spans (see the module docstring)."""
    delta = length / (n + 1)
    xs = np.arange(1, n + 1) * delta
    rows = []
    for t in threats:
        if not 0 < t.x < length:
            continue
        spanned = [x for x in xs if abs(x - t.x) < t.radius] or [xs[int(np.clip(round(t.x / delta), 1, n)) - 1]]
        for x in spanned:
            half_chord = math.sqrt(max(t.radius**2 - (x - t.x) ** 2, 0.0))
            if (limit := _limit(t, half_chord, delta, side)) is not None:
                rows.append(LimitRow(lo=min(limit), hi=max(limit), x=float(x),
                                     crossing=abs(t.d) < t.radius))
    return rows


def _merge_hull(rows: Sequence[LimitRow], side: int, delta: float) -> tuple[float, float]:
    return min(r.lo for r in rows), max(r.hi for r in rows)


def _merge_constraints(rows: Sequence[LimitRow], side: int, delta: float) -> tuple[float, float]:
    """Intersect the rows of one dimension as constraints along ``side`` (see the module docstring)."""
    def near(r: LimitRow) -> float:   # the circle's edge: the row's end nearest the circle
        return r.hi if (side == LOWER) == r.crossing else r.lo

    beyond = [side * near(r) for r in rows if r.crossing]
    inside = [side * near(r) for r in rows if not r.crossing]
    if beyond and inside and max(beyond) < min(inside):   # room between the two kinds
        a, b = max(beyond), min(inside)
    elif beyond:                                           # only crossing bounds, or a conflict
        a = max(beyond)
        b = a + delta
    else:
        b = min(inside)
        a = b - delta
    return min(side * a, side * b), max(side * a, side * b)


def dimension_limits(rows: Sequence[LimitRow], n: int, length: float,
                     constraint_side: int | None = None) -> tuple[Array, Array]:
    """B (paper Fig. 6, SPEC §4.4): rows on their nearest dimension, merged, anchored interpolation.

    Rows that land on one dimension merge into their hull (SPEC), or, with ``constraint_side``, into
    the intersection of their constraints (the chord rule's merge).
    """
    delta = length / (n + 1)
    if not rows:
        return np.full(n, -delta), np.full(n, delta)
    by_dim: dict[int, list[LimitRow]] = {}
    for row in rows:
        by_dim.setdefault(int(np.clip(round(row.x / delta), 1, n)), []).append(row)
    merge = _merge_hull if constraint_side is None else _merge_constraints
    js = sorted(by_dim)
    limits = [merge(by_dim[j], constraint_side or UPPER, delta) for j in js]
    grid = np.arange(1, n + 1, dtype=float)
    anchors = np.array([0, *js, n + 1], dtype=float)
    lo = np.interp(grid, anchors, [0.0, *(a for a, _ in limits), 0.0])
    hi = np.interp(grid, anchors, [0.0, *(b for _, b in limits), 0.0])
    return lo, hi


RULES = ("chord", "spec")


def line_space(threats: Sequence[ThreatInFrame], length: float, n: int, rule: str = "chord",
               side: int | None = None) -> tuple[Array, Array, int, list[LimitRow]]:
    """The space of one (sub-)line from its own start: bounds, side (eq. 7 unless given), rows."""
    alongside = [t for t in threats if 0 < t.x < length]
    side = side_of_path(alongside) if side is None else side
    if rule == "spec":
        rows = initial_limits(alongside, length, length / (n + 1), side)
        lo, hi = dimension_limits(rows, n, length)
    elif rule == "chord":
        rows = chord_limits(alongside, length, n, side)
        lo, hi = dimension_limits(rows, n, length, constraint_side=side)
    else:
        raise ValueError(f"unknown rule {rule!r}; expected one of {', '.join(RULES)}")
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
                splits: Sequence[int], rule: str = "chord",
                sides: Sequence[int] | None = None) -> SearchSpace:
    """The space with the given dimensions pinned to the line, each sub-line built on its own.

    ``sides`` forces the side of each non-empty sub-line; by default eq. 7 chooses it.
    """
    delta = length / (n + 1)
    lo, hi = np.zeros(n), np.zeros(n)
    chosen: list[int] = []
    rows: list[LimitRow] = []
    for i, (j_a, j_b) in enumerate(sub_lines(n, splits)):
        sub_n = j_b - j_a - 1
        x_a = j_a * delta
        local = [ThreatInFrame(t.x - x_a, t.d, t.radius, t.degree) for t in threats]
        sub_lo, sub_hi, side, sub_rows = line_space(local, (j_b - j_a) * delta, sub_n, rule,
                                                    None if sides is None else sides[i])
        lo[j_a:j_b - 1], hi[j_a:j_b - 1] = sub_lo, sub_hi
        chosen.append(side)
        rows.extend(LimitRow(r.lo, r.hi, r.x + x_a, r.crossing) for r in sub_rows)
    return SearchSpace(lo=lo, hi=hi, sides=tuple(chosen), splits=tuple(sorted(splits)), rows=tuple(rows))


def sub_lines(n: int, splits: Sequence[int]) -> list[tuple[int, int]]:
    """(first, last) dimension indices bounding each non-empty sub-line; 0 and n+1 are Ps and Pf."""
    edges = [0, *sorted(splits), n + 1]
    return [(a, b) for a, b in zip(edges, edges[1:]) if b - a > 1]


def candidate_spaces(threats: Sequence[ThreatInFrame], length: float, n: int,
                     max_splits: Sequence[int] = (0, 1, 2), rule: str = "chord",
                     both_sides: bool = True) -> list[SearchSpace]:
    """B⁰ and the spaces split at the midpoints of the m longest interior gaps, m in ``max_splits``.

    With ``both_sides`` every assignment of sides to the sub-lines is a candidate too (SPEC §4.2's
    "more robust equivalent": eq. 7 is a heuristic, the mid-seed cost is a measurement).
    """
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
        by_rule = split_space(threats, length, n, splits, rule)
        spaces.append(by_rule)
        if both_sides:
            for sides in itertools.product((UPPER, LOWER), repeat=len(sub_lines(n, splits))):
                if sides != by_rule.sides:
                    spaces.append(split_space(threats, length, n, splits, rule, sides))
    return spaces


MAX_SIDE_THREATS = 10   # 2^10 side assignments at most; beyond that only eq. 7 and its splits


def side_assignment_spaces(threats: Sequence[ThreatInFrame], length: float, n: int,
                           width_steps: float = 2.0) -> list[SearchSpace]:
    """One space per way of passing each threat near the line on one side or the other.

    Beyond the paper (its conclusion asks for "more rules"): §4.5's splits let the path change sides
    only at threat-free gaps, and random battlefields rarely have one. Here every threat within 3 R
    of the line is passed on a side of its own. At each coded abscissa its circle spans, passing on
    side ``s`` bounds the ordinate beyond the circle's edge ``d + s h`` (h the half-chord) — a bound
    only where the straight line would not already satisfy it. A dimension between a lower and an
    upper bound gets the corridor between them; with one bound, a band ``width_steps`` ΔL wide
    beyond it (Fig. 3 uses one ΔL; two found a feasible path in 38 of 39 feasible random §4.2
    scenarios against 36); with none, the anchored interpolation of §4.4. An assignment whose bounds cross (the path
    cannot pass between two overlapping circles) is dropped. Identical bands are kept once.
    """
    near = [t for t in threats if 0 < t.x < length and abs(t.d) <= INFLUENCE_RADII * t.radius]
    if not near or len(near) > MAX_SIDE_THREATS:
        return []
    delta = length / (n + 1)
    xs = np.arange(1, n + 1) * delta
    d = np.array([t.d for t in near])[None, :, None]
    x = np.array([t.x for t in near])[:, None]
    r = np.array([t.radius for t in near])[:, None]
    half = np.sqrt(np.maximum(r**2 - (xs[None, :] - x) ** 2, 0.0))[None]      # (1, T, n)
    spanned = (np.abs(xs[None, :] - x) < r)[None]
    signs = np.array(list(itertools.product((UPPER, LOWER), repeat=len(near))), dtype=float)[:, :, None]
    edge = d + signs * half                                                    # (C, T, n)
    binding = spanned & (signs * edge > 0)
    lower = np.where(binding & (signs > 0), edge, -np.inf).max(axis=1)        # (C, n)
    upper = np.where(binding & (signs < 0), edge, np.inf).min(axis=1)
    has_lo, has_hi = np.isfinite(lower), np.isfinite(upper)
    valid = ~(has_lo & has_hi & (lower >= upper)).any(axis=1)
    lo = np.where(has_lo, lower, upper - width_steps * delta)
    hi = np.where(has_hi, upper, lower + width_steps * delta)
    free = ~(has_lo | has_hi)
    grid = np.arange(1, n + 1, dtype=float)
    spaces, seen = [], set()
    for c in np.nonzero(valid)[0]:
        bounded = ~free[c]
        if bounded.any():
            anchors = np.concatenate([[0.0], grid[bounded], [n + 1.0]])
            lo_c = np.interp(grid, anchors, np.concatenate([[0.0], lo[c, bounded], [0.0]]))
            hi_c = np.interp(grid, anchors, np.concatenate([[0.0], hi[c, bounded], [0.0]]))
        else:
            lo_c, hi_c = np.full(n, -delta), np.full(n, delta)
        key = (lo_c.round(9).tobytes(), hi_c.round(9).tobytes())
        if key in seen:
            continue
        seen.add(key)
        spaces.append(SearchSpace(lo=lo_c, hi=hi_c, sides=tuple(int(v) for v in signs[c, :, 0]),
                                  splits=(), rows=()))
    return spaces


def prior_space(threats: Sequence[ThreatInFrame], length: float, n: int,
                cost: Callable[[Array], Array],
                max_splits: Sequence[int] = (0, 1, 2), rule: str = "chord", both_sides: bool = True,
                per_threat_sides: bool = True) -> tuple[SearchSpace, list[SearchSpace], Array]:
    """The refined space of §4.5: the candidate whose mid-seed ``cost`` is lowest.

    Candidates are B⁰ and its splits (both sides of each with ``both_sides``) and, with
    ``per_threat_sides``, :func:`side_assignment_spaces`. Returns the chosen space, every
    candidate, and the candidates' mid-seed costs (one vectorised call).
    """
    spaces = candidate_spaces(threats, length, n, max_splits, rule, both_sides)
    if per_threat_sides:
        spaces += side_assignment_spaces(threats, length, n)
    costs = np.asarray(cost(np.array([s.mid_seed for s in spaces])), dtype=float)
    return spaces[int(np.argmin(costs))], spaces, costs


def free_path_space(along: Array, cross: Array, length: float, n: int, width_steps: float,
                    threats: Sequence[ThreatInFrame] = ()) -> SearchSpace | None:
    """The band that follows the shortest threat-free path: its ordinate ± ``width_steps`` ΔL.

    ``along``/``cross`` sample the path in the line frame (start to target). Beyond the paper:
    the exact shortest threat-free path (the certificate's visibility graph) already says on which
    side of every threat the optimum passes, which eq. 7 and the Fig. 9 splits only guess; on
    every one of 120 tuning worlds the optimum lay inside this band at ±0.5 ΔL (see
    ``docs/planner-decisions.md``). ``None`` when the path turns back along the line (a coded
    path, whose abscissae increase, cannot follow it); the caller then uses :func:`prior_space`.
    ``sides`` gives, per threat within 3 R of the line and alongside it, the side the path takes.
    """
    if len(along) < 2 or np.any(np.diff(along) < -1e-9 * length):
        return None
    delta = length / (n + 1)
    xs = np.arange(1, n + 1) * delta
    centre = np.interp(xs, along, cross)
    lo, hi = centre - width_steps * delta, centre + width_steps * delta
    sides = tuple(UPPER if np.interp(t.x, along, cross) >= t.d else LOWER for t in threats
                  if 0 < t.x < length and abs(t.d) <= INFLUENCE_RADII * t.radius)
    return SearchSpace(lo=lo, hi=hi, sides=sides, splits=(), rows=(), centre=centre)
