"""Other vehicles as moving obstacles with known paths: the separation a planned path must keep.

In a fleet, each vehicle's plan is a trajectory in time: its route flown at its speed from where it
is now, then a loiter at its target. A vehicle planned after others (prioritised planning) treats
their trajectories as :class:`Traffic`: piecewise-linear in time, known knot by knot. Its own
trajectory comes from the coded path: waypoint ``W_j`` is reached at ``T_j = delay + s_j / speed``,
``s_j`` the path length up to it.

The separation a path must keep from traffic ``k`` at look-ahead ``t`` seconds is

    required_k(t) = separation + min(growth_per_s * t, buffer_max)  (+ either side's loiter radius once it loiters)

The growth is the buffer for what is flown rather than planned: a speed error of ±ε moves a vehicle
±ε·v·t along its track by time ``t``, so two vehicles drift apart in time by up to ε(v_i + v_j)·t.
The buffer stops growing at ``buffer_max``: the bridge re-predicts every vehicle from its latest fix
every second, so far ahead only the drift until the next prediction has to be covered, not the whole
look-ahead's. Beyond ``horizon_s`` nothing is checked (the bridge replans long before).

Between consecutive knots of either trajectory both move linearly, so their distance is the norm of
a linear function of time and its minimum over the interval has a closed form. The required
separation is taken at the interval's end (it only grows): a conservative check on intervals a few
seconds long. A path is separated when every interval's margin (distance minus required) is ≥ 0.

:func:`separation_violation` scores a whole population (the optimisers' hot path, compiled in
:mod:`lavlink.plan.traffic_kernels`);
:func:`encounters` reports, for one path, the closest approach to every traffic vehicle: the
separation certificate the bridge reports with every plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from lavlink.plan.geometry import Array, LineFrame

Point = tuple[float, float]


@dataclass(frozen=True)
class Traffic:
    """Another vehicle's trajectory: at ``times_s[i]`` (seconds from now, increasing) it is at
    ``points[i]`` (map units), moving linearly between; before the first knot it is at the first
    point, after the last it loiters there within ``tail_radius`` (map units)."""

    name: str
    times_s: tuple[float, ...]
    points: tuple[Point, ...]
    tail_radius: float = 0.0

    def __post_init__(self) -> None:
        if not self.times_s or len(self.times_s) != len(self.points):
            raise ValueError("a trajectory needs as many knot times as points, at least one")
        if any(b < a for a, b in zip(self.times_s, self.times_s[1:])):
            raise ValueError("knot times must not decrease")


@dataclass(frozen=True)
class Deconfliction:
    """What a path must keep clear of, in time: the traffic, the own vehicle's speed and the rule.

    Distances are in map units, times in seconds from the moment of planning."""

    traffic: tuple[Traffic, ...]
    speed: float                       # own ground speed, map units per second
    separation: float                  # required at look-ahead 0
    growth_per_s: float = 0.0          # added per second of look-ahead ...
    buffer_max: float = math.inf       # ... up to this
    horizon_s: float = 600.0
    start_delay_s: float = 0.0         # the own vehicle reaches the coded start this long from now
    loiter_radius: float = 0.0         # the own vehicle's loiter at the target

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ValueError("speed must be > 0")
        if self.separation < 0 or self.growth_per_s < 0 or self.buffer_max < 0 or not self.horizon_s > 0:
            raise ValueError("separation, growth and buffer must be >= 0, the horizon > 0")


@dataclass(frozen=True)
class Encounter:
    """The closest approach of a path to one traffic vehicle within the horizon, and its tightest
    margin (the required separation grows with look-ahead, so the tightest moment may be another)."""

    name: str
    distance: float        # map units, at the closest approach
    at_s: float            # seconds from now
    required: float        # the separation required then (map units)
    margin: float          # the smallest distance-minus-required over the horizon

    @property
    def separated(self) -> bool:
        return self.margin >= 0.0


@dataclass(frozen=True, eq=False)
class TrafficTable:
    """A :class:`Deconfliction` in the line frame of one objective, as the compiled kernels take it.

    Traffic whose whole trajectory stays farther from the corridor ``reach`` (the box the path can
    occupy) than any separation it could need is left out: it cannot constrain the path."""

    ptr: NDArray[np.int64]      # (K+1,): traffic k's knots are [ptr[k], ptr[k+1])
    t: Array                    # knot times, seconds
    a: Array                    # knot along-track coordinates
    c: Array                    # knot cross-track coordinates
    va: Array                   # velocity of the segment from each knot (along, cross; 0 at a last knot)
    vc: Array
    box: Array                  # (K, 4): bounding box (along lo, hi, cross lo, hi) grown by the most it could need
    tail: Array                 # (K,) loiter radius after the last knot
    names: tuple[str, ...]
    speed: float
    separation: float
    growth: float
    horizon: float
    cap: float
    delay: float
    own_tail: float
    kept_out: tuple[str, ...] = field(default=())

    @classmethod
    def build(cls, d: Deconfliction, frame: LineFrame, cross_reach: float) -> TrafficTable:
        worst = d.separation + min(d.growth_per_s * d.horizon_s, d.buffer_max) + d.loiter_radius
        from lavlink.plan.traffic_kernels import velocities

        ptr, ts, al, cr, tails, names, out, boxes = [0], [], [], [], [], [], [], []
        for tr in d.traffic:
            along, cross = frame.to_frame(np.asarray(tr.points, dtype=float).reshape(-1, 2))
            reach = worst + tr.tail_radius
            if _segments_far(along, cross, frame.length, cross_reach, reach):
                out.append(tr.name)
                continue
            ts += list(tr.times_s)
            al += list(along)
            cr += list(cross)
            tails.append(tr.tail_radius)
            names.append(tr.name)
            ptr.append(len(ts))
            boxes.append((along.min() - reach, along.max() + reach, cross.min() - reach, cross.max() + reach))
        t, a, c = np.asarray(ts, dtype=float), np.asarray(al, dtype=float), np.asarray(cr, dtype=float)
        va, vc = np.zeros(len(ts)), np.zeros(len(ts))
        for k in range(len(ptr) - 1):
            velocities(t, a, c, ptr[k], ptr[k + 1], va, vc)
        return cls(ptr=np.asarray(ptr, dtype=np.int64), t=t, a=a, c=c, va=va, vc=vc,
                   box=np.asarray(boxes, dtype=float).reshape(-1, 4),
                   tail=np.asarray(tails, dtype=float), names=tuple(names), speed=d.speed,
                   separation=d.separation, growth=d.growth_per_s, horizon=d.horizon_s, cap=d.buffer_max,
                   delay=d.start_delay_s, own_tail=d.loiter_radius, kept_out=tuple(out))

    @property
    def empty(self) -> bool:
        return len(self.names) == 0


def _segments_far(along: Array, cross: Array, length: float, reach: float, worst: float) -> bool:
    """Whether the polyline (along, cross) stays farther than ``worst`` from the box
    [0, length] × [-reach, reach] (checked on the segments' bounding boxes: conservative)."""
    lo_a, hi_a = np.minimum(along[:-1], along[1:]), np.maximum(along[:-1], along[1:])
    lo_c, hi_c = np.minimum(cross[:-1], cross[1:]), np.maximum(cross[:-1], cross[1:])
    if len(along) == 1:
        lo_a = hi_a = along
        lo_c = hi_c = cross
    gap_a = np.maximum(np.maximum(lo_a - length, -hi_a), 0.0)
    gap_c = np.maximum(np.maximum(lo_c - reach, -reach - hi_c), 0.0)
    return bool(np.all(np.hypot(gap_a, gap_c) > worst))


def separation_violation(table: TrafficTable, xs: Array, ordinates: NDArray[np.float64]) -> Array:
    """The separation shortfall of each path of a (P, n) population (0: separated from all traffic)."""
    y = np.ascontiguousarray(np.atleast_2d(ordinates), dtype=float)
    out = np.zeros(y.shape[0])
    if not table.empty:
        from lavlink.plan.traffic_kernels import population_violation

        population_violation(y, np.ascontiguousarray(xs, dtype=float), table.ptr, table.t, table.a, table.c,
                             table.va, table.vc, table.box, table.tail, table.speed, table.separation, table.growth,
                             table.horizon, table.cap, table.delay, table.own_tail, out)
    return out


def closest_encounter(a: Traffic, b: Traffic, separation: float, growth_per_s: float, horizon_s: float,
                      buffer_max: float = math.inf) -> Encounter:
    """The closest approach of two trajectories timed from now, within the horizon, and the
    separation due then (``separation + min(growth_per_s · t, buffer_max)``, plus each one's tail
    radius once it loiters). Knots before now are passed over: a trajectory may begin in the past."""
    from lavlink.plan.traffic_kernels import pair_walk

    pa = np.asarray(a.points, dtype=float).reshape(-1, 2)
    pb = np.asarray(b.points, dtype=float).reshape(-1, 2)
    worst, at, dist, req = pair_walk(np.asarray(a.times_s, dtype=float), pa[:, 0].copy(), pa[:, 1].copy(), 0,
                                     len(pb), np.asarray(b.times_s, dtype=float), pb[:, 0].copy(), pb[:, 1].copy(),
                                     b.tail_radius, a.tail_radius, separation, growth_per_s, horizon_s, buffer_max)
    return Encounter(b.name, float(dist), float(at), float(req), float(worst))


def path_traffic(waypoints: NDArray[np.float64], d: Deconfliction, name: str = "own") -> Traffic:
    """The path through ``waypoints`` (map units, start first) flown as ``d`` says: its trajectory."""
    pts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    return Traffic(name, trajectory(pts, d.speed, d.start_delay_s), tuple(map(tuple, pts)), d.loiter_radius)


def encounters(waypoints: NDArray[np.float64], d: Deconfliction) -> tuple[Encounter, ...]:
    """The closest approach of the path through ``waypoints`` (map units, start first, target
    last) to every traffic vehicle of ``d``: the separation certificate of a plan."""
    own = path_traffic(waypoints, d)
    return tuple(closest_encounter(own, tr, d.separation, d.growth_per_s, d.horizon_s, d.buffer_max)
                 for tr in d.traffic)


def trajectory(points: NDArray[np.float64], speed: float, start_s: float = 0.0) -> tuple[float, ...]:
    """Knot times of a route flown at ``speed`` from ``start_s``: its arrival at each point."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    seg = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
    return tuple(float(t) for t in start_s + np.concatenate([[0.0], np.cumsum(seg)]) / speed)
