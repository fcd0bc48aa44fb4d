"""Bridge settings (``configs/bridge.toml``) as frozen dataclasses, validated field by field.

Security is on by default: the listen link (threat sources, target updates, ground stations) signs
and requires MAVLink 2 signatures, so a bridge needs ``security.key_file`` (``lavlink keygen FILE``)
or an explicit ``security.sign_listen = false`` (which it announces loudly at start). A relative
``key_file``/``state_dir`` in a config file is relative to that file's folder.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from lavlink.plan import METHODS
from lavlink.scenario import REQUIRED, ScenarioError, TableReader, read_toml


@dataclass(frozen=True)
class Ids:
    system: int = 1
    component: int = 195
    vehicle_system: int = 1
    vehicle_component: int = 1


@dataclass(frozen=True)
class PlannerConfig:
    method: str = "efwa-pk"
    n: int = 20
    evaluations: int = 4000
    seed: int = 0
    k: float = 0.5
    unit_m: float = 1000.0
    timeout_s: float = 2.0
    margin_m: float = 250.0
    watchdog_s: float = 10.0        # a planning call still running after this is abandoned (ERROR)


@dataclass(frozen=True)
class MissionConfig:
    autopilot: str = "auto"         # auto: from the vehicle's HEARTBEAT; or ardupilot | px4
    altitude_m: float = 120.0
    acceptance_radius_m: float = 0.0
    loiter_radius_m: float = 300.0
    upload_retries: int = 3
    retry_backoff_s: float = 0.5
    check_interval_s: float = 30.0  # download and compare the vehicle's mission this often (0: never)
    simplify_m: float = 100.0       # drop a coded waypoint within this of a clear straight leg (0: keep all)
    timeout_s: float = 1.5          # mission protocol: wait for an answer (slow radios need more)
    item_timeout_s: float = 0.25    # ... for an item, in a download
    retries: int = 5                # ... waits without progress before a transfer gives up
    hold_guard_s: float = 15.0      # in-place autopilots: hold before writing if the item is this close (s)


@dataclass(frozen=True)
class ReplanConfig:
    debounce_s: float = 0.02
    moved_m: float = 200.0
    off_route_m: float = 1500.0
    horizon_s: float = 600.0
    speed_mps: float = 30.0
    supersede_max_s: float = 2.0   # under a stream of changes, upload a still-safe plan at least this often


@dataclass(frozen=True)
class ThreatLimits:
    max_count: int = 64
    max_radius_m: float = 50_000.0
    max_degree: float = 100.0
    max_speed_mps: float = 400.0


@dataclass(frozen=True)
class AdsbConfig:
    enabled: bool = True
    radius_m: float = 1500.0
    degree: float = 1.0
    stale_s: float = 10.0


@dataclass(frozen=True)
class FenceConfig:
    enabled: bool = True
    mirror: bool = False                # issue 12: copy the threat picture into the vehicle's fence (fence_mirror.py)


@dataclass(frozen=True)
class DeskConfig:
    """Answers to operator tools (issue 12, :mod:`lavlink.bridge.desk`)."""

    answer: bool = True                 # LAV_ACK/LAV_CYCLE for commands, answers to list/status requests
    report_wait_s: float = 120.0        # an accepted command whose cycle has not ended after this: NO_RESULT
    recent_cycles: int = 5              # cycles in a status answer
    request_interval_s: float = 0.2     # list/status requests answered at most this often per requester


@dataclass(frozen=True)
class SecurityConfig:
    key_file: str = ""                  # 32-byte key (lavlink keygen FILE); required while signing is on
    sign_listen: bool = True            # sign and require signatures on the listen link
    sign_vehicle: bool = False          # the same on the vehicle link (the autopilot must hold the key)
    allow_unsigned: bool = False        # accept unsigned frames on signed links too (migration only)
    unsigned_ids: tuple[int, ...] = ()  # message ids accepted unsigned on signed links (e.g. 109 RADIO_STATUS)
    sources: tuple[int, ...] = ()       # system ids allowed to send LAV_THREAT/LAV_TARGET/ADSB_VEHICLE; () = any
    state_dir: str = ""                 # where signing timestamps persist ("": beside the key file)
    local_listen: str = ""              # issue 12: an UNSIGNED second listen link, udpin on 127.0.0.1 only
    max_future_s: float = 60.0          # a signed frame dated further ahead of our clock is refused
    gcs_addresses: tuple[str, ...] = () # "HOST:PORT" the listen link answers from the start (udpin)


@dataclass(frozen=True)
class LimitsConfig:
    source_rate_hz: float = 50.0        # messages per second per listen-link source system ...
    source_burst: int = 100             # ... with bursts up to this many; the rest is dropped, counted
    inbox: int = 10_000                 # messages waiting for the world thread (then dropped, counted)
    mission_items: int = 700            # a plan with more items is not uploaded; fence items beyond ignored
    outcomes_kept: int = 200            # recent cycles kept for snapshot() (memory stays flat)
    peers: int = 16                     # udpin: peer addresses answered at most
    area_km: float = 500.0              # positions farther than this from home are refused and counted


@dataclass(frozen=True)
class TargetConfig:
    lat: float
    lon: float
    alt_m: float = 120.0
    loiter_radius_m: float = 300.0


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

    def __post_init__(self) -> None:
        if self.planner.watchdog_s <= self.planner.timeout_s:
            raise ScenarioError("<bridge config>", "planner.watchdog_s", f"a number > planner.timeout_s "
                                f"({self.planner.timeout_s})", self.planner.watchdog_s)


def unsigned_config(config: BridgeConfig) -> BridgeConfig:
    """``config`` with signing off on both links: for tests and demos on 127.0.0.1 only (the bridge
    warns loudly at start)."""
    return replace(config, security=replace(config.security, sign_listen=False, sign_vehicle=False))


_CHOICES = {("planner", "method"): METHODS, ("mission", "autopilot"): ("auto", "ardupilot", "px4")}
_POSITIVE = {("planner", "n"), ("planner", "evaluations"), ("planner", "unit_m"), ("planner", "timeout_s"),
             ("mission", "altitude_m"), ("mission", "loiter_radius_m"), ("mission", "timeout_s"),
             ("mission", "item_timeout_s"), ("replan", "moved_m"),
             ("replan", "off_route_m"), ("replan", "horizon_s"), ("replan", "speed_mps"),
             ("threats", "max_count"), ("threats", "max_radius_m"), ("threats", "max_degree"),
             ("threats", "max_speed_mps"), ("adsb", "radius_m"), ("adsb", "degree"), ("adsb", "stale_s"),
             ("ids", "system"), ("ids", "component"), ("ids", "vehicle_system"), ("planner", "watchdog_s"),
             ("limits", "source_rate_hz"), ("limits", "source_burst"), ("limits", "inbox"),
             ("limits", "mission_items"), ("limits", "outcomes_kept"), ("limits", "peers"), ("limits", "area_km"),
             ("desk", "report_wait_s"), ("desk", "recent_cycles"), ("security", "max_future_s")}
_RANGES = {("planner", "k"): (0.0, 1.0), ("limits", "area_km"): (None, 1500.0), ("target", "lat"): (-90.0, 90.0),
           ("target", "lon"): (-180.0, 180.0),
           ("ids", "system"): (1, 255), ("ids", "component"): (0, 255), ("ids", "vehicle_system"): (1, 255),
           ("ids", "vehicle_component"): (0, 255), ("security", "sources"): (1, 255),
           ("security", "unsigned_ids"): (0, 16_777_215)}


def _section(source: str, name: str, cls: type, table: Any) -> Any:
    """Build dataclass ``cls`` from one TOML table, each field checked against its default's type."""
    reader = TableReader(source, name, table)
    known = {f.name for f in fields(cls)}
    for key in table:
        if key not in known:
            raise ScenarioError(source, f"{name}.{key}", f"one of the keys {', '.join(sorted(known))}")
    values: dict[str, Any] = {}
    for f in fields(cls):
        default = REQUIRED if f.default is MISSING else f.default
        if f.name not in table and default is not REQUIRED:
            continue
        key = (name, f.name)
        kind = f.type if isinstance(f.type, str) else f.type.__name__
        lo_hi = _RANGES.get(key, (None, None))
        if kind == "bool":
            value = reader.value(f.name, default)
            if not isinstance(value, bool):
                raise ScenarioError(source, reader.name(f.name), "true or false", value)
        elif kind == "int":
            value = reader.integer(f.name, default, minimum=lo_hi[0] if lo_hi[0] is not None else
                                   (1 if key in _POSITIVE else 0))
            if lo_hi[1] is not None and value > lo_hi[1]:
                raise ScenarioError(source, reader.name(f.name), f"an integer <= {lo_hi[1]}", value)
        elif kind == "tuple[int, ...]":
            value = reader.value(f.name, default)
            lo, hi = lo_hi
            if not isinstance(value, (list, tuple)) or not all(
                    isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi for v in value):
                raise ScenarioError(source, reader.name(f.name), f"a list of integers {lo}..{hi}", value)
            value = tuple(value)
        elif kind == "tuple[str, ...]":
            value = reader.value(f.name, default)
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
                raise ScenarioError(source, reader.name(f.name), "a list of strings", value)
            value = tuple(value)
            if key == ("security", "gcs_addresses"):
                _check_addresses(source, reader.name(f.name), value)
        elif kind == "float":
            value = reader.number(f.name, default, positive=key in _POSITIVE, minimum=lo_hi[0],
                                  maximum=lo_hi[1])
            if key not in _POSITIVE and lo_hi[0] is None and value < 0:
                raise ScenarioError(source, reader.name(f.name), "a number >= 0", value)
        else:
            value = reader.string(f.name, default, choices=_CHOICES.get(key))
        values[f.name] = value
    return cls(**values)


def _check_addresses(source: str, name: str, values: tuple[str, ...]) -> None:
    from lavlink.mavlink.transport import LinkError, parse_host_port

    for text in values:
        try:
            parse_host_port(text)
        except LinkError:
            raise ScenarioError(source, name, "a list of \"HOST:PORT\" strings (port 1..65535)", text) from None


_SECTIONS = {"ids": Ids, "planner": PlannerConfig, "mission": MissionConfig, "replan": ReplanConfig,
             "threats": ThreatLimits, "adsb": AdsbConfig, "fence": FenceConfig, "security": SecurityConfig,
             "limits": LimitsConfig, "desk": DeskConfig}


def parse_bridge_config(data: dict[str, Any], source: str = "<bridge config>") -> BridgeConfig:
    for key in data:
        if key not in (*_SECTIONS, "target"):
            raise ScenarioError(source, key, f"one of the tables {', '.join([*_SECTIONS, 'target'])}")
    parts = {name: _section(source, name, cls, data.get(name, {})) for name, cls in _SECTIONS.items()}
    target = _section(source, "target", TargetConfig, data["target"]) if "target" in data else None
    return BridgeConfig(**parts, target=target)


def load_bridge_config(path: str | Path | None) -> BridgeConfig:
    """The settings in ``path``, or the defaults when ``path`` is None."""
    if path is None:
        return BridgeConfig()
    config = parse_bridge_config(read_toml(path), str(path))
    sec = config.security
    base = Path(path).resolve().parent
    resolved = {k: str(base / v) for k, v in (("key_file", sec.key_file), ("state_dir", sec.state_dir))
                if v and not Path(v).expanduser().is_absolute()}
    return replace(config, security=replace(sec, **resolved)) if resolved else config
