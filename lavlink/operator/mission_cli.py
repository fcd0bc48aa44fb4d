"""``lavlink mission upload|download|clear``: mission transfer from the command line.

Each prints the result name (``ACCEPTED``, ``TIMEOUT``, ``DENIED``, ``NO_SPACE``…) and exits 0
only on ACCEPTED (1 on any other result, 2 on a bad file or a bad ``--connect``: an unknown scheme,
a port out of range, a refused connection, a missing device, a port in use, each in one line). ``download`` without ``-o`` writes the
QGC WPL 110 text to stdout and the result line to stderr, so the output can be redirected.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

EXIT_FAILED = 1
EXIT_USAGE = 2


def add_mission_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``mission`` and its sub-commands on the ``lavlink`` sub-parsers. The defaults that
    live in the MAVLink layer (component ids, transfer timings) are looked up when the command
    runs: building the parser imports no MAVLink code."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--connect", required=True, metavar="URL", help="e.g. udpout:127.0.0.1:14560, udpin:0.0.0.0:14550, tcp:HOST:PORT")
    common.add_argument("--target-system", type=int, default=1, metavar="N", help="the vehicle's system id (default 1)")
    common.add_argument("--target-component", type=int, default=None, metavar="N",
                        help="the vehicle's component id (default MAV_COMP_ID_AUTOPILOT1, 1)")
    common.add_argument("--timeout", type=float, default=None, metavar="S",
                        help="wait for each answer, seconds (default: TransferConfig's, 1.5)")
    common.add_argument("--item-timeout", type=float, default=None, metavar="S",
                        help="wait for each item/request inside a transfer, seconds (default: TransferConfig's)")
    common.add_argument("--retries", type=int, default=None, metavar="N",
                        help="silences survived before a transfer gives up (default: TransferConfig's)")
    common.add_argument("--type", choices=("mission", "fence"), default="mission", help="mission type (default mission)")
    common.add_argument("--source-system", type=int, default=255, metavar="N", help="our system id (default 255)")
    common.add_argument("--source-component", type=int, default=None, metavar="N",
                        help="our component id (default MAV_COMP_ID_MISSIONPLANNER, 190)")

    m = subparsers.add_parser("mission", help="upload, download or clear a vehicle's mission (MAVLink)")
    msub = m.add_subparsers(dest="mission_command", required=True)
    up = msub.add_parser("upload", parents=[common], help="upload a QGC WPL 110 file")
    up.add_argument("file", type=Path, metavar="FILE.waypoints")
    up.add_argument("--set-current", type=int, default=None, metavar="SEQ", help="then make SEQ the current item")
    down = msub.add_parser("download", parents=[common], help="download the vehicle's plan")
    down.add_argument("-o", "--output", type=Path, default=None, metavar="FILE.waypoints")
    msub.add_parser("clear", parents=[common], help="clear the vehicle's plan")
    m.set_defaults(func=run_mission_command)
    return m


def _defaults(args: argparse.Namespace) -> None:
    """The MAVLink layer's defaults for the options left unset."""
    from lavlink.mavlink.dialects.lavlink_v20 import MAV_COMP_ID_AUTOPILOT1, MAV_COMP_ID_MISSIONPLANNER
    from lavlink.mavlink.transfer import TransferConfig

    base = TransferConfig()
    for name, value in (("target_component", MAV_COMP_ID_AUTOPILOT1), ("source_component", MAV_COMP_ID_MISSIONPLANNER),
                        ("timeout", base.timeout_s), ("item_timeout", base.item_timeout_s), ("retries", base.retries)):
        if getattr(args, name) is None:
            setattr(args, name, value)


def run_mission_command(args: argparse.Namespace) -> int:
    from lavlink.mavlink.items import MissionType, WplError, format_wpl, read_wpl
    from lavlink.mavlink.link import MavLink
    from lavlink.mavlink.operations import MissionLink
    from lavlink.mavlink.result import MissionResult
    from lavlink.mavlink.transfer import TransferConfig

    _defaults(args)

    mtype = MissionType.FENCE if args.type == "fence" else MissionType.MISSION
    items: tuple[Any, ...] = ()
    if args.mission_command == "upload":
        try:
            items = read_wpl(args.file, mtype)
        except (OSError, WplError) as exc:
            print(f"lavlink: error: {args.file}: {exc}", file=sys.stderr)
            return EXIT_USAGE
    try:
        config = TransferConfig(timeout_s=args.timeout, item_timeout_s=min(args.item_timeout, args.timeout), retries=args.retries)
    except ValueError as exc:
        print(f"lavlink: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        # a bad URL or id is one line and exit 2 here; one that cannot be opened (refused, in use,
        # no such device) raises LinkError from start(), which lavlink.cli.main reports the same way
        link = MavLink(args.connect, source_system=args.source_system, source_component=args.source_component)
    except ValueError as exc:
        print(f"lavlink: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    with link:
        # a vehicle behind udpin learns our address from our heartbeat; not hearing it is not fatal
        link.wait_heartbeat(args.timeout, system=args.target_system)
        client = MissionLink(link, args.target_system, args.target_component, config)
        if args.mission_command == "upload":
            done = client.upload(items, mtype)
            if done.result is MissionResult.ACCEPTED and args.set_current is not None:
                done = client.set_current(args.set_current)
        elif args.mission_command == "download":
            done = client.download(mtype)
        else:
            done = client.clear(mtype)
    out = sys.stdout
    if args.mission_command == "download" and done.result is MissionResult.ACCEPTED:
        if args.output is not None:
            args.output.write_text(format_wpl(done.items))
        else:
            sys.stdout.write(format_wpl(done.items))
            out = sys.stderr
    print(done.result.name, file=out)
    return 0 if done.result is MissionResult.ACCEPTED else EXIT_FAILED
