"""A scripted threat feed: a ground station that sends LAV_TARGET and LAV_THREAT messages.

It stands in for the threat sources a ground crew connects to the bridge's listen link, in the demo
and in tests. It talks MAVLink only (no bridge import), through lavlink's link layer.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from lavlink.mavlink.dialects.lavlink_v20 import (
    LAV_THREAT_ACTION_ADD_OR_UPDATE,
    LAV_THREAT_ACTION_CLEAR_ALL,
    LAV_THREAT_ACTION_REMOVE,
    MAV_COMP_ID_MISSIONPLANNER,
)
from lavlink.mavlink.items import deg_to_e7
from lavlink.mavlink.link import Heartbeat, MavLink
from lavlink.mavlink.signing import SigningConfig

ADD_OR_UPDATE, REMOVE, CLEAR_ALL = LAV_THREAT_ACTION_ADD_OR_UPDATE, LAV_THREAT_ACTION_REMOVE, LAV_THREAT_ACTION_CLEAR_ALL


class ThreatFeed:
    """``udpout`` to a bridge's listen port; ``start()``/``stop()`` or a context manager.

    With ``signing`` (the bridge's key) every frame it sends is signed, as a signed listen link needs.
    """

    def __init__(self, url: str, *, system: int = 250, component: int = MAV_COMP_ID_MISSIONPLANNER,
                 signing: SigningConfig | None = None) -> None:
        self.link = MavLink(url, source_system=system, source_component=component, heartbeat=Heartbeat(),
                            name="feed", signing=signing)
        self.mav = self.link.mav

    def start(self) -> ThreatFeed:
        self.link.start()
        return self

    def stop(self) -> None:
        self.link.close()

    def __enter__(self) -> ThreatFeed:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def threat(self, threat_id: int, lat_deg: float, lon_deg: float, radius_m: float, *, degree: float = 1.0,
               vel_north_mps: float = 0.0, vel_east_mps: float = 0.0, action: int = ADD_OR_UPDATE) -> None:
        self.link.send(self.mav.MAVLink_lav_threat_message(
            int(time.time() * 1e6), threat_id, action, deg_to_e7(lat_deg), deg_to_e7(lon_deg), radius_m, degree,
            vel_north_mps, vel_east_mps))

    def remove(self, threat_id: int) -> None:
        self.threat(threat_id, 0.0, 0.0, 0.0, action=REMOVE)

    def clear(self) -> None:
        self.threat(0, 0.0, 0.0, 0.0, action=CLEAR_ALL)

    def target(self, lat_deg: float, lon_deg: float, alt_m: float, loiter_radius_m: float = 0.0) -> None:
        self.link.send(self.mav.MAVLink_lav_target_message(deg_to_e7(lat_deg), deg_to_e7(lon_deg), alt_m,
                                                           loiter_radius_m))

    def raw(self, msgs: Iterable[object]) -> None:
        """Send arbitrary messages (tests use it for malformed ones)."""
        self.link.send_all(list(msgs))
