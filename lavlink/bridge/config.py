"""Bridge settings (``configs/bridge.toml``): frozen dataclasses whose fields carry their rules.

Each field is declared once, with its default, its type and what its value must satisfy
(:func:`lavlink.foundations.settings.setting`); :func:`parse_bridge_config` is
:func:`lavlink.foundations.settings.build` over :class:`BridgeConfig`, which refuses a bad file with one line
naming the file, the field, what was expected and what it got.

Security is on by default: the listen link (threat sources, target updates, ground stations) signs
and requires MAVLink 2 signatures, so a bridge needs ``security.key_file`` (``lavlink keygen FILE``)
or an explicit ``security.sign_listen = false`` (which it announces loudly at start). A relative
``key_file``/``state_dir`` in a config file is relative to that file's folder.

State files (the signing timestamps, the threat picture ``world.json``) go to ``security.state_dir``;
a settings file that names none puts them in the user's state directory
(:func:`default_state_dir`: ``$XDG_STATE_HOME/lavlink/KEY-HASH``, by default under
``~/.local/state``), never the working directory. The bridge says where at start.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import MAV_COMP_ID_AUTOPILOT1, MAV_COMP_ID_PATHPLANNER
from lavlink.mission.landing import LandingConfig
from lavlink.plan import METHODS
from lavlink.foundations.settings import ConfigError, build, read_toml, setting

AUTOPILOTS = ("auto", "ardupilot", "px4")


def _host_ports(values: tuple[str, ...]) -> str | None:
    from lavlink.mavlink.transport import LinkError, parse_host_port

    for text in values:
        try:
            parse_host_port(text)
        except LinkError:
            return 'a list of "HOST:PORT" strings (port 1..65535)'
    return None


@dataclass(frozen=True)
class Ids:
    system: int = setting(1, ge=1, le=255)
    component: int = setting(MAV_COMP_ID_PATHPLANNER, ge=0, le=255)
    vehicle_system: int = setting(1, ge=1, le=255)
    vehicle_component: int = setting(MAV_COMP_ID_AUTOPILOT1, ge=0, le=255)


@dataclass(frozen=True)
class PlannerConfig:
    method: str = setting("efwa-pk", choices=METHODS)
    n: int = setting(20, ge=1)
    evaluations: int = setting(4000, ge=1)
    seed: int = setting(0, ge=0)
    k: float = setting(0.5, ge=0.0, le=1.0)
    unit_m: float = setting(1000.0, gt=0)
    timeout_s: float = setting(2.0, gt=0)
    margin_m: float = setting(250.0, ge=0)
    watchdog_s: float = setting(10.0, gt=0)     # a planning call still running after this is abandoned (ERROR)


@dataclass(frozen=True)
class MissionConfig:
    autopilot: str = setting("auto", choices=AUTOPILOTS)   # auto: from the vehicle's HEARTBEAT
    altitude_m: float = setting(120.0, gt=0)
    acceptance_radius_m: float = setting(0.0, ge=0)
    loiter_radius_m: float = setting(300.0, gt=0)
    upload_retries: int = setting(3, ge=0)
    retry_backoff_s: float = setting(0.5, ge=0)
    check_interval_s: float = setting(30.0, ge=0)  # download and compare the vehicle's mission this often (0: never)
    simplify_m: float = setting(100.0, ge=0)       # drop a coded waypoint within this of a clear straight leg (0: keep all)
    timeout_s: float = setting(1.5, gt=0)          # mission protocol: wait for an answer (slow radios need more)
    item_timeout_s: float = setting(0.25, gt=0)    # ... for an item, in a download
    retries: int = setting(5, ge=0)                # ... waits without progress before a transfer gives up
    hold_guard_s: float = setting(15.0, ge=0)      # in-place autopilots: hold before writing if the item is this close (s)
    landing: LandingConfig | None = None           # [mission.landing]: appended for a PX4 that requires one


@dataclass(frozen=True)
class ReplanConfig:
    debounce_s: float = setting(0.02, ge=0)
    moved_m: float = setting(200.0, gt=0)
    off_route_m: float = setting(1500.0, gt=0)
    horizon_s: float = setting(600.0, gt=0)
    speed_mps: float = setting(30.0, gt=0)
    supersede_max_s: float = setting(2.0, ge=0)    # under a stream of changes, upload a still-safe plan at least this often


@dataclass(frozen=True)
class ThreatLimits:
    max_count: int = setting(64, ge=1)
    max_radius_m: float = setting(50_000.0, gt=0)
    max_degree: float = setting(100.0, gt=0)
    max_speed_mps: float = setting(400.0, gt=0)


@dataclass(frozen=True)
class AdsbConfig:
    enabled: bool = True
    radius_m: float = setting(1500.0, gt=0)
    degree: float = setting(1.0, gt=0)
    stale_s: float = setting(10.0, gt=0)


@dataclass(frozen=True)
class FenceConfig:
    enabled: bool = True
    mirror: bool = False                # copy the threat picture into the vehicle's fence (fence_mirror.py)


@dataclass(frozen=True)
class ZonesConfig:
    """Polygon no-fly zones and the operating area (:mod:`lavlink.bridge.zones`)."""

    max_count: int = setting(200, ge=1)             # zones held at most (the fence's and the operators')
    max_vertices: int = setting(100, ge=3, le=1000)  # vertices of one polygon at most


@dataclass(frozen=True)
class DeskConfig:
    """Answers to operator tools (:mod:`lavlink.bridge.desk`)."""

    answer: bool = True                 # LAV_ACK/LAV_CYCLE for commands, answers to list/status requests
    report_wait_s: float = setting(120.0, gt=0)     # an accepted command whose cycle has not ended after this: NO_RESULT
    recent_cycles: int = setting(5, ge=1)           # cycles in a status answer
    request_interval_s: float = setting(0.2, ge=0)  # list/status requests answered at most this often per requester


@dataclass(frozen=True)
class SecurityConfig:
    key_file: str = ""                  # 32-byte key (lavlink keygen FILE); required while signing is on
    sign_listen: bool = True            # sign and require signatures on the listen link
    sign_vehicle: bool = False          # the same on the vehicle link (the autopilot must hold the key)
    allow_unsigned: bool = False        # accept unsigned frames on signed links too (migration only)
    # message ids accepted unsigned on signed links (e.g. 109 RADIO_STATUS)
    unsigned_ids: tuple[int, ...] = setting((), ge=0, le=16_777_215)
    # system ids allowed to send LAV_THREAT/LAV_TARGET/ADSB_VEHICLE; () = any
    sources: tuple[int, ...] = setting((), ge=1, le=255)
    state_dir: str = ""                 # where state files persist ("": load_bridge_config's default_state_dir)
    local_listen: str = ""              # an UNSIGNED second listen link, udpin on 127.0.0.1 only
    max_future_s: float = setting(60.0, gt=0)       # a signed frame dated further ahead of our clock is refused
    # "HOST:PORT" the listen link answers from the start (udpin)
    gcs_addresses: tuple[str, ...] = setting((), check=_host_ports)


@dataclass(frozen=True)
class LimitsConfig:
    source_rate_hz: float = setting(50.0, gt=0)     # messages per second per listen-link source system ...
    source_burst: int = setting(100, ge=1)          # ... with bursts up to this many; the rest is dropped, counted
    inbox: int = setting(10_000, ge=1)              # messages waiting for the world thread (then dropped, counted)
    mission_items: int = setting(700, ge=1)         # a plan with more items is not uploaded; fence items beyond ignored
    outcomes_kept: int = setting(200, ge=1)         # recent cycles kept for snapshot() (memory stays flat)
    peers: int = setting(16, ge=1)                  # udpin: peer addresses answered at most
    area_km: float = setting(500.0, gt=0, le=1500.0)  # positions farther than this from home are refused and counted


@dataclass(frozen=True)
class TargetConfig:
    lat: float = setting(ge=-90.0, le=90.0)
    lon: float = setting(ge=-180.0, le=180.0)
    alt_m: float = setting(120.0, ge=0)
    loiter_radius_m: float = setting(300.0, ge=0)


def _lat_lon(value: tuple[float, ...]) -> str | None:
    if value and (len(value) != 2 or not -90.0 <= value[0] <= 90.0 or not -180.0 <= value[1] <= 180.0):
        return "[lat, lon] in degrees (latitude -90..90, longitude -180..180)"
    return None


@dataclass(frozen=True)
class VehicleConfig:
    """One ``[[vehicle]]`` table: a vehicle of the fleet and what is its own. Unset values come from
    the shared settings (``--target``/``[target]``, ``mission.altitude_m``, ``mission.loiter_radius_m``)."""

    system: int = setting(ge=1, le=255)                  # the autopilot's system id (SYSID_THISMAV, MAV_SYS_ID)
    component: int = setting(MAV_COMP_ID_AUTOPILOT1, ge=1, le=255)
    link: int = setting(0, ge=0)                         # which --vehicle link it is on (1 = the first); 0: any
    target: tuple[float, ...] = setting((), check=_lat_lon)   # [lat, lon]
    altitude_m: float | None = setting(None, gt=0)       # its cruise altitude above home
    priority: int = setting(0, ge=-1000, le=1000)        # higher plans first; the others give way to it
    loiter_radius_m: float | None = setting(None, gt=0)  # its loiter at the target


def _distinct_systems(vehicles: tuple[VehicleConfig, ...]) -> str | None:
    seen: set[int] = set()
    for v in vehicles:
        if v.system in seen:
            return f"one [[vehicle]] table per system id (system {v.system} appears twice)"
        seen.add(v.system)
    return None


@dataclass(frozen=True)
class FleetConfig:
    """Several vehicles on one bridge (:mod:`lavlink.bridge.fleet`)."""

    max_vehicles: int = setting(16, ge=1, le=255)        # a vehicle beyond this is refused (one log line)
    discover: bool = True                                # an autopilot HEARTBEAT on a vehicle link adds a vehicle
    separation_m: float = setting(300.0, ge=0)           # horizontal separation kept at every moment of the horizon
    plan_margin_m: float = setting(30.0, ge=0)           # plans keep this much more, so that the next prediction finds them clear
    vertical_separation_m: float = setting(100.0, gt=0)  # cruise altitudes this far apart need no horizontal separation
    speed_uncertainty: float = setting(0.02, ge=0, le=0.5)   # the buffer: +/- this fraction of each speed, times look-ahead ...
    buffer_max_m: float = setting(200.0, ge=0)           # ... up to this (predictions are renewed every check_interval_s)
    check_interval_s: float = setting(1.0, gt=0)         # the predicted separation is re-checked this often


@dataclass(frozen=True)
class BridgeConfig:
    ids: Ids = field(default_factory=Ids)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    replan: ReplanConfig = field(default_factory=ReplanConfig)
    threats: ThreatLimits = field(default_factory=ThreatLimits)
    adsb: AdsbConfig = field(default_factory=AdsbConfig)
    fence: FenceConfig = field(default_factory=FenceConfig)
    security: SecurityConfig = field(default_factory=SecurityConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    target: TargetConfig | None = None
    desk: DeskConfig = field(default_factory=DeskConfig)
    fleet: FleetConfig = field(default_factory=FleetConfig)
    vehicle: tuple[VehicleConfig, ...] = setting((), check=_distinct_systems)
    zones: ZonesConfig = field(default_factory=ZonesConfig)

    def __post_init__(self) -> None:
        if len(self.vehicle) > self.fleet.max_vehicles:
            raise ConfigError("<bridge config>", "vehicle", f"at most fleet.max_vehicles = {self.fleet.max_vehicles} "
                              "[[vehicle]] tables", len(self.vehicle))
        if self.planner.watchdog_s <= self.planner.timeout_s:
            raise ConfigError("<bridge config>", "planner.watchdog_s", f"a number > planner.timeout_s "
                              f"({self.planner.timeout_s})", self.planner.watchdog_s)


def unsigned_config(config: BridgeConfig) -> BridgeConfig:
    """``config`` with signing off on both links: for tests and demos on 127.0.0.1 only (the bridge
    warns loudly at start)."""
    return replace(config, security=replace(config.security, sign_listen=False, sign_vehicle=False))


def parse_bridge_config(data: dict[str, Any], source: str = "<bridge config>") -> BridgeConfig:
    """The settings of a parsed TOML file (``source`` names it in errors)."""
    try:
        config: BridgeConfig = build(BridgeConfig, data, source, keys_are="table")
    except ConfigError as exc:
        if exc.source != "<bridge config>":
            raise
        raise ConfigError(source, exc.field_name, exc.expected, exc.got) from None   # a rule across sections
    return config


def default_state_dir(key_file: str) -> Path:
    """The user's state folder for a bridge signing with ``key_file``: under systemd's
    ``$STATE_DIRECTORY`` (a unit's ``StateDirectory=``), else the XDG base directory rules'
    ``$XDG_STATE_HOME/lavlink``, else ``~/.local/state/lavlink``; one folder per key file, so that
    two bridges with keys of the same name keep apart."""
    systemd = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
    root = Path(systemd) if systemd else \
        Path(os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state") / "lavlink"
    if not key_file:
        return root / "unsigned"
    key = Path(key_file).expanduser().resolve()
    return root / f"{key.stem}-{hashlib.sha256(str(key).encode()).hexdigest()[:8]}"


def load_bridge_config(path: str | Path | None) -> BridgeConfig:
    """The settings in ``path``, or the defaults when ``path`` is None; state files in the user's
    state folder unless the file names ``security.state_dir``."""
    config = BridgeConfig() if path is None else parse_bridge_config(read_toml(path), str(path))
    sec = config.security
    base = Path(path).resolve().parent if path is not None else Path.cwd()
    resolved = {k: str(base / v) for k, v in (("key_file", sec.key_file), ("state_dir", sec.state_dir))
                if v and not Path(v).expanduser().is_absolute()}
    if not sec.state_dir:
        resolved["state_dir"] = str(default_state_dir(resolved.get("key_file", sec.key_file)))
    return replace(config, security=replace(sec, **resolved))
