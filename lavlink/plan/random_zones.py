"""Random worlds of polygon no-fly zones inside an operating area, drawn from ``configs/random-zones.toml``.

Every draw takes a seed (the same seed, the same world). A world is the §4.2 geometry (start
(0, 0), target (100, 100), kilometre units) with ``count`` random simple polygons (star-shaped round
a random centre: 4–9 vertices at sorted random angles and random radii, so some corners are
reflex), each grown by ``margin`` as the bridge grows its zones, and an operating area: the square
round start and target with two notches cut into it (reflex corners the path may have to wrap
round). Zones are smaller the more there are, ``radius_range × sqrt(reference_count / count)``,
so that worlds of 10, 50 and 200 zones cover about the same share of the map. A zone that would
hold the start or the target is drawn again (counted).

Seeds: ``first_seed``… are the reporting seeds ``bench zones`` reports on (held out: nothing was
tuned on them); ``tuning_first_seed``… the ones its settings were measured on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lavlink.plan.random_scenarios import _ordered_range
from lavlink.plan.scenario import (
    REQUIRED,
    PlannerSettings,
    Point,
    Scenario,
    ScenarioError,
    TableReader,
    parse_planner,
    read_toml,
)
from lavlink.plan.zones import Zone

MAX_REDRAWS = 1000


@dataclass(frozen=True)
class ZoneWorldSettings:
    """How random zone worlds are drawn."""

    name: str = "random-zones"
    counts: tuple[int, ...] = (10, 50, 200)
    reference_count: int = 10
    centre_range: Point = (5.0, 95.0)
    radius_range: Point = (9.0, 15.0)
    vertices_range: tuple[int, int] = (4, 9)
    margin: float = 0.25
    area_pad: float = 8.0               # the operating area reaches this far beyond start and target
    start: Point = (0.0, 0.0)
    target: Point = (100.0, 100.0)
    units_m: float = 1000.0
    scenarios: int = 60                 # worlds per count the bench reports on (--quick: 10)
    first_seed: int = 60_000
    tuning_first_seed: int = 50_000
    tuning_scenarios: int = 30
    planner: PlannerSettings = PlannerSettings(n=20, evaluations=4000)


@dataclass(frozen=True)
class DrawnZoneWorld:
    scenario: Scenario
    seed: int
    count: int
    redraws: int


def load_zone_generator(path: str | Path) -> ZoneWorldSettings:
    """Read and validate a zone-world generator file (``[generator]`` and ``[planner]`` tables)."""
    source = str(path)
    data = read_toml(path)
    g = TableReader(source, "generator", TableReader(source, "", data).value("generator", REQUIRED))
    g.check_keys(("name", "counts", "reference_count", "centre_range", "radius_range", "vertices_range",
                  "margin", "area_pad", "start", "target", "units_m", "scenarios", "first_seed",
                  "tuning_first_seed", "tuning_scenarios"))
    d = ZoneWorldSettings()
    counts = g.value("counts", list(d.counts))
    if not isinstance(counts, list) or not counts or not all(isinstance(c, int) and c >= 0 for c in counts):
        raise ScenarioError(source, g.name("counts"), "a list of zone counts >= 0", counts)
    lo_v, hi_v = _ordered_range(g, "vertices_range", d.vertices_range)
    if lo_v < 3 or lo_v != int(lo_v) or hi_v != int(hi_v):
        raise ScenarioError(source, g.name("vertices_range"), "[lo, hi] integers with lo >= 3", [lo_v, hi_v])
    return ZoneWorldSettings(
        name=g.string("name", d.name), counts=tuple(counts),
        reference_count=g.integer("reference_count", d.reference_count, minimum=1),
        centre_range=_ordered_range(g, "centre_range", d.centre_range),
        radius_range=_ordered_range(g, "radius_range", d.radius_range, positive=True),
        vertices_range=(int(lo_v), int(hi_v)), margin=g.number("margin", d.margin, minimum=0.0),
        area_pad=g.number("area_pad", d.area_pad, positive=True),
        start=g.point("start", list(d.start)), target=g.point("target", list(d.target)),
        units_m=g.number("units_m", d.units_m, positive=True),
        scenarios=g.integer("scenarios", d.scenarios, minimum=1),
        first_seed=g.integer("first_seed", d.first_seed, minimum=0),
        tuning_first_seed=g.integer("tuning_first_seed", d.tuning_first_seed, minimum=0),
        tuning_scenarios=g.integer("tuning_scenarios", d.tuning_scenarios, minimum=1),
        planner=parse_planner(TableReader(source, "planner", data.get("planner", {}))),
    )


def _star_polygon(rng: np.random.Generator, centre: np.ndarray, radius: float, vertices: int) -> np.ndarray:
    """A simple polygon round ``centre``: one vertex in each of ``vertices`` even sectors (so the
    angles increase), at radii in [0.45, 1] × radius (the smaller ones make reflex corners)."""
    step = 2 * math.pi / vertices
    angles = rng.uniform(0, 2 * math.pi) + (np.arange(vertices) + rng.uniform(0.1, 0.9, vertices)) * step
    radii = radius * rng.uniform(0.45, 1.0, vertices)
    return centre + np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])


def operating_area(settings: ZoneWorldSettings, rng: np.random.Generator) -> Zone:
    """The square round start and target with a notch cut into its top and one into its right side."""
    (sx, sy), (tx, ty) = settings.start, settings.target
    x0, x1 = min(sx, tx) - settings.area_pad, max(sx, tx) + settings.area_pad
    y0, y1 = min(sy, ty) - settings.area_pad, max(sy, ty) + settings.area_pad
    w, h = x1 - x0, y1 - y0
    a = rng.uniform(0.15, 0.6)
    b = rng.uniform(0.2, 0.6)
    depth_top, depth_right = rng.uniform(0.2, 0.45) * h, rng.uniform(0.2, 0.45) * w
    pts = [(x0, y0), (x1, y0),
           (x1, y0 + b * h), (x1 - depth_right, y0 + b * h), (x1 - depth_right, y0 + (b + 0.12) * h), (x1, y0 + (b + 0.12) * h),
           (x1, y1),
           (x0 + (a + 0.12) * w, y1), (x0 + (a + 0.12) * w, y1 - depth_top), (x0 + a * w, y1 - depth_top), (x0 + a * w, y1),
           (x0, y1)]
    return Zone(0, tuple((float(x), float(y)) for x, y in pts), inclusion=True, margin=settings.margin,
                name="operating area")


def draw_zone_world(settings: ZoneWorldSettings, count: int, seed: int) -> DrawnZoneWorld:
    """One world of ``count`` polygon zones; the same (count, seed) gives the same world."""
    rng = np.random.default_rng([seed, count])
    area = operating_area(settings, rng)
    scale = math.sqrt(settings.reference_count / max(count, 1))
    zones: list[Zone] = [area]
    redraws = 0
    ends = (settings.start, settings.target)
    while len(zones) < count + 1:
        centre = rng.uniform(*settings.centre_range, size=2)
        radius = float(rng.uniform(*settings.radius_range)) * scale
        vertices = int(rng.integers(settings.vertices_range[0], settings.vertices_range[1] + 1))
        poly = _star_polygon(rng, centre, radius, vertices)
        zone = Zone(len(zones), tuple((float(x), float(y)) for x, y in poly), margin=settings.margin)
        if any(zone.contains(p) for p in ends):
            redraws += 1
            if redraws > MAX_REDRAWS:
                raise ScenarioError(settings.name, "generator", "ranges that leave start and target outside zones")
            continue
        zones.append(zone)
    scenario = Scenario(name=f"{settings.name}-{count}-{seed}", start=settings.start, target=settings.target,
                        units_m=settings.units_m, planner=settings.planner, zones=tuple(zones))
    return DrawnZoneWorld(scenario=scenario, seed=seed, count=count, redraws=redraws)


def reporting_seeds(settings: ZoneWorldSettings, count: int | None = None) -> list[int]:
    return list(range(settings.first_seed, settings.first_seed + (count or settings.scenarios)))


def zone_tuning_seeds(settings: ZoneWorldSettings, count: int | None = None) -> list[int]:
    """The seeds the zone planner's settings were measured on; refuses an overlap with the reporting ones."""
    seeds = list(range(settings.tuning_first_seed, settings.tuning_first_seed + (count or settings.tuning_scenarios)))
    if set(seeds) & set(reporting_seeds(settings)):
        raise ScenarioError(settings.name, "generator.tuning_first_seed",
                            "tuning seeds disjoint from the reporting seeds", seeds[0])
    return seeds
