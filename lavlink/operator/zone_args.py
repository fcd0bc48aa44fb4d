"""The ``lavlink zone`` command line: its arguments, checked as they are parsed.

Apart from :mod:`lavlink.operator.zone_cli` (which runs the commands, imported by the CLI only when
one runs) so that building the CLI's parser imports no MAVLink code: ``lavlink --help`` and ``lavlink threat --help`` start in a tenth
of a second, not after the 1.8 MB generated dialect.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

MAX_ZONE_ID = 2**32 - 1        # LAV_ZONE.zone_id is a uint32


def _zone_id(text: str) -> int:
    if not text.isdigit() or int(text) > MAX_ZONE_ID:
        raise argparse.ArgumentTypeError(f"expected an integer zone id 0..{MAX_ZONE_ID}, got {text!r}")
    return int(text)


def _vertex(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"expected a latitude in [-90, 90] and a longitude in [-180, 180], "
                                         f"got {text!r}")
    return lat, lon


def _circle(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, radius = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,RADIUS_M, got {text!r}") from None
    _vertex(f"{lat},{lon}")
    if not (math.isfinite(radius) and radius > 0):
        raise argparse.ArgumentTypeError(f"expected a radius in metres > 0, got {text!r}")
    return lat, lon, radius


def add_zone_parser(sub: Any, common: argparse.ArgumentParser, one_line: Callable[[Any], Any],
                    run: Callable[[argparse.Namespace], int]) -> None:
    """Register ``zone`` (``one_line``: the CLI's one-line error parser wrapper; ``run``: what runs
    a parsed command, :func:`cli_runner` bound to the CLI's client and guard)."""
    z = one_line(sub.add_parser("zone", help="add, remove, clear, list or load the bridge's polygon zones"))
    zsub = z.add_subparsers(dest="zone_command", required=True)
    add = one_line(zsub.add_parser("add", parents=[common], help="a no-fly polygon or circle, or the operating area"))
    add.add_argument("id", type=_zone_id)
    add.add_argument("vertices", type=_vertex, nargs="*", metavar="LAT,LON", help="the polygon's vertices (3 or more)")
    add.add_argument("--circle", type=_circle, default=None, metavar="LAT,LON,RADIUS_M", help="a circle instead")
    add.add_argument("--inclusion", action="store_true", help="the operating area (every leg stays inside)")
    rm = one_line(zsub.add_parser("remove", parents=[common], help="remove a zone"))
    rm.add_argument("id", type=_zone_id)
    one_line(zsub.add_parser("clear", parents=[common], help="remove every zone this system id sent"))
    ls = one_line(zsub.add_parser("list", parents=[common], help="the bridge's zones (the vehicle's fence's too)"))
    ls.add_argument("--json", action="store_true", help="one JSON array")
    load = one_line(zsub.add_parser("load", parents=[common], help="add the zones of a GeoJSON or TOML file"))
    load.add_argument("file", metavar="FILE")
    z.set_defaults(func=run)
