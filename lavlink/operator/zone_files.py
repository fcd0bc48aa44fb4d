"""Zone files for ``lavlink zone load`` and ``lavlink threat load``: GeoJSON polygons, or TOML.

- **GeoJSON** (``.geojson``, ``.json``): ``Polygon`` and ``MultiPolygon`` features. Coordinates are
  GeoJSON's ``[lon, lat]``; a ring's closing vertex (equal to its first) is dropped. ``properties``
  may say ``"kind": "inclusion"`` (or ``"inclusion": true``) for the operating area (default: a
  no-fly zone) and give an integer ``id`` (a MultiPolygon's polygons get id, id + 1, ...; default:
  1, 2, ... in file order). A polygon with holes is refused: draw each hole as a zone of its own.
  ``Point`` features are threats (:mod:`lavlink.operator.files`).
- **TOML**: ``[[zones]]`` tables with ``id``, ``vertices = [[lat, lon], ...]`` or ``centre =
  [lat, lon]`` and ``radius_m``, and optionally ``kind = "inclusion"``.

Every zone is checked before anything is sent (finite coordinates in range, a simple polygon of 3
or more vertices, at most :data:`MAX_VERTICES`): a bad one is refused with one message naming the
file, the feature and what is wrong, as :class:`lavlink.foundations.settings.ConfigError`. The
bridge checks them again against its own limits (``[zones]``) and its planning area.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lavlink.foundations.settings import ConfigError, read_toml
from lavlink.operator.zone_args import MAX_ZONE_ID
from lavlink.operator.zone_protocol import ADD, ZoneCommand
from lavlink.plan.zones import Zone, zone_problem

MAX_VERTICES = 1000              # the bridge's own limit (zones.max_vertices, default 100) is checked there
ZONE_KINDS = ("exclusion", "inclusion")


def _inclusion(source: str, where: str, props: Mapping[str, Any]) -> bool:
    kind = props.get("kind", "inclusion" if props.get("inclusion") is True else "exclusion")
    if kind not in ZONE_KINDS:
        raise ConfigError(source, f"{where}.properties.kind", f"one of {', '.join(ZONE_KINDS)}", kind)
    return kind == "inclusion"


def _lat_lon(source: str, where: str, value: Any, lon_first: bool) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) < 2 or \
            not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value[:2]):
        raise ConfigError(source, where, "[lon, lat]" if lon_first else "[lat, lon]", value)
    lat, lon = (float(value[1]), float(value[0])) if lon_first else (float(value[0]), float(value[1]))
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise ConfigError(source, where, "finite numbers", value)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ConfigError(source, where, "a latitude in [-90, 90] and a longitude in [-180, 180]", value)
    return lat, lon


def polygon_problem(vertices: tuple[tuple[float, float], ...]) -> str | None:
    """What is wrong with a (lat, lon) polygon as a zone (checked in a local flat projection)."""
    if len(vertices) > MAX_VERTICES:
        return f"{len(vertices)} vertices (at most {MAX_VERTICES})"
    lat0 = vertices[0][0] if vertices else 0.0
    scale = math.cos(math.radians(lat0))
    return zone_problem(Zone(0, tuple((lon * scale, lat) for lat, lon in vertices)), max_vertices=MAX_VERTICES)


def _zone(source: str, where: str, zone_id: int, vertices: tuple[tuple[float, float], ...], inclusion: bool
          ) -> ZoneCommand:
    if not 0 <= zone_id <= MAX_ZONE_ID:
        raise ConfigError(source, f"{where}.id", f"an integer id in 0..{MAX_ZONE_ID}", zone_id)
    problem = polygon_problem(vertices)
    if problem is not None:
        raise ConfigError(source, where, "a simple polygon of 3 or more vertices", problem)
    return ZoneCommand(ADD, zone_id, inclusion, vertices)


def _ring(source: str, where: str, ring: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(ring, list):
        raise ConfigError(source, where, "a ring: an array of [lon, lat] positions", type(ring).__name__)
    points = [_lat_lon(source, f"{where}[{i}]", p, lon_first=True) for i, p in enumerate(ring)]
    if len(points) > 1 and points[0] == points[-1]:
        points = points[:-1]                   # GeoJSON closes its rings
    return tuple(points)


def geojson_zones(source: str, where: str, feature: Mapping[str, Any], next_id: int) -> list[ZoneCommand]:
    """The zones of one Polygon or MultiPolygon feature (``next_id``: the default id)."""
    geom = feature.get("geometry")
    assert isinstance(geom, Mapping)
    props = feature.get("properties") or {}
    inclusion = _inclusion(source, where, props)
    first_id = props.get("id", next_id)
    if isinstance(first_id, str) and first_id.strip().isdigit():
        first_id = int(first_id)
    if isinstance(first_id, bool) or not isinstance(first_id, int):
        raise ConfigError(source, f"{where}.properties.id", "an integer zone id", first_id)
    coords = geom.get("coordinates")
    polygons = [coords] if geom.get("type") == "Polygon" else coords
    if not isinstance(polygons, list) or not polygons:
        raise ConfigError(source, f"{where}.geometry.coordinates", "polygons of [lon, lat] rings", coords)
    out = []
    for k, rings in enumerate(polygons):
        at = f"{where}.geometry.coordinates" + (f"[{k}]" if geom.get("type") == "MultiPolygon" else "")
        if not isinstance(rings, list) or not rings:
            raise ConfigError(source, at, "a polygon: an outer ring of [lon, lat] positions", rings)
        if len(rings) > 1:
            raise ConfigError(source, at, "a polygon without holes (draw each hole as a zone of its own)",
                              f"{len(rings) - 1} holes")
        out.append(_zone(source, at, first_id + k, _ring(source, f"{at}[0]", rings[0]), inclusion))
    return out


def _from_toml(path: Path) -> list[ZoneCommand]:
    data = read_toml(path)
    rows = data.get("zones")
    source = str(path)
    if not isinstance(rows, list) or not rows:
        raise ConfigError(source, "zones", "one or more [[zones]] tables")
    known = {"id", "vertices", "centre", "radius_m", "kind"}
    out = []
    for i, row in enumerate(rows):
        where = f"zones[{i}]"
        unknown = set(row) - known
        if unknown:
            raise ConfigError(source, f"{where}.{sorted(unknown)[0]}", f"one of {', '.join(sorted(known))}")
        zid = row.get("id", i + 1)
        if isinstance(zid, bool) or not isinstance(zid, int):
            raise ConfigError(source, f"{where}.id", "an integer zone id", zid)
        inclusion = _inclusion(source, where, row)
        if "vertices" in row:
            raw = row["vertices"]
            if not isinstance(raw, list):
                raise ConfigError(source, f"{where}.vertices", "an array of [lat, lon] pairs", raw)
            vertices = tuple(_lat_lon(source, f"{where}.vertices[{j}]", v, lon_first=False) for j, v in enumerate(raw))
            out.append(_zone(source, where, zid, vertices, inclusion))
        else:
            centre = _lat_lon(source, f"{where}.centre", row.get("centre"), lon_first=False)
            radius = row.get("radius_m")
            if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not math.isfinite(radius) \
                    or radius <= 0:
                raise ConfigError(source, f"{where}.radius_m", "a radius in metres > 0", radius)
            out.append(ZoneCommand(ADD, zid, inclusion, (), centre, float(radius)))
    return out


def geojson_features(source: str, text: str) -> list[Any]:
    """The features of a GeoJSON FeatureCollection (one ConfigError for anything else)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(source, f"line {exc.lineno}", "valid JSON", exc.msg) from None
    features = data.get("features") if isinstance(data, dict) and data.get("type") == "FeatureCollection" else None
    if not isinstance(features, list) or not features:
        raise ConfigError(source, "features", "a GeoJSON FeatureCollection with Point, Polygon or MultiPolygon features")
    return features


def is_area(feature: Any) -> bool:
    """A Polygon or MultiPolygon feature: a zone (a Point is a threat)."""
    geom = feature.get("geometry") if isinstance(feature, dict) else None
    return isinstance(geom, dict) and geom.get("type") in ("Polygon", "MultiPolygon")


def load_zones(path: Path | str) -> list[ZoneCommand]:
    """The zones in ``path`` (.geojson/.json: its Polygon and MultiPolygon features; .toml)."""
    path = Path(path)
    source = str(path)
    if path.suffix.lower() == ".toml":
        zones = _from_toml(path)
    elif path.suffix.lower() in (".geojson", ".json"):
        try:
            text = path.read_text()
        except OSError as exc:
            raise ConfigError(source, "file", "a readable file", exc.strerror or str(exc)) from None
        zones = []
        for i, feat in enumerate(geojson_features(source, text)):
            if is_area(feat):
                zones += geojson_zones(source, f"features[{i}]", feat, len(zones) + 1)
        if not zones:
            raise ConfigError(source, "features", "one or more Polygon or MultiPolygon features")
    else:
        raise ConfigError(source, "file", "a .geojson or .toml file", path.suffix or "no suffix")
    check_unique(source, zones)
    return zones


def check_unique(source: str, zones: list[ZoneCommand]) -> None:
    """Zone ids unique in a file, and at most one operating area."""
    ids = [z.zone_id for z in zones]
    dup = next((i for i in ids if ids.count(i) > 1), None)
    if dup is not None:
        raise ConfigError(source, "id", "zone ids that are unique in the file", dup)
    if sum(z.inclusion for z in zones) > 1:
        raise ConfigError(source, "kind", "at most one operating area (kind = inclusion)",
                          sum(z.inclusion for z in zones))
