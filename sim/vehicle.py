"""The SITL vehicle: a fixed-wing that stands in for the air vehicle in tests and in the demo.

It starts airborne over home, in AUTO with an empty mission, loitering. It heartbeats at 1 Hz,
streams GLOBAL_POSITION_INT (5 Hz by default; SET_MESSAGE_INTERVAL honoured), answers
MAV_CMD_REQUEST_MESSAGE (HOME_POSITION, AUTOPILOT_VERSION, GLOBAL_POSITION_INT), runs the mission
server of :mod:`lavlink.mavlink.transfer` (ArduPilot flavour: seq 0 is home; PX4 flavour: it is
not), flies the accepted mission from its current item at constant speed with a bounded turn rate,
reports MISSION_CURRENT (1 Hz and on change) and MISSION_ITEM_REACHED, loiters at LOITER_UNLIM and
after the last item, and acknowledges every command with COMMAND_ACK.

:class:`FlightModel` is the deterministic part (fixed 50 ms steps of simulated time; the same
missions given at the same steps give the same flight). :class:`SitlVehicle` wraps it with a link
and one simulation thread; simulated time runs ``speedup`` times faster than the wall clock, while
the mission protocol's timeouts stay in wall time (the peer's clock is a wall clock).

Run ``python -m sim.vehicle --listen udpin:127.0.0.1:14560``; in-process, use
``SitlVehicle(VehicleOptions(...)).start()`` … ``.stop()`` (or the ``sitl_vehicle`` pytest fixture).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pymap3d

from lavlink.mavlink.items import (
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MissionItem,
    MissionType,
    deg_to_e7,
)
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import MissionServer, PlanAccepted, PlanCleared, TransferConfig
from lavlink.mavlink.worker import Worker
from lavlink.security import SigningConfig

log = logging.getLogger(__name__)

GRAVITY = 9.80665
STEP_S = 0.05  # simulated seconds per model step
MAV_TYPE_FIXED_WING = 1
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_ACTIVE = 4
ARDUPLANE_MODE_AUTO = 10
PX4_MODE_AUTO_MISSION = (4 << 16) | (4 << 24)  # main mode AUTO, sub mode MISSION
MSG_GLOBAL_POSITION_INT = 33
MSG_AUTOPILOT_VERSION = 148
MSG_HOME_POSITION = 242
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 0, 2, 3, 4
MISSION_STATE_NO_MISSION, MISSION_STATE_ACTIVE, MISSION_STATE_COMPLETE = 1, 3, 5
# MISSION_FLOAT | MISSION_INT | COMMAND_INT | MAVLINK2 | MISSION_FENCE
CAPABILITIES = 1 | 4 | 8 | 8192 | 16384
_NAV_COMMANDS = range(16, 96)
_RELATIVE_FRAMES = {3, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_SUPPORTED_FRAMES = {MAV_FRAME_GLOBAL, 2, 3, MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True)
class VehicleOptions:
    """Everything the SITL vehicle can be told (the command line maps onto this)."""

    listen: str = "udpin:127.0.0.1:0"
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)  # lat deg, lon deg, alt m AMSL
    speed_mps: float = 20.0
    speedup: float = 1.0
    autopilot: str = "ardupilot"  # or "px4"
    sysid: int = 1
    compid: int = 1
    log: Path | None = None  # tlog of everything the vehicle sent and received
    start_alt_m: float = 100.0  # above home
    loiter_radius_m: float = 80.0
    bank_deg: float = 30.0  # bounds the turn rate: g tan(bank) / speed
    climb_mps: float = 5.0
    position_rate_hz: float = 5.0
    capacity: int = 700
    set_current_command: bool = True  # False: refuse MAV_CMD_DO_SET_MISSION_CURRENT (UNSUPPORTED)
    signing_key: bytes | None = field(default=None, repr=False)  # MAVLink 2 signing: sign, require signatures
    transfer: TransferConfig = field(default_factory=TransferConfig)

    def __post_init__(self) -> None:
        if self.autopilot not in ("ardupilot", "px4"):
            raise ValueError(f"autopilot must be ardupilot or px4, not {self.autopilot!r}")
        if self.speed_mps <= 0 or self.speedup <= 0 or not 0 < self.bank_deg < 80:
            raise ValueError("speed, speedup and bank must be positive (bank < 80 deg)")

    @property
    def home_seq0(self) -> bool:
        return self.autopilot == "ardupilot"


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class _Nav:
    """A mission item as the model flies it: a point in east/north/up metres around home."""

    seq: int
    kind: str  # "waypoint", "loiter", "skip"
    east_m: float
    north_m: float
    up_m: float
    radius_m: float
    clockwise: bool


class FlightModel:
    """Deterministic kinematic fixed-wing: constant speed, bounded turn rate, bounded climb."""

    def __init__(self, options: VehicleOptions) -> None:
        self.options = options
        self.turn_rate_rps = GRAVITY * math.tan(math.radians(options.bank_deg)) / options.speed_mps
        self.turn_radius_m = options.speed_mps / self.turn_rate_rps
        self.time_s = 0.0
        self.east_m, self.north_m, self.up_m = options.loiter_radius_m, 0.0, options.start_alt_m
        self.heading_rad = math.pi  # southward on the east side: clockwise around home
        self._nav: tuple[_Nav, ...] = ()
        self._first = 0
        self.current = 0
        self.total = 0
        self.complete = False
        self._arrived = False  # reached the current loiter (report once)
        self._hold = _Nav(-1, "loiter", 0.0, 0.0, options.start_alt_m, options.loiter_radius_m, True)

    # -- mission --
    def set_mission(self, items: Sequence[MissionItem]) -> None:
        """A newly accepted mission. The current index is kept (as ArduPilot does in AUTO), clamped."""
        first = 1 if self.options.home_seq0 else 0
        nav = tuple(self._to_nav(it) for it in items)
        had = bool(self._nav)
        self._nav, self._first, self.total = nav, first, len(items)
        self.complete = False
        self._arrived = False
        if len(nav) <= first:
            self._nav = ()
            self.current = 0
            self._hold = self._hold_here()
            return
        self.current = min(max(self.current if had else first, first), len(nav) - 1)
        self._skip_non_nav()

    def set_current(self, seq: int) -> bool:
        if not self._nav or not self._first <= seq < len(self._nav):
            return False
        self.current, self.complete, self._arrived = seq, False, False
        self._skip_non_nav()
        return True

    def _hold_here(self) -> _Nav:
        return _Nav(-1, "loiter", self.east_m, self.north_m, self.up_m, self.options.loiter_radius_m, True)

    def _to_nav(self, it: MissionItem) -> _Nav:
        lat0, lon0, alt0 = self.options.home
        up = it.alt_m if it.frame in _RELATIVE_FRAMES else it.alt_m - alt0
        if it.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return _Nav(it.seq, "loiter", 0.0, 0.0, self.up_m, self.options.loiter_radius_m, True)
        if it.command not in _NAV_COMMANDS or it.frame == 2:
            return _Nav(it.seq, "skip", 0.0, 0.0, 0.0, 0.0, True)
        east, north, _ = pymap3d.geodetic2enu(it.lat_deg, it.lon_deg, alt0, lat0, lon0, alt0)
        if it.command == MAV_CMD_NAV_LOITER_UNLIM:
            radius = abs(it.param3) or self.options.loiter_radius_m
            return _Nav(it.seq, "loiter", float(east), float(north), up, max(radius, self.turn_radius_m), it.param3 >= 0)
        # other NAV commands (takeoff, land, loiter turns/time) are flown as waypoints
        return _Nav(it.seq, "waypoint", float(east), float(north), up, max(it.param2, self.turn_radius_m), True)

    def _skip_non_nav(self) -> None:
        for _ in range(len(self._nav)):
            if self._nav[self.current].kind != "skip" or self.current == len(self._nav) - 1:
                return
            self.current += 1

    @property
    def target(self) -> _Nav:
        if not self._nav:
            return self._hold
        nav = self._nav[self.current]
        return nav if nav.kind != "skip" else self._hold

    # -- dynamics --
    def step(self) -> list[int]:
        """Advance STEP_S of simulated time; returns the seqs reached during it."""
        reached: list[int] = []
        tgt = self.target
        de, dn = tgt.east_m - self.east_m, tgt.north_m - self.north_m
        dist = math.hypot(de, dn)
        loiter = tgt.kind == "loiter" or self.complete
        if loiter:
            # vector field: straight in from far away, tangent on the circle (clockwise +)
            theta = math.atan2(-de, -dn)  # bearing from centre to vehicle
            sign = 1.0 if tgt.clockwise else -1.0
            desired = theta + sign * (math.pi / 2 + math.atan(2.0 * (dist - tgt.radius_m) / tgt.radius_m))
            if not self._arrived and dist <= tgt.radius_m * 1.05 and tgt.seq >= 0 and not self.complete:
                self._arrived = True
                reached.append(tgt.seq)
        else:
            desired = math.atan2(de, dn)
            if dist <= tgt.radius_m:
                reached.append(tgt.seq)
                self._advance()
        limit = self.turn_rate_rps * STEP_S
        self.heading_rad = _wrap(self.heading_rad + max(-limit, min(limit, _wrap(desired - self.heading_rad))))
        v = self.options.speed_mps
        self.east_m += v * math.sin(self.heading_rad) * STEP_S
        self.north_m += v * math.cos(self.heading_rad) * STEP_S
        climb = self.options.climb_mps * STEP_S
        self.up_m += max(-climb, min(climb, tgt.up_m - self.up_m))
        self.time_s += STEP_S
        return reached

    def _advance(self) -> None:
        if self.current + 1 < len(self._nav):
            self.current += 1
            self._arrived = False
            self._skip_non_nav()
        else:
            # end of mission: orbit the last point, staying on the last item
            last = self._nav[self.current]
            self._nav = self._nav[:-1] + (_Nav(last.seq, "loiter", last.east_m, last.north_m, last.up_m, self.options.loiter_radius_m, True),)
            self._arrived = True
            self.complete = True

    def geodetic(self) -> tuple[float, float, float]:
        """(lat deg, lon deg, altitude above home m)."""
        lat0, lon0, alt0 = self.options.home
        lat, lon, _ = pymap3d.enu2geodetic(self.east_m, self.north_m, 0.0, lat0, lon0, alt0)
        return float(lat), float(lon), self.up_m


class SitlVehicle:
    """The SITL vehicle with its link and its one simulation thread (the owner of both)."""

    def __init__(self, options: VehicleOptions | None = None) -> None:
        self.options = options or VehicleOptions()
        o = self.options
        self.model = FlightModel(o)
        signing = SigningConfig(o.signing_key) if o.signing_key is not None else None
        self.link = MavLink(o.listen, source_system=o.sysid, source_component=o.compid, heartbeat=None, tlog=o.log, name="sitl",
                            signing=signing)
        self.mav = self.link.mav
        self.server = MissionServer(config=o.transfer, mav=self.mav, capacity=o.capacity, validate=self._validate)
        self._lock = threading.Condition()  # guards the model and the records below; notified each cycle
        self._reached: list[int] = []
        self._worker = Worker(self._run, "sitl-sim")
        self._position_interval_s = 1.0 / o.position_rate_hz
        self._next: dict[str, float] = {"heartbeat": 0.0, "position": 0.0, "current": 0.0}
        self._last_current: int | None = None
        self._handlers: dict[str, Callable[[Any], None]] = {
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "MISSION_SET_CURRENT": self._on_mission_set_current,
        }

    # -- lifetime --
    def start(self) -> SitlVehicle:
        self.link.start()
        self._sub = self.link.subscribe()
        self._worker.start()
        log.info("SITL vehicle %d (%s) listening on %s", self.options.sysid, self.options.autopilot, self.listen_url)
        return self

    def stop(self) -> None:
        self._worker.stop()
        self.link.close()

    @property
    def running(self) -> bool:
        return self._worker.alive

    def reboot(self) -> None:
        """Lose what an autopilot reboot loses: the mission (a transfer in progress too), the current
        item, the flight state (back to the start over home). The link and its port stay; simulated
        time runs on, so the flight does not fast-forward."""
        with self._lock:
            o = self.options
            sim_time = self.model.time_s
            self.model = FlightModel(o)
            self.model.time_s = sim_time
            self.server = MissionServer(config=o.transfer, mav=self.mav, capacity=o.capacity, validate=self._validate)
            self._reached.clear()
            self._next = {k: sim_time for k in self._next}
            self._last_current = None
            self._position_interval_s = 1.0 / o.position_rate_hz
        log.info("SITL vehicle %d rebooted", o.sysid)

    def __enter__(self) -> SitlVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- the handle --
    @property
    def port(self) -> int:
        return self.link.local_address[1]

    @property
    def listen_url(self) -> str:
        host, port = self.link.local_address
        return f"udpin:{host}:{port}"

    @property
    def url(self) -> str:
        """What a ground station connects to (pymavlink form; MAVSDK: ``udpout://…``)."""
        host, port = self.link.local_address
        return f"udpout:{host}:{port}"

    @property
    def mavsdk_url(self) -> str:
        """The same, as MAVSDK spells it."""
        host, port = self.link.local_address
        return f"udpout://{host}:{port}"

    def mission(self, mission_type: MissionType = MissionType.MISSION) -> tuple[MissionItem, ...]:
        with self._lock:
            return self.server.plan(mission_type)

    def position(self) -> tuple[float, float, float]:
        """(lat deg, lon deg, altitude above home m)."""
        with self._lock:
            return self.model.geodetic()

    def reached(self) -> list[int]:
        with self._lock:
            return list(self._reached)

    def current_seq(self) -> int:
        with self._lock:
            return self.model.current

    @property
    def sim_time_s(self) -> float:
        with self._lock:
            return self.model.time_s

    def wait_for(self, predicate: Callable[[SitlVehicle], bool], timeout_s: float) -> bool:
        """Wait (wall time) until ``predicate(self)`` holds; False on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while not predicate(self):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._lock.wait(min(left, 0.1))
            return True

    # -- the simulation thread --
    def _run(self, stopping: threading.Event) -> None:
        wall0 = time.monotonic()
        speedup = self.options.speedup
        try:
            while not stopping.is_set():
                now = time.monotonic()
                with self._lock:
                    for _ in range(1000):  # drain what arrived, bounded
                        msg = self._sub.get(0)
                        if msg is None:
                            break
                        self._handle(msg, now)
                    self._send(self.server.poll(now).send)
                    # catch simulated time up with the wall clock (bounded per cycle)
                    for _ in range(400):
                        if self.model.time_s + STEP_S > (now - wall0) * speedup:
                            break
                        for seq in self.model.step():
                            self._reached.append(seq)
                            self.link.send(self.mav.MAVLink_mission_item_reached_message(seq))
                        self._periodic()
                    self._lock.notify_all()
                    next_step_wall = wall0 + (self.model.time_s + STEP_S) / speedup
                wait = next_step_wall - time.monotonic()
                if self.server.deadline is not None:
                    wait = min(wait, self.server.deadline - time.monotonic())
                msg = self._sub.get(max(0.0, min(wait, 0.2)))
                if msg is not None:
                    with self._lock:
                        self._handle(msg, time.monotonic())
        except Exception:  # the owner of the thread must learn it died
            log.exception("SITL simulation thread crashed")
            raise
        finally:
            self._sub.close()

    def _send(self, msgs: Sequence[Any]) -> None:
        for msg in msgs:
            self.link.send(msg)

    def _periodic(self) -> None:
        t = self.model.time_s
        nxt = self._next
        if t >= nxt["heartbeat"]:
            nxt["heartbeat"] = t + 1.0
            self.link.send(self._heartbeat())
        if self._position_interval_s > 0 and t >= nxt["position"]:
            nxt["position"] = t + self._position_interval_s
            self.link.send(self._position())
        if t >= nxt["current"] or self.model.current != self._last_current:
            nxt["current"] = t + 1.0
            self._send_current()

    def _send_current(self) -> None:
        m = self.model
        state = MISSION_STATE_NO_MISSION if not m.total else (MISSION_STATE_COMPLETE if m.complete else MISSION_STATE_ACTIVE)
        self._last_current = m.current
        self.link.send(self.mav.MAVLink_mission_current_message(m.current, m.total, state, 0))

    def _heartbeat(self) -> Any:
        if self.options.autopilot == "ardupilot":
            autopilot, custom = MAV_AUTOPILOT_ARDUPILOTMEGA, ARDUPLANE_MODE_AUTO
        else:
            autopilot, custom = MAV_AUTOPILOT_PX4, PX4_MODE_AUTO_MISSION
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_AUTO_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED
        return self.mav.MAVLink_heartbeat_message(MAV_TYPE_FIXED_WING, autopilot, base, custom, MAV_STATE_ACTIVE, 3)

    def _position(self) -> Any:
        m = self.model
        lat, lon, up = m.geodetic()
        v = self.options.speed_mps
        vx, vy = v * math.cos(m.heading_rad), v * math.sin(m.heading_rad)
        hdg = round(math.degrees(m.heading_rad) % 360.0 * 100) % 36000
        return self.mav.MAVLink_global_position_int_message(
            int(m.time_s * 1000), deg_to_e7(lat), deg_to_e7(lon), round((self.options.home[2] + up) * 1000), round(up * 1000),
            round(vx * 100), round(vy * 100), 0, hdg,
        )

    def _home_position(self) -> Any:
        lat, lon, alt = self.options.home
        return self.mav.MAVLink_home_position_message(deg_to_e7(lat), deg_to_e7(lon), round(alt * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)

    def _home_item(self) -> MissionItem:
        lat, lon, alt = self.options.home
        return MissionItem(0, MAV_CMD_NAV_WAYPOINT, deg_to_e7(lat), deg_to_e7(lon), alt, frame=MAV_FRAME_GLOBAL_INT)

    def _validate(self, item: MissionItem) -> MissionResult:
        if item.mission_type is MissionType.MISSION and item.frame not in _SUPPORTED_FRAMES:
            return MissionResult.UNSUPPORTED_FRAME
        return MissionResult.ACCEPTED

    # -- inbound --
    def _handle(self, msg: Any, now: float) -> None:
        try:
            step = self.server.receive(msg, now)
            self._send(step.send)
            for event in step.events:
                if isinstance(event, PlanAccepted) and event.mission_type is MissionType.MISSION:
                    plan = event.items
                    if self.options.home_seq0:
                        plan = (self._home_item(),) + plan[1:]  # ArduPilot keeps home at seq 0
                        self.server.set_plan(MissionType.MISSION, plan)
                    self.model.set_mission(plan)
                    self._send_current()
                elif isinstance(event, PlanCleared) and event.mission_type is MissionType.MISSION:
                    self.model.set_mission(())
                    self._send_current()
            handler = self._handlers.get(msg.get_type())
            if handler is not None:
                handler(msg)
        except Exception:  # bad input is logged and dropped, never fatal
            log.exception("SITL: dropped %s", msg.get_type())

    def _ack(self, msg: Any, result: int) -> None:
        self.link.send(self.mav.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command(self, msg: Any) -> None:
        cmd = int(msg.command)
        p1, p2 = float(msg.param1), float(msg.param2)
        if cmd == MAV_CMD_DO_SET_MISSION_CURRENT:
            if not self.options.set_current_command:
                return self._ack(msg, MAV_RESULT_UNSUPPORTED)
            ok = self.model.set_current(int(p1))
            self._ack(msg, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
            if ok:
                self._send_current()
        elif cmd == MAV_CMD_SET_MESSAGE_INTERVAL:
            if int(p1) != MSG_GLOBAL_POSITION_INT:
                return self._ack(msg, MAV_RESULT_UNSUPPORTED)
            if p2 < 0:
                self._position_interval_s = 0.0  # disabled
            elif p2 == 0:
                self._position_interval_s = 1.0 / self.options.position_rate_hz
            else:
                self._position_interval_s = p2 / 1e6
            self._next["position"] = self.model.time_s
            self._ack(msg, MAV_RESULT_ACCEPTED)
        elif cmd == MAV_CMD_REQUEST_MESSAGE:
            reply = {MSG_HOME_POSITION: self._home_position, MSG_GLOBAL_POSITION_INT: self._position, MSG_AUTOPILOT_VERSION: self._autopilot_version}.get(int(p1))
            if reply is None:
                return self._ack(msg, MAV_RESULT_UNSUPPORTED)
            self._ack(msg, MAV_RESULT_ACCEPTED)
            self.link.send(reply())
        elif cmd == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(msg, MAV_RESULT_ACCEPTED)
            self.link.send(self._autopilot_version())
        elif cmd == MAV_CMD_DO_SET_MODE:
            self._ack(msg, MAV_RESULT_ACCEPTED)  # the SITL is always in AUTO
        else:
            self._ack(msg, MAV_RESULT_UNSUPPORTED)

    def _on_mission_set_current(self, msg: Any) -> None:
        if self.model.set_current(int(msg.seq)):
            self._send_current()

    def _autopilot_version(self) -> Any:
        return self.mav.MAVLink_autopilot_version_message(CAPABILITIES, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError("expected LAT,LON,ALT") from None
    return lat, lon, alt


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim.vehicle", description="lavlink's SITL fixed-wing vehicle")
    p.add_argument("--listen", default="udpin:127.0.0.1:14560", help="pymavlink URL (udpin:HOST:PORT; port 0 = any)")
    p.add_argument("--home", type=_home, default=VehicleOptions.home, metavar="LAT,LON,ALT")
    p.add_argument("--speed", type=float, default=VehicleOptions.speed_mps, metavar="MPS")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X")
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument("--sysid", type=int, default=1)
    p.add_argument("--log", type=Path, default=None, metavar="FILE.tlog")
    p.add_argument("-v", "--verbose", action="store_true")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    options = VehicleOptions(listen=args.listen, home=args.home, speed_mps=args.speed, speedup=args.speedup, autopilot=args.autopilot, sysid=args.sysid, log=args.log)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with SitlVehicle(options) as vehicle:
        # the first stdout line tells a parent process where to connect (useful with port 0)
        print(f"listening {vehicle.listen_url} connect {vehicle.url}", flush=True)
        while not stop.wait(0.5):
            if not vehicle.running:
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
