"""What the fleet tests share: several SITL vehicles (separate links, or one shared link through a
router), one bridge on a clock that runs as fast as the vehicles' simulated time, a threat feed, and
the crossing layout: vehicles on a circle, each flying to the point opposite its home."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from lavlink_sim.feed import ThreatFeed
from lavlink_sim.router import VehicleRouter
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, VehicleConfig, unsigned_config
from lavlink.foundations.geo import LocalFrame
from lavlink.foundations.polling import wait_until
from lavlink.replay.flown import Closest, Track, closest_flown, flown_tracks

CENTRE = LocalFrame(47.397742, 8.545594, 488.0)


def geo(e: float, n: float) -> tuple[float, float]:
    lat, lon = CENTRE.to_geodetic(e, n)
    return float(lat), float(lon)


def crossing(n: int = 3, radius_m: float = 1500.0) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """(homes, targets) in east/north metres of CENTRE: n vehicles evenly on a circle, each bound for
    the opposite point, so that every straight route passes the centre."""
    angles = [90.0 + 360.0 * i / n for i in range(n)]
    homes = [(radius_m * math.cos(math.radians(a)), radius_m * math.sin(math.radians(a))) for a in angles]
    return homes, [(-e, -n_) for e, n_ in homes]


def scaled_clock(speedup: float) -> Any:
    """A monotonic clock that runs ``speedup`` times faster, as the vehicles' simulated time does."""
    t0 = time.monotonic()
    return lambda: t0 + (time.monotonic() - t0) * speedup


def fleet_config(targets_en: list[tuple[float, float]], *, separation_m: float = 300.0, shared_link: bool = False,
                 systems: list[int] | None = None, **planner: Any) -> BridgeConfig:
    base = unsigned_config(BridgeConfig())
    systems = systems or list(range(1, len(targets_en) + 1))
    vehicles = tuple(VehicleConfig(system=s, link=0 if shared_link else i + 1, target=geo(*targets_en[i]))
                     for i, s in enumerate(systems))
    return replace(base, vehicle=vehicles, fleet=replace(base.fleet, separation_m=separation_m),
                   planner=replace(base.planner, **{"n": 20, "evaluations": 4000, **planner}),
                   replan=replace(base.replan, debounce_s=0.02))


@dataclass
class Fleet:
    vehicles: list[SitlVehicle]
    bridge: Bridge
    feed: ThreatFeed
    tlog: Path
    speedup: float

    def sim_time(self) -> float:
        return min(v.sim_time_s for v in self.vehicles)

    def run_until(self, sim_s: float) -> None:
        """Wait (bounded in wall time) until every vehicle's simulated time passed ``sim_s``."""
        assert wait_until(lambda: self.sim_time() >= sim_s, sim_s / self.speedup * 3 + 10.0), "the vehicles stalled"

    def tracks(self) -> dict[int, Track]:
        return flown_tracks(self.tlog, CENTRE)

    def closest(self) -> Closest | None:
        return closest_flown(self.tracks())

    def threat(self, tid: int, e: float, n: float, r: float) -> None:
        self.feed.threat(tid, *geo(e, n), r)


class fleet_context:
    """n SITL vehicles (systems 1..n) + one bridge + a feed; everything stopped on exit."""

    def __init__(self, config: BridgeConfig, homes_en: list[tuple[float, float]], tlog: Path, *,
                 speedup: float = 8.0, speed_mps: float = 25.0, shared_link: bool = False,
                 systems: list[int] | None = None, autopilot: str = "ardupilot") -> None:
        self.config, self.homes, self.tlog, self.speedup = config, homes_en, tlog, speedup
        self.speed, self.shared, self.autopilot = speed_mps, shared_link, autopilot
        self.systems = systems or list(range(1, len(homes_en) + 1))
        self.router: VehicleRouter | None = None

    def __enter__(self) -> Fleet:
        self.vehicles = [SitlVehicle(VehicleOptions(home=(*geo(*h), CENTRE.alt_m), sysid=s, speed_mps=self.speed,
                                                    speedup=self.speedup, autopilot=self.autopilot)).start()
                         for h, s in zip(self.homes, self.systems)]
        if self.shared:
            self.router = VehicleRouter([("127.0.0.1", v.port) for v in self.vehicles]).start()
            urls = [self.router.url]
        else:
            urls = [v.url for v in self.vehicles]
        self.bridge = Bridge(self.config, urls, "udpin:127.0.0.1:0", clock=scaled_clock(self.speedup),
                             tlog=self.tlog).start()
        host, port = self.bridge.listen_link.local_address
        self.feed = ThreatFeed(f"udpout:{host}:{port}").start()
        return Fleet(self.vehicles, self.bridge, self.feed, self.tlog, self.speedup)

    def __exit__(self, *exc: object) -> None:
        self.feed.stop()
        self.bridge.stop()
        if self.router is not None:
            self.router.stop()
        for v in self.vehicles:
            v.stop()
