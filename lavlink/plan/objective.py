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

    @cached_property
    def _pairs(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """(segment, threat) pairs that can touch: the abscissae are fixed, so a threat whose
        along-track extent [x - R, x + R] misses a segment's [x_i, x_i+1] can never gate it."""
        xs = self._xs
        near = ((self.centres_along[None, :] + self.radii[None, :] > xs[:-1, None])
                & (self.centres_along[None, :] - self.radii[None, :] < xs[1:, None]))
        seg, threat = np.nonzero(near)
        return seg, threat

    def __call__(self, ordinates: ArrayLike) -> Array:
        return self.parts(ordinates).cost

    def parts(self, ordinates: ArrayLike) -> CostParts:
        y = np.atleast_2d(np.asarray(ordinates, dtype=float))
        if y.shape[-1] != self.n:
            raise ValueError(f"expected ordinates of length {self.n}, got shape {y.shape}")
        p = y.shape[0]
        xs = self._xs
        ys = np.zeros((p, self.n + 2))
        ys[:, 1:-1] = y
        dx = np.diff(xs)                               # (S,)
        dy = ys[:, 1:] - ys[:, :-1]                    # (P, S)
        seg_len = np.sqrt(dx**2 + dy**2)               # (P, S)
        fuel = seg_len.sum(axis=1)
        seg, threat = self._pairs
        if seg.size == 0:
            return CostParts(cost=(1 - self.k) * fuel, threat_cost=np.zeros(p), fuel_cost=fuel,
                             feasible=np.ones(p, dtype=bool))
        # Segment start -> threat centre for every candidate pair: (P, M).
        cx = self.centres_along[threat] - xs[seg]      # (M,), fixed abscissae
        cy = self.centres_cross[threat] - ys[:, seg]   # (P, M)
        ddx, ddy = dx[seg], dy[:, seg]
        len2 = np.maximum(seg_len[:, seg] ** 2, DISTANCE_EPS)
        t = np.clip((cx * ddx + cy * ddy) / len2, 0.0, 1.0)
        gate = (cx - t * ddx) ** 2 + (cy - t * ddy) ** 2 < self.radii[threat] ** 2
        # The quadrature only where a segment enters a circle.
        ip, im = np.nonzero(gate)
        s = SAMPLE_FRACTIONS[None, :]
        sx = cx[im][:, None] - s * ddx[im][:, None]
        sy = cy[ip, im][:, None] - s * ddy[ip, im][:, None]
        ratio2 = self.radii[threat[im]][:, None] ** 2 / np.maximum(sx**2 + sy**2, DISTANCE_EPS**2)
        exposure = (ratio2 * ratio2).sum(axis=1) * self.degrees[threat[im]] * seg_len[ip, seg[im]]
        threat_cost = np.bincount(ip, weights=exposure, minlength=p) / len(SAMPLE_FRACTIONS)
        return CostParts(cost=self.k * threat_cost + (1 - self.k) * fuel, threat_cost=threat_cost,
                         fuel_cost=fuel, feasible=~gate.any(axis=1))
