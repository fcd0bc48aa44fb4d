"""The planning facade: determinism, validity, and quality on the paper's scenario."""

from __future__ import annotations

import numpy as np
import pytest

from lavlink.plan import plan
from lavlink.plan.objective import PathObjective
from lavlink.plan.scenario import Scenario, Threat
from lavlink.plan.random_scenarios import GeneratorSettings, draw_scenario
from tests.conftest import J_STAR


def test_same_seed_same_plan_and_other_seeds_valid_plans(paper: Scenario) -> None:
    a = plan(paper, n=15, seed=5, evaluations=3000)
    b = plan(paper, n=15, seed=5, evaluations=3000)
    np.testing.assert_array_equal(a.ordinates, b.ordinates)
    assert a.cost == b.cost
    others = [plan(paper, n=15, seed=s, evaluations=3000) for s in (6, 7)]
    assert not np.array_equal(others[0].ordinates, a.ordinates)
    for r in [a, *others]:
        assert r.feasible and r.nfev == 3000
        assert np.all(r.ordinates >= r.bounds[:, 0]) and np.all(r.ordinates <= r.bounds[:, 1])
        assert r.waypoints.shape == (17, 2)
        np.testing.assert_allclose(r.waypoints[0], paper.start)
        np.testing.assert_allclose(r.waypoints[-1], paper.target)
        assert np.all(np.diff(r.history) <= 0) and r.history[-1] == pytest.approx(r.cost)


def test_reported_parts_are_the_objective_of_the_waypoints(paper: Scenario) -> None:
    r = plan(paper, n=20, seed=2, evaluations=2000)
    obj = PathObjective.build(paper.start, paper.target, paper.threats, 20)
    parts = obj.parts(obj.frame.encode(r.waypoints)[None, :])
    assert parts.cost[0] == pytest.approx(r.cost)
    assert parts.threat_cost[0] == pytest.approx(r.threat_cost)
    assert parts.fuel_cost[0] == pytest.approx(r.fuel_cost)
    assert r.cost == pytest.approx(0.5 * r.threat_cost + 0.5 * r.fuel_cost)


@pytest.mark.parametrize("seed", range(10))
def test_efwa_pk_quality_on_paper_table1(paper: Scenario, seed: int) -> None:
    r = plan(paper, n=20, seed=seed, method="efwa-pk")
    assert r.feasible
    assert r.cost <= J_STAR[20] * 1.005
    assert r.cost >= J_STAR[20] * (1 - 1e-4)          # nothing beats the reference optimum


def test_naive_efwa_searches_the_half_length_box(paper: Scenario) -> None:
    r = plan(paper, n=10, seed=0, method="efwa", evaluations=4000)
    half = paper.length / 2
    np.testing.assert_allclose(r.bounds, np.tile([-half, half], (10, 1)))
    assert r.space is None and r.nfev == 4000


def test_no_threats_gives_the_straight_line() -> None:
    sc = Scenario(name="empty", start=(0.0, 0.0), target=(30.0, 40.0))
    r = plan(sc, n=6, seed=0, evaluations=3000)
    assert r.feasible and r.threat_cost == 0
    assert r.fuel_cost == pytest.approx(50.0, rel=1e-3)


def test_target_inside_a_threat_is_reported_infeasible() -> None:
    sc = Scenario(name="defended", start=(0.0, 0.0), target=(100.0, 0.0),
                  threats=(Threat(1, (100.0, 0.0), 10.0),))
    r = plan(sc, n=8, seed=0, evaluations=1000)
    assert not r.feasible and r.threat_cost > 0


def test_random_scenarios_give_valid_plans_on_every_seed() -> None:
    for seed in range(4):
        drawn = draw_scenario(GeneratorSettings(), seed)
        r = plan(drawn.scenario, n=30, seed=seed, evaluations=2000)
        assert r.nfev == 2000 and np.isfinite(r.cost)
        assert np.all(r.ordinates >= r.bounds[:, 0]) and np.all(r.ordinates <= r.bounds[:, 1])
        # the search never ends worse than the best candidate space's mid-seed it started from
        obj = PathObjective.build(drawn.scenario.start, drawn.scenario.target, drawn.scenario.threats, 30)
        assert r.cost <= float(obj(r.space.mid_seed[None, :])[0]) + 1e-9


def test_unknown_method_and_bad_n_are_refused(paper: Scenario) -> None:
    with pytest.raises(ValueError, match="unknown method"):
        plan(paper, method="astar")
    with pytest.raises(ValueError, match="n must be"):
        plan(paper, n=0)


def test_warm_start_is_a_firework_so_the_replan_is_never_worse(paper: Scenario) -> None:
    from lavlink.plan.planner import waypoints_to_ordinates

    first = plan(paper, n=20, seed=0, evaluations=2000)
    moved = paper.moved(1.0)
    again = plan(moved, n=20, seed=1, evaluations=600, warm_start=first.waypoints)
    obj = PathObjective.build(moved.start, moved.target, moved.threats, 20)
    start_from = waypoints_to_ordinates(first.waypoints, moved.start, moved.target, 20)
    cost, infeasible = obj.evaluate(start_from[None, :])
    assert again.feasible or infeasible[0]
    if not infeasible[0]:
        assert again.cost <= cost[0] + 1e-9
    # re-expressing a plan on its own line gives back its ordinates
    np.testing.assert_allclose(waypoints_to_ordinates(first.waypoints, paper.start, paper.target, 20),
                               first.ordinates, atol=1e-9)


def test_the_band_follows_the_free_path_and_the_paper_bands_remain(paper: Scenario) -> None:
    from lavlink.plan import PriorOptions

    r = plan(paper, n=20, seed=0, evaluations=2000)
    assert r.space is not None and r.space.splits == ()
    width = r.bounds[:, 1] - r.bounds[:, 0]
    np.testing.assert_allclose(width, 2 * paper.length / 21)          # +-1 dL round the path
    old = plan(paper, n=20, seed=0, evaluations=2000, prior=PriorOptions(band="paper", seed_grid=0))
    assert not np.allclose(old.bounds, r.bounds)
    with pytest.raises(ValueError, match="unknown band"):
        plan(paper, prior=PriorOptions(band="nope"))


def test_no_threat_free_path_falls_back_to_the_paper_bands() -> None:
    sc = Scenario(name="defended", start=(0.0, 0.0), target=(100.0, 0.0),
                  threats=(Threat(1, (100.0, 0.0), 10.0), Threat(2, (50.0, 3.0), 8.0)))
    r = plan(sc, n=10, seed=0, evaluations=1000)
    assert not r.free_path_exists and r.space is not None and r.nfev == 1000


def test_free_path_space_refuses_a_path_that_turns_back() -> None:
    from lavlink.plan.prior import free_path_space

    along = np.array([0.0, 5.0, 3.0, 10.0])
    cross = np.array([0.0, 2.0, 4.0, 0.0])
    assert free_path_space(along, cross, 10.0, 5, 1.0) is None
    space = free_path_space(np.array([0.0, 5.0, 10.0]), np.array([0.0, 2.0, 0.0]), 10.0, 4, 1.0)
    assert space is not None
    np.testing.assert_allclose(space.mid_seed, [0.8, 1.6, 1.6, 0.8])
    np.testing.assert_allclose(space.hi - space.lo, 2 * 10.0 / 5)


def test_warm_up_loads_the_kernels() -> None:
    from lavlink.plan import warm_up

    assert warm_up() >= 0.0


def test_the_certificate_catches_a_band_the_grown_circles_got_wrong() -> None:
    # world 20001 (a retired reporting seed), n = 20: the exact free path threads a gap no coded
    # path fits through, and growing the circles by a whole sagitta also closes the gap the optimum
    # uses; the chosen band's grid optimum lies > 1 % above the bound, so less-grown bands and the
    # paper's spaces are ranked too (without that rule: 4.6 % above the optimum)
    from lavlink.plan import PriorOptions

    sc = draw_scenario(GeneratorSettings(), 20001).scenario
    best = plan(sc, n=20, method="dp")
    r = plan(sc, n=20, seed=1, evaluations=4000)
    assert r.feasible and r.cost <= best.cost * 1.001
    blind = plan(sc, n=20, seed=1, evaluations=4000, prior=PriorOptions(suspect_gap_pct=None))
    assert blind.cost > best.cost * 1.02
