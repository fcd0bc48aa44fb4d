"""Scenarios: the planning problem as frozen dataclasses, and their TOML files.

A scenario is a start, a target, a set of circular threats and, optionally, zones (polygon no-fly
zones and an operating area, ``[[zones]]``: :mod:`lavlink.plan.zones`) in a plane measured in
*map units* (``units_m`` metres each), plus the planner settings to use on it. ``load_scenario`` refuses a bad file
with one :class:`ScenarioError` that names the file, the field and what was expected: a missing or
mistyped value, an unknown key or table (``velocty``, ``[plannr]``: a misspelling must not be
silently ignored), and values outside what the planner can work with (:data:`LIMITS`): every
position and radius within 10 000 km of the map origin, ``n`` up to 1000 path dimensions, at most
10 million evaluations, a seed of 0..2^64-1. :func:`check_overrides` applies the same limits to the
command line's ``--n``, ``--evals`` and ``--seed``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lavlink.foundations.settings import ConfigError, read_toml, refuse_unknown
from lavlink.plan.zones import MAX_VERTICES, Zone, zone_problem

if TYPE_CHECKING:
    from lavlink.plan.traffic import Deconfliction

Point = tuple[float, float]

DEFAULT_N = 20
DEFAULT_METHOD = "efwa-pk"
DEFAULT_K = 0.5


@dataclass(frozen=True)
class Limits:
    """What a scenario may ask of the planner. Beyond these, planning overflows (a target at
    [1e300, 1e300]) or allocates without bound (``n`` = 10^6 is a 15 GiB population)."""

    max_n: int = 1000
    max_evaluations: int = 10_000_000
    max_seed: int = 2**64 - 1
    max_extent_m: float = 1e7          # positions, radii and velocities, in metres from the map origin
    max_map_units: float = 1e7         # ... and in map units whatever units_m is (the planner's arithmetic)
    max_altitude_m: float = 100_000.0
    max_degree: float = 1e6
    max_threat_id: int = 2**31 - 1


LIMITS = Limits()


class ScenarioError(ConfigError):
    """A scenario file or value is malformed (a :class:`lavlink.foundations.settings.ConfigError`: the message
    names the source, the field and the rule)."""


@dataclass(frozen=True)
class Threat:
    """A circular threat: detection range ``radius`` and threat degree, moving ``velocity`` per step."""

    id: int
    position: Point
    radius: float
    degree: float = 1.0
    velocity: Point = (0.0, 0.0)

    def moved(self, steps: float = 1.0) -> Threat:
        """This threat after ``steps`` steps at its constant velocity."""
        x, y = self.position
        vx, vy = self.velocity
        return replace(self, position=(x + vx * steps, y + vy * steps))

    def contains(self, point: Point) -> bool:
        """True when ``point`` lies strictly inside the circle."""
        return math.dist(point, self.position) < self.radius


@dataclass(frozen=True)
class Origin:
    """The geodetic point that map coordinate (0, 0) stands for (WGS-84, altitude in metres AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


@dataclass(frozen=True)
class PlannerSettings:
    """The planner's knobs as a scenario file gives them; ``None`` means the method's default."""

    n: int = DEFAULT_N
    method: str = DEFAULT_METHOD
    evaluations: int | None = None
    seed: int = 0
    k: float = DEFAULT_K


@dataclass(frozen=True)
class Scenario:
    """Start, target and threats in map units; ``units_m`` metres per map unit."""

    name: str
    start: Point
    target: Point
    threats: tuple[Threat, ...] = ()
    units_m: float = 1.0
    origin: Origin | None = None
    altitude_m: float = 100.0
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    #: other vehicles' trajectories to keep clear of, in time (a fleet's planning); None: none
    deconfliction: Deconfliction | None = None
    zones: tuple[Zone, ...] = ()          # polygon no-fly zones, the operating area (lavlink.plan.zones)

    @property
    def length(self) -> float:
        """Straight-line distance from start to target, in map units."""
        return math.dist(self.start, self.target)

    def moved(self, steps: float = 1.0) -> Scenario:
        """The scenario with every threat advanced by ``steps`` steps."""
        return replace(self, threats=tuple(t.moved(steps) for t in self.threats))

    def check(self, source: str = "<scenario>") -> Scenario:
        """Raise :class:`ScenarioError` if start or target is unusable; return self otherwise."""
        if self.length <= 0:
            raise ScenarioError(source, "scenario.target", "a point different from scenario.start",
                                list(self.target))
        for i, t in enumerate(self.threats):
            if t.contains(self.start):
                raise ScenarioError(source, f"threats[{i}]",
                                    f"a threat that does not contain scenario.start {list(self.start)}",
                                    f"id {t.id} at {list(t.position)} radius {t.radius}")
        for i, z in enumerate(self.zones):
            for what, point in (("start", self.start), ("target", self.target)):
                if z.contains(point):
                    raise ScenarioError(source, f"zones[{i}]", f"a zone that leaves scenario.{what} "
                                        f"{list(point)} free", f"{z.label}, margin {z.margin:g}")
        if sum(z.inclusion for z in self.zones) > 1:
            raise ScenarioError(source, "zones", "at most one operating area (inclusion zone)",
                                sum(z.inclusion for z in self.zones))
        return self


# --- TOML loading -----------------------------------------------------------------------------------


REQUIRED = object()  # sentinel: the field has no default


class TableReader:
    """Typed access to one TOML table, raising ScenarioError with the dotted field name."""

    def __init__(self, source: str, prefix: str, table: Any) -> None:
        if not isinstance(table, Mapping):
            raise ScenarioError(source, prefix, "a table", type(table).__name__)
        self.source, self.prefix, self.table = source, prefix, table

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def check_keys(self, known: Sequence[str], what: str = "key") -> None:
        """Refuse a key not in ``known`` (a misspelt setting must not be silently ignored)."""
        try:
            refuse_unknown(self.source, self.prefix, [str(k) for k in self.table], known, what)
        except ConfigError as exc:
            raise ScenarioError(exc.source, exc.field_name, exc.expected) from None

    def value(self, key: str, default: Any) -> Any:
        if key in self.table:
            return self.table[key]
        if default is REQUIRED:
            raise ScenarioError(self.source, self.name(key), "a value (the field is missing)")
        return default

    def number(self, key: str, default: Any = None, *, positive: bool = False,
               minimum: float | None = None, maximum: float | None = None) -> float:
        value = self.value(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(self.source, self.name(key), "a number", value)
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError(self.source, self.name(key), "a finite number", value)
        if positive and value <= 0:
            raise ScenarioError(self.source, self.name(key), "a number > 0", value)
        if minimum is not None and value < minimum:
            raise ScenarioError(self.source, self.name(key), f"a number >= {minimum}", value)
        if maximum is not None and value > maximum:
            raise ScenarioError(self.source, self.name(key), f"a number <= {maximum}", value)
        return value

    def integer(self, key: str, default: Any = None, *, minimum: int | None = None) -> int:
        value = self.value(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(self.source, self.name(key), "an integer", value)
        if minimum is not None and value < minimum:
            raise ScenarioError(self.source, self.name(key), f"an integer >= {minimum}", value)
        return value

    def optional_integer(self, key: str, *, minimum: int) -> int | None:
        return None if key not in self.table else self.integer(key, minimum=minimum)

    def string(self, key: str, default: Any = None, choices: Sequence[str] | None = None) -> str:
        value = self.value(key, default)
        if not isinstance(value, str):
            raise ScenarioError(self.source, self.name(key), "a string", value)
        if choices is not None and value not in choices:
            raise ScenarioError(self.source, self.name(key), f"one of {', '.join(choices)}", value)
        return value

    def point(self, key: str, default: Any = None) -> Point:
        value = self.value(key, default)
        if (not isinstance(value, list) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise ScenarioError(self.source, self.name(key), "a pair of numbers [x, y]", value)
        if not all(math.isfinite(v) for v in value):
            raise ScenarioError(self.source, self.name(key), "finite numbers", value)
        return (float(value[0]), float(value[1]))

    def table_or_none(self, key: str) -> TableReader | None:
        if key not in self.table:
            return None
        return TableReader(self.source, self.name(key), self.table[key])



_SCENARIO_KEYS = ("name", "start", "target", "units_m", "altitude_m", "origin")
_THREAT_KEYS = ("id", "position", "radius", "degree", "velocity")
_PLANNER_KEYS = ("n", "method", "evaluations", "seed", "k")
_ZONE_KEYS = ("id", "name", "kind", "vertices", "centre", "radius", "margin")
_TABLES = ("scenario", "planner", "threats", "zones")
ZONE_KINDS = ("exclusion", "inclusion")


def _bounded_int(reader: TableReader, key: str, default: Any, lo: int, hi: int) -> int:
    value = reader.integer(key, default, minimum=lo)
    if value > hi:
        raise ScenarioError(reader.source, reader.name(key), f"an integer {lo}..{hi}", value)
    return value


def _threat(source: str, index: int, table: Any, extent: float) -> Threat:
    f = TableReader(source, f"threats[{index}]", table)
    f.check_keys(_THREAT_KEYS)
    threat = Threat(
        id=_bounded_int(f, "id", index + 1, 0, LIMITS.max_threat_id),
        position=f.point("position", REQUIRED),
        radius=f.number("radius", REQUIRED, positive=True),
        degree=f.number("degree", 1.0, positive=True, maximum=LIMITS.max_degree),
        velocity=f.point("velocity", [0.0, 0.0]),
    )
    for key, values in (("position", threat.position), ("radius", (threat.radius,)), ("velocity", threat.velocity)):
        _within(f, key, values, extent)
    return threat


def _zone(source: str, index: int, table: Any, extent: float) -> Zone:
    """One ``[[zones]]`` table: ``vertices = [[x, y], ...]`` (a polygon) or ``centre`` and ``radius``
    (a circle), ``kind`` "exclusion" (default) or "inclusion", ``margin`` (default 0)."""
    f = TableReader(source, f"zones[{index}]", table)
    f.check_keys(_ZONE_KEYS)
    kind = f.string("kind", "exclusion", choices=ZONE_KINDS)
    margin = f.number("margin", 0.0, minimum=0.0)
    common = dict(id=_bounded_int(f, "id", index + 1, 0, LIMITS.max_threat_id), inclusion=kind == "inclusion",
                  margin=margin, name=f.string("name", ""))
    if "vertices" in f.table and ("centre" in f.table or "radius" in f.table):
        raise ScenarioError(source, f.name("vertices"), "either vertices (a polygon) or centre and radius (a circle)")
    if "vertices" in f.table:
        raw = f.table["vertices"]
        if not isinstance(raw, list):
            raise ScenarioError(source, f.name("vertices"), "an array of [x, y] pairs", raw)
        points = tuple(TableReader(source, f.name("vertices"), {str(i): v for i, v in enumerate(raw)}).point(str(i))
                       for i in range(len(raw)))
        zone = Zone(vertices=points, **common)  # type: ignore[arg-type]
    else:
        zone = Zone(centre=f.point("centre", REQUIRED), radius=f.number("radius", REQUIRED, positive=True),
                    **common)  # type: ignore[arg-type]
    problem = zone_problem(zone, extent, MAX_VERTICES)
    if problem is not None:
        raise ScenarioError(source, f"zones[{index}]", "a simple polygon of 3 or more finite vertices within "
                            "the planning area, or a circle", problem)
    return zone


def _within(reader: TableReader, key: str, values: Sequence[float], extent: float) -> None:
    """Refuse a coordinate beyond the planning extent (``extent`` map units from the origin)."""
    if any(abs(v) > extent for v in values):
        raise ScenarioError(reader.source, reader.name(key),
                            f"magnitudes of at most {extent:g} map units (the planning limit: "
                            f"{LIMITS.max_extent_m / 1000:g} km, {LIMITS.max_map_units:g} units)",
                            list(values) if len(values) > 1 else values[0])


def parse_planner(pl: TableReader) -> PlannerSettings:
    """The ``[planner]`` table."""
    from lavlink.plan.methods import METHODS

    pl.check_keys(_PLANNER_KEYS)
    evaluations = pl.optional_integer("evaluations", minimum=1)
    if evaluations is not None and evaluations > LIMITS.max_evaluations:
        raise ScenarioError(pl.source, pl.name("evaluations"), f"an integer 1..{LIMITS.max_evaluations}", evaluations)
    return PlannerSettings(
        n=_bounded_int(pl, "n", DEFAULT_N, 1, LIMITS.max_n),
        method=pl.string("method", DEFAULT_METHOD, choices=METHODS),
        evaluations=evaluations,
        seed=_bounded_int(pl, "seed", 0, 0, LIMITS.max_seed),
        k=pl.number("k", DEFAULT_K, minimum=0.0, maximum=1.0),
    )


def check_overrides(n: int | None = None, evaluations: int | None = None, seed: int | None = None,
                    source: str = "command line") -> None:
    """Refuse planner settings from the command line (``--n``, ``--evals``, ``--seed``) outside the
    limits a scenario file has (None: not given)."""
    for flag, value, lo, hi in (("--n", n, 1, LIMITS.max_n), ("--evals", evaluations, 1, LIMITS.max_evaluations),
                                ("--seed", seed, 0, LIMITS.max_seed)):
        if value is not None and not lo <= value <= hi:
            raise ScenarioError(source, flag, f"an integer {lo}..{hi}", value)


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Build a :class:`Scenario` from parsed TOML, validating every field."""
    top = TableReader(source, "", data)
    top.check_keys(_TABLES, "table")
    sc = TableReader(source, "scenario", top.value("scenario", REQUIRED))
    sc.check_keys(_SCENARIO_KEYS)
    origin = None
    if (o := sc.table_or_none("origin")) is not None:
        o.check_keys(("lat", "lon", "alt"))
        origin = Origin(lat_deg=o.number("lat", REQUIRED, minimum=-90, maximum=90),
                        lon_deg=o.number("lon", REQUIRED, minimum=-180, maximum=180),
                        alt_m=o.number("alt", 0.0, minimum=-LIMITS.max_altitude_m, maximum=LIMITS.max_altitude_m))
    units_m = sc.number("units_m", 1.0, positive=True)
    extent = min(LIMITS.max_extent_m / units_m, LIMITS.max_map_units)
    threats_raw = data.get("threats", [])
    if not isinstance(threats_raw, list):
        raise ScenarioError(source, "threats", "an array of tables [[threats]]", type(threats_raw).__name__)
    threats = tuple(_threat(source, i, t, extent) for i, t in enumerate(threats_raw))
    ids = [t.id for t in threats]
    if len(set(ids)) != len(ids):
        raise ScenarioError(source, "threats[].id", "unique ids", ids)
    zones_raw = data.get("zones", [])
    if not isinstance(zones_raw, list):
        raise ScenarioError(source, "zones", "an array of tables [[zones]]", type(zones_raw).__name__)
    zones = tuple(_zone(source, i, z, extent) for i, z in enumerate(zones_raw))

    planner = parse_planner(TableReader(source, "planner", data.get("planner", {})))
    start, target = sc.point("start", REQUIRED), sc.point("target", REQUIRED)
    _within(sc, "start", start, extent)
    _within(sc, "target", target, extent)
    scenario = Scenario(
        name=sc.string("name", REQUIRED),
        start=start,
        target=target,
        threats=threats,
        units_m=units_m,
        origin=origin,
        altitude_m=sc.number("altitude_m", 100.0, positive=True, maximum=LIMITS.max_altitude_m),
        planner=planner,
        zones=zones,
    )
    return scenario.check(source)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    return parse_scenario(read_toml(path), str(path))
