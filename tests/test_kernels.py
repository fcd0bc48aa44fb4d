"""The compiled kernels against their numpy oracles (1e-9 relative, or exactly where they must be)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from lavlink.plan import efwa as E
from lavlink.plan import kernels
from lavlink.plan import plan
from lavlink.plan.objective import PathObjective
from lavlink.plan.optimize import feasibility_ranked
from lavlink.plan.scenario import Scenario
from lavlink.plan.random_scenarios import GeneratorSettings, draw_scenario


def worlds() -> list[Scenario]:
    return [draw_scenario(GeneratorSettings(), s).scenario for s in range(4)]


@pytest.mark.parametrize("n", [1, 5, 20, 30])
def test_compiled_objective_matches_numpy(paper: Scenario, n: int) -> None:
    rng = np.random.default_rng(n)
    for sc in [paper, *worlds()]:
        k = float(rng.uniform(0.1, 0.9))
        fast = PathObjective.build(sc.start, sc.target, sc.threats, n, k)
        slow = PathObjective.build(sc.start, sc.target, sc.threats, n, k, backend="numpy")
        # wide and narrow populations: paths far off, through threats, hugging the line, and the
        # optimum (feasible, hugging circle edges) with small perturbations
        best = plan(sc, n=n, method="dp", k=k).ordinates
        y = np.vstack([rng.uniform(-70, 70, (40, n)), rng.uniform(-15, 15, (40, n)), np.zeros((1, n)),
                       best, best + rng.normal(0, 0.05, (20, n))])
        a, b = fast.parts(y), slow.parts(y)
        np.testing.assert_array_equal(a.feasible, b.feasible)
        np.testing.assert_allclose(a.cost, b.cost, rtol=1e-9)
        np.testing.assert_allclose(a.fuel_cost, b.fuel_cost, rtol=1e-9)
        np.testing.assert_allclose(a.threat_cost, b.threat_cost, rtol=1e-9, atol=1e-12)
        cost, infeasible = fast.evaluate(y)
        np.testing.assert_array_equal(cost, a.cost)
        np.testing.assert_array_equal(infeasible, ~a.feasible)
        assert (~a.feasible).any() and a.feasible.any()


def test_compiled_generation_step_matches_numpy() -> None:
    rng = np.random.default_rng(5)
    for _ in range(30):
        dims = int(rng.integers(1, 25))
        fireworks = rng.normal(size=(3, dims))
        counts = rng.integers(1, 30, size=3)
        amps = np.abs(rng.normal(size=(3, dims)))
        lo, hi = -np.ones(dims), np.ones(dims)
        draws = E.Draws.draw(rng, int(counts.sum()), 5, dims, 2)
        a = E.generation_sparks(fireworks, counts, amps, fireworks[1], lo, hi, draws)
        b = kernels.efwa_sparks(fireworks, counts.astype(np.int64), amps, fireworks[1], lo, hi, draws.z,
                                draws.keys, draws.offsets, draws.base, draws.normals, draws.mapping)
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=0)
        assert np.all((b >= lo) & (b <= hi))


def test_compiled_allocation_and_selection_match_numpy() -> None:
    rng = np.random.default_rng(6)
    for _ in range(200):
        fit = rng.exponential(3, size=int(rng.integers(2, 8)))
        bad = rng.random(fit.size) < 0.4
        a_hat, a_min = rng.uniform(0.5, 2, 6), rng.uniform(0, 0.3, 6)
        counts, amps = kernels.efwa_allocate(fit, bad, 50, 0.04, 0.8, a_hat, a_min)
        ranked = feasibility_ranked(fit, bad)
        np.testing.assert_array_equal(counts, E.spark_counts(ranked, 50, 0.04, 0.8))
        np.testing.assert_allclose(amps, np.maximum(E.amplitudes(ranked, a_hat), a_min), rtol=1e-12)
        pool = rng.normal(size=int(rng.integers(1, 40)))
        pool_bad = rng.random(pool.size) < 0.5
        u = rng.random(4)
        np.testing.assert_array_equal(kernels.efwa_select(pool, pool_bad, 5, u),
                                      E._selection(pool, pool_bad, 5, u))


def test_both_efwa_backends_make_the_same_plan(paper: Scenario) -> None:
    fast = plan(paper, n=20, seed=4, evaluations=3000)
    slow = plan(paper, n=20, seed=4, evaluations=3000, options=E.EFWAOptions(backend="numpy"))
    np.testing.assert_allclose(fast.ordinates, slow.ordinates, rtol=1e-9, atol=1e-9)
    assert fast.cost == pytest.approx(slow.cost, rel=1e-9)


def test_compiled_dijkstra_matches_scipy() -> None:
    rng = np.random.default_rng(8)
    for _ in range(20):
        v = int(rng.integers(2, 40))
        m = int(rng.integers(1, 4 * v))
        rows, cols = rng.integers(0, v, m), rng.integers(0, v, m)
        weights = rng.uniform(0.1, 5, m)
        dist, pred = kernels.dense_dijkstra(v, rows, cols, weights, 0, -1)
        dense = np.full((v, v), np.inf)
        for r, c, w in zip(rows, cols, weights):
            dense[r, c] = min(dense[r, c], w)
        graph = csr_matrix(np.where(np.isfinite(dense), dense, 0.0))
        expected = dijkstra(graph, directed=True, indices=0)
        np.testing.assert_allclose(dist, expected, rtol=1e-12)
