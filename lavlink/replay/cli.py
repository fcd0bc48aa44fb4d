"""``lavlink replay``: re-run planning on recorded tlogs and compare methods.

One log: its report as before (``replans.jsonl``, ``summary.md``, ``replay.png``; a fleet bridge's
log also ``vehicles.json``, its replans grouped by vehicle). Several logs or
a folder: a fleet replay on Dask (:mod:`lavlink.replay.fleet`), one report merging every log.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

EXIT_USAGE = 2


def add_replay_parser(sub: Any) -> None:
    from lavlink.bridge.cli import parse_latlon

    p = sub.add_parser("replay", help="re-run the bridge's planning on recorded tlogs (one, several, or a folder)")
    p.add_argument("logs", type=Path, nargs="+", metavar="LOG.tlog|DIR",
                   help="one log, several, or folders of *.tlog (searched recursively): a fleet report")
    p.add_argument("--method", default=None, help="planning method(s), comma-separated (default: the config's)")
    p.add_argument("--seed", type=int, default=None, help="planner seed (default: the config's)")
    p.add_argument("--out", type=Path, default=Path("replay-out"))
    p.add_argument("--realtime", action="store_true", help="replay at the recorded pace (one log)")
    p.add_argument("--config", type=Path, default=None, help="the bridge settings the logs were made with")
    p.add_argument("--target", type=parse_latlon, default=None, metavar="LAT,LON",
                   help="the target of logs that hold no LAV_TARGET (a bridge started with --target)")
    p.add_argument("--workers", type=int, default=None,
                   help="Dask worker processes of an embedded cluster (several logs: default the machine's "
                        "cores; 0 = in this process)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786", help="run on this Dask cluster")
    p.add_argument("--profile", action="store_true",
                   help="one log: time start-up, reading and filtering, decoding, ingestion, planning and the "
                        "report apart, with the peak memory; printed and written to OUT/profile.json")
    p.set_defaults(func=run_replay)


def _error(text: str) -> int:
    print(f"lavlink: error: {text}", file=sys.stderr)
    return EXIT_USAGE


def run_replay(args: argparse.Namespace) -> int:
    from lavlink.replay.profile import Stopwatch

    args.stopwatch = Stopwatch()
    from lavlink.bridge.config import TargetConfig, load_bridge_config
    from lavlink.foundations.parallel import EngineMissing, ParallelError, check_engine
    from lavlink.plan import METHODS
    from lavlink.foundations.settings import ConfigError

    config = load_bridge_config(args.config)
    methods = args.method.split(",") if args.method else [config.planner.method]
    for m in methods:
        if m not in METHODS:
            raise ConfigError("--method", m, f"one of {', '.join(METHODS)}")
    target = None
    if args.target is not None:
        target = TargetConfig(args.target[0], args.target[1], config.mission.altitude_m,
                              config.mission.loiter_radius_m)
    single = len(args.logs) == 1 and not args.logs[0].is_dir()
    workers, scheduler = args.workers, args.scheduler
    if not single and workers is None and scheduler is None:
        try:
            check_engine(1)
            workers = os.cpu_count() or 1
        except EngineMissing:
            log.info("Dask is not installed (pip install 'lavlink[fleet]'): replaying the logs one after another")
            workers = 0
    try:
        check_engine(workers, scheduler)
        if single:
            return _replay_one(args, config, methods, target, workers, scheduler)
        if args.realtime:
            return _error("--realtime: replays one log at its recorded pace, not a fleet")
        if args.profile:
            return _error("--profile: profiles the replay of one log, not a fleet")
        return _replay_fleet(args, config, methods, target, workers, scheduler)
    except ParallelError as exc:
        return _error(str(exc))


def _replay_one(args: argparse.Namespace, config: Any, methods: list[str], target: Any, workers: int | None,
                scheduler: str | None) -> int:
    from lavlink.foundations.parallel import is_sequential, map_tasks
    from lavlink.replay.replay import LogUnreadable, replay_log, replay_method_task

    path: Path = args.logs[0]
    if not path.is_file():
        return _error(f"{path}: no such log file")
    watch = args.stopwatch
    watch.lap("start-up")
    try:
        if is_sequential(workers, scheduler):
            from lavlink.foundations.progress import StatusLine

            line = StatusLine()
            runs = []
            for m in methods:
                runs.append(replay_log(path, config, method=m, seed=args.seed, target=target, realtime=args.realtime,
                                       profile=args.profile, progress=lambda text: line.show(f"[replay {m}] {text}")))
            line.close()
        else:       # one task per method
            runs = map_tasks(replay_method_task, [(str(path), config, m, args.seed, target, args.realtime)
                                                  for m in methods], workers=workers, scheduler=scheduler)
    except LogUnreadable as exc:
        return _error(str(exc))
    except OSError as exc:
        return _error(f"{path}: cannot read: {exc.strerror or exc}")
    watch.lap("replay")
    from lavlink.replay.report import summary_rows, write_report

    paths = write_report(args.out, path, runs)
    watch.lap("report")
    for row in summary_rows(runs):
        print(f"{row['method']:>8}: {row['replans']} replans, {row['identical_to_live']} identical to the live "
              f"plan, median cost {row['cost_median']:.3f}, replay {row['replay_s']:.2f} s "
              f"({row['speed_x']:.0f}x real time)")
        print(f"{'':>8}  reading and filtering {row['reading_s']:.2f} s ({row['frames_per_s']:,.0f} frames/s), "
              f"planning cycles {row['planning_s']:.2f} s")
    if runs[0].fleet:
        from lavlink.replay.vehicles_report import vehicle_rows

        for run in runs:
            for row in vehicle_rows(run):
                print(f"{run.method:>8}: vehicle {row['vehicle']}: {row['replans']} replans, {row['same_mission']} "
                      f"with the live mission, {row['cost_within_tolerance']} with the live cost, "
                      f"{row['separation_matches']} with the live separation certificate")
    st = runs[0].stats
    print(f"log: {st.frames} frames, {st.corrupt} corrupt, {st.unknown} unknown, {st.garbage_bytes} garbage "
          f"bytes, {st.truncated_bytes} truncated bytes")
    if args.profile:
        from lavlink.replay.profile import profile_table, write_profile

        paths["profile"] = write_profile(args.out / "profile.json", path, runs, watch)
        print(profile_table(path, runs, watch))
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def _replay_fleet(args: argparse.Namespace, config: Any, methods: list[str], target: Any, workers: int | None,
                  scheduler: str | None) -> int:
    from lavlink.foundations.progress import Progress
    from lavlink.replay.fleet import find_logs, fleet_tasks, method_rows, replay_fleet
    from lavlink.replay.fleet_report import write_fleet_report

    try:
        logs = find_logs(args.logs)
    except FileNotFoundError as exc:
        return _error(f"{exc}: no such log file or folder")
    if not logs:
        return _error(f"{', '.join(map(str, args.logs))}: no *.tlog found")
    tasks = fleet_tasks(logs, config, methods, seed=args.seed, target=target)
    progress = Progress("replay", len(tasks))
    fleet = replay_fleet(tasks, workers=workers, scheduler=scheduler, progress=progress.step)
    paths = write_fleet_report(args.out, fleet)
    replayed = [lr for lr in fleet.logs if lr.ok]
    print(f"{len(fleet.logs)} log{'s' if len(fleet.logs) != 1 else ''}, {len(replayed)} replayed in "
          f"{fleet.seconds:.1f} s ({fleet.engine})")
    for row in method_rows(fleet):
        print(f"{row['method']:>8}: {row['replans']} replans, {row['identical_to_live']} identical to the live "
              f"plan, median cost {row['cost_median']:.3f}, median planning {row['planning_ms_median']:.0f} ms")
    for lr in fleet.logs:
        if not lr.ok:
            print(f"unreadable: {lr.path}: {lr.error}")
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if replayed else _error("no log could be replayed")
