"""``lavlink replay``: re-run planning on a recorded tlog and compare methods."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_replay_parser(sub: Any) -> None:
    from lavlink.bridge.cli import parse_latlon

    p = sub.add_parser("replay", help="re-run the bridge's planning on a recorded tlog")
    p.add_argument("log", type=Path, metavar="LOG.tlog")
    p.add_argument("--method", default=None, help="planning method(s), comma-separated (default: the config's)")
    p.add_argument("--seed", type=int, default=None, help="planner seed (default: the config's)")
    p.add_argument("--out", type=Path, default=Path("replay-out"))
    p.add_argument("--realtime", action="store_true", help="replay at the recorded pace")
    p.add_argument("--config", type=Path, default=None, help="the bridge settings the log was made with")
    p.add_argument("--target", type=parse_latlon, default=None, metavar="LAT,LON",
                   help="the target, when the log holds no LAV_TARGET (a bridge started with --target)")
    p.set_defaults(func=run_replay)


def run_replay(args: argparse.Namespace) -> int:
    from lavlink.bridge.config import TargetConfig, load_bridge_config
    from lavlink.plan import METHODS
    from lavlink.replay.replay import replay_methods
    from lavlink.replay.report import summary_rows, write_report
    from lavlink.scenario import ScenarioError

    config = load_bridge_config(args.config)
    methods = args.method.split(",") if args.method else [config.planner.method]
    for m in methods:
        if m not in METHODS:
            raise ScenarioError("--method", m, f"one of {', '.join(METHODS)}")
    if not args.log.is_file():
        raise ScenarioError(str(args.log), "<file>", "a readable tlog")
    target = None
    if args.target is not None:
        target = TargetConfig(args.target[0], args.target[1], config.mission.altitude_m,
                              config.mission.loiter_radius_m)
    runs = replay_methods(args.log, config, methods, seed=args.seed, target=target, realtime=args.realtime)
    paths = write_report(args.out, args.log, runs)
    for row in summary_rows(runs):
        print(f"{row['method']:>8}: {row['replans']} replans, {row['identical_to_live']} identical to the live "
              f"plan, median cost {row['cost_median']:.3f}, replay {row['replay_s']:.2f} s "
              f"({row['speed_x']:.0f}x real time)")
    st = runs[0].stats
    print(f"log: {st.frames} frames, {st.corrupt} corrupt, {st.unknown} unknown, {st.garbage_bytes} garbage "
          f"bytes, {st.truncated_bytes} truncated bytes")
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0
