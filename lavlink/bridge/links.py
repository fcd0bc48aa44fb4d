"""The bridge's links as its config asks for them: one per ``--vehicle`` URL, the listen link, signing.

- **Signing**: the listen link signs and requires MAVLink 2 signatures unless the config turns it
  off (``security.sign_listen``; a bridge without ``security.key_file`` refuses to start, naming the
  setting); the vehicle links optionally (``security.sign_vehicle``). Each signed link keeps its own
  replay-protection state file (``listen``, ``vehicle``, ``vehicle2``, …).
- The first vehicle link is named ``vehicle`` (as a single-vehicle bridge's always was), the next
  ``vehicle2``, ``vehicle3``, ….
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

from lavlink.bridge.config import BridgeConfig
from lavlink.foundations.settings import ConfigError
from lavlink.mavlink.dialects.lavlink_v20 import MAV_AUTOPILOT_INVALID, MAV_STATE_ACTIVE, MAV_TYPE_ONBOARD_CONTROLLER
from lavlink.mavlink.link import Heartbeat, MavLink
from lavlink.mavlink.signing import SigningConfig, SigningKeyError, load_key, state_file_for
from lavlink.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)

LISTEN_LINK_ID, VEHICLE_LINK_ID = 1, 2      # MAVLink 2 signing link ids; vehicle link i gets 2 + i
HEARTBEAT = Heartbeat(type=MAV_TYPE_ONBOARD_CONTROLLER, autopilot=MAV_AUTOPILOT_INVALID, system_status=MAV_STATE_ACTIVE)


def vehicle_link_name(index: int) -> str:
    return "vehicle" if index == 0 else f"vehicle{index + 1}"


def signing_config(config: BridgeConfig, which: str) -> SigningConfig | None:
    """The signing of link ``which`` ("listen", or a vehicle link's name), or None, announced in the log."""
    sec = config.security
    listen = which == "listen"
    setting = "security.sign_listen" if listen else "security.sign_vehicle"
    if not (sec.sign_listen if listen else sec.sign_vehicle):
        if listen:
            log.warning("SECURITY: MAVLink signing is OFF on the listen link (%s = false): anyone who can "
                        "reach it can inject threats and targets%s. Not for flight.", setting,
                        "" if sec.sources else " from any system id")
        elif which == "vehicle":
            log.info("the vehicle link is not signed (%s = false)", setting)
        return None
    if not sec.key_file:
        raise ConfigError("bridge config", "security.key_file",
                          f"a signing key file, because {setting} is on (the listen link signs by default): "
                          "create one with `lavlink keygen FILE`, or set "
                          f"{setting} = false to run that link unsigned (not for flight)")
    path = Path(sec.key_file).expanduser()
    try:
        key = load_key(path)
    except SigningKeyError as exc:
        raise ConfigError("bridge config", "security.key_file", "a 32-byte key file of mode 0600", str(exc)) from exc
    if sec.allow_unsigned:
        log.warning("SECURITY: security.allow_unsigned = true: the %s link also accepts UNSIGNED frames", which)
    link_id = LISTEN_LINK_ID if listen else VEHICLE_LINK_ID + (0 if which == "vehicle" else int(which[7:]) - 1)
    return SigningConfig(key, sign_outgoing=True, allow_unsigned_ids=frozenset(sec.unsigned_ids),
                         allow_all_unsigned=sec.allow_unsigned, max_future_s=sec.max_future_s,
                         state_file=state_file_for(path, which, sec.state_dir), link_id=link_id)


def bridge_links(config: BridgeConfig, vehicle_urls: Sequence[str], listen_url: str,
                 tlog: TlogWriter | None) -> tuple[list[MavLink], MavLink]:
    """(the vehicle links, the listen link), made but not started. Received frames are logged by
    the world thread, in processing order; sent ones by the links."""
    if not vehicle_urls:
        raise ConfigError("command line", "--vehicle", "at least one vehicle link URL")
    ids, lim = config.ids, config.limits
    vehicles = [MavLink(url, source_system=ids.system, source_component=ids.component, heartbeat=HEARTBEAT, tlog=tlog,
                        tlog_received=False, name=vehicle_link_name(i),
                        signing=signing_config(config, vehicle_link_name(i)), max_peers=lim.peers)
                for i, url in enumerate(vehicle_urls)]
    listen = MavLink(listen_url, source_system=ids.system, source_component=ids.component, heartbeat=HEARTBEAT,
                     tlog=tlog, tlog_received=False, name="listen", signing=signing_config(config, "listen"),
                     max_peers=lim.peers, answer=config.security.gcs_addresses)
    return vehicles, listen
