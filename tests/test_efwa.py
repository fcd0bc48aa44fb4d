"""Each EFWA operator on its own (SPEC §3), and the optimiser's contract."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import Bounds

from lavlink.plan import efwa as E
from lavlink.plan.optimize import map_to_bounds


def test_spark_counts_are_bounded_and_favour_better_fireworks() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        fit = rng.exponential(5, size=5)
        counts = E.spark_counts(fit, m=50, a=0.04, b=0.8)
        assert counts.dtype.kind == "i"
        assert np.all(counts >= round(0.04 * 50)) and np.all(counts <= round(0.8 * 50))
        order = np.argsort(fit)
        assert np.all(np.diff(counts[order]) <= 0)   # better fitness, at least as many sparks


def test_spark_counts_bound_rule_matches_spec_case_by_case() -> None:
    fit = np.array([0.0, 100.0, 100.0, 100.0, 100.0])   # one firework would get all 50
    assert E.spark_counts(fit, 50, 0.04, 0.8).tolist() == [40, 2, 2, 2, 2]


def test_amplitudes_are_small_for_the_best() -> None:
    fit = np.array([1.0, 2.0, 5.0])
    amps = E.amplitudes(fit, np.array([10.0, 20.0]))
    assert amps.shape == (3, 2)
    assert amps[0, 0] < 1e-10 and amps[2, 0] > amps[1, 0]
    np.testing.assert_allclose(amps[:, 1], 2 * amps[:, 0])


def test_minimal_amplitude_follows_the_schedule() -> None:
    a_init, a_final, budget = np.array([0.02, 2.0]), np.array([0.001, 0.1]), 1000
    np.testing.assert_allclose(E.minimal_amplitude(0, budget, a_init, a_final), a_init)
    np.testing.assert_allclose(E.minimal_amplitude(budget, budget, a_init, a_final), a_final)
    half = a_init - (a_init - a_final) * np.sqrt(1.5 * 0.5)
    np.testing.assert_allclose(E.minimal_amplitude(500, budget, a_init, a_final), half)
    values = [E.minimal_amplitude(t, budget, a_init, a_final)[0] for t in range(0, budget + 1, 50)]
    assert np.all(np.diff(values) < 0)


def test_explosion_sparks_stay_within_amplitude_on_a_random_subset() -> None:
    rng = np.random.default_rng(2)
    fireworks = rng.normal(size=(3, 12))
    amps = np.abs(rng.normal(size=(3, 12))) + 0.1
    counts = np.array([10, 5, 2])
    sparks = E.explosion_sparks(fireworks, counts, amps, rng)
    assert sparks.shape == (17, 12)
    owner = np.repeat(np.arange(3), counts)
    delta = sparks - fireworks[owner]
    assert np.all(np.abs(delta) <= amps[owner] + 1e-12)
    changed = (delta != 0).sum(axis=1)
    assert np.all(changed >= 1)
    assert len(set(changed.tolist())) > 1            # z varies from spark to spark


def test_mapping_keeps_every_coordinate_in_bounds_and_leaves_the_rest() -> None:
    rng = np.random.default_rng(3)
    lo, hi = np.array([-1.0, 0.0, 5.0]), np.array([1.0, 0.0, 9.0])
    x = rng.normal(0, 10, size=(500, 3))
    inside = (x >= lo) & (x <= hi)
    before = x.copy()
    mapped = map_to_bounds(x, lo, hi, rng)
    assert np.all((mapped >= lo) & (mapped <= hi))
    np.testing.assert_array_equal(mapped[inside], before[inside])


def test_gaussian_sparks_move_along_the_line_to_the_best() -> None:
    rng = np.random.default_rng(4)
    firework = rng.normal(size=(1, 8))
    best = rng.normal(size=8) + 3
    sparks = E.gaussian_sparks(firework, best, 200, rng)
    for s in sparks:
        moved = s != firework[0]
        assert moved.any()
        ratio = (s - firework[0])[moved] / (best - firework[0])[moved]
        np.testing.assert_allclose(ratio, ratio[0])  # one e per spark: along (best - x)
    # on average, sparks that move by e in (0, 2) end up nearer the best
    near = [np.linalg.norm(s - best) < np.linalg.norm(firework[0] - best) for s in sparks
            if 0 < ((s - firework[0]) / (best - firework[0]))[s != firework[0]][0] < 2]
    assert all(near)


def test_selection_keeps_the_best_and_distinct_others() -> None:
    rng = np.random.default_rng(5)
    for _ in range(100):
        cand = rng.normal(size=(60, 4))
        fit = rng.normal(size=60)
        kept, kept_fit = E.select(cand, fit, 5, rng)
        assert kept_fit[0] == fit.min()
        assert len({tuple(r) for r in kept}) == 5


def sphere(x: np.ndarray) -> np.ndarray:
    return ((x - 0.3) ** 2).sum(axis=1)


def test_efwa_converges_and_never_gets_worse() -> None:
    calls: list[int] = []

    def f(x: np.ndarray) -> np.ndarray:
        calls.append(len(x))
        return sphere(x)

    res = E.efwa(f, Bounds([-5] * 6, [5] * 6), E.EFWAOptions(max_evaluations=8000), rng=11)
    assert res.fun < 1e-3
    assert np.all(np.diff(res.history) <= 0)
    assert len(calls) == res.nit + 1                 # one objective call per generation
    assert res.nfev == sum(calls) == 8000            # the budget is exact, never exceeded
    assert res.reason == "evaluations"
    assert res.fun == pytest.approx(float(sphere(res.x[None, :])[0]))


def test_efwa_is_deterministic_per_seed_and_honours_x0_and_stall() -> None:
    bounds = [(-5, 5)] * 4
    a = E.efwa(sphere, bounds, E.EFWAOptions(max_evaluations=2000), rng=3)
    b = E.efwa(sphere, bounds, E.EFWAOptions(max_evaluations=2000), rng=3)
    c = E.efwa(sphere, bounds, E.EFWAOptions(max_evaluations=2000), rng=4)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)
    seeded = E.efwa(sphere, bounds, E.EFWAOptions(max_evaluations=5), rng=3, x0=[0.3] * 4)
    assert seeded.fun == 0.0
    stalled = E.efwa(lambda x: np.zeros(len(x)), bounds,
                     E.EFWAOptions(max_evaluations=10_000, stall_generations=3), rng=1)
    assert stalled.reason == "stall" and stalled.nit == 3


class Walled:
    """A toy constrained problem: minimise |x|² subject to x_0 >= 1 (infeasible below)."""

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.evaluate(x)[0]

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (x**2).sum(axis=1), x[:, 0] < 1.0


def test_feasibility_first_helpers_order_as_debs_rule() -> None:
    from lavlink.plan.optimize import best_index, better, feasibility_ranked

    rng = np.random.default_rng(9)
    for _ in range(200):
        f = rng.normal(size=8)
        bad = rng.random(8) < 0.5
        ranked = feasibility_ranked(f, bad)
        deb = np.lexsort((f, bad))                 # infeasible last, then by cost
        assert np.array_equal(np.argsort(ranked, kind="stable"), deb) or \
            np.allclose(ranked[np.argsort(ranked, kind="stable")], ranked[deb])
        assert best_index(f, bad) == deb[0]
    assert better(5.0, False, 1.0, True) and not better(1.0, True, 5.0, False)
    assert better(1.0, True, 2.0, True)


def test_efwa_and_facpso_return_the_feasible_optimum_not_the_cheaper_infeasible_one() -> None:
    from lavlink.plan.facpso import facpso

    bounds = [(-5, 5)] * 3
    res = E.efwa(Walled(), bounds, E.EFWAOptions(max_evaluations=6000), rng=2)
    assert res.feasible and res.x[0] >= 1.0
    assert res.fun == pytest.approx(1.0, abs=0.02)
    assert res.history_feasible is not None and res.history_feasible[-1]
    pso = facpso(Walled(), bounds, rng=2)
    assert pso.feasible and pso.x[0] >= 1.0 and pso.fun < 1.2
    # an infeasible start point never beats a feasible one found later
    seeded = E.efwa(Walled(), bounds, E.EFWAOptions(max_evaluations=3000), rng=3, x0=[[0.0, 0.0, 0.0]])
    assert seeded.feasible and seeded.fun >= 1.0 - 1e-12
