"""FAC-PSO (SPEC §5 reconstruction) and the exact DP reference solver."""

from __future__ import annotations

import numpy as np
import pytest

from lavlink.plan import plan
from lavlink.plan.dp import DPOptions, grid_shortest_path
from lavlink.plan.facpso import ChaoticStream, facpso, rank_scaled_fitness
from lavlink.plan.objective import PathObjective
from lavlink.plan.scenario import Scenario, Threat
from tests.conftest import J_STAR


def test_chaotic_stream_is_the_logistic_map_and_stays_in_the_open_interval() -> None:
    stream = ChaoticStream((4, 5), np.random.default_rng(0))
    a = stream.next()
    b = stream.next()
    np.testing.assert_allclose(b, 4 * a * (1 - a))
    for _ in range(2000):
        c = stream.next()
        assert np.all((c > 0) & (c < 1))


def test_rank_scaling_gives_the_best_one() -> None:
    s = rank_scaled_fitness(np.array([3.0, 1.0, 2.0, 9.0]))
    np.testing.assert_allclose(s, [(2 / 4) ** 4, 1.0, (3 / 4) ** 4, (1 / 4) ** 4])


def test_facpso_valid_and_deterministic(paper: Scenario) -> None:
    a = plan(paper, n=10, method="facpso", seed=3, evaluations=2000)
    b = plan(paper, n=10, method="facpso", seed=3, evaluations=2000)
    np.testing.assert_array_equal(a.ordinates, b.ordinates)
    assert a.nfev == 2000 and np.all(np.diff(a.history) <= 0)
    half = paper.length / 2
    assert np.all(np.abs(a.ordinates) <= half)
    sphere = facpso(lambda x: ((x - 0.3) ** 2).sum(axis=1), [(-5, 5)] * 4, rng=1)
    assert sphere.fun < 1e-6


def test_dp_on_paper_table1_matches_the_reference_optimum(paper: Scenario) -> None:
    r = plan(paper, n=20, method="dp")
    assert r.feasible
    assert r.cost == pytest.approx(J_STAR[20], rel=1e-4)
    again = plan(paper, n=20, method="dp", seed=99)
    np.testing.assert_array_equal(r.ordinates, again.ordinates)   # deterministic, seed-free


def test_grid_shortest_path_is_the_brute_force_optimum() -> None:
    sc = Scenario(name="small", start=(0.0, 0.0), target=(40.0, 0.0),
                  threats=(Threat(1, (15.0, 2.0), 6.0), Threat(2, (27.0, -3.0), 5.0)))
    obj = PathObjective.build(sc.start, sc.target, sc.threats, 3)
    grid = np.linspace(-12, 12, 9)
    grids = np.tile(grid, (3, 1))
    y, cost = grid_shortest_path(obj, grids)
    mesh = np.array(np.meshgrid(grid, grid, grid, indexing="ij")).reshape(3, -1).T
    costs = obj(mesh)
    assert cost == pytest.approx(costs.min())
    assert obj(y[None, :])[0] == pytest.approx(costs.min())


@pytest.mark.parametrize("seed", range(3))
def test_dp_is_never_worse_than_the_stochastic_methods(seed: int) -> None:
    rng = np.random.default_rng(seed)
    threats = tuple(Threat(i, (float(x), float(y)), float(r)) for i, (x, y, r) in
                    enumerate(zip(rng.uniform(15, 45, 4), rng.uniform(-10, 10, 4), rng.uniform(4, 8, 4))))
    sc = Scenario(name="small", start=(0.0, 0.0), target=(60.0, 0.0), threats=threats)
    if any(t.contains(sc.start) or t.contains(sc.target) for t in threats):
        pytest.skip("drawn inside")
    exact = plan(sc, n=6, method="dp", dp_options=DPOptions(grid=61))
    for method in ("efwa-pk", "efwa", "facpso"):
        other = plan(sc, n=6, method=method, seed=seed, evaluations=4000)
        assert exact.cost <= other.cost + 1e-9
