"""The ``lavlink`` command line: parses arguments and calls the library functions the tests call.

Building the parser imports no command's machinery (no planner, no MAVLink dialect, no numpy):
each command imports what it needs when it runs, so ``lavlink --version`` and ``lavlink threat
--help`` answer in a fraction of a second. Every command ends with one line, not a traceback, on
bad input (exit 2), on Ctrl-C (exit 130) and when its output pipe closes (``lavlink status | head``).
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from lavlink import __version__
from lavlink.foundations.argv import join_option_values
from lavlink.foundations.interrupts import interrupted

log = logging.getLogger("lavlink")

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130           # 128 + SIGINT, as shells report a command ended by Ctrl-C
EXIT_PIPE = 141                  # 128 + SIGPIPE, as a tool ends whose reader went away

DESCRIPTION = """lavlink plans threat-avoiding paths for loitering air vehicles and flies them over MAVLink. The
bridge runs beside your ground station (QGroundControl, MAVProxy): it listens for threats and the
target, plans a path round the threats, uploads it to the autopilot as a mission and replans when
the world changes. The operator's commands (threat, target, status) talk to a running bridge."""

EPILOG = """examples:
  lavlink keygen --passphrase bridge.key            # a signing key (MAVProxy's `signing key WORD` too)
  lavlink bridge --vehicle udpout:127.0.0.1:14570 --listen udpin:0.0.0.0:14560 --config bridge.toml
  lavlink threat add 1 47.3977 8.6780 2000 --key bridge.key   # id lat lon radius_m
  lavlink status --watch --key bridge.key
  lavlink plan configs/paper-table1.toml --plot plan.png      # offline, no vehicle
  lavlink replay flight.tlog --out replay-out                 # re-run the planning of a log
Each command has --help. The operator's guide: docs/operator.md."""


def _cmd_plan(args: argparse.Namespace) -> int:
    from lavlink.foundations.settings import ConfigError
    from lavlink.plan import plan
    from lavlink.plan.report import plan_to_json, plan_table
    from lavlink.plan.scenario import ScenarioError, check_overrides, load_scenario

    check_overrides(args.n, args.evals, args.seed)      # ScenarioError: one line, exit 2 (main)
    scenario = load_scenario(args.scenario)
    if args.wpl and scenario.origin is None:             # before planning, not after
        raise ScenarioError(str(args.scenario), "scenario.origin",
                            "an origin { lat, lon, alt } to write a mission (--wpl) in geodetic coordinates")
    result = plan(
        scenario,
        n=args.n,
        method=args.method,
        evaluations=args.evals,
        seed=args.seed,
    )
    refused = bool(args.wpl) and not result.feasible and not args.allow_infeasible

    def write_plot(path: Path) -> None:
        from lavlink.plan.figures import plot_plan

        plot_plan(scenario, result, path)

    def write_mission(path: Path) -> None:
        from lavlink.mission.wpl import write_plan_wpl

        write_plan_wpl(path, scenario, result.waypoints)

    for path, write in ((args.plot, write_plot), (None if refused else args.wpl, write_mission)):
        if path:
            try:
                write(path)
            except OSError as exc:     # an output path that is a folder, or not writable: one line
                raise ConfigError(str(path), "<output>", "a file that can be written",
                                  exc.strerror or str(exc)) from None
    if args.json:
        print(json.dumps(plan_to_json(result)))
    else:
        print(plan_table(scenario, [result]))
        if args.plot:
            print(f"plot: {args.plot}")
        if args.wpl and not refused:
            print(f"mission: {args.wpl}")
    if refused:
        # a mission that flies through a threat must not be one typo away from a vehicle
        print(f"lavlink: error: {args.wpl}: not written: the best path found enters a threat (threat cost "
              f"{result.threat_cost:.3g}; is the target inside one?); --allow-infeasible writes it anyway",
              file=sys.stderr)
        return EXIT_USAGE
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from lavlink.bench import ALL, EXPERIMENTS, BenchOptions

    options = BenchOptions(quick=args.quick, seeds=args.seeds, out=Path(args.out), minutes=args.minutes,
                           evaluations=args.evals, steps=args.steps, workers=args.workers, autopilot=args.autopilot,
                           scheduler=args.scheduler, vehicle=args.vehicle)
    names = ALL if args.experiment == "all" else (args.experiment,)
    for name in names:
        module = importlib.import_module(f"lavlink.bench.{EXPERIMENTS[name]}")
        module.run(options)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    if args.vehicles > 1:
        from lavlink.demo.fleet import FleetDemoOptions, run_fleet_demo

        return run_fleet_demo(Path(args.out), FleetDemoOptions(vehicles=args.vehicles))
    from lavlink.demo.single import run_demo

    return run_demo(Path(args.out))


def build_parser() -> argparse.ArgumentParser:
    from lavlink.bench import EXPERIMENTS
    from lavlink.bridge.cli import add_bridge_parser
    from lavlink.replay.cli import add_replay_parser
    from lavlink.operator.keygen_cli import add_keygen_parser
    from lavlink.operator.mission_cli import add_mission_parser
    from lavlink.plan.methods import METHODS

    parser = argparse.ArgumentParser(prog="lavlink", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"lavlink {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("plan", help="plan a threat-avoiding path for a scenario file")
    p.add_argument("scenario", type=Path, help="scenario TOML (see configs/)")
    p.add_argument("--n", type=int, default=None, help="path dimensions (default: the scenario's)")
    p.add_argument("--method", choices=METHODS, default=None)
    p.add_argument("--evals", type=int, default=None, help="evaluation budget")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png")
    p.add_argument("--wpl", type=Path, default=None, metavar="OUT.waypoints", help="QGC WPL 110 mission")
    p.add_argument("--allow-infeasible", action="store_true",
                   help="write the --wpl mission even when the path enters a threat")
    p.set_defaults(func=_cmd_plan)

    b = sub.add_parser("bench", help="run a benchmark experiment")
    b.add_argument("experiment", choices=[*EXPERIMENTS, "all"])
    b.add_argument("--quick", action="store_true", help="a short run (minutes, not hours)")
    b.add_argument("--seeds", type=int, default=None)
    b.add_argument("--out", default="bench-out")
    b.add_argument("--minutes", type=float, default=None, help="duration, for soak-type experiments")
    b.add_argument("--evals", type=int, default=None, help="planner evaluation budget (default: each method's)")
    b.add_argument("--steps", type=int, default=None, help="replanning steps (dynamic; default 20)")
    b.add_argument("--autopilot", choices=("ardupilot", "px4", "ideal"), default="ardupilot",
                   help="the SITL profile for mission, bridge and soak (default ardupilot)")
    b.add_argument("--vehicle", default=None, metavar="URL",
                   help="mission: measure this external vehicle instead (a real ArduPlane SITL: tcp:127.0.0.1:5762)")
    b.add_argument("--workers", type=int, default=None, help="run tasks on N worker processes (table2, static, dynamic)")
    b.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="run tasks on this cluster")
    b.set_defaults(func=_cmd_bench)

    add_mission_parser(sub)
    add_keygen_parser(sub)
    add_bridge_parser(sub)
    add_replay_parser(sub)
    from lavlink.operator.cli import add_operator_parsers   # threat, target, status: the operator's tools
    add_operator_parsers(sub)

    d = sub.add_parser("demo", help="the main job, end to end")
    d.add_argument("--out", default="demo-out")
    d.add_argument("--vehicles", type=int, default=1, choices=range(1, 9), metavar="N",
                   help="N > 1: N vehicles crossing through a common centre, one bridge (1..8; default 1)")
    d.set_defaults(func=_cmd_demo)
    return parser


def _one_line_errors() -> tuple[type[BaseException], ...]:
    """Bad input of any command (a file, a setting, a link URL, a cluster address)."""
    from lavlink.foundations.parallel import ParallelError
    from lavlink.foundations.settings import ConfigError
    from lavlink.mavlink.transport import LinkError

    return ConfigError, LinkError, ParallelError


def _say(text: str) -> None:
    """One line on stderr, even when stderr's reader is gone too."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (BrokenPipeError, OSError):
        pass


def _quiet_stdout() -> None:
    """After a closed pipe: send what is left of stdout nowhere, so that the interpreter's flush at
    exit does not print a second error (the recipe of Python's ``signal`` documentation)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: Sequence[str] | None = None) -> int:
    words = list(sys.argv[1:] if argv is None else argv)
    if words == ["--version"]:          # before the parser: nothing else to import
        print(f"lavlink {__version__}")
        return 0
    try:
        return _main(words)
    except KeyboardInterrupt:
        _say("lavlink: interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_PIPE
    except Exception as exc:
        if not interrupted(exc):
            raise
        _say("lavlink: interrupted")
        return EXIT_INTERRUPTED


def _main(words: list[str]) -> int:
    args = build_parser().parse_args(join_option_values(words))
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    logging.getLogger("matplotlib").setLevel(logging.WARNING)
    try:
        return int(args.func(args))
    except Exception as exc:
        if not isinstance(exc, _one_line_errors()):
            raise
        print(f"lavlink: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
