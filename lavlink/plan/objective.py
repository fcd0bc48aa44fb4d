"""The path objective of SPEC §2: radar-equation threat exposure plus fuel, vectorised over paths.

``J = k J_t + (1 - k) J_f`` where ``J_f`` is the path length and ``J_t`` a five-point quadrature of
``t_k (R_k / d)^4`` along every segment that enters threat ``k``'s circle. A path is feasible when no
segment enters any circle. Everything is computed in the line frame, where the abscissae are fixed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lavlink.plan.geometry import Array, LineFrame
from lavlink.scenario import Threat

SAMPLE_FRACTIONS = np.array([0.1, 0.3, 0.5, 0.7, 0.9])
DISTANCE_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class CostParts:
    """Per-path objective parts for a population of P paths."""

    cost: Array
    threat_cost: Array
    fuel_cost: Array
    feasible: NDArray[np.bool_]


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

    @classmethod
    def build(cls, start: ArrayLike, target: ArrayLike, threats: Sequence[Threat], n: int,
              k: float = 0.5) -> PathObjective:
        frame = LineFrame.between(start, target)
        centres = np.array([t.position for t in threats], dtype=float).reshape(-1, 2)
        along, cross = frame.to_frame(centres)
        return cls(frame=frame, n=n, centres_along=along, centres_cross=cross,
                   radii=np.array([t.radius for t in threats], dtype=float),
                   degrees=np.array([t.degree for t in threats], dtype=float), k=k)

    @cached_property
    def _xs(self) -> Array:
        return np.concatenate([[0.0], self.frame.abscissae(self.n), [self.frame.length]])

    def _pairs_of(self, segments: NDArray[np.intp]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """(column, threat) pairs that can touch, for segments given by index.

        The abscissae are fixed, so a threat whose along-track extent [x - R, x + R] misses a
        segment's [x_i, x_i+1] can never gate it, whatever the ordinates.
        """
        xs = self._xs
        a, b = xs[segments][:, None], xs[segments + 1][:, None]
        near = (self.centres_along + self.radii > a) & (self.centres_along - self.radii < b)
        column, threat = np.nonzero(near)
        return column, threat

    @cached_property
    def _all_segments(self) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
        segments = np.arange(self.n + 1)
        return (segments, *self._pairs_of(segments))

    def __call__(self, ordinates: ArrayLike) -> Array:
        return self.parts(ordinates).cost

    def parts(self, ordinates: ArrayLike) -> CostParts:
        y = np.atleast_2d(np.asarray(ordinates, dtype=float))
        if y.shape[-1] != self.n:
            raise ValueError(f"expected ordinates of length {self.n}, got shape {y.shape}")
        ys = np.zeros((y.shape[0], self.n + 2))
        ys[:, 1:-1] = y
        segments, column, threat = self._all_segments
        threat_cost, length, gated = self._segments(segments, column, threat, ys[:, :-1], ys[:, 1:])
        fuel = length.sum(axis=1)
        threat_total = threat_cost.sum(axis=1)
        return CostParts(cost=self.k * threat_total + (1 - self.k) * fuel, threat_cost=threat_total,
                         fuel_cost=fuel, feasible=~gated.any(axis=1))

    def segment_parts(self, segments: ArrayLike, y_from: ArrayLike, y_to: ArrayLike
                      ) -> tuple[Array, Array, NDArray[np.bool_]]:
        """Threat cost, length and gate of segments ``i`` from ordinate ``y_from`` at ``x_i`` to
        ``y_to`` at ``x_i+1`` (0 and n+1 are start and target, whose ordinate is 0).

        ``y_from`` and ``y_to`` are (P, len(segments)); the objective is the sum over segments of
        ``k threat + (1 - k) length``, which is what the exact dynamic programme exploits.
        """
        seg = np.asarray(segments, dtype=np.intp)
        column, threat = self._pairs_of(seg)
        return self._segments(seg, column, threat, np.asarray(y_from, dtype=float),
                              np.asarray(y_to, dtype=float))

    def _segments(self, seg: NDArray[np.intp], column: NDArray[np.intp], threat: NDArray[np.intp],
                  ya: Array, yb: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        xs = self._xs
        p, s_count = ya.shape
        dx = xs[seg + 1] - xs[seg]                      # (S,)
        dy = yb - ya                                    # (P, S)
        seg_len = np.sqrt(dx**2 + dy**2)
        threat_cost = np.zeros((p, s_count))
        gated = np.zeros((p, s_count), dtype=bool)
        if column.size == 0:
            return threat_cost, seg_len, gated
        # Segment start -> threat centre for every candidate pair: (P, M).
        cx = self.centres_along[threat] - xs[seg[column]]   # (M,): the abscissae are fixed
        cy = self.centres_cross[threat] - ya[:, column]     # (P, M)
        ddx, ddy = dx[column], dy[:, column]
        len2 = np.maximum(seg_len[:, column] ** 2, DISTANCE_EPS)
        t = np.clip((cx * ddx + cy * ddy) / len2, 0.0, 1.0)
        gate = (cx - t * ddx) ** 2 + (cy - t * ddy) ** 2 < self.radii[threat] ** 2
        # The quadrature only where a segment enters a circle.
        ip, im = np.nonzero(gate)
        s = SAMPLE_FRACTIONS[None, :]
        sx = cx[im][:, None] - s * ddx[im][:, None]
        sy = cy[ip, im][:, None] - s * ddy[ip, im][:, None]
        ratio2 = self.radii[threat[im]][:, None] ** 2 / np.maximum(sx**2 + sy**2, DISTANCE_EPS**2)
        col = column[im]
        exposure = (ratio2 * ratio2).sum(axis=1) * self.degrees[threat[im]] * seg_len[ip, col]
        flat = ip * s_count + col
        threat_cost = (np.bincount(flat, weights=exposure, minlength=p * s_count)
                       .reshape(p, s_count) / len(SAMPLE_FRACTIONS))
        gated.reshape(-1)[flat] = True
        return threat_cost, seg_len, gated
