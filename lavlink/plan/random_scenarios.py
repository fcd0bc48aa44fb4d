"""Random static scenarios (paper §4.2, SPEC §6), drawn from ``configs/random-static.toml``.

Every draw takes a seed. A draw whose start or target lies inside a threat is redrawn, and the number
of redraws is kept so that reports can say so. Two disjoint seed ranges: the reporting seeds
(``first_seed``…, what ``bench static`` reports on, never looked at while tuning) and the tuning
seeds (``tuning_first_seed``…, what ``bench tune`` measures the planner's settings on).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lavlink.plan.scenario import (
    REQUIRED,
    PlannerSettings,
    Point,
    Scenario,
    ScenarioError,
    TableReader,
    Threat,
    parse_planner,
    read_toml,
)

MAX_REDRAWS = 1000


@dataclass(frozen=True)
class GeneratorSettings:
    """How random scenarios are drawn: threat count, centre and radius ranges, start and target."""

    name: str = "random-static"
    threats: int = 8
    centre_range: Point = (10.0, 80.0)
    radius_range: Point = (10.0, 15.0)
    degree: float = 1.0
    start: Point = (0.0, 0.0)
    target: Point = (100.0, 100.0)
    units_m: float = 1000.0
    scenarios: int = 200
    first_seed: int = 0                 # the reporting seeds: first_seed, first_seed + 1, ...
    tuning_first_seed: int = 10_000     # the tuning seeds (``bench tune``), disjoint from those
    tuning_scenarios: int = 60
    planner: PlannerSettings = PlannerSettings(n=30)


@dataclass(frozen=True)
class DrawnScenario:
    scenario: Scenario
    seed: int
    redraws: int


def _ordered_range(f: TableReader, key: str, default: Point, positive: bool = False) -> Point:
    lo, hi = f.point(key, list(default))
    if lo > hi or (positive and lo <= 0):
        raise ScenarioError(f.source, f.name(key), "[lo, hi] with lo <= hi" + (" and lo > 0" if positive
                                                                              else ""), [lo, hi])
    return (lo, hi)


def load_generator(path: str | Path) -> GeneratorSettings:
    """Read and validate a generator file (``[generator]`` and ``[planner]`` tables)."""
    source = str(path)
    data = read_toml(path)
    g = TableReader(source, "generator", TableReader(source, "", data).value("generator", REQUIRED))
    d = GeneratorSettings()
    return GeneratorSettings(
        name=g.string("name", d.name),
        threats=g.integer("threats", d.threats, minimum=0),
        centre_range=_ordered_range(g, "centre_range", d.centre_range),
        radius_range=_ordered_range(g, "radius_range", d.radius_range, positive=True),
        degree=g.number("degree", d.degree, positive=True),
        start=g.point("start", list(d.start)),
        target=g.point("target", list(d.target)),
        units_m=g.number("units_m", d.units_m, positive=True),
        scenarios=g.integer("scenarios", d.scenarios, minimum=1),
        first_seed=g.integer("first_seed", d.first_seed, minimum=0),
        tuning_first_seed=g.integer("tuning_first_seed", d.tuning_first_seed, minimum=0),
        tuning_scenarios=g.integer("tuning_scenarios", d.tuning_scenarios, minimum=1),
        planner=parse_planner(TableReader(source, "planner", data.get("planner", {}))),
    )


def draw_scenario(settings: GeneratorSettings, seed: int) -> DrawnScenario:
    """One random scenario; the same seed gives the same scenario."""
    rng = np.random.default_rng(seed)
    for redraws in range(MAX_REDRAWS):
        centres = rng.uniform(*settings.centre_range, size=(settings.threats, 2))
        radii = rng.uniform(*settings.radius_range, size=settings.threats)
        threats = tuple(Threat(id=i + 1, position=(float(c[0]), float(c[1])), radius=float(r),
                               degree=settings.degree) for i, (c, r) in enumerate(zip(centres, radii)))
        if not any(t.contains(settings.start) or t.contains(settings.target) for t in threats):
            scenario = Scenario(name=f"{settings.name}-{seed}", start=settings.start,
                                target=settings.target, threats=threats, units_m=settings.units_m,
                                planner=settings.planner)
            return DrawnScenario(scenario=scenario, seed=seed, redraws=redraws)
    raise ScenarioError(settings.name, "generator", "ranges that leave start and target outside threats")


def draw_scenarios(settings: GeneratorSettings, count: int | None = None, first_seed: int | None = None
                   ) -> list[DrawnScenario]:
    """``count`` scenarios (default: the settings' ``scenarios``) with seeds first_seed, first_seed+1…
    (default: the settings' reporting seeds)."""
    first = settings.first_seed if first_seed is None else first_seed
    return [draw_scenario(settings, first + i) for i in range(count or settings.scenarios)]


def tuning_seeds(settings: GeneratorSettings, count: int | None = None) -> list[int]:
    """The seeds ``bench tune`` tunes on; a check refuses any overlap with the reporting seeds."""
    seeds = list(range(settings.tuning_first_seed,
                       settings.tuning_first_seed + (count or settings.tuning_scenarios)))
    reporting = range(settings.first_seed, settings.first_seed + settings.scenarios)
    if set(seeds) & set(reporting):
        raise ScenarioError(settings.name, "generator.tuning_first_seed",
                            "tuning seeds disjoint from the reporting seeds", seeds[0])
    return seeds


def transformed_variants(scenario: Scenario) -> list[Scenario]:
    """Hand-made variants of a scenario that no setting was tuned on: mirrored across the line
    start→target (every threat changes side), flown the other way (start and target swapped),
    both, and rotated by 90° about the start (a different heading, same geometry)."""
    sx, sy = scenario.start
    tx, ty = scenario.target
    ux, uy = tx - sx, ty - sy
    norm2 = ux * ux + uy * uy

    def mirror(p: Point) -> Point:
        # reflect across the line through start along (ux, uy)
        px, py = p[0] - sx, p[1] - sy
        along = (px * ux + py * uy) / norm2
        fx, fy = along * ux, along * uy
        return (sx + 2 * fx - px, sy + 2 * fy - py)

    def rotate(p: Point) -> Point:
        px, py = p[0] - sx, p[1] - sy
        return (sx - py, sy + px)

    def moved(f, name: str, swap: bool = False) -> Scenario:  # type: ignore[no-untyped-def]
        threats = tuple(replace(t, position=f(t.position)) for t in scenario.threats)
        start, target = f(scenario.start), f(scenario.target)
        if swap:
            start, target = target, start
        return replace(scenario, name=f"{scenario.name}-{name}", start=start, target=target, threats=threats)

    return [moved(mirror, "mirrored"), moved(lambda p: p, "reversed", swap=True),
            moved(mirror, "mirrored-reversed", swap=True), moved(rotate, "rotated")]
