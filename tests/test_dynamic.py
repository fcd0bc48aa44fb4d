"""Replanning against moving threats (paper §4.3)."""

from __future__ import annotations

import numpy as np
import pytest

from lavlink.plan import plan
from lavlink.plan.dp import DPOptions
from lavlink.plan.dynamic import remainder_ordinates, replan_dynamic, with_random_velocities
from lavlink.plan.geometry import LineFrame
from lavlink.plan.objective import PathObjective
from lavlink.plan.scenario import Scenario


def test_threats_move_by_their_velocity_and_each_plan_is_checked_against_its_own_step(
        paper: Scenario) -> None:
    moving = with_random_velocities(paper, seed=4, max_speed=1.0)
    assert all(0 < np.hypot(*t.velocity) <= 1.0 for t in moving.threats)
    steps = replan_dynamic(moving, steps=6, n=10, seed=1, evaluations=1500)
    assert [s.step for s in steps] == [1, 2, 3, 4, 5, 6]
    assert [s.result.n for s in steps] == [10, 9, 8, 7, 6, 5]
    for s in steps:
        for t0, t in zip(moving.threats, s.scenario.threats):
            expected = (t0.position[0] + t0.velocity[0] * (s.step - 1),
                        t0.position[1] + t0.velocity[1] * (s.step - 1))
            assert t.position == pytest.approx(expected)
        # feasibility is judged against the threats where they are at this step
        obj = PathObjective.build(s.scenario.start, s.scenario.target, s.scenario.threats, s.result.n)
        parts = obj.parts(obj.frame.encode(s.result.waypoints)[None, :])
        assert bool(parts.feasible[0]) == s.result.feasible
        assert parts.cost[0] == pytest.approx(s.result.cost)
    # the vehicle advances to the first waypoint of the previous plan
    for prev, cur in zip(steps, steps[1:]):
        np.testing.assert_allclose(cur.scenario.start, prev.result.waypoints[1])
    # every step is feasible where a feasible path exists at all (here a threat drifts over the
    # vehicle at step 6: the paper's replanning does not predict threat motion)
    for s in steps:
        exact = plan(s.scenario, n=s.result.n, method="dp", dp_options=DPOptions(grid=61, max_passes=3))
        assert s.result.feasible or not exact.feasible
    assert sum(s.result.feasible for s in steps) >= 5


def test_warm_start_reexpresses_the_remainder_on_the_new_line(paper: Scenario) -> None:
    first = replan_dynamic(paper, steps=1, n=8, seed=0, evaluations=800)[0].result
    start, target = first.waypoints[1], np.array(paper.target)
    y = remainder_ordinates(first, start, target, 7)
    frame = LineFrame.between(start, target)
    # linear interpolation in the new line's frame keeps every new waypoint on the old polyline
    old = first.waypoints[1:]
    for p in frame.decode(y):
        a, b = old[:-1], old[1:]
        t = np.clip(np.einsum("ij,ij->i", p - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
        assert np.min(np.linalg.norm(a + t[:, None] * (b - a) - p, axis=1)) < 1e-9
