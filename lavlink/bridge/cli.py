"""``lavlink bridge``: run the bridge beside a ground station until interrupted."""

from __future__ import annotations

import argparse
import signal
import threading
import time
from pathlib import Path
from typing import Any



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
    p.add_argument("--vehicle", required=True, help="link to the autopilot, e.g. udpout:127.0.0.1:14550")
    p.add_argument("--listen", required=True, help="where threat sources and GCSs connect, e.g. udpin:0.0.0.0:14560")
    p.add_argument("--config", type=Path, default=None, help="bridge settings (configs/bridge.toml)")
    p.add_argument("--target", type=parse_latlon, default=None, metavar="LAT,LON")
    p.add_argument("--log", type=Path, default=None, metavar="FILE.tlog", help="telemetry log of the vehicle link")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.set_defaults(func=run_bridge)


def run_bridge(args: argparse.Namespace) -> int:
    from lavlink.bridge.bridge import Bridge, PlanState
    from lavlink.bridge.config import TargetConfig, load_bridge_config
    from lavlink.progress import StatusLine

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
            status.show(f"[bridge] {time.monotonic() - started:6.0f} s  threats {len(bridge.world.threats):3d}  "
                        f"replans {s.cycles:4d}  accepted {s.uploads_accepted:4d}  "
                        f"rejected {sum(s.rejected.values()):4d}  {PlanState.NAMES[s.state]}"
                        f"{'  VEHICLE LOST' if s.vehicle_lost else ''}")
            if args.duration is not None and time.monotonic() - started >= args.duration:
                break
        status.close()
    return 0

