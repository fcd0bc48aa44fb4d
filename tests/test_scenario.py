"""Scenario files: loading, validation messages, and the random generator."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lavlink.plan.scenario import load_scenario
from lavlink.foundations.settings import ConfigError
from lavlink.plan.random_scenarios import draw_scenario, draw_scenarios, load_generator
from tests.conftest import CONFIGS

GOOD = """
[scenario]
name = "t"
start = [0, 0]
target = [100, 0]
units_m = 10
[planner]
n = 12
seed = 3
[[threats]]
id = 7
position = [50, 5]
radius = 10
degree = 2
velocity = [0.5, -1]
"""


def test_paper_scenario_loads(paper) -> None:  # type: ignore[no-untyped-def]
    assert paper.name == "paper-table1"
    assert len(paper.threats) == 8 and paper.threats[2].radius == 20
    assert paper.start == (0.0, 0.0) and paper.target == (100.0, 100.0)
    assert paper.origin is not None and paper.units_m == 1000
    assert all(t.degree == 1 for t in paper.threats)


def test_a_good_file_round_trips_every_field(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(GOOD)
    sc = load_scenario(f)
    t = sc.threats[0]
    assert (t.id, t.position, t.radius, t.degree, t.velocity) == (7, (50.0, 5.0), 10.0, 2.0, (0.5, -1.0))
    assert sc.planner.n == 12 and sc.planner.seed == 3 and sc.planner.method == "efwa-pk"
    assert sc.moved(2).threats[0].position == (51.0, 3.0)


@pytest.mark.parametrize("edit, field, expected", [
    (lambda s: s.replace('name = "t"\n', ""), "scenario.name", "missing"),
    (lambda s: s.replace("radius = 10", "radius = -3"), "threats[0].radius", "> 0"),
    (lambda s: s.replace("radius = 10", 'radius = "big"'), "threats[0].radius", "a number"),
    (lambda s: s.replace("position = [50, 5]", "position = [nan, 5]"), "threats[0].position", "finite"),
    (lambda s: s.replace("degree = 2", "degree = inf"), "threats[0].degree", "finite"),
    (lambda s: s.replace("position = [50, 5]", "position = [3, 2]"), "threats[0]", "scenario.start"),
    (lambda s: s.replace("n = 12", "n = 1.5"), "planner.n", "an integer"),
    (lambda s: s.replace("seed = 3", 'method = "astar"'), "planner.method", "one of"),
    (lambda s: s.replace("start = [0, 0]", "start = [0]"), "scenario.start", "pair"),
    (lambda s: s + "\n[oops", "<toml>", "valid TOML"),
])
def test_bad_files_name_the_file_and_the_field(tmp_path: Path, edit, field, expected) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "bad.toml"
    f.write_text(edit(GOOD))
    with pytest.raises(ConfigError) as info:      # a ScenarioError, or a ConfigError for the TOML itself
        load_scenario(f)
    message = str(info.value)
    assert str(f) in message and field in message and expected in message


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="readable file"):
        load_scenario(tmp_path / "nope.toml")


def test_generator_is_seeded_and_keeps_start_and_target_clear() -> None:
    settings = load_generator(CONFIGS / "random-static.toml")
    assert settings.threats == 8 and settings.radius_range == (10.0, 15.0) and settings.planner.n == 30
    a, b = draw_scenario(settings, 3), draw_scenario(settings, 3)
    assert a == b
    drawn = draw_scenarios(settings, 50)
    assert len({d.scenario.threats for d in drawn}) == 50
    for d in drawn:
        sc = d.scenario
        assert len(sc.threats) == 8
        assert not any(t.contains(sc.start) or t.contains(sc.target) for t in sc.threats)
        assert all(10 <= t.position[0] <= 80 and 10 <= t.radius <= 15 for t in sc.threats)
    # centres near the start force redraws: each redrawn scenario's earlier draws really covered it
    crowded = replace(settings, centre_range=(0.0, 30.0))
    redrawn = [d for d in draw_scenarios(crowded, 30) if d.redraws > 0]
    assert len(redrawn) >= 5
    for d in redrawn:
        rng = np.random.default_rng(d.seed)        # the generator's draws, in its order
        for _ in range(d.redraws):
            centres = rng.uniform(*crowded.centre_range, size=(crowded.threats, 2))
            radii = rng.uniform(*crowded.radius_range, size=crowded.threats)
            assert any(math.dist(c, crowded.start) < r or math.dist(c, crowded.target) < r
                       for c, r in zip(centres, radii))
        assert not any(t.contains(crowded.start) for t in d.scenario.threats)
