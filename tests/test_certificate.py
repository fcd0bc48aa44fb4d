"""The certificate: the exact shortest threat-free path, the lower bound it gives, and the flag."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lavlink.plan import plan
from lavlink.plan.planner import certificate
from lavlink.plan.visibility import shortest_free_path, shortest_free_path_reference
from lavlink.plan.report import plan_to_json
from lavlink.plan.scenario import Scenario, Threat
from lavlink.plan.random_scenarios import GeneratorSettings, draw_scenario


def circles(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([t.position for t in sc.threats], dtype=float).reshape(-1, 2),
            np.array([t.radius for t in sc.threats], dtype=float))


def test_one_circle_is_two_tangents_and_an_arc() -> None:
    fp = shortest_free_path((-10.0, 0.0), (10.0, 0.0), np.array([[0.0, 0.0]]), np.array([5.0]))
    tangent = math.sqrt(10**2 - 5**2)
    arc = 5 * (math.pi - 2 * math.acos(5 / 10))
    assert fp.length == pytest.approx(2 * tangent + arc, rel=1e-12)
    # the sampled shape is the path: start, target, never inside the circle
    np.testing.assert_allclose(fp.points[[0, -1]], [[-10, 0], [10, 0]])
    assert np.all(np.hypot(*fp.points.T) >= 5 - 1e-9)
    assert np.hypot(*np.diff(fp.points, axis=0).T).sum() == pytest.approx(fp.length, rel=1e-3)


def test_clear_line_and_overlapping_circles() -> None:
    assert shortest_free_path((0, 0), (10, 0), np.array([[5.0, 5.0]]), np.array([2.0])).length == 10.0
    # two overlapping circles across the line: the path goes round their union, longer than round either
    two = np.array([[0.0, 2.0], [0.0, -2.0]])
    both = shortest_free_path((-10.0, 0.0), (10.0, 0.0), two, np.array([3.0, 3.0])).length
    one = shortest_free_path((-10.0, 0.0), (10.0, 0.0), two[:1], np.array([3.0])).length
    assert both > one
    ref = shortest_free_path_reference((-10.0, 0.0), (10.0, 0.0), two, np.array([3.0, 3.0])).length
    assert both == pytest.approx(ref, rel=1e-12)


def test_paper_table1_free_length_is_the_spec_figure(paper: Scenario) -> None:
    cert = certificate(paper, 0.5)
    assert cert.free_path_length == pytest.approx(146.889, abs=1e-3)
    assert cert.lower_bound == pytest.approx(73.444, abs=1e-3)


def test_compiled_graph_matches_the_reference_on_random_worlds() -> None:
    for seed in range(40):
        sc = draw_scenario(GeneratorSettings(), seed).scenario
        a = shortest_free_path(sc.start, sc.target, *circles(sc))
        b = shortest_free_path_reference(sc.start, sc.target, *circles(sc))
        assert a.length == b.length or a.length == pytest.approx(b.length, rel=1e-12)


def test_the_bound_lies_below_every_feasible_plan_and_no_coded_path_beats_it() -> None:
    for seed in range(6):
        sc = draw_scenario(GeneratorSettings(), 300 + seed).scenario
        r = plan(sc, n=20, method="dp")
        assert r.free_path_exists
        assert r.lower_bound == pytest.approx(0.5 * r.free_path_length)
        if r.feasible:
            assert r.cost >= r.lower_bound
            assert r.gap_to_bound_pct == pytest.approx(100 * (r.cost / r.lower_bound - 1))
        # the free path is no longer than a fine polyline that avoids every circle (dp at n = 60)
        fine = plan(sc, n=60, method="dp")
        if fine.feasible:
            assert r.free_path_length <= fine.fuel_cost + 1e-9


def test_no_threat_free_path_gives_no_bound() -> None:
    sc = Scenario(name="defended", start=(0.0, 0.0), target=(100.0, 0.0),
                  threats=(Threat(1, (100.0, 0.0), 10.0),))
    r = plan(sc, n=8, seed=0, evaluations=500)
    assert not r.free_path_exists and math.isnan(r.lower_bound) and math.isnan(r.gap_to_bound_pct)
    assert not r.feasible and not r.infeasible_but_free_path_exists
    out = plan_to_json(r)
    assert out["lower_bound"] is None and out["free_path_exists"] is False


def test_an_infeasible_plan_where_a_free_path_exists_is_flagged() -> None:
    # one evaluation of naive EFWA: a random path across a big threat on the line
    sc = Scenario(name="wall", start=(0.0, 0.0), target=(100.0, 0.0), threats=(Threat(1, (50.0, 0.0), 30.0),))
    r = plan(sc, n=3, method="efwa", seed=0, evaluations=1)
    assert not r.feasible and r.free_path_exists
    assert r.infeasible_but_free_path_exists
    out = plan_to_json(r)
    assert out["infeasible_but_free_path_exists"] is True and out["lower_bound"] == pytest.approx(r.lower_bound)
