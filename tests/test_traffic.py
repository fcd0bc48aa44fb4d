"""Other vehicles as moving obstacles (lavlink.plan.traffic): the closed-form separation check
against dense sampling, the planner giving way, and what separation costs a plan."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lavlink.plan import plan
from lavlink.plan.objective import PathObjective
from lavlink.plan.scenario import PlannerSettings, Scenario, Threat
from lavlink.plan.traffic import Deconfliction, Traffic, closest_encounter, encounters, trajectory
from lavlink.plan.traffic_space import giving_way_arcs


def sampled_position(times: np.ndarray, points: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, times, points[:, 0]), np.interp(t, times, points[:, 1])])


def sampled_margin(a: Traffic, b: Traffic, sep: float, growth: float, horizon: float) -> float:
    """The smallest distance-minus-required over a dense time grid (the oracle)."""
    t = np.linspace(0.0, horizon, 20001)
    pa = sampled_position(np.array(a.times_s), np.array(a.points), t)
    pb = sampled_position(np.array(b.times_s), np.array(b.points), t)
    req = sep + growth * t + np.where(t >= a.times_s[-1], a.tail_radius, 0.0) + np.where(t >= b.times_s[-1], b.tail_radius, 0.0)
    return float(np.min(np.hypot(*(pa - pb).T) - req))


points = st.tuples(st.floats(-20, 20), st.floats(-20, 20))


@settings(max_examples=60, deadline=None)
@given(pa=st.lists(points, min_size=1, max_size=5), pb=st.lists(points, min_size=1, max_size=5),
       va=st.floats(0.2, 3.0), vb=st.floats(0.2, 3.0), start_b=st.floats(-5.0, 5.0),
       growth=st.floats(0.0, 0.05), tails=st.tuples(st.floats(0, 2), st.floats(0, 2)))
def test_the_closed_form_closest_approach_matches_dense_sampling(pa, pb, va, vb, start_b, growth, tails) -> None:  # type: ignore[no-untyped-def]
    a = Traffic("a", trajectory(np.array(pa), va), tuple(pa), tails[0])
    b = Traffic("b", trajectory(np.array(pb), vb, start_b), tuple(pb), tails[1])
    horizon = 40.0
    e = closest_encounter(a, b, 1.0, growth, horizon)
    oracle = sampled_margin(a, b, 1.0, growth, horizon)
    # the kernel takes the required separation at each interval's end (it only grows): never
    # more optimistic than the truth, and within one interval's growth of it
    grid = 0.02        # what the oracle's 2 ms steps can miss at these speeds
    assert e.margin <= oracle + 1e-6
    assert e.margin >= oracle - growth * horizon - grid


def crossing() -> tuple[Scenario, Traffic]:
    """A vehicle flying west to east meets one flying south to north in the middle, at the same moment."""
    other = Traffic("2", trajectory(np.array([[1.5, 0.0], [1.5, 3.0]]), 0.02), ((1.5, 0.0), (1.5, 3.0)), 0.3)
    scenario = Scenario(name="crossing", start=(0.0, 1.5), target=(3.0, 1.5), units_m=1000.0,
                        planner=PlannerSettings(n=20, evaluations=4000))
    return scenario, other


def test_a_path_that_meets_another_vehicle_is_infeasible_and_the_planner_gives_way() -> None:
    scenario, other = crossing()
    d = Deconfliction((other,), speed=0.02, separation=0.3, growth_per_s=0.0004, loiter_radius=0.3)
    straight = PathObjective.build(scenario.start, scenario.target, (), 20, deconfliction=d)
    cost, bad = straight.evaluate(np.zeros((1, 20)))
    assert bad[0] and cost[0] > 30.0          # the straight line meets it: infeasible, penalised
    alone = plan(scenario, seed=1)
    given_way = plan(Scenario(**{**scenario.__dict__, "deconfliction": d}), seed=1)
    assert alone.feasible and given_way.feasible
    assert all(e.separated for e in encounters(given_way.waypoints, d))
    assert not all(e.separated for e in encounters(alone.waypoints, d))
    # giving way costs length, and no more than the detour needs: a few percent of the leg
    assert alone.fuel_cost < given_way.fuel_cost < 1.15 * alone.fuel_cost


def test_giving_way_keeps_out_of_threats_and_is_deterministic() -> None:
    scenario, other = crossing()
    d = Deconfliction((other,), speed=0.02, separation=0.3, growth_per_s=0.0004)
    s = Scenario(**{**scenario.__dict__, "threats": (Threat(1, (1.2, 1.8), 0.15),), "deconfliction": d})
    a, b = plan(s, seed=4), plan(s, seed=4)
    assert a.feasible and np.array_equal(a.waypoints, b.waypoints)
    assert a.threat_cost == 0.0 and all(e.separated for e in encounters(a.waypoints, d))


def test_traffic_far_from_the_corridor_is_left_out_of_the_kernel() -> None:
    scenario, _ = crossing()
    far = Traffic("9", (0.0, 100.0), ((20.0, 20.0), (30.0, 20.0)))
    d = Deconfliction((far,), speed=0.02, separation=0.3)
    objective = PathObjective.build(scenario.start, scenario.target, (), 20, deconfliction=d)
    assert objective.traffic is None        # nothing it could constrain: the plain objective


def test_giving_way_arcs_bulge_to_one_side_each_both_sides_in_all() -> None:
    arcs = giving_way_arcs(20, 30.0)
    left, right = (arcs >= 0).all(axis=1), (arcs <= 0).all(axis=1)
    assert arcs.shape[1] == 20 and (left | right).all() and left.sum() == right.sum()
    peaks = np.argmax(np.abs(arcs), axis=1)
    assert len({int(p) for p in peaks}) == 3 and min(peaks) < 7 < max(peaks) > 12   # early, midway, late
    assert np.abs(arcs).max() == pytest.approx(15.0, rel=0.05)


def test_a_loitering_vehicle_counts_its_loiter_circle() -> None:
    parked = Traffic("3", (0.0,), ((10.0, 0.0),), tail_radius=0.3)
    passer = Traffic("own", trajectory(np.array([[0.0, 0.5], [20.0, 0.5]]), 0.02), ((0.0, 0.5), (20.0, 0.5)))
    e = closest_encounter(passer, parked, 0.3, 0.0, 2000.0)
    assert e.distance == pytest.approx(0.5) and e.required == pytest.approx(0.6) and not e.separated
    assert math.isclose(e.at_s, 500.0, rel_tol=1e-6)


def test_the_population_kernel_scores_each_path_as_its_encounters_say() -> None:
    """The optimisers' hot path (bounding-box skips included) against the one-path certificate."""
    scenario, other = crossing()
    far = Traffic("3", trajectory(np.array([[0.0, 8.0], [3.0, 8.0]]), 0.02), ((0.0, 8.0), (3.0, 8.0)))
    near = Traffic("4", (0.0, 40.0), ((2.0, 1.7), (2.0, 1.4)), 0.2)
    d = Deconfliction((other, far, near), speed=0.02, separation=0.3, growth_per_s=0.001, buffer_max=0.1,
                      loiter_radius=0.3)
    objective = PathObjective.build(scenario.start, scenario.target, (), 20, deconfliction=d)
    rng = np.random.default_rng(5)
    paths = rng.uniform(-0.8, 0.8, size=(40, 20))
    parts = objective.parts(paths)
    for y, short in zip(paths, parts.separation_shortfall):  # type: ignore[arg-type]
        expected = sum(max(0.0, -e.margin) for e in encounters(objective.frame.decode(y), d))
        assert short == pytest.approx(expected, abs=1e-9)
