"""dp is exact: its grid programme against brute-force enumeration, and dp against finer dp."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from lavlink.plan import plan
from lavlink.plan.dp import DPOptions, _refined_column, dp, grid_dp, grid_shortest_path
from lavlink.plan import kernels
from lavlink.plan.objective import PathObjective
from lavlink.plan.planner import naive_bounds
from lavlink.plan.scenario import Scenario, Threat
from lavlink.plan.random_scenarios import GeneratorSettings, draw_scenario


def small_world(rng: np.random.Generator, n: int) -> PathObjective:
    count = int(rng.integers(1, 5))
    threats = tuple(Threat(i, (float(rng.uniform(5, 35)), float(rng.uniform(-8, 8))), float(rng.uniform(2, 7)))
                    for i in range(count))
    return PathObjective.build((0.0, 0.0), (40.0, 0.0), threats, n, k=float(rng.uniform(0.2, 0.8)))


@pytest.mark.parametrize("case", range(60))
def test_grid_programme_is_the_brute_force_optimum_feasible_first(case: int) -> None:
    rng = np.random.default_rng(case)
    n = int(rng.integers(2, 5))
    g = int(rng.integers(4, 8))
    obj = small_world(rng, n)
    grids = np.sort(rng.uniform(-14, 14, size=(n, g)), axis=1)
    paths = np.array(list(itertools.product(*grids)))
    cost, infeasible = obj.evaluate(paths)
    feasible_cost = np.where(infeasible, np.inf, cost)
    for backend in ("numba", "numpy"):
        idx, best, fwd, bwd = grid_dp(obj, grids, feasible_only=True, backend=backend)
        if np.isfinite(feasible_cost.min()):
            assert best == pytest.approx(feasible_cost.min(), rel=1e-9)
            assert not obj.evaluate(grids[np.arange(n), idx][None, :])[1][0]
        else:
            assert best == np.inf
        # forward + backward is the best path through each node
        through = (fwd + bwd).ravel()
        for j in range(n):
            for q in range(g):
                on = paths[:, j] == grids[j, q]
                assert through[j * g + q] == pytest.approx(feasible_cost[on].min(), rel=1e-9) or \
                    (through[j * g + q] == np.inf and feasible_cost[on].min() == np.inf)
        _, plain, _, _ = grid_dp(obj, grids, feasible_only=False, backend=backend)
        assert plain == pytest.approx(cost.min(), rel=1e-9)


def test_compiled_and_numpy_dp_agree_on_random_worlds() -> None:
    for seed in range(3):
        sc = draw_scenario(GeneratorSettings(), seed).scenario
        obj = PathObjective.build(sc.start, sc.target, sc.threats, 12)
        bounds = naive_bounds(obj.frame.length, 12)
        a = dp(obj, bounds, DPOptions(grid=41, refine_grid=21, max_passes=4))
        b = dp(obj, bounds, DPOptions(grid=41, refine_grid=21, max_passes=4, backend="numpy"))
        np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9)
        assert a.fun == pytest.approx(b.fun, rel=1e-9)


def test_refined_grids_kernel_matches_the_oracle() -> None:
    rng = np.random.default_rng(7)
    grids = np.sort(rng.uniform(-10, 10, size=(6, 15)), axis=1)
    keep = rng.random((6, 15)) < 0.3
    best = grids[:, 4]
    half, lo, hi = np.full(6, 0.7), np.full(6, -9.0), np.full(6, 9.0)
    out, steps = kernels.refine_grids(grids, keep, best, half, lo, hi, 21)
    for j in range(6):
        values, step = _refined_column(grids[j][keep[j]] if keep[j].any() else best[j:j + 1], 0.7, -9.0,
                                       9.0, 21, best[j])
        np.testing.assert_allclose(np.unique(out[j]), values, rtol=1e-12, atol=1e-12)
        assert steps[j] == pytest.approx(step)


def test_dp_finds_the_narrow_passage_the_uniform_grid_misses() -> None:
    # random §4.2 world 33, n = 30: the optimum threads a gap between circles that no
    # uniform-grid path fits through; the earlier dp returned a detour 8.6 % longer
    sc = draw_scenario(GeneratorSettings(), 33).scenario
    r = plan(sc, n=30, method="dp")
    assert r.feasible
    assert r.cost <= 76.4468
    assert r.cost >= r.lower_bound


@pytest.mark.parametrize("seed", range(4))
def test_dp_matches_a_much_finer_dp(seed: int) -> None:
    sc = draw_scenario(GeneratorSettings(), 100 + seed).scenario
    obj = PathObjective.build(sc.start, sc.target, sc.threats, 16)
    bounds = naive_bounds(obj.frame.length, 16)
    fast = dp(obj, bounds)
    fine = dp(obj, bounds, DPOptions(grid=301, refine_grid=61, margin=1.0, margin_decay=0.3, max_passes=30))
    assert fast.feasible == fine.feasible
    assert fast.fun <= fine.fun * (1 + 1e-6)


def test_dp_prefers_a_feasible_path_to_a_cheaper_cut_through_a_threat() -> None:
    # a faint threat makes cutting through it cheaper than the detour; feasibility still comes first
    sc = Scenario(name="cut", start=(0.0, 0.0), target=(40.0, 0.0),
                  threats=(Threat(1, (20.0, 0.5), 3.0, degree=1e-4),))
    obj = PathObjective.build(sc.start, sc.target, sc.threats, 5)
    r = dp(obj, naive_bounds(40.0, 5))
    straight, straight_bad = obj.evaluate(np.zeros((1, 5)))
    assert straight_bad[0]
    assert r.feasible and r.fun > straight[0]


def test_grid_shortest_path_returns_grid_ordinates() -> None:
    rng = np.random.default_rng(3)
    obj = small_world(rng, 3)
    grids = np.tile(np.linspace(-12, 12, 9), (3, 1))
    y, cost = grid_shortest_path(obj, grids)
    assert set(np.round(y, 12)) <= set(np.round(grids[0], 12))
    assert obj(y[None, :])[0] == pytest.approx(cost)
