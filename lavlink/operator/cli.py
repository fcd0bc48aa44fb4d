"""``lavlink threat``, ``lavlink target``, ``lavlink status`` and ``keygen --passphrase``: thin.

Each parses its arguments, calls :class:`lavlink.operator.client.OperatorClient` and prints what
happened. Exit status: 0 done (accepted, and the vehicle ACCEPTED the plan the change led to, or no
replan was needed); 1 rejected, timed out, or the cycle did not put a plan on the vehicle; 2 bad
arguments (one line naming the problem).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import types
from pathlib import Path
from typing import Any, NoReturn

from lavlink.operator.client import (
    DEFAULT_CONNECT,
    DEFAULT_SYSID,
    BridgeTimeout,
    CommandResult,
    OperatorClient,
    read_key,
)
from lavlink.operator.protocol import ADD, CLEAR, MOVE, REMOVE, TargetCommand, ThreatCommand
from lavlink.foundations.settings import ConfigError

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
DEFAULT_TIMEOUT_S = 30.0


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


LAT = _finite("a latitude in degrees", -90.0, 90.0)
LON = _finite("a longitude in degrees", -180.0, 180.0)


def _common() -> argparse.ArgumentParser:
    c = argparse.ArgumentParser(add_help=False)
    c.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL",
                   help=f"the bridge's listen link (default {DEFAULT_CONNECT})")
    keys = c.add_mutually_exclusive_group()
    keys.add_argument("--key", type=Path, default=None, metavar="FILE", help="the bridge's signing key file")
    keys.add_argument("--config", type=Path, default=None, metavar="BRIDGE.toml",
                      help="the bridge's config: its security.key_file")
    keys.add_argument("--unsigned", action="store_true",
                      help="send unsigned (a bridge's security.local_listen link, or sign_listen = false)")
    c.add_argument("--sysid", type=int, default=DEFAULT_SYSID, metavar="N",
                   help=f"our system id (default {DEFAULT_SYSID}); threats are the sender's: lav:SYSID:ID")
    c.add_argument("--timeout", type=_finite("seconds", positive=True), default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"wait at most this long for the bridge's answers (default {DEFAULT_TIMEOUT_S:g})")
    return c


def add_operator_parsers(sub: Any, common: argparse.ArgumentParser | None = None) -> None:
    """Register ``threat``, ``target`` and ``status`` on the ``lavlink`` sub-parsers (the MAVProxy
    module passes an empty ``common``: its link options are module settings)."""
    common = _common() if common is None else common
    t = _one_line(sub.add_parser("threat", help="add, move, remove, clear, list or load the bridge's threats"))
    tsub = t.add_subparsers(dest="threat_command", required=True)
    add = _one_line(tsub.add_parser("add", parents=[common], help="add a threat (or replace one with this ID)"))
    add.add_argument("id", type=_threat_id)
    add.add_argument("lat", type=LAT)
    add.add_argument("lon", type=LON)
    add.add_argument("radius_m", type=_finite("a radius in metres", positive=True), metavar="RADIUS_M")
    add.add_argument("--degree", type=_finite("a threat degree", positive=True), default=1.0, metavar="D")
    add.add_argument("--vel", type=_pair, default=(0.0, 0.0), metavar="NORTH,EAST", help="velocity, m/s")
    add.add_argument("--ttl", type=_finite("seconds", 0.0, 7 * 24 * 3600.0), default=0.0, metavar="S",
                     help="the bridge drops the threat S seconds after it took it (default never)")
    move = _one_line(tsub.add_parser("move", parents=[common], help="move a threat, keeping its radius and speed"))
    move.add_argument("id", type=_threat_id)
    move.add_argument("lat", type=LAT)
    move.add_argument("lon", type=LON)
    rm = _one_line(tsub.add_parser("remove", parents=[common], help="remove a threat"))
    rm.add_argument("id", type=_threat_id)
    _one_line(tsub.add_parser("clear", parents=[common], help="remove every threat this system id sent"))
    ls = _one_line(tsub.add_parser("list", parents=[common], help="the bridge's threat picture"))
    ls.add_argument("--json", action="store_true", help="one JSON array")
    load = _one_line(tsub.add_parser("load", parents=[common], help="add the threats of a TOML, CSV or GeoJSON file"))
    load.add_argument("file", type=Path, metavar="FILE")
    t.set_defaults(func=run_threat)

    g = _one_line(sub.add_parser("target", parents=[common], help="set the target the vehicle flies to and loiters at"))
    g.add_argument("lat", type=LAT)
    g.add_argument("lon", type=LON)
    g.add_argument("--alt", type=_finite("an altitude in metres", positive=True), default=120.0, metavar="M",
                   help="above home (default 120)")
    g.add_argument("--loiter-radius", type=_finite("a radius in metres", 0.0, 50_000.0), default=0.0, metavar="M",
                   help="(default 0: the bridge's mission.loiter_radius_m)")
    g.set_defaults(func=run_target)

    s = _one_line(sub.add_parser("status", parents=[common], help="the bridge at a glance"))
    s.add_argument("--json", action="store_true", help="one JSON object (fields: README)")
    s.add_argument("--watch", action="store_true", help="a live view, refreshed every --interval (Ctrl-C ends it)")
    s.add_argument("--interval", type=_finite("seconds", positive=True), default=1.0, metavar="S")
    s.add_argument("--count", type=int, default=None, metavar="N", help="with --watch: stop after N refreshes")
    s.set_defaults(func=run_status)
    from lavlink.operator.zone_cli import add_zone_parser, cli_runner     # zones: lavlink.operator.zone_cli
    add_zone_parser(sub, common, _one_line, cli_runner(_client, _guard, UsageError))


# --- shared --------------------------------------------------------------------------------------

def _key(args: argparse.Namespace) -> bytes | None:
    from lavlink.mavlink.signing import SigningKeyError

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


def _client(args: argparse.Namespace) -> OperatorClient:
    if not 1 <= args.sysid <= 255:
        raise UsageError(f"--sysid: expected 1..255, got {args.sysid}")
    key = _key(args)
    try:
        return OperatorClient(args.connect, key, sysid=args.sysid)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _guard(run: Any, args: argparse.Namespace) -> int:
    try:
        return int(run(args))
    except UsageError as exc:
        print(f"lavlink: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ConfigError as exc:
        print(f"lavlink: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BridgeTimeout as exc:
        print(f"lavlink: {exc}", file=sys.stderr)
        return EXIT_FAILED


def print_result(result: CommandResult, client: OperatorClient, timeout_s: float) -> None:
    """What happened to one command, one or two lines."""
    what = result.command.describe()
    if result.ack is None:
        print(f"{what}: {client.no_answer(timeout_s)}")
        return
    if not result.ack.accepted:
        print(f"{what}: REJECTED: {result.ack.text} ({result.ack.reason})")
        return
    print(f"{what}: accepted: {result.ack.text}")
    if result.report is None:
        print(f"  no report of the cycle within {timeout_s:g} s (the change is in force)")
    else:
        print(f"  {result.report.line()}")


def _run_commands(args: argparse.Namespace, commands: list[Any]) -> int:
    with _client(args) as client:
        results = client.commands(commands, args.timeout)
        cycles_shown: set[int] = set()
        for r in results:
            if r.report is not None and r.report.cycle and r.report.cycle in cycles_shown and r.ack is not None:
                # several commands of one load carried by one cycle: the cycle is printed once
                print(f"{r.command.describe()}: accepted: {r.ack.text} (cycle {r.report.cycle}, above)")
                continue
            print_result(r, client, args.timeout)
            if r.report is not None and r.report.cycle:
                cycles_shown.add(r.report.cycle)
        return EXIT_OK if results and all(r.ok for r in results) else EXIT_FAILED


# --- threat, target ------------------------------------------------------------------------------

def run_threat(args: argparse.Namespace) -> int:
    return _guard(_threat, args)


def _threat(args: argparse.Namespace) -> int:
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

        return run_loaded(args, load_threats(args.file), _run_commands, _client)   # ConfigError: exit 2 first
    with _client(args) as client:
        threats = client.threats(args.timeout)
    if args.json:
        print(json.dumps([t.to_json() for t in threats]))
    else:
        from lavlink.operator.view import threat_table

        print(threat_table(threats))
    return EXIT_OK


def run_target(args: argparse.Namespace) -> int:
    return _guard(lambda a: _run_commands(a, [TargetCommand(a.lat, a.lon, a.alt, a.loiter_radius)]), args)


# --- status --------------------------------------------------------------------------------------

def run_status(args: argparse.Namespace) -> int:
    return _guard(_status, args)


def _status(args: argparse.Namespace) -> int:
    from lavlink.operator.protocol import status_json
    from lavlink.operator.view import status_text, watch

    if args.count is not None and args.count < 1:
        raise UsageError(f"--count: expected an integer >= 1, got {args.count}")
    with _client(args) as client:
        if args.watch:
            return watch(client, args.interval, args.timeout, count=args.count, as_json=args.json)
        info = client.status(args.timeout)
    if args.json:
        print(json.dumps(status_json(info, args.connect)))
    else:
        print(status_text(info, args.connect))
    return EXIT_OK
