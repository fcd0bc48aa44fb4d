"""The path objective of SPEC §2: radar-equation threat exposure plus fuel, vectorised over paths.

``J = k J_t + (1 - k) J_f`` where ``J_f`` is the path length and ``J_t`` a five-point quadrature of
``t_k (R_k / d)^4`` along every segment that enters threat ``k``'s circle. A path is feasible when no
segment enters any circle. Everything is computed in the line frame, where the abscissae are fixed.

Zones (:mod:`lavlink.plan.zones`: polygon no-fly zones, the operating area) are hard constraints
checked segment by segment: a segment that enters one makes the path infeasible and adds its
penalty ``J_z`` (the segment's length times one plus the mean depth of its five samples in the
zone, in units of its along-track length) to the threat term: ``J = k (J_t + J_z) + (1 - k) J_f``.
A feasible path has ``J_z = 0``, so the SPEC's objective, its certificate and the feasibility-first
ranking are unchanged; the penalty only orders infeasible paths by how much they intrude. A world
without zones runs exactly the threat kernels it ran before.

With other vehicles' trajectories (:class:`~lavlink.plan.traffic.Deconfliction`, a fleet's
prioritised planning) a path is also infeasible where it comes closer to one of them than the
required separation, and its cost grows with the shortfall (``SEPARATION_PENALTY`` per map unit):
feasibility-first ranking then leads the search out of the conflict as it leads it out of threats.
A separated path's cost is exactly the threat-and-fuel cost above.

Two implementations compute the same numbers: the numpy one below (``backend="numpy"``, the test
oracle) and the numba kernels of :mod:`lavlink.plan.kernels` (``backend="numba"``, the default: the
populations are small, so per-call overhead dominates numpy's cost).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lavlink.plan import kernels, zone_kernels
from lavlink.plan.geometry import Array, LineFrame
from lavlink.plan.scenario import Threat
from lavlink.plan.traffic import Deconfliction, TrafficTable, separation_violation
from lavlink.plan.zone_strips import segment_index
from lavlink.plan.zones import Zone, ZoneTable, penetration, segment_blocked

SAMPLE_FRACTIONS = np.array([0.1, 0.3, 0.5, 0.7, 0.9])
DISTANCE_EPS = 1e-9
BACKENDS = ("numba", "numpy")
#: cost per map unit of separation shortfall: 100 m short (0.1 km) costs 10, more than any detour
#: that gives way
SEPARATION_PENALTY = 100.0


@dataclass(frozen=True, eq=False)
class CostParts:
    """Per-path objective parts for a population of P paths."""

    cost: Array
    threat_cost: Array
    fuel_cost: Array
    feasible: NDArray[np.bool_]
    separation_shortfall: Array | None = None     # map units; None without traffic
    zone_cost: Array | None = None      # J_z (None: a world without zones)


@dataclass(frozen=True, eq=False)
class PathObjective:
    """The objective over ``n`` ordinates for fixed start, target and threats.

    Calling it on a ``(P, n)`` population returns ``P`` costs; :meth:`parts` also returns the threat
    and fuel parts and feasibility. It holds no counters: optimisers count their evaluations.
    """

    frame: LineFrame
    n: int
    centres_along: Array
    centres_cross: Array
    radii: Array
    degrees: Array
    k: float = 0.5
    backend: str = "numba"
    traffic: TrafficTable | None = None
    _deconfliction: Deconfliction | None = None
    zones: ZoneTable | None = None      # in the line frame (None: no zones)

    @classmethod
    def build(cls, start: ArrayLike, target: ArrayLike, threats: Sequence[Threat], n: int,
              k: float = 0.5, backend: str = "numba", deconfliction: Deconfliction | None = None,
              zones: ZoneTable | Sequence[Zone] = ()) -> PathObjective:
        """``zones``: polygon zones and operating areas in map units (a table or the zones);
        ``deconfliction``: the other vehicles' trajectories to keep clear of."""
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
        frame = LineFrame.between(start, target)
        centres = np.array([t.position for t in threats], dtype=float).reshape(-1, 2)
        along, cross = frame.to_frame(centres)
        zone_table = zones if isinstance(zones, ZoneTable) else ZoneTable.of(zones)
        table = None
        if deconfliction is not None and deconfliction.traffic:
            # the naive box [-L/2, L/2] bounds every search space the planner uses
            table = TrafficTable.build(deconfliction, frame, frame.length / 2)
            table = None if table.empty else table
        return cls(frame=frame, n=n, centres_along=along, centres_cross=cross,
                   radii=np.array([t.radius for t in threats], dtype=float),
                   degrees=np.array([t.degree for t in threats], dtype=float), k=k, backend=backend,
                   traffic=table, _deconfliction=deconfliction,
                   zones=zone_table.transformed(frame.to_frame) if zone_table.count else None)

    def narrowed(self, bounds: Array) -> PathObjective:
        """The same objective for a search within ``bounds`` ((n, 2) ordinates): traffic that can come
        near no path of the box is left out of the kernel (it cannot change a cost there)."""
        if self.traffic is None or self._deconfliction is None:
            return self
        reach = float(np.max(np.abs(bounds)))
        table = TrafficTable.build(self._deconfliction, self.frame, reach)
        return replace(self, traffic=None if table.empty else table)

    @cached_property
    def zone_segments(self) -> tuple[NDArray[np.int64], Array]:
        """The zones as the coded segments see them (:func:`lavlink.plan.zone_strips.segment_index`),
        what the compiled kernels take."""
        assert self.zones is not None
        return segment_index(self.zones, self._xs)

    def cached(self, name: str, make: Callable[[], Any]) -> Any:
        """``make()``, computed once per objective (what the planner derives from the world and the
        coding alone: the zones' edge ordinates of every band's grid)."""
        store = self.__dict__.setdefault("_derived", {})
        if name not in store:
            store[name] = make()
        return store[name]

    @cached_property
    def frame_zones(self) -> list[Zone]:
        """The zones in the line frame as :class:`Zone`\\ s (the numpy oracle's geometry)."""
        assert self.zones is not None
        return self.zones.zones()

    @cached_property
    def table(self) -> PairTable:
        """The (segment, threat) pairs that can touch, in the compiled kernels' CSR form."""
        xs = self._xs
        a, b = xs[:-1][:, None], xs[1:][:, None]
        near = (self.centres_along + self.radii > a) & (self.centres_along - self.radii < b)
        counts = near.sum(axis=1)
        ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return PairTable(xs=np.ascontiguousarray(xs), ptr=ptr,
                         thr=np.nonzero(near)[1].astype(np.int64),
                         ca=np.ascontiguousarray(self.centres_along, dtype=float),
                         cc=np.ascontiguousarray(self.centres_cross, dtype=float),
                         r2=np.ascontiguousarray(self.radii**2, dtype=float),
                         deg=np.ascontiguousarray(self.degrees, dtype=float), k=float(self.k))

    def evaluate(self, ordinates: ArrayLike) -> tuple[Array, NDArray[np.bool_]]:
        """(cost, infeasible) of a population: what feasibility-first optimisers rank by."""
        if self.backend == "numba":
            # the optimisers' hot path: straight to the kernel, no CostParts
            y = np.ascontiguousarray(np.atleast_2d(ordinates), dtype=float)
            self._check_shape(y)
            cost, _, _, infeasible, _ = self._kernel_parts(y)
            if self.traffic is not None:
                short = separation_violation(self.traffic, self._xs, y)
                cost = cost + SEPARATION_PENALTY * short
                infeasible = infeasible | (short > 0.0)
            return cost, infeasible
        parts = self.parts(ordinates)
        return parts.cost, ~parts.feasible

    @cached_property
    def _xs(self) -> Array:
        return np.concatenate([[0.0], self.frame.abscissae(self.n), [self.frame.length]])

    def _pairs_of(self, segments: NDArray[np.intp]) -> _Pairs:
        """The (segment, threat) pairs that can touch, with what is fixed about them precomputed.

        The abscissae are fixed, so a threat whose along-track extent [x - R, x + R] misses a
        segment's [x_i, x_i+1] can never gate it, whatever the ordinates.
        """
        xs = self._xs
        a, b = xs[segments][:, None], xs[segments + 1][:, None]
        near = (self.centres_along + self.radii > a) & (self.centres_along - self.radii < b)
        column, threat = np.nonzero(near)
        dx = xs[segments + 1] - xs[segments]
        cx = self.centres_along[threat] - xs[segments[column]]
        ddx = dx[column]
        return _Pairs(dx2=dx**2, column=column, cx=cx, ddx=ddx, cx_ddx=cx * ddx,
                      cross=self.centres_cross[threat], r2=self.radii[threat] ** 2,
                      sx0=cx[:, None] - SAMPLE_FRACTIONS[None, :] * ddx[:, None],
                      degree=self.degrees[threat])

    @cached_property
    def _all_pairs(self) -> _Pairs:
        return self._pairs_of(np.arange(self.n + 1))

    def __call__(self, ordinates: ArrayLike) -> Array:
        return self.parts(ordinates).cost

    def _check_shape(self, y: Array) -> None:
        if y.shape[-1] != self.n:
            raise ValueError(f"expected ordinates of length {self.n}, got shape {y.shape}")

    def parts(self, ordinates: ArrayLike) -> CostParts:
        parts = self._threat_fuel_parts(ordinates)
        if self.traffic is None:
            return parts
        short = separation_violation(self.traffic, self._xs, np.atleast_2d(np.asarray(ordinates, dtype=float)))
        return CostParts(cost=parts.cost + SEPARATION_PENALTY * short, threat_cost=parts.threat_cost,
                         fuel_cost=parts.fuel_cost, feasible=parts.feasible & (short <= 0.0),
                         separation_shortfall=short, zone_cost=parts.zone_cost)

    def _threat_fuel_parts(self, ordinates: ArrayLike) -> CostParts:
        y = np.atleast_2d(np.asarray(ordinates, dtype=float))
        self._check_shape(y)
        if self.backend == "numba":
            cost, threat, fuel, infeasible, zone = self._kernel_parts(np.ascontiguousarray(y))
            return CostParts(cost=cost, threat_cost=threat, fuel_cost=fuel, feasible=~infeasible, zone_cost=zone)
        ys = np.zeros((y.shape[0], self.n + 2))
        ys[:, 1:-1] = y
        threat_cost, length, gated = self._segments(self._all_pairs, ys[:, :-1], ys[:, 1:])
        fuel = length.sum(axis=1)
        threat_total = threat_cost.sum(axis=1)
        if self.zones is None:
            return CostParts(cost=self.k * threat_total + (1 - self.k) * fuel, threat_cost=threat_total,
                             fuel_cost=fuel, feasible=np.asarray(~gated.any(axis=1)))
        zone_cost, blocked = self._zone_segments_numpy(np.arange(self.n + 1), ys[:, :-1], ys[:, 1:])
        zone_total = zone_cost.sum(axis=1)
        return CostParts(cost=self.k * (threat_total + zone_total) + (1 - self.k) * fuel, threat_cost=threat_total,
                         fuel_cost=fuel, feasible=np.asarray(~(gated.any(axis=1) | blocked.any(axis=1))),
                         zone_cost=zone_total)

    def _kernel_parts(self, y: Array) -> tuple[Array, Array, Array, NDArray[np.bool_], Array | None]:
        """(cost, threat cost, fuel, infeasible, zone cost) of a C-contiguous population, by the
        compiled kernels (the zones' only in a world with zones)."""
        t = self.table
        p = y.shape[0]
        cost, threat, fuel = np.empty(p), np.empty(p), np.empty(p)
        infeasible = np.empty(p, dtype=np.bool_)
        kernels.path_parts(y, t.xs, t.ptr, t.thr, t.ca, t.cc, t.r2, t.deg, t.k, cost, threat, fuel,
                           infeasible)
        if self.zones is None:
            return cost, threat, fuel, infeasible, None
        zone = np.empty(p)
        zone_kernels.path_zones(y, t.xs, *self.zone_segments, *self.zones.packed, zone, infeasible)
        cost = self.k * (threat + zone) + (1 - self.k) * fuel
        return cost, threat, fuel, infeasible, zone

    def _zone_segments_numpy(self, segments: NDArray[np.intp], ya: Array, yb: Array) -> tuple[Array, NDArray[np.bool_]]:
        """(penalty, blocked) of segments ``segments`` from ``ya`` to ``yb`` ((P, S) each), by the
        reference geometry of :mod:`lavlink.plan.zones`, leg by leg (the oracle)."""
        xs = self._xs
        zones = self.frame_zones
        cost = np.zeros(ya.shape)
        blocked = np.zeros(ya.shape, dtype=bool)
        for p in range(ya.shape[0]):
            for c, i in enumerate(segments):
                a = np.array([xs[i], ya[p, c]])
                b = np.array([xs[i + 1], yb[p, c]])
                for z in zones:
                    if segment_blocked(z, a, b):
                        blocked[p, c] = True
                        samples = [penetration(z, a + s * (b - a)) for s in SAMPLE_FRACTIONS]
                        cost[p, c] += float(np.hypot(*(b - a))) * (1 + sum(samples) / (5 * (b[0] - a[0])))
        return cost, blocked

    def segment_parts(self, segments: ArrayLike, y_from: ArrayLike, y_to: ArrayLike
                      ) -> tuple[Array, Array, NDArray[np.bool_]]:
        """Threat cost (zone penalties included), length and gate (zones included) of segments ``i``
        from ordinate ``y_from`` at ``x_i`` to ``y_to`` at ``x_i+1`` (0 and n+1 are start and
        target, whose ordinate is 0).

        ``y_from`` and ``y_to`` are (P, len(segments)); the objective is the sum over segments of
        ``k threat + (1 - k) length``, which is what the exact dynamic programme exploits.
        """
        pairs = self._pairs_of(np.asarray(segments, dtype=np.intp))
        ya, yb = np.asarray(y_from, dtype=float), np.asarray(y_to, dtype=float)
        threat, length, gated = self._segments(pairs, ya, yb)
        if self.zones is None:
            return threat, length, gated
        zone, blocked = self._zone_segments_numpy(np.asarray(segments, dtype=np.intp), ya, yb)
        return threat + zone, length, gated | blocked

    def _segments(self, pairs: _Pairs, ya: Array, yb: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        p, s_count = ya.shape
        dy = yb - ya                                    # (P, S)
        len2_all = pairs.dx2 + dy * dy
        seg_len = np.sqrt(len2_all)
        threat_cost = np.zeros((p, s_count))
        gated = np.zeros((p, s_count), dtype=bool)
        column = pairs.column
        if column.size == 0:
            return threat_cost, seg_len, gated
        # Segment start -> threat centre for every candidate pair: (P, M); the x parts are fixed.
        cy = pairs.cross - ya[:, column]
        ddy = dy[:, column]
        len2 = np.maximum(len2_all[:, column], DISTANCE_EPS)
        t = np.minimum(np.maximum((pairs.cx_ddx + cy * ddy) / len2, 0.0), 1.0)
        ex = pairs.cx - t * pairs.ddx
        ey = cy - t * ddy
        gate = ex * ex + ey * ey < pairs.r2
        # The quadrature only where a segment enters a circle.
        ip, im = np.nonzero(gate)
        sy = cy[ip, im][:, None] - SAMPLE_FRACTIONS[None, :] * ddy[ip, im][:, None]
        sx = pairs.sx0[im]
        ratio2 = pairs.r2[im][:, None] / np.maximum(sx * sx + sy * sy, DISTANCE_EPS**2)
        col = column[im]
        exposure = (ratio2 * ratio2).sum(axis=1) * pairs.degree[im] * seg_len[ip, col]
        flat = ip * s_count + col
        threat_cost = (np.bincount(flat, weights=exposure, minlength=p * s_count)
                       .reshape(p, s_count) / len(SAMPLE_FRACTIONS))
        gated.reshape(-1)[flat] = True
        return threat_cost, seg_len, gated


@dataclass(frozen=True, eq=False)
class _Pairs:
    """Segment-threat pairs that can touch, and their fixed (along-track) quantities."""

    dx2: Array          # (S,) squared along-track length of each segment
    column: NDArray[np.intp]   # (M,) the pair's segment, as a column of the segment arrays
    cx: Array           # (M,) along-track offset from the segment start to the centre
    ddx: Array          # (M,) along-track length of the pair's segment
    cx_ddx: Array
    cross: Array        # (M,) the centre's ordinate
    r2: Array           # (M,) squared radius
    sx0: Array          # (M, 5) along-track offsets from the sample points to the centre
    degree: Array


@dataclass(frozen=True, eq=False)
class PairTable:
    """What the compiled kernels need of an objective: abscissae, CSR pairs, threats, k."""

    xs: Array                   # (n+2,) abscissae, start and target included
    ptr: NDArray[np.int64]      # (n+2,) segment i's threats are thr[ptr[i]:ptr[i+1]]
    thr: NDArray[np.int64]
    ca: Array                   # (K,) along-track centres
    cc: Array                   # (K,) cross-track centres
    r2: Array                   # (K,) squared radii
    deg: Array                  # (K,) threat degrees
    k: float
