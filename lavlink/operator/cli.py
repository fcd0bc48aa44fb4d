"""``lavlink threat``, ``lavlink target``, ``lavlink status``: thin.

Each parses its arguments, calls :class:`lavlink.operator.client.OperatorClient` and prints what
happened. Exit status: 0 done (accepted, and the vehicle ACCEPTED the plan the change led to, or no
replan was needed); 1 rejected, no bridge answering (said within seconds, with the reason), or the
cycle did not put a plan on the vehicle; 2 bad arguments (one line naming the problem).

Building these parsers imports no MAVLink code (``lavlink threat --help`` starts fast): the client,
the dialect and the threat files are imported when a command runs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import types
from pathlib import Path
from typing import Any, NoReturn

from lavlink.operator.defaults import CONNECT_VARIABLE, DEFAULT_CONNECT, DEFAULT_SYSID, DEFAULT_TIMEOUT_S

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

THREAT_EPILOG = """\
examples:
  lavlink threat add 1 47.3977 8.6780 2000 --key bridge.key         # id lat lon radius_m
  lavlink threat add 2 47.41 8.60 1500 --vel 0,12 --ttl 600 --key bridge.key
  lavlink threat move 1 47.40 8.69 --key bridge.key                 # keeps radius and speed
  lavlink threat list --key bridge.key
  lavlink threat load threats.geojson --key bridge.key              # TOML, CSV or GeoJSON
  lavlink threat remove 1 --key bridge.key
The bridge keys threats by sender: lav:SYSID:ID (--sysid, default 255). An ID already in force is
replaced, so new threats need new ids."""
TARGET_EPILOG = """\
examples:
  lavlink target 47.45 8.70 --alt 150 --key bridge.key      # every vehicle of the bridge
  lavlink target 47.45 8.70 --vehicle 2 --key bridge.key    # vehicle 2 only"""
STATUS_EPILOG = """\
examples:
  lavlink status --key bridge.key
  lavlink status --json --key bridge.key | jq .plan
  lavlink status --watch --key bridge.key          # refreshed every second; Ctrl-C ends it"""


class UsageError(Exception):
    """Bad arguments found after parsing (exit 2)."""


def _one_line_error(self: argparse.ArgumentParser, message: str) -> NoReturn:
    print(f"{self.prog}: error: {message}", file=sys.stderr)
    raise SystemExit(EXIT_USAGE)


def _one_line(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.error = types.MethodType(_one_line_error, parser)  # type: ignore[method-assign]
    return parser


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NORTH,EAST in m/s, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return a, b


def _finite(kind: str, lo: float | None = None, hi: float | None = None, positive: bool = False) -> Any:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
        if not math.isfinite(value) or (positive and value <= 0) or (lo is not None and value < lo) \
                or (hi is not None and value > hi):
            bounds = "> 0" if positive else f"in [{lo:g}, {hi:g}]" if lo is not None and hi is not None else \
                f">= {lo:g}" if lo is not None else "finite"
            raise argparse.ArgumentTypeError(f"expected {kind} {bounds}, got {text!r}")
        return value
    return parse


def _threat_id(text: str) -> int:
    if not text.isdigit() or int(text) > 2**32 - 1:
        raise argparse.ArgumentTypeError(f"expected an integer threat id 0..4294967295, got {text!r}")
    return int(text)


def _count(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return int(text)


def _system_id(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 255:
        raise argparse.ArgumentTypeError(f"expected a vehicle's system id in 1..255, got {text!r}")
    return int(text)


LAT = _finite("a latitude in degrees", -90.0, 90.0)
LON = _finite("a longitude in degrees", -180.0, 180.0)


def _common() -> argparse.ArgumentParser:
    c = argparse.ArgumentParser(add_help=False)
    c.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL",
                   help=f"the bridge's listen link (default ${CONNECT_VARIABLE} if set, else udpout:127.0.0.1:14560; "
                        f"now {DEFAULT_CONNECT})")
    keys = c.add_mutually_exclusive_group()
    keys.add_argument("--key", type=Path, default=None, metavar="FILE", help="the bridge's signing key file")
    keys.add_argument("--config", type=Path, default=None, metavar="BRIDGE.toml",
                      help="the bridge's config: its security.key_file")
    keys.add_argument("--unsigned", action="store_true",
                      help="send unsigned (a bridge's security.local_listen link, or sign_listen = false)")
    c.add_argument("--sysid", type=int, default=DEFAULT_SYSID, metavar="N",
                   help=f"our system id (default {DEFAULT_SYSID}); threats are the sender's: lav:SYSID:ID")
    c.add_argument("--timeout", type=_finite("seconds", positive=True), default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"wait at most S seconds for a settled answer, such as a replan's upload (default "
                        f"{DEFAULT_TIMEOUT_S:g}); a bridge that cannot be answering is reported within seconds")
    return c


def _add(sub: Any, name: str, common: argparse.ArgumentParser, help: str, epilog: str | None = None,
         description: str | None = None) -> argparse.ArgumentParser:
    return _one_line(sub.add_parser(name, parents=[common], help=help, description=description or help,
                                    epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter))


def _position(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("lat", type=LAT, metavar="LAT", help=f"latitude of {what}, degrees (-90..90)")
    p.add_argument("lon", type=LON, metavar="LON", help=f"longitude of {what}, degrees (-180..180)")


def add_operator_parsers(sub: Any, common: argparse.ArgumentParser | None = None) -> None:
    """Register ``threat``, ``target`` and ``status`` on the ``lavlink`` sub-parsers (the MAVProxy
    module passes an empty ``common``: its link options are module settings)."""
    common = _common() if common is None else common
    bare = argparse.ArgumentParser(add_help=False)
    t = _one_line(sub.add_parser("threat", help="add, move, remove, clear, list or load the bridge's threats",
                                 description="The bridge's threat picture: add, move, remove, clear, list or "
                                             "load threats (circles the planned path keeps out of).",
                                 epilog=THREAT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
                                 parents=[bare]))
    tsub = t.add_subparsers(dest="threat_command", required=True, metavar="{add,move,remove,clear,list,load}")
    add = _add(tsub, "add", common, "add a threat, or replace the one with this ID", THREAT_EPILOG)
    add.add_argument("id", type=_threat_id, metavar="ID",
                     help="the threat's id, 0..4294967295 (the bridge keys it lav:SYSID:ID)")
    _position(add, "its centre")
    add.add_argument("radius_m", type=_finite("a radius in metres", positive=True), metavar="RADIUS_M",
                     help="its radius, metres")
    add.add_argument("--degree", type=_finite("a threat degree", positive=True), default=1.0, metavar="D",
                     help="how strongly the planner avoids it (the paper's threat degree, > 0; default 1)")
    add.add_argument("--vel", type=_pair, default=(0.0, 0.0), metavar="NORTH,EAST",
                     help="velocity of its centre, m/s north and east (default 0,0: still)")
    add.add_argument("--ttl", type=_finite("seconds", 0.0, 7 * 24 * 3600.0), default=0.0, metavar="S",
                     help="the bridge drops the threat S seconds after it took it (default 0: never)")
    move = _add(tsub, "move", common, "move a threat, keeping its radius, degree, velocity and expiry")
    move.add_argument("id", type=_threat_id, metavar="ID", help="the threat's id")
    _position(move, "its new centre")
    rm = _add(tsub, "remove", common, "remove a threat")
    rm.add_argument("id", type=_threat_id, metavar="ID", help="the threat's id")
    _add(tsub, "clear", common, "remove every threat this system id (--sysid) sent")
    ls = _add(tsub, "list", common, "the bridge's threat picture (every source: lav, adsb, fence)")
    ls.add_argument("--json", action="store_true", help="one JSON array (fields: docs/operator.md)")
    load = _add(tsub, "load", common, "add the threats of a TOML, CSV or GeoJSON file",
                description="Add the threats of a TOML, CSV or GeoJSON file; the whole file is checked before "
                            "anything is sent. Threats without an id (GeoJSON) get new ids, never in use.")
    load.add_argument("file", type=Path, metavar="FILE", help="a .toml, .csv, .geojson or .json file")
    t.set_defaults(func=run_threat)

    g = _add(sub, "target", common, "set the target the vehicles fly to and loiter at", TARGET_EPILOG)
    _position(g, "the target")
    g.add_argument("--alt", type=_finite("an altitude in metres", positive=True), default=120.0, metavar="M",
                   help="altitude above home, metres (default 120)")
    g.add_argument("--loiter-radius", type=_finite("a radius in metres", 0.0, 50_000.0), default=0.0, metavar="M",
                   help="loiter radius at the target, metres (default 0: the bridge's mission.loiter_radius_m)")
    g.add_argument("--vehicle", type=_system_id, default=0, metavar="SYSID",
                   help="the system id of the one vehicle to send there (default: every vehicle)")
    g.set_defaults(func=run_target)

    s = _add(sub, "status", common, "the bridge at a glance: links, vehicle, target, plan, cycles, counters",
             STATUS_EPILOG)
    s.add_argument("--json", action="store_true", help="one JSON object (fields: docs/operator.md)")
    s.add_argument("--watch", action="store_true",
                   help="a live view, refreshed every --interval; figures the bridge stopped sending are "
                        "marked stale (Ctrl-C ends it)")
    s.add_argument("--interval", type=_finite("seconds", positive=True), default=1.0, metavar="S",
                   help="with --watch: seconds between refreshes (default 1)")
    s.add_argument("--count", type=_count, default=None, metavar="N",
                   help="with --watch: stop after N refreshes (default: until Ctrl-C)")
    s.set_defaults(func=run_status)
    from lavlink.operator.zone_args import add_zone_parser     # zones: lavlink.operator.zone_cli
    add_zone_parser(sub, common, _one_line, run_zone)


def run_zone(args: argparse.Namespace) -> int:
    from lavlink.operator.zone_cli import cli_runner     # the MAVLink side, only when a zone command runs

    return cli_runner(_client, _guard, UsageError)(args)


# --- shared --------------------------------------------------------------------------------------

def _key(args: argparse.Namespace) -> bytes | None:
    from lavlink.mavlink.signing import SigningKeyError
    from lavlink.operator.client import read_key

    if args.unsigned:
        return None
    path = args.key
    if path is None and args.config is not None:
        from lavlink.bridge.config import load_bridge_config

        path = load_bridge_config(args.config).security.key_file
        if not path:
            raise UsageError(f"{args.config}: security.key_file is empty: pass --key FILE, or --unsigned")
    if path is None:
        raise UsageError("no signing key: pass --key FILE (the bridge's key), --config BRIDGE.toml, "
                         "or --unsigned for an unsigned link")
    try:
        return read_key(path)
    except SigningKeyError as exc:
        raise UsageError(str(exc)) from None


def _client(args: argparse.Namespace) -> Any:
    from lavlink.operator.client import OperatorClient

    if not 1 <= args.sysid <= 255:
        raise UsageError(f"--sysid: expected 1..255, got {args.sysid}")
    key = _key(args)
    try:
        return OperatorClient(args.connect, key, sysid=args.sysid)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _guard(run: Any, args: argparse.Namespace) -> int:
    from lavlink.foundations.settings import ConfigError
    from lavlink.operator.client import BridgeTimeout, NoAnswer

    try:
        return int(run(args))
    except (UsageError, ConfigError) as exc:
        print(f"lavlink: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (BridgeTimeout, NoAnswer) as exc:
        print(f"lavlink: {exc}", file=sys.stderr)
        return EXIT_FAILED


class _Waiting:
    """The progress line of one wait: nothing for a quick answer; on a terminal, what is awaited."""

    def __init__(self, url: str) -> None:
        from lavlink.foundations.progress import StatusLine

        self.url = url
        self.what = f"waiting for the bridge at {url}"
        self.started: float | None = None
        self._line = StatusLine(every_s=10.0, after_s=0.3 if sys.stderr.isatty() else 3.0)

    def tick(self, now: float) -> None:
        if self.started is None:
            self.started = now
        self._line.show(f"[lavlink] {self.what}: {now - self.started:.0f} s (Ctrl-C stops waiting)")

    def accepted(self, *_: object) -> None:
        self.what = "accepted; waiting for the cycle it leads to (planning, upload to the vehicle)"

    def done(self) -> None:
        self._line.clear()


def print_result(result: Any) -> None:
    """What happened to one command, one or two lines."""
    what = result.command.describe()
    if result.ack is None:
        print(f"{what}: {result.note or 'not acknowledged'}")
        return
    if not result.ack.accepted:
        print(f"{what}: REJECTED: {result.ack.explanation} ({result.ack.reason})")
        return
    print(f"{what}: accepted: {result.ack.text}")
    if result.report is None:
        print(f"  {result.note or 'no report of its cycle'} (the change is in force)")
    else:
        print(f"  {result.report.line()}")


def _run_commands(args: argparse.Namespace, commands: list[Any], client: Any = None) -> int:
    """Send ``commands`` and print what became of each (on ``client`` if given, already open)."""
    if client is None:
        with _client(args) as opened:
            return _run_commands(args, commands, opened)
    waiting = _Waiting(client.url)
    try:
        results = client.commands(commands, args.timeout, on_ack=waiting.accepted, on_tick=waiting.tick)
    finally:
        waiting.done()
    cycles_shown: set[int] = set()
    for r in results:
        if r.report is not None and r.report.cycle and r.report.cycle in cycles_shown and r.ack is not None:
            # several commands of one load carried by one cycle: the cycle is printed once
            print(f"{r.command.describe()}: accepted: {r.ack.text} (cycle {r.report.cycle}, above)")
            continue
        print_result(r)
        if r.report is not None and r.report.cycle:
            cycles_shown.add(r.report.cycle)
    return EXIT_OK if results and all(r.ok for r in results) else EXIT_FAILED


# --- threat, target ------------------------------------------------------------------------------

def run_threat(args: argparse.Namespace) -> int:
    return _guard(_threat, args)


def _threat(args: argparse.Namespace) -> int:
    from lavlink.operator.protocol import ADD, CLEAR, MOVE, REMOVE, ThreatCommand

    c = args.threat_command
    if c == "add":
        return _run_commands(args, [ThreatCommand(ADD, args.id, args.lat, args.lon, args.radius_m, args.degree,
                                                  args.vel[0], args.vel[1], args.ttl)])
    if c == "move":
        return _run_commands(args, [ThreatCommand(MOVE, args.id, args.lat, args.lon)])
    if c == "remove":
        return _run_commands(args, [ThreatCommand(REMOVE, args.id)])
    if c == "clear":
        return _run_commands(args, [ThreatCommand(CLEAR)])
    if c == "load":
        from lavlink.operator.files import load_threats

        from lavlink.operator.zone_cli import run_loaded     # a GeoJSON file's polygons are zones

        return run_loaded(args, load_threats(args.file), _load, _client)   # ConfigError: exit 2 first
    with _client(args) as client:
        waiting = _Waiting(client.url)
        try:
            threats = client.threats(args.timeout, on_tick=waiting.tick)
        finally:
            waiting.done()
    if args.json:
        print(json.dumps([t.to_json() for t in threats]))
    else:
        from lavlink.operator.view import threat_table

        print(threat_table(threats))
    return EXIT_OK


def _load(args: argparse.Namespace, threats: list[Any]) -> int:
    """A loaded file's threats, those without an id numbered first."""
    from lavlink.operator.files import number_threats, unnumbered

    with _client(args) as client:
        if unnumbered(threats):
            # ids the file does not give are chosen among those this sender does not use at the
            # bridge: an id in force would replace that threat
            waiting = _Waiting(client.url)
            try:
                picture = client.threats(args.timeout, on_tick=waiting.tick)
            finally:
                waiting.done()
            threats, assigned = number_threats(threats, picture, args.sysid)
            print(f"{args.file}: {len(assigned)} threats without an id get new ids "
                  f"{', '.join(str(i) for i in assigned)} (loading the file again adds them again)")
        return _run_commands(args, threats, client)


def run_target(args: argparse.Namespace) -> int:
    def target(a: argparse.Namespace) -> int:
        from lavlink.operator.protocol import TargetCommand

        return _run_commands(a, [TargetCommand(a.lat, a.lon, a.alt, a.loiter_radius, a.vehicle)])

    return _guard(target, args)


# --- status --------------------------------------------------------------------------------------

def run_status(args: argparse.Namespace) -> int:
    return _guard(_status, args)


def _status(args: argparse.Namespace) -> int:
    from lavlink.operator.protocol import status_json
    from lavlink.operator.view import status_text, watch

    if args.count is not None and not args.watch:
        raise UsageError("--count: only with --watch")
    with _client(args) as client:
        if args.watch:
            return watch(client, args.interval, args.timeout, count=args.count, as_json=args.json)
        waiting = _Waiting(client.url)
        try:
            info = client.status(args.timeout, on_tick=waiting.tick)
        finally:
            waiting.done()
    if args.json:
        print(json.dumps(status_json(info, args.connect)))
    else:
        print(status_text(info, args.connect))
    return EXIT_OK
