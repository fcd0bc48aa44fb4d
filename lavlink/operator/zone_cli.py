"""``lavlink zone add|remove|clear|list|load`` and the MAVProxy module's ``lav zone ...``: thin.

Zones are the operator's polygon no-fly zones and operating area (``--inclusion``), sent to the
bridge as LAV_ZONE (:mod:`lavlink.operator.zone_protocol`); the bridge plans round them, keeps them
in its state directory and shows them back with ``zone list``, its vehicle's geofence zones too::

    lavlink zone add ID LAT,LON LAT,LON LAT,LON ... [--inclusion]
    lavlink zone add ID --circle LAT,LON,RADIUS_M [--inclusion]
    lavlink zone remove ID | clear | list [--json] | load FILE (GeoJSON polygons, TOML [[zones]])

Exit status as ``lavlink threat``'s: 0 done (accepted, and the plan the change led to is on the
vehicle, or none was needed), 1 rejected or timed out, 2 bad arguments. ``lavlink threat load``
runs a GeoJSON file's polygons through :func:`run_zone_commands` too. This module is registered
from :func:`lavlink.operator.cli.add_operator_parsers`, which hands it the link options and its
client and guard functions (so that nothing here imports that module back).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from lavlink.operator.zone_protocol import (
    ADD,
    CLEAR,
    REMOVE,
    ZoneCommand,
    ZoneExchange,
    ZoneInfo,
    ZoneListExchange,
    zone_table,
)

EXIT_OK, EXIT_FAILED = 0, 1
ZONE_LAYER, ZONE_COLOUR, AREA_COLOUR = "LavlinkZones", (255, 160, 0), (0, 200, 0)
MAP_REFRESH_S = 5.0


def commands_of(args: argparse.Namespace) -> list[ZoneCommand] | str:
    """The commands a parsed ``zone`` line asks for, or the usage problem (add, remove, clear, load)."""
    c = args.zone_command
    if c == "add":
        if args.circle is not None and args.vertices:
            return "zone add: give either vertices or --circle"
        if args.circle is not None:
            lat, lon, radius = args.circle
            return [ZoneCommand(ADD, args.id, args.inclusion, (), (lat, lon), radius)]
        from lavlink.operator.zone_files import polygon_problem

        vertices = tuple(args.vertices)
        problem = polygon_problem(vertices) if len(vertices) >= 3 else f"{len(vertices)} vertices (at least 3)"
        if problem is not None:
            return f"zone add {args.id}: not a zone: {problem}"
        return [ZoneCommand(ADD, args.id, args.inclusion, vertices)]
    if c == "remove":
        return [ZoneCommand(REMOVE, args.id)]
    if c == "clear":
        return [ZoneCommand(CLEAR)]
    from lavlink.operator.zone_files import load_zones

    return load_zones(args.file)          # ConfigError: exit 2 before anything is sent


def cli_runner(client: Callable[[argparse.Namespace], Any], guard: Callable[[Any, argparse.Namespace], int],
               usage_error: type[Exception]) -> Callable[[argparse.Namespace], int]:
    """What ``lavlink zone`` runs, with the CLI's client, guard and usage error."""
    def run(args: argparse.Namespace) -> int:
        def body(a: argparse.Namespace) -> int:
            if a.zone_command == "list":
                with client(a) as c:
                    zones = list_zones(c, a.timeout)
                print(json.dumps([z.to_json() for z in zones]) if a.json else zone_table(zones))
                return EXIT_OK
            commands = commands_of(a)
            if isinstance(commands, str):
                raise usage_error(commands)
            with client(a) as c:
                return run_zone_commands(c, commands, a.timeout)
        return guard(body, args)
    return run


def list_zones(client: Any, timeout_s: float) -> list[ZoneInfo]:
    from lavlink.operator.client import BridgeTimeout

    ex = ZoneListExchange(client.mav, resend_s=client.resend_s)
    if not client.run([ex], timeout_s):
        raise BridgeTimeout(client.no_answer(timeout_s))
    return ex.zones


def run_zone_commands(client: Any, commands: Sequence[ZoneCommand], timeout_s: float,
                      say: Callable[[str], None] = print) -> int:
    """Send ``commands`` one after the other over ``client`` (an OperatorClient) and say what
    became of each; the exit status (0: every one done and its plan on the vehicle)."""
    deadline = time.monotonic() + timeout_s
    ok = True
    for command in commands:
        ex = ZoneExchange(command, client.mav, resend_s=client.resend_s)
        client.run([ex], max(0.0, deadline - time.monotonic()))
        say(result_line(ex, client.no_answer(timeout_s)))
        ok = ok and ex.ok
    return EXIT_OK if commands and ok else EXIT_FAILED


def result_line(ex: ZoneExchange, no_answer: str) -> str:
    what = ex.command.describe()
    if ex.ack is None:
        return f"{what}: {no_answer}"
    if not ex.ack.accepted:
        return f"{what}: REJECTED: {ex.ack.text} ({ex.ack.reason})"
    if ex.report is None:
        return f"{what}: accepted: {ex.ack.text}\n  no report of the cycle in time (the change is in force)"
    return f"{what}: accepted: {ex.ack.text}\n  {ex.report.line()}"


def run_loaded(args: argparse.Namespace, loaded: Sequence[Any], run_threats: Callable[[argparse.Namespace, list[Any]], int],
               client: Callable[[argparse.Namespace], Any]) -> int:
    """``lavlink threat load``: a file's threats (``run_threats``, the threat CLI's) and its zones."""
    zones = [c for c in loaded if isinstance(c, ZoneCommand)]
    threats = [c for c in loaded if not isinstance(c, ZoneCommand)]
    status = run_threats(args, threats) if threats else EXIT_OK
    if zones:
        with client(args) as c:
            status = max(status, run_zone_commands(c, zones, args.timeout))
    return status


# --- the MAVProxy module ---------------------------------------------------------------------------

def start_loaded_zones(module: Any, loaded: Sequence[Any]) -> list[Any]:
    """``lav threat load``: start the exchanges of a file's zones, return its threat commands."""
    for c in loaded:
        if isinstance(c, ZoneCommand):
            module._add(ZoneExchange(c, module.link.mav), lambda ex: module._say("lav: " + result_line(ex, "no answer")))
    return [c for c in loaded if not isinstance(c, ZoneCommand)]


def start_in_mavproxy(module: Any, ns: argparse.Namespace) -> None:
    """``lav zone ...`` in the MAVProxy module: its exchanges driven by the module's idle task."""
    mav = module.link.mav
    if ns.zone_command == "list":
        module._add(ZoneListExchange(mav), lambda ex: module._say(zone_table(ex.zones)))
        return
    try:
        commands = commands_of(ns)
    except Exception as exc:           # a bad file: one line, MAVProxy keeps running
        module._say(f"lav: {exc}")
        return
    if isinstance(commands, str):
        module._say(f"lav: {commands}")
        return
    for c in commands:
        module._add(ZoneExchange(c, mav), lambda ex: module._say("lav: " + result_line(ex, "no answer")))


class ZoneMapLayer:
    """The zones on MAVProxy's maps (``SlipPolygon``: no-fly zones orange, the operating area green),
    asked for every :data:`MAP_REFRESH_S` while a map is loaded; redrawn only when they change."""

    def __init__(self) -> None:
        self._drawn: dict[str, tuple[Any, ...]] = {}
        self._due = 0.0

    def refresh(self, module: Any, now: float) -> None:
        maps = module.drawer.maps()
        if not maps or now < self._due or any(isinstance(ex, ZoneListExchange) for ex, _, _ in module._exchanges):
            return
        self._due = now + MAP_REFRESH_S
        module._exchanges.append((ZoneListExchange(module.link.mav), now + MAP_REFRESH_S,
                                  lambda ex: self.draw(maps, ex.zones)))

    def draw(self, maps: Sequence[Any], zones: Sequence[ZoneInfo]) -> None:
        from MAVProxy.modules.mavproxy_map.mp_slipmap_util import SlipPolygon

        want = {f"lav-zone:{z.key}": z for z in zones}
        for m in maps:
            for key in self._drawn.keys() - want.keys():
                m.remove_object(key)
            for key, z in want.items():
                points = outline(z)
                if self._drawn.get(key) != tuple(points):
                    m.add_object(SlipPolygon(key, points, ZONE_LAYER, AREA_COLOUR if z.inclusion else ZONE_COLOUR, 2))
        self._drawn = {key: tuple(outline(z)) for key, z in want.items()}


def outline(zone: ZoneInfo, steps: int = 48) -> list[tuple[float, float]]:
    """A zone's closed outline of (lat, lon) points (a circle as a polygon of ``steps`` sides)."""
    if zone.centre is not None:
        lat, lon = zone.centre
        dlat = zone.radius_m / 111_320.0
        dlon = dlat / max(math.cos(math.radians(lat)), 1e-6)
        return [(lat + dlat * math.sin(2 * math.pi * k / steps), lon + dlon * math.cos(2 * math.pi * k / steps))
                for k in range(steps + 1)]
    return list(zone.vertices) + list(zone.vertices[:1])
