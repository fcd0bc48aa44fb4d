"""Path coding (SPEC §1): the frame of the line Ps→Pf and the decoding of ordinates into waypoints.

A path of ``n`` ordinates ``y_1..y_n`` has waypoints ``W_j = Ps + x_j u + y_j v`` at the fixed
abscissae ``x_j = j L/(n+1)``; ``u`` points from Ps to Pf and ``v`` is its left normal, so a positive
ordinate is left of travel ("upper" in the paper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class LineFrame:
    """Coordinates along (``u``) and across (``v``) the straight line from ``start`` to ``target``."""

    start: Array
    u: Array
    v: Array
    length: float

    @classmethod
    def between(cls, start: ArrayLike, target: ArrayLike) -> LineFrame:
        ps = np.asarray(start, dtype=float)
        pf = np.asarray(target, dtype=float)
        delta = pf - ps
        length = float(np.hypot(*delta))
        if not length > 0:
            raise ValueError("start and target coincide")
        u = delta / length
        return cls(start=ps, u=u, v=np.array([-u[1], u[0]]), length=length)

    def to_frame(self, points: ArrayLike) -> tuple[Array, Array]:
        """(along-track, signed cross-track) of map points shaped (..., 2)."""
        rel = np.asarray(points, dtype=float) - self.start
        return rel @ self.u, rel @ self.v

    def to_map(self, along: ArrayLike, cross: ArrayLike) -> Array:
        """Map points (..., 2) of frame coordinates."""
        a = np.asarray(along, dtype=float)[..., None]
        c = np.asarray(cross, dtype=float)[..., None]
        return self.start + a * self.u + c * self.v

    def abscissae(self, n: int) -> Array:
        """The fixed along-track positions ``x_1..x_n`` of the ``n`` coded waypoints."""
        return np.arange(1, n + 1, dtype=float) * (self.length / (n + 1))

    def decode(self, ordinates: ArrayLike) -> Array:
        """Waypoints in map units, start and target included: (..., n+2, 2) for ordinates (..., n)."""
        y = np.asarray(ordinates, dtype=float)
        n = y.shape[-1]
        along = np.concatenate([[0.0], self.abscissae(n), [self.length]])
        cross = np.concatenate([np.zeros(y.shape[:-1] + (1,)), y, np.zeros(y.shape[:-1] + (1,))], axis=-1)
        return self.to_map(np.broadcast_to(along, cross.shape), cross)

    def encode(self, waypoints: ArrayLike) -> Array:
        """Ordinates of waypoints that lie on the coding's abscissae (the inverse of :meth:`decode`)."""
        _, cross = self.to_frame(np.asarray(waypoints, dtype=float)[..., 1:-1, :])
        return cross
