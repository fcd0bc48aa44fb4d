"""``lavlink bridge``: run the bridge beside a ground station until interrupted; ``lavlink signing``:
show or reset the signing state the bridge keeps.

A bad ``--vehicle`` or ``--listen`` URL, a port already in use, a refused TCP connection or a
missing serial device ends the command with one line naming the URL and the problem, and exit
status 2 (:class:`~lavlink.mavlink.transport.LinkError`, reported by ``lavlink.cli.main``).

``lavlink signing show --config bridge.toml`` lists the streams (link id, system, component) whose
last timestamp each signed link remembers; ``lavlink signing reset --config bridge.toml --system N
[--component C] [--link listen|vehicle]`` (or ``--all``) forgets them, e.g. for a ground station
whose clock was set far ahead and back again. It refuses while a bridge holds the state (exit 1).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

EXIT_FAILED = 1
EXIT_USAGE = 2
LINKS = ("listen", "vehicle")



def parse_latlon(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from exc
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"LAT,LON out of range: {text!r}")
    return lat, lon


def add_bridge_parser(sub: Any) -> None:
    p = sub.add_parser("bridge", help="run the mission-planning bridge (Ctrl-C stops it)")
    p.add_argument("--vehicle", required=True, action="append", metavar="URL",
                   help="link to the autopilot(s), e.g. udpout:127.0.0.1:14550; repeat it for one link per vehicle "
                        "(one link may carry several autopilots, each with its own system id)")
    p.add_argument("--listen", required=True, help="where threat sources and GCSs connect, e.g. udpin:0.0.0.0:14560")
    p.add_argument("--config", type=Path, default=None, help="bridge settings (configs/bridge.toml)")
    p.add_argument("--target", type=parse_latlon, default=None, metavar="LAT,LON",
                   help="the target, degrees (e.g. 47.40,8.94) of every vehicle without a target of its own "
                        "([[vehicle]] target); wins over the target the last run saved, which the bridge then names")
    p.add_argument("--log", type=Path, default=None, metavar="FILE.tlog",
                   help="telemetry log of both links (what the bridge sent and received)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (default: at Ctrl-C)")
    p.set_defaults(func=run_bridge)
    add_signing_parser(sub)     # the state the bridge's signed links keep: one registration point


def add_signing_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``signing show|reset`` on the ``lavlink`` sub-parsers."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--config", type=Path, default=None, help="the bridge settings whose key_file/state_dir to use")
    common.add_argument("--state", type=Path, action="append", default=None, metavar="FILE.signing.json",
                        help="a signing state file (instead of --config; repeatable)")
    common.add_argument("--link", choices=LINKS, default=None, help="only this link's state (default: both)")
    s = sub.add_parser("signing", help="show or reset the signing state (stream timestamps) the bridge keeps")
    ssub = s.add_subparsers(dest="signing_command", required=True)
    ssub.add_parser("show", parents=[common], help="list the streams each signed link remembers")
    reset = ssub.add_parser("reset", parents=[common], help="forget streams (stop the bridge first)")
    reset.add_argument("--system", type=int, default=None, help="streams from this system id")
    reset.add_argument("--component", type=int, default=None, help="... and this component id")
    reset.add_argument("--link-id", type=int, default=None, help="... and this signing link id")
    reset.add_argument("--all", action="store_true", help="every stream, and the bridge's own signing clock")
    s.set_defaults(func=run_signing)
    return s


def _state_files(args: argparse.Namespace) -> list[Path] | None:
    """The state files the command works on, or None (after one line on stderr)."""
    from lavlink.bridge.config import load_bridge_config
    from lavlink.mavlink.signing import state_file_for

    if args.state:
        return list(args.state)
    if args.config is None:
        print("lavlink: error: give --config bridge.toml (its security.key_file and state_dir locate the "
              "state) or --state FILE", file=sys.stderr)
        return None
    sec = load_bridge_config(args.config).security     # ConfigError: reported by main, exit 2
    if not sec.key_file:
        print(f"lavlink: error: {args.config}: security.key_file is not set: the bridge signs nothing, "
              "so it keeps no signing state", file=sys.stderr)
        return None
    links = (args.link,) if args.link else LINKS
    return [state_file_for(sec.key_file, which, sec.state_dir) for which in links]


def run_signing(args: argparse.Namespace) -> int:
    from lavlink.mavlink.signing import SigningState, SigningStateError, describe_streams, reset_streams, stream_filter

    files = _state_files(args)
    if files is None:
        return EXIT_USAGE
    existing = [f for f in files if f.exists()]
    if not existing:
        print(f"lavlink: error: no signing state at {', '.join(map(str, files))} (has the bridge run?)",
              file=sys.stderr)
        return EXIT_USAGE
    if args.signing_command == "show":
        for path in existing:
            try:
                state = SigningState.load(path)
            except SigningStateError as exc:
                print(f"lavlink: error: {exc}", file=sys.stderr)
                return EXIT_USAGE
            print(f"{path}: our signing clock {state.timestamp}, {len(state.streams)} stream(s)")
            for line in describe_streams(state):
                print(f"  {line}")
        return 0
    chosen = (args.system, args.component, args.link_id)
    if not args.all and all(v is None for v in chosen):
        print("lavlink: error: signing reset: choose the streams with --system [--component] [--link-id], "
              "or give --all", file=sys.stderr)
        return EXIT_USAGE
    match = stream_filter() if args.all else stream_filter(args.link_id, args.system, args.component)
    for path in existing:
        try:
            removed = reset_streams(path, match, outgoing=args.all)
        except SigningStateError as exc:
            print(f"lavlink: error: {exc}", file=sys.stderr)
            return EXIT_FAILED
        print(f"{path}: forgot {len(removed)} stream(s)"
              + "".join(f"\n  link {a} system {b} component {c}" for a, b, c in removed))
    return 0


def run_bridge(args: argparse.Namespace) -> int:
    from lavlink.bridge.bridge import Bridge, PlanState
    from lavlink.bridge.config import TargetConfig, load_bridge_config
    from lavlink.foundations.progress import StatusLine

    config = load_bridge_config(args.config)
    target = None
    if args.target is not None:
        base = config.target
        target = TargetConfig(args.target[0], args.target[1], base.alt_m if base else config.mission.altitude_m,
                              base.loiter_radius_m if base else config.mission.loiter_radius_m)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with Bridge(config, args.vehicle, args.listen, target=target, tlog=args.log) as bridge:
        started = time.monotonic()
        status = StatusLine(every_s=30.0)
        while not stop.wait(1.0):
            s = bridge.snapshot()
            n = len(bridge.fleet.vehicles)
            lost = [v.system for v in bridge.fleet.vehicles.values() if v.core.vehicle_lost]
            who = f"  {n} vehicles" if n > 1 else ""
            gone = (f"  VEHICLE{'S' if len(lost) > 1 else ''} LOST{' ' + ', '.join(map(str, lost)) if n > 1 else ''}"
                    if lost else "")
            status.show(f"[bridge] {time.monotonic() - started:6.0f} s{who}  threats {len(bridge.fleet.picture.threats):3d}  "
                        f"replans {s.cycles:4d}  accepted {s.uploads_accepted:4d}  "
                        f"rejected {sum(s.rejected.values()):4d}  {PlanState.NAMES[s.state]}{gone}")
            if args.duration is not None and time.monotonic() - started >= args.duration:
                break
        status.close()
    return 0

