"""The prior-knowledge space (SPEC §4) on paper-table1, checked against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lavlink.plan.objective import PathObjective
from lavlink.plan.planner import threats_in_frame
from lavlink.plan.prior import (
    LOWER,
    UPPER,
    ThreatInFrame,
    candidate_spaces,
    dimension_limits,
    effective_degree,
    initial_limits,
    prior_space,
    side_assignment_spaces,
    side_of_path,
    split_space,
    threat_free_gaps,
)
from lavlink.plan.scenario import Scenario

SQ2 = math.sqrt(2)
DELTA20 = 100 * SQ2 / 21


def frame_threats(paper: Scenario, n: int = 20) -> list[ThreatInFrame]:
    return threats_in_frame(PathObjective.build(paper.start, paper.target, paper.threats, n))


def test_threats_in_the_line_frame(paper: Scenario) -> None:
    t = frame_threats(paper)
    # threat 5 at (45, 50): along (45+50)/sqrt2, signed distance (50-45)/sqrt2 (left of travel)
    assert t[4].x == pytest.approx(95 / SQ2)
    assert t[4].d == pytest.approx(5 / SQ2)
    assert t[7].d == pytest.approx(-40 / SQ2)        # (80, 40) is right of travel: lower side


def test_effective_degree_cases() -> None:
    # crossing, centre above: the larger part is up; areas add up to the degree
    up, down = effective_degree(ThreatInFrame(0, 7.0710678, 12, 1))
    assert up + down == pytest.approx(1)
    seg = 144 * math.acos(7.0710678 / 12) - 7.0710678 * math.sqrt(144 - 50)
    assert down == pytest.approx(seg / (math.pi * 144))
    assert effective_degree(ThreatInFrame(0, -20, 10, 2)) == pytest.approx((0, 2 * 100 / 400))
    assert effective_degree(ThreatInFrame(0, 31, 10, 1)) == (0, 0)


def test_side_is_the_lower_side_and_the_printed_rule_would_not_be(paper: Scenario) -> None:
    threats = frame_threats(paper)
    assert side_of_path(threats) == LOWER
    t_up = sum(effective_degree(t)[0] for t in threats)
    t_down = sum(effective_degree(t)[1] for t in threats)
    assert t_up == pytest.approx(3.889, abs=2e-3) and t_down == pytest.approx(1.338, abs=2e-3)
    # the paper's eq. 7 as printed, sign(T_up - T_down), would choose the upper side
    assert np.sign(t_up - t_down) == UPPER


def test_initial_limit_rows_match_hand_computation(paper: Scenario) -> None:
    rows = initial_limits(frame_threats(paper), 100 * SQ2, DELTA20, LOWER)
    got = sorted((round(r.x, 3), round(r.lo, 3), round(r.hi, 3)) for r in rows)
    d4, d5, d7, d8 = 10 / SQ2, 5 / SQ2, -5 / SQ2, -40 / SQ2
    want = sorted([
        (round(90 / SQ2, 3), round(d4 - 12 - DELTA20, 3), round(d4 - 12, 3)),   # 4 crosses
        (round(95 / SQ2, 3), round(d5 - 15 - DELTA20, 3), round(d5 - 15, 3)),   # 5 crosses
        (round(145 / SQ2, 3), round(d7 - 14 - DELTA20, 3), round(d7 - 14, 3)),  # 7 crosses
        (round(120 / SQ2, 3), round(d8 + 12, 3), round(d8 + 12 + DELTA20, 3)),  # 8 on our side
    ])
    assert got == want


def test_anchored_interpolation_matches_hand_computation(paper: Scenario) -> None:
    rows = initial_limits(frame_threats(paper), 100 * SQ2, DELTA20, LOWER)
    lo, hi = dimension_limits(rows, 20, 100 * SQ2)
    # rows land on dimensions 9, 10, 13, 15; anchors 0 at j = 0 and j = 21
    assert lo[8] == pytest.approx(10 / SQ2 - 12 - DELTA20)
    assert hi[9] == pytest.approx(5 / SQ2 - 15)
    assert lo[0] == pytest.approx((10 / SQ2 - 12 - DELTA20) / 9)
    assert lo[10] == pytest.approx((5 / SQ2 - 15 - DELTA20) * 2 / 3 + (-40 / SQ2 + 12) / 3)
    assert lo[13] == pytest.approx(((-40 / SQ2 + 12) + (-5 / SQ2 - 14 - DELTA20)) / 2)
    assert hi[19] == pytest.approx((-5 / SQ2 - 14) / 6)
    assert np.all(lo <= hi)


def test_no_influencing_threat_gives_the_band_around_the_line() -> None:
    lo, hi = dimension_limits([], 9, 100.0)
    np.testing.assert_allclose(lo, -10.0)
    np.testing.assert_allclose(hi, 10.0)


@pytest.mark.parametrize("n", [10, 15, 20, 30])
def test_the_chosen_space_mid_seed_is_feasible(paper: Scenario, n: int) -> None:
    obj = PathObjective.build(paper.start, paper.target, paper.threats, n)
    space, candidates, costs = prior_space(frame_threats(paper, n), obj.frame.length, n, obj)
    # the lower side (eq. 7's B⁰, or a side assignment equivalent to it)
    assert np.all(space.mid_seed <= 1e-9) and space.splits == ()
    assert obj.parts(space.mid_seed[None, :]).feasible[0]
    assert costs.min() == pytest.approx(obj(space.mid_seed[None, :])[0])


def test_spec_rows_put_the_mid_seed_inside_threat_5(paper: Scenario) -> None:
    """Why lavlink uses chord rows: with SPEC §4.3's one row per threat, the n = 20 mid-seed's
    waypoint 9 lies 13.5 units from threat 5's centre (radius 15)."""
    obj = PathObjective.build(paper.start, paper.target, paper.threats, 20)
    space, _, _ = prior_space(frame_threats(paper), obj.frame.length, 20, obj, rule="spec")
    assert not obj.parts(space.mid_seed[None, :]).feasible[0]
    w9 = np.array([9 * DELTA20, space.mid_seed[8]])
    assert np.hypot(*(w9 - (95 / SQ2, 5 / SQ2))) == pytest.approx(13.53, abs=0.01)


def test_chord_rows_bound_each_spanned_dimension(paper: Scenario) -> None:
    obj = PathObjective.build(paper.start, paper.target, paper.threats, 20)
    space, _, _ = prior_space(frame_threats(paper), obj.frame.length, 20, obj)
    # dimension 9 lies inside threat 5's along-track extent: its near edge is the circle's far
    # boundary at x_9, below the line (threat 4's, nearer the line, does not bind)
    edge = 5 / SQ2 - math.sqrt(15**2 - (9 * DELTA20 - 95 / SQ2) ** 2)
    assert space.hi[8] == pytest.approx(edge)
    assert space.lo[8] == pytest.approx(edge - DELTA20)
    # dimension 12: between threat 5's far edge (a bound to pass beyond) and threat 8's near edge
    # (a bound to stay inside of): the band is the corridor between them
    x12 = 12 * DELTA20
    assert space.hi[11] == pytest.approx(5 / SQ2 - math.sqrt(15**2 - (x12 - 95 / SQ2) ** 2))
    assert space.lo[11] == pytest.approx(-40 / SQ2 + math.sqrt(12**2 - (x12 - 120 / SQ2) ** 2))


def test_gaps_and_splits_let_the_path_change_sides() -> None:
    # two clusters: one below the line early, one above it late; a gap between them
    threats = [ThreatInFrame(25, -4, 6, 1), ThreatInFrame(75, 4, 6, 1)]
    gaps = threat_free_gaps(threats, 100.0)
    assert gaps == [(pytest.approx(43.0), pytest.approx(57.0))]
    spaces = candidate_spaces(threats, 100.0, 19, both_sides=False)
    assert [s.splits for s in spaces] == [(), (10,)]
    split = spaces[1]
    assert split.lo[9] == split.hi[9] == 0.0          # the split point is pinned to the line
    assert split.sides == (UPPER, LOWER)              # each sub-line goes round its own cluster
    assert split.hi[4] > 0 and split.lo[14] < 0
    same = split_space(threats, 100.0, 19, (10,))
    np.testing.assert_array_equal(same.lo, split.lo)
    # with both sides: every side assignment of every split set, the eq. 7 one first
    every = candidate_spaces(threats, 100.0, 19)
    assert [(s.splits, s.sides) for s in every] == [
        ((), (UPPER,)), ((), (LOWER,)),
        ((10,), (UPPER, LOWER)), ((10,), (UPPER, UPPER)), ((10,), (LOWER, UPPER)), ((10,), (LOWER, LOWER))]


def test_side_assignments_pass_each_threat_on_its_own_side() -> None:
    # one threat just above the line early, one just below it late: passing the first below and the
    # second above needs no threat-free gap, which B⁰ and its splits would need
    threats = [ThreatInFrame(30, 3, 8, 1), ThreatInFrame(70, -3, 8, 1)]
    spaces = side_assignment_spaces(threats, 100.0, 19)
    by_sides = {s.sides: s for s in spaces}
    assert set(by_sides) == {(UPPER, UPPER), (UPPER, LOWER), (LOWER, UPPER), (LOWER, LOWER)}
    weave = by_sides[(LOWER, UPPER)]
    x = np.arange(1, 20) * 5.0
    j30, j70 = 5, 13                                   # x = 30 and x = 70
    assert weave.hi[j30] == pytest.approx(3 - 8) and weave.lo[j30] == pytest.approx(3 - 8 - 10)
    assert weave.lo[j70] == pytest.approx(-3 + 8) and weave.hi[j70] == pytest.approx(-3 + 8 + 10)
    assert x[j30] == 30 and x[j70] == 70
    # overlapping circles on opposite sides cannot be passed between: that assignment is dropped
    blocked = side_assignment_spaces([ThreatInFrame(50, 6, 8, 1), ThreatInFrame(52, -6, 8, 1)], 100.0, 19)
    assert (LOWER, UPPER) not in {s.sides for s in blocked}
