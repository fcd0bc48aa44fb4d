"""Planning round polygon zones: validation, the leg checks (compiled against the reference
geometry), the certificate's shortest path round inflated corners, dp and efwa-pk on worlds with
no-fly polygons inside an operating area — every leg checked against the polygons, not only the
waypoints."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from lavlink.plan import plan
from lavlink.plan.dp import grid_dp
from lavlink.plan.objective import PathObjective
from lavlink.plan.random_zones import ZoneWorldSettings, draw_zone_world
from lavlink.plan.scenario import Scenario, ScenarioError, parse_scenario
from lavlink.plan.zone_graph import shortest_free_path_zones
from lavlink.plan.zones import Zone, ZoneTable, route_blocked_by, segment_blocked, zone_problem

SQUARE = ((40.0, -10.0), (60.0, -10.0), (60.0, 10.0), (40.0, 10.0))


def world(count: int, seed: int) -> Scenario:
    """A tuning world of configs/random-zones.toml (the bench reports on others)."""
    return draw_zone_world(ZoneWorldSettings(), count, seed).scenario


@pytest.mark.parametrize("vertices, problem", [
    (((0, 0), (10, 10), (10, 0), (0, 10)), "self-intersecting"),
    (((0, 0), (10, 0)), "2 vertices"),
    (((0, 0), (math.nan, 0), (0, 10)), "non-finite"),
    (((0, 0), (2e7, 0), (0, 10)), "beyond the planning area"),
    (tuple((math.cos(a), math.sin(a)) for a in np.linspace(0, 6.2, 150)), "150 vertices"),
    (((0, 0), (5, 5), (10, 10)), "no area"),
])
def test_bad_zones_are_named_and_good_ones_pass(vertices: tuple, problem: str) -> None:
    found = zone_problem(Zone(1, vertices), extent=1e7, max_vertices=100)
    assert found is not None and problem in found, found
    assert zone_problem(Zone(1, SQUARE), extent=1e7) is None


def test_a_bad_zone_in_a_scenario_file_is_one_line_naming_it() -> None:
    data = {"scenario": {"name": "z", "start": [0, 0], "target": [100, 0]},
            "zones": [{"vertices": [list(v) for v in SQUARE]},
                      {"vertices": [[0, 0], [10, 10], [10, 0], [0, 10]]}]}
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "z.toml")
    assert str(err.value).count("\n") == 0 and "zones[1]" in str(err.value) and "self-intersecting" in str(err.value)
    data["zones"] = data["zones"][:1]
    assert parse_scenario(data, "z.toml").zones[0].vertices == SQUARE


def test_legs_are_checked_along_their_length_not_at_their_ends() -> None:
    zone = Zone(1, SQUARE, margin=2.0)
    a, b = np.array([30.0, 0.0]), np.array([70.0, 0.0])        # both ends outside, the middle inside
    assert segment_blocked(zone, a, b)
    assert not segment_blocked(zone, np.array([30.0, 12.5]), np.array([70.0, 12.5]))   # beyond the margin
    assert segment_blocked(zone, np.array([30.0, 11.5]), np.array([70.0, 11.5]))       # within it
    # a diagonal leg past the corner (60, 10): just outside its rounded margin, then just inside it
    for offset, inside in ((2.05, False), (1.95, True)):
        c = 70.0 + offset * math.sqrt(2)                                    # the line x + y = c
        assert segment_blocked(zone, np.array([c - 40, 40.0]), np.array([c + 20, -20.0])) is inside
    area = Zone(2, ((0, -20), (100, -20), (100, 20), (0, 20)), inclusion=True, margin=1.0)
    assert not segment_blocked(area, np.array([5.0, 0.0]), np.array([95.0, 0.0]))
    assert segment_blocked(area, np.array([5.0, 0.0]), np.array([95.0, 19.5]))          # leaves with the margin


@pytest.mark.parametrize("count, seed", [(10, 50001), (50, 50002), (200, 50003)])
def test_compiled_leg_checks_match_the_reference_geometry(count: int, seed: int) -> None:
    sc = world(count, seed)
    fast = PathObjective.build(sc.start, sc.target, sc.threats, 20, zones=sc.zones)
    slow = PathObjective.build(sc.start, sc.target, sc.threats, 20, zones=sc.zones, backend="numpy")
    best = plan(sc, n=20, seed=0, evaluations=1500).ordinates
    rng = np.random.default_rng(seed)
    # paths that graze the zones: the optimum and small perturbations of it, and wide ones
    y = np.vstack([best, best + rng.normal(0, 0.3, (12, 20)), rng.uniform(-30, 30, (3, 20))])
    a, b = fast.parts(y), slow.parts(y)
    np.testing.assert_array_equal(a.feasible, b.feasible)
    np.testing.assert_allclose(a.zone_cost, b.zone_cost, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.cost, b.cost, rtol=1e-9)
    assert a.feasible.any() and (~a.feasible).any()


def test_the_free_path_round_a_square_with_and_without_a_margin() -> None:
    for margin in (0.0, 2.0):
        table = ZoneTable.of([Zone(1, SQUARE, margin=margin)])
        path = shortest_free_path_zones((0, 0), (100, 0), np.zeros((0, 2)), np.zeros(0), table)
        # over the top: the tangent from the start to the disc round corner (40, 10), its arc up to
        # the offset edge, the edge, and the same down to the target (by symmetry)
        d = math.hypot(40, 10)
        tangent = math.sqrt(d * d - margin * margin)
        normal = math.atan2(-10, -40) + 2 * math.pi - math.acos(margin / d)    # at the tangent point
        expected = 2 * (tangent + margin * (normal - math.pi / 2)) + 20
        assert path.length == pytest.approx(expected, rel=1e-9), (margin, path.length, expected)


def test_the_free_path_wraps_the_reflex_corners_of_the_operating_area() -> None:
    area = Zone(2, ((-5, -5), (105, -5), (105, 5), (70, 5), (70, 40), (30, 40), (30, 5), (-5, 5)),
                inclusion=True, margin=1.0)
    block = Zone(1, SQUARE, margin=2.0)
    path = shortest_free_path_zones((0, 0), (100, 0), np.zeros((0, 2)), np.zeros(0), ZoneTable.of([area, block]))
    assert 104 < path.length < 110
    assert route_blocked_by([z.with_margin(z.margin * 0.999) for z in (area, block)], path.points) is None
    corridor = Zone(3, ((-5, -5), (105, -5), (105, 5), (-5, 5)), inclusion=True, margin=1.0)
    closed = shortest_free_path_zones((0, 0), (100, 0), np.zeros((0, 2)), np.zeros(0), ZoneTable.of([corridor, block]))
    assert not closed.exists


@pytest.mark.parametrize("count, seed", [(10, 50004), (50, 50005), (200, 50006)])
def test_efwa_pk_keeps_every_leg_out_of_the_zones_and_in_the_area(count: int, seed: int) -> None:
    sc = world(count, seed)
    assert any(z.inclusion for z in sc.zones) and sum(not z.inclusion for z in sc.zones) == count
    result = plan(sc, n=20, seed=seed, evaluations=4000)
    exact = plan(sc, n=20, method="dp")
    assert exact.feasible and result.feasible
    assert route_blocked_by(sc.zones, result.waypoints) is None         # every leg, by the reference geometry
    assert route_blocked_by(sc.zones, exact.waypoints) is None
    assert result.lower_bound <= exact.cost <= result.cost * (1 + 1e-9)    # the certificate is a lower bound
    assert result.cost <= exact.cost * 1.01


def test_dp_grid_programme_with_zones_equals_enumeration() -> None:
    sc = world(50, 50007)
    rng = np.random.default_rng(3)
    for n in (2, 3):
        obj = PathObjective.build(sc.start, sc.target, sc.threats, n, zones=sc.zones)
        grids = rng.uniform(-40, 40, (n, 6))
        for feasible_only in (True, False):
            idx, best, _, _ = grid_dp(obj, grids, feasible_only=feasible_only)
            combos = np.array(np.meshgrid(*grids, indexing="ij")).reshape(n, -1).T
            cost, infeasible = obj.evaluate(combos)
            if feasible_only:
                cost = np.where(infeasible, np.inf, cost)
            assert best == pytest.approx(float(cost.min()), rel=1e-9) or (math.isinf(best) and math.isinf(cost.min()))


def test_a_world_without_zones_plans_exactly_as_before(paper: Scenario) -> None:
    a = plan(paper, n=20, seed=3, evaluations=2000)
    b = plan(replace(paper, zones=()), n=20, seed=3, evaluations=2000)
    np.testing.assert_array_equal(a.ordinates, b.ordinates)
    assert a.zone_cost == 0.0 and a.cost == b.cost
    d = plan(paper, n=20, method="dp")
    assert d.cost == pytest.approx(73.540, abs=5e-4)


def test_exclusion_circle_zones_are_planned_as_threat_circles() -> None:
    sc = Scenario(name="c", start=(0.0, 0.0), target=(100.0, 0.0),
                  zones=(Zone(1, centre=(50.0, 0.0), radius=10.0, margin=1.0),))
    r = plan(sc, n=20, method="dp")
    assert r.feasible and min(math.dist(p, (50, 0)) for p in r.waypoints) >= 11.0 - 1e-6
    assert r.free_path_length > 100.0
