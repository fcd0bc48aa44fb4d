"""A landing sequence after the target loiter, for autopilots that demand one in every mission.

A PX4 fixed-wing's airframe defaults set ``MIS_TKO_LAND_REQ 2`` (``ROMFS/px4fmu_common/init.d/
rc.fw_defaults``): its navigator refuses to fly a mission without a landing
(``FeasibilityChecker::checkTakeoffLandAvailable``, "Mission rejected: Landing waypoint/pattern
required"), although its mission manager ACCEPTED the upload. The same defaults set
``RTL_TYPE 1``: RTL flies to the mission's landing, from its ``DO_LAND_START``. A bridge mission
ends in a LOITER_UNLIM at the target, which never completes, so a landing after it is flown only
when the operator or PX4 (RTL, a failsafe) sends the vehicle there; it is what PX4 wants, and it
gives the vehicle a place to come back to.

:class:`LandingConfig` (``[mission.landing]`` in the bridge's settings) says where: the touchdown
point, the direction of the landing run, and the approach. :func:`landing_items` makes the items
PX4's fixed-wing landing pattern has (as QGroundControl's fixed-wing landing pattern writes it):
``DO_LAND_START``; ``NAV_LOITER_TO_ALT`` at the approach point, ``approach_distance_m`` before
the touchdown against the landing direction, descending on a circle to ``approach_alt_m``; then
``NAV_LAND`` at the touchdown. PX4 checks the approach (``checkFixedWindLandApproach``): the
approach above the touchdown, the touchdown outside the orbit, and the glide slope
``(approach_alt - land_alt) / sqrt(distance² - radius²)`` no steeper than ``FW_LND_ANG`` (5° by
default, + 0.1°); the config refuses a slope steeper than ``max_glide_deg`` at load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from lavlink.foundations.geo import LocalFrame
from lavlink.foundations.settings import ConfigError, setting
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_DO_LAND_START,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TO_ALT,
    MAV_FRAME_MISSION,
)
from lavlink.mavlink.items import MissionItem, deg_to_e7
from lavlink.mission.route import Mission

LANDING_COMMANDS = frozenset({MAV_CMD_DO_LAND_START, MAV_CMD_NAV_LOITER_TO_ALT, MAV_CMD_NAV_LAND})


@dataclass(frozen=True)
class LandingConfig:
    """Where the vehicle lands (``[mission.landing]``)."""

    lat: float = setting(ge=-90.0, le=90.0)           # the touchdown point
    lon: float = setting(ge=-180.0, le=180.0)
    heading_deg: float = setting(0.0, ge=0.0, le=360.0)   # the direction of the landing run, from north
    approach_alt_m: float = setting(50.0, gt=0)       # above home, where the approach circle ends
    approach_distance_m: float = setting(900.0, gt=0)  # touchdown to the approach circle's centre
    loiter_radius_m: float = setting(150.0, gt=0)     # the approach circle (clockwise)
    land_alt_m: float = setting(0.0)                  # the touchdown, above home
    max_glide_deg: float = setting(5.0, gt=0, le=45.0)   # the vehicle's FW_LND_ANG

    def __post_init__(self) -> None:
        if self.approach_distance_m <= self.loiter_radius_m:
            raise ConfigError("<bridge config>", "mission.landing.approach_distance_m",
                              f"a distance > loiter_radius_m ({self.loiter_radius_m:g}): PX4 refuses a touchdown "
                              "inside the approach circle", self.approach_distance_m)
        if self.approach_alt_m <= self.land_alt_m:
            raise ConfigError("<bridge config>", "mission.landing.approach_alt_m",
                              f"an altitude above land_alt_m ({self.land_alt_m:g})", self.approach_alt_m)
        if self.glide_deg > self.max_glide_deg:
            raise ConfigError("<bridge config>", "mission.landing.approach_distance_m",
                              f"a glide slope no steeper than max_glide_deg = {self.max_glide_deg:g}° (it is "
                              f"{self.glide_deg:.2f}°): lengthen the approach or lower approach_alt_m",
                              self.approach_distance_m)

    @property
    def glide_deg(self) -> float:
        """The slope from the approach circle to the touchdown, as PX4 computes it."""
        run = math.sqrt(self.approach_distance_m ** 2 - self.loiter_radius_m ** 2)
        return math.degrees(math.atan2(self.approach_alt_m - self.land_alt_m, run))


def landing_items(landing: LandingConfig, frame: LocalFrame, first_seq: int) -> tuple[MissionItem, ...]:
    """DO_LAND_START, the approach (LOITER_TO_ALT) and the touchdown (LAND), numbered from ``first_seq``."""
    touch = frame.point_en(landing.lat, landing.lon)
    h = math.radians(landing.heading_deg)
    centre = touch - landing.approach_distance_m * np.array([math.sin(h), math.cos(h)])
    lat, lon = frame.to_geodetic(centre[0], centre[1])
    return (
        MissionItem(first_seq, MAV_CMD_DO_LAND_START, frame=MAV_FRAME_MISSION),
        MissionItem(first_seq + 1, MAV_CMD_NAV_LOITER_TO_ALT, deg_to_e7(float(lat)), deg_to_e7(float(lon)),
                    landing.approach_alt_m, param1=1.0, param2=float(round(landing.loiter_radius_m))),
        MissionItem(first_seq + 2, MAV_CMD_NAV_LAND, deg_to_e7(landing.lat), deg_to_e7(landing.lon),
                    landing.land_alt_m),
    )


def with_landing(mission: Mission, landing: LandingConfig, frame: LocalFrame) -> Mission:
    """``mission`` with the landing after its last item (the route, and so every safety check, is
    unchanged: the landing is flown only when something sends the vehicle there)."""
    extra = landing_items(landing, frame, len(mission.items))
    return replace(mission, items=mission.items + extra)


def route_items(mission: Mission) -> tuple[MissionItem, ...]:
    """The items that fly the route (from the first waypoint to the target loiter), without a
    home placeholder before them or a landing after them."""
    return mission.items[mission.first_seq:mission.first_seq + len(mission.route_en_m)]
