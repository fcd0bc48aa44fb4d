"""The objective (SPEC §2) against a plain-loop reimplementation, and its basic physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lavlink.plan.geometry import LineFrame
from lavlink.plan.objective import PathObjective
from lavlink.plan.scenario import Scenario, Threat


def reference_parts(scenario: Scenario, y: list[float], k: float = 0.5) -> tuple[float, float, float, bool]:
    """SPEC §2 written as loops over map points, with no frame tricks and no vectorisation."""
    (sx, sy), (fx, fy) = scenario.start, scenario.target
    length = math.hypot(fx - sx, fy - sy)
    ux, uy = (fx - sx) / length, (fy - sy) / length
    vx, vy = -uy, ux
    n = len(y)
    pts = [(sx, sy)]
    for j in range(1, n + 1):
        x = j * length / (n + 1)
        pts.append((sx + x * ux + y[j - 1] * vx, sy + x * uy + y[j - 1] * vy))
    pts.append((fx, fy))
    threat = fuel = 0.0
    feasible = True
    for (ax, ay), (bx, by) in zip(pts, pts[1:]):
        seg = math.hypot(bx - ax, by - ay)
        fuel += seg
        for t in scenario.threats:
            cx, cy = t.position
            # distance from the centre to the segment
            tt = ((cx - ax) * (bx - ax) + (cy - ay) * (by - ay)) / max(seg * seg, 1e-18)
            tt = min(1.0, max(0.0, tt))
            dseg = math.hypot(ax + tt * (bx - ax) - cx, ay + tt * (by - ay) - cy)
            if dseg < t.radius:
                feasible = False
                acc = 0.0
                for s in (0.1, 0.3, 0.5, 0.7, 0.9):
                    px, py = ax + s * (bx - ax), ay + s * (by - ay)
                    acc += (t.radius / max(math.hypot(px - cx, py - cy), 1e-9)) ** 4
                threat += seg / 5 * t.degree * acc
    return k * threat + (1 - k) * fuel, threat, fuel, feasible


def test_parts_match_plain_loops_on_random_paths(paper: Scenario) -> None:
    rng = np.random.default_rng(7)
    seen_feasible = seen_infeasible = 0
    for n in (5, 10, 20):
        scenario = Scenario(name="mixed", start=(3.0, -2.0), target=(95.0, 110.0),
                            threats=tuple(Threat(i, tuple(rng.uniform(10, 90, 2)), float(rng.uniform(5, 15)),
                                                 float(rng.uniform(0.5, 3))) for i in range(6)))
        for sc in (paper, scenario):
            obj = PathObjective.build(sc.start, sc.target, sc.threats, n, k=0.3)
            # random paths, plus wide detours on both sides that clear most threats
            population = np.vstack([rng.normal(0, 15, size=(40, n)), np.full((1, n), 60.0),
                                    np.full((1, n), -60.0), rng.normal(0, 0.5, size=(2, n))])
            parts = obj.parts(population)
            for i, y in enumerate(population):
                cost, threat, fuel, feasible = reference_parts(sc, list(y), k=0.3)
                assert parts.cost[i] == pytest.approx(cost, rel=1e-10)
                assert parts.threat_cost[i] == pytest.approx(threat, rel=1e-10, abs=1e-12)
                assert parts.fuel_cost[i] == pytest.approx(fuel, rel=1e-12)
                assert bool(parts.feasible[i]) is feasible
            seen_feasible += int(parts.feasible.sum())
            seen_infeasible += int((~parts.feasible).sum())
    assert seen_feasible > 0 and seen_infeasible > 0   # both branches were exercised


def test_clear_path_costs_only_fuel_and_crossing_path_is_infeasible() -> None:
    sc = Scenario(name="one", start=(0.0, 0.0), target=(100.0, 0.0),
                  threats=(Threat(1, (50.0, 0.0), 10.0),))
    obj = PathObjective.build(sc.start, sc.target, sc.threats, 9)
    frame = LineFrame.between(sc.start, sc.target)
    around = np.where(np.abs(frame.abscissae(9) - 50) < 25, -15.0, 0.0)[None, :]
    straight = np.zeros((1, 9))
    clear, crossing = obj.parts(around), obj.parts(straight)
    assert clear.feasible[0] and clear.threat_cost[0] == 0.0
    assert clear.cost[0] == pytest.approx(0.5 * clear.fuel_cost[0])
    assert not crossing.feasible[0] and crossing.threat_cost[0] > 0
    assert crossing.cost[0] > clear.cost[0]          # the detour is cheaper than the intrusion
    # a shallow intrusion costs about R t per crossing: far more than the detour
    shallow = obj.parts(np.where(np.abs(frame.abscissae(9) - 50) < 25, -9.0, 0.0)[None, :])
    assert not shallow.feasible[0]
    assert shallow.cost[0] > clear.cost[0]


def test_tangent_segment_is_feasible() -> None:
    # the gate is strict: touching the circle is allowed (the optimum touches circles)
    obj = PathObjective.build((0, 0), (100, 0), [Threat(1, (50.0, 10.0), 10.0)], 1)
    assert obj.parts(np.zeros((1, 1))).feasible[0]
    assert not obj.parts(np.full((1, 1), 0.5)).feasible[0]


def test_decode_encode_round_trip() -> None:
    frame = LineFrame.between((5, 5), (60, 95))
    y = np.linspace(-3, 7, 12)
    wp = frame.decode(y)
    assert wp.shape == (14, 2)
    np.testing.assert_allclose(wp[0], (5, 5))
    np.testing.assert_allclose(wp[-1], (60, 95))
    np.testing.assert_allclose(frame.encode(wp), y, atol=1e-12)
