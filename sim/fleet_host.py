"""Several SITL vehicles in one process of their own: the fleet a benchmark flies against.

``python -m sim.fleet_host --home LAT,LON,ALT --home … [--autopilot ardupilot] [--speed 25] [--speedup 1]``
starts one vehicle per ``--home`` (system ids 1, 2, …, each on its own udpin port on 127.0.0.1) and
prints one line, ``{"urls": [...]}``, with the URLs a ground station connects to; it runs until its
stdin closes or it is told to stop (SIGINT, SIGTERM). Apart from the bridge's process, the CPU the
vehicles take is not counted as the bridge's.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from collections.abc import Sequence

from lavlink.foundations.argv import join_option_values

from .profiles import PROFILES
from .vehicle import SitlVehicle, VehicleOptions, _home


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim.fleet_host", description="several SITL vehicles in one process")
    p.add_argument("--home", type=_home, action="append", required=True, metavar="LAT,LON,ALT")
    p.add_argument("--autopilot", choices=tuple(PROFILES), default="ardupilot")
    p.add_argument("--speed", type=float, default=25.0, metavar="MPS")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X")
    args = p.parse_args(join_option_values(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    vehicles = [SitlVehicle(VehicleOptions(home=home, sysid=i + 1, speed_mps=args.speed, speedup=args.speedup,
                                           autopilot=args.autopilot)).start() for i, home in enumerate(args.home)]
    try:
        print(json.dumps({"urls": [v.url for v in vehicles]}), flush=True)
        # stdin closing (the parent gone) stops the fleet too
        threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
        while not stop.wait(0.5):
            if not all(v.running for v in vehicles):
                return 1
        return 0
    finally:
        for v in vehicles:
            v.stop()


if __name__ == "__main__":
    sys.exit(main())
