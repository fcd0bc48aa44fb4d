"""Threat files for ``lavlink threat load``: TOML, CSV or GeoJSON, all read into :class:`ThreatCommand`s.

- **TOML**: ``[[threats]]`` tables with ``id``, ``lat``, ``lon``, ``radius_m`` and optionally
  ``degree`` (default 1), ``vel = [north, east]`` (m/s, default still) and ``ttl_s`` (default never).
- **CSV**: a header row naming the columns ``id,lat,lon,radius_m`` and optionally ``degree``,
  ``vel_north``, ``vel_east``, ``ttl_s``; one threat per row (blank lines and ``#`` lines skipped).
- **GeoJSON** (``.geojson``, or ``.json`` holding a FeatureCollection): Point features whose
  properties hold ``radius_m`` (the circle's radius, as many tools write circles) and optionally
  ``id``, ``degree``, ``vel_north``, ``vel_east``, ``ttl_s``. Coordinates are GeoJSON's
  ``[lon, lat]``. ``Polygon`` and ``MultiPolygon`` features are zones (no-fly, or
  ``"kind": "inclusion"`` for the operating area: :mod:`lavlink.operator.zone_files`); other
  geometries are refused.

**Ids.** The bridge keys a threat by its sender and id, and a threat whose id is already in force
*replaces* that one. A GeoJSON feature without an ``id`` is therefore read with :data:`NEW_ID`, and
:func:`number_threats` gives it an id that the sender does not use at the bridge (after the highest
one in force), never 1..N by position: those would overwrite the operator's own threats.

Every value is checked (finite, in range, integer ids) and a bad one is refused with one message
naming the file, the entry and the field, as :class:`lavlink.foundations.settings.ConfigError`.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from lavlink.operator.protocol import ADD, ThreatCommand
from lavlink.operator.zone_files import check_unique, geojson_features, geojson_zones, is_area
from lavlink.operator.zone_protocol import ZoneCommand
from lavlink.foundations.settings import ConfigError, read_toml

MAX_THREAT_ID = 2**32 - 1
NEW_ID = -1          # a threat the file gives no id: number_threats() chooses one
_NO_ID = object()    # a feature's missing id (an explicit -1 in a file stays an error)


def _number(source: str, where: str, value: Any, *, positive: bool = False, lo: float | None = None,
            hi: float | None = None) -> float:
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ConfigError(source, where, "a number", value) from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(source, where, "a finite number", value)
    if positive and value <= 0:
        raise ConfigError(source, where, "a number > 0", value)
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(source, where, f"a number in [{lo:g}, {hi:g}]", value)
    return float(value)


def _threat_id(source: str, where: str, value: Any) -> int:
    if value is _NO_ID:
        return NEW_ID
    if isinstance(value, str) and value.strip().isdigit():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_THREAT_ID:
        raise ConfigError(source, where, f"an integer id in 0..{MAX_THREAT_ID}", value)
    return value


def threat_from_fields(source: str, where: str, f: Mapping[str, Any]) -> ThreatCommand:
    """One threat from a mapping of field values (strings are parsed as numbers)."""
    for key in ("id", "lat", "lon", "radius_m"):
        if key not in f or f[key] in ("", None):
            raise ConfigError(source, f"{where}.{key}", "a value (required)")
    vel = f.get("vel")
    if vel is not None:
        if not isinstance(vel, (list, tuple)) or len(vel) != 2:
            raise ConfigError(source, f"{where}.vel", "[north, east] in m/s", vel)
        vn, ve = vel
    else:
        vn, ve = f.get("vel_north", 0.0) or 0.0, f.get("vel_east", 0.0) or 0.0
    return ThreatCommand(
        action=ADD, threat_id=_threat_id(source, f"{where}.id", f["id"]),
        lat_deg=_number(source, f"{where}.lat", f["lat"], lo=-90.0, hi=90.0),
        lon_deg=_number(source, f"{where}.lon", f["lon"], lo=-180.0, hi=180.0),
        radius_m=_number(source, f"{where}.radius_m", f["radius_m"], positive=True),
        degree=_number(source, f"{where}.degree", f.get("degree", 1.0) or 1.0, positive=True),
        vel_north_mps=_number(source, f"{where}.vel_north", vn), vel_east_mps=_number(source, f"{where}.vel_east", ve),
        ttl_s=_number(source, f"{where}.ttl_s", f.get("ttl_s", 0.0) or 0.0, lo=0.0, hi=7 * 24 * 3600.0))


def _from_toml(path: Path) -> list[ThreatCommand]:
    data = read_toml(path)
    rows = data.get("threats")
    if not isinstance(rows, list) or not rows:
        raise ConfigError(str(path), "threats", "one or more [[threats]] tables")
    extra = set(data) - {"threats"}
    if extra:
        raise ConfigError(str(path), sorted(extra)[0], "only [[threats]] tables")
    known = {"id", "lat", "lon", "radius_m", "degree", "vel", "ttl_s"}
    out = []
    for i, row in enumerate(rows):
        unknown = set(row) - known
        if unknown:
            raise ConfigError(str(path), f"threats[{i}].{sorted(unknown)[0]}", f"one of {', '.join(sorted(known))}")
        out.append(threat_from_fields(str(path), f"threats[{i}]", row))
    return out


def _from_csv(path: Path, text: str) -> list[ThreatCommand]:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    known = {"id", "lat", "lon", "radius_m", "degree", "vel_north", "vel_east", "ttl_s"}
    header = [h.strip() for h in (reader.fieldnames or [])]
    if not {"id", "lat", "lon", "radius_m"} <= set(header):
        raise ConfigError(str(path), "header", "columns id,lat,lon,radius_m (and optionally degree, vel_north, "
                            "vel_east, ttl_s)", ",".join(header))
    unknown = set(header) - known
    if unknown:
        raise ConfigError(str(path), "header", f"columns among {', '.join(sorted(known))}", sorted(unknown)[0])
    out = []
    for i, row in enumerate(reader):
        row = {(k or "").strip(): (v or "").strip() for k, v in row.items()}
        out.append(threat_from_fields(str(path), f"row {i + 1}", row))
    if not out:
        raise ConfigError(str(path), "rows", "one or more threats")
    return out


def _from_geojson(path: Path, text: str) -> list[ThreatCommand | ZoneCommand]:
    out: list[ThreatCommand | ZoneCommand] = []
    zones = 0
    for i, feat in enumerate(geojson_features(str(path), text)):
        where = f"features[{i}]"
        if is_area(feat):                 # a polygon is a zone (lavlink.operator.zone_files)
            found = geojson_zones(str(path), where, feat, zones + 1)
            zones += len(found)
            out += found
            continue
        geom = feat.get("geometry") if isinstance(feat, dict) else None
        if not isinstance(geom, dict) or geom.get("type") != "Point":
            raise ConfigError(str(path), f"{where}.geometry", "a Point (a threat: centre + radius_m) or a Polygon",
                                geom.get("type") if isinstance(geom, dict) else geom)
        coords = geom.get("coordinates")
        if not isinstance(coords, list) or len(coords) < 2:
            raise ConfigError(str(path), f"{where}.geometry.coordinates", "[lon, lat]", coords)
        props = feat.get("properties") or {}
        if "radius_m" not in props and "radius" in props:
            props = {**props, "radius_m": props["radius"]}
        fields = {**props, "lon": coords[0], "lat": coords[1], "id": props.get("id", _NO_ID)}
        out.append(threat_from_fields(str(path), where, fields))
    return out


def load_threats(path: Path | str) -> list[ThreatCommand | ZoneCommand]:
    """The threats in ``path`` (by its suffix: .toml, .csv, .geojson or .json); a GeoJSON file's
    polygons are zones (:class:`lavlink.operator.zone_protocol.ZoneCommand`)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".toml":
        threats = _from_toml(path)
    else:
        try:
            text = path.read_text()
        except OSError as exc:
            raise ConfigError(str(path), "file", "a readable file", exc.strerror or str(exc)) from None
        if suffix == ".csv":
            threats = _from_csv(path, text)
        elif suffix in (".geojson", ".json"):
            threats = _from_geojson(path, text)
        else:
            raise ConfigError(str(path), "file", "a .toml, .csv or .geojson file", suffix or "no suffix")
    ids = [t.threat_id for t in threats if isinstance(t, ThreatCommand) and t.threat_id != NEW_ID]
    dup = next((i for i in ids if ids.count(i) > 1), None)
    if dup is not None:
        raise ConfigError(str(path), "id", "ids that are unique in the file", dup)
    check_unique(str(path), [z for z in threats if isinstance(z, ZoneCommand)])
    return threats


def unnumbered(threats: list[ThreatCommand]) -> bool:
    """Whether some threat of a file still needs an id (:func:`number_threats`)."""
    return any(t.threat_id == NEW_ID for t in threats)


def number_threats(threats: list[ThreatCommand], picture: Any, sysid: int) -> tuple[list[ThreatCommand], list[int]]:
    """``threats`` with every :data:`NEW_ID` replaced by an id that sender ``sysid`` neither holds at
    the bridge (``picture``: its ThreatInfos) nor uses elsewhere in the file; and the ids given."""
    taken = {int(t.threat_id) for t in picture if t.source == "lav" and t.source_system == sysid}
    taken |= {t.threat_id for t in threats if t.threat_id != NEW_ID}
    next_id = max(taken, default=0) + 1
    out, given = [], []
    for t in threats:
        if t.threat_id == NEW_ID:
            while next_id in taken:
                next_id += 1
            if next_id > MAX_THREAT_ID:
                raise ConfigError("threat load", "id", f"a free threat id <= {MAX_THREAT_ID}", next_id)
            t = replace(t, threat_id=next_id)
            taken.add(next_id)
            given.append(next_id)
        out.append(t)
    return out, given
