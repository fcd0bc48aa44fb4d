"""The SITL vehicle: a fixed-wing that stands in for the air vehicle in tests and in the demo.

It imitates a real autopilot (:mod:`sim.profiles`: ``ardupilot`` by default, ``px4``, or the
forgiving ``ideal`` for unit tests of lavlink's own machines). It starts airborne over home, in
AUTO with an empty mission, circling. It heartbeats at 1 Hz with the profile's autopilot code and
flight mode, streams GLOBAL_POSITION_INT (5 Hz by default; SET_MESSAGE_INTERVAL honoured), answers
MAV_CMD_REQUEST_MESSAGE (HOME_POSITION, AUTOPILOT_VERSION, GLOBAL_POSITION_INT), runs the mission
server of :mod:`lavlink.mavlink.server` with the profile's behaviour, flies the mission
(:mod:`sim.flight`), reports MISSION_CURRENT (1 Hz and on change) and MISSION_ITEM_REACHED, takes
DO_SET_MISSION_CURRENT, MISSION_SET_CURRENT and DO_SET_MODE (AUTO, the hold mode, RTL), and
acknowledges every command with COMMAND_ACK (FAILED for a NaN parameter, as a command must not be
guessed at).

Everything the autopilot times — its re-requests, its give-up, its 50 Hz input handling — runs on
simulated time, which runs ``speedup`` times faster than the wall clock, as a real SITL's does.

Run ``python -m sim.vehicle --listen udpin:127.0.0.1:14560``; in-process, use
``SitlVehicle(VehicleOptions(...)).start()`` … ``.stop()`` (or the ``sitl_vehicle`` pytest fixture).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import struct
import sys
import threading
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lavlink.foundations.argv import join_option_values
from lavlink.mavlink.dialect import load as _load_dialect
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    MAVLINK_MSG_ID_HOME_POSITION,
    MAV_CMD_DO_SET_MISSION_CURRENT,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_WAYPOINT,
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_COMP_ID_AUTOPILOT1,
    MAV_FRAME_GLOBAL_INT,
    MAV_MODE_FLAG_AUTO_ENABLED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
    MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
    MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
    MAV_PROTOCOL_CAPABILITY_MISSION_INT,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_ACTIVE,
    MAV_TYPE_FIXED_WING,
    MISSION_STATE_ACTIVE,
    MISSION_STATE_COMPLETE,
    MISSION_STATE_NO_MISSION,
)
from lavlink.mavlink.items import MissionItem, MissionType, deg_to_e7
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.transport import LinkError
from lavlink.mavlink.server import MissionServer
from lavlink.mavlink.transfer import PlanAccepted, PlanCleared, PlanWritten, TransferConfig
from lavlink.mavlink.worker import Worker
from lavlink.mavlink.signing import SigningConfig
from .flight import STEP_S, FlightModel, FlightSettings
from .profiles import PROFILES, VehicleProfile
from .px4_side import HOME_INTERVAL_S, Px4Side

log = logging.getLogger(__name__)
_DIALECT = _load_dialect()

CAPABILITIES = (MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | MAV_PROTOCOL_CAPABILITY_COMMAND_INT | MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | MAV_PROTOCOL_CAPABILITY_MISSION_FENCE)
_MIN_WAIT_S = 0.001     # the simulation thread never spins faster than this


@dataclass(frozen=True)
class VehicleOptions:
    """Everything the SITL vehicle can be told (the command line maps onto this)."""

    listen: str = "udpin:127.0.0.1:0"
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)  # lat deg, lon deg, alt m AMSL
    speed_mps: float = 20.0
    speedup: float = 1.0
    autopilot: str = "ardupilot"  # a profile of sim.profiles: ardupilot, px4 or ideal
    sysid: int = 1
    compid: int = MAV_COMP_ID_AUTOPILOT1
    log: Path | None = None  # tlog of everything the vehicle sent and received
    start_alt_m: float = 100.0  # above home
    loiter_radius_m: float = 80.0
    bank_deg: float = 30.0  # bounds the turn rate: g tan(bank) / speed
    climb_mps: float = 5.0
    position_rate_hz: float = 5.0
    capacity: int = 700
    set_current_command: bool = True  # False: refuse MAV_CMD_DO_SET_MISSION_CURRENT (UNSUPPORTED; PX4 always does)
    params: tuple[tuple[str, float], ...] = ()   # px4: parameters other than the fixed-wing defaults
    signing_key: bytes | None = field(default=None, repr=False)  # MAVLink 2 signing: sign, require signatures
    transfer: TransferConfig = field(default_factory=TransferConfig)   # the ideal profile's timings

    def __post_init__(self) -> None:
        if self.autopilot not in PROFILES:
            raise ValueError(f"autopilot must be one of {', '.join(PROFILES)}, not {self.autopilot!r}")
        if self.speed_mps <= 0 or self.speedup <= 0 or not 0 < self.bank_deg < 80:
            raise ValueError("speed, speedup and bank must be positive (bank < 80 deg)")

    @property
    def profile(self) -> VehicleProfile:
        return PROFILES[self.autopilot]

    @property
    def home_seq0(self) -> bool:
        return self.profile.home_at_seq0


class SitlVehicle:
    """The SITL vehicle with its link and its one simulation thread (the owner of both)."""

    def __init__(self, options: VehicleOptions | None = None) -> None:
        self.options = options or VehicleOptions()
        o = self.options
        self.profile = o.profile
        signing = SigningConfig(o.signing_key) if o.signing_key is not None else None
        self.link = MavLink(o.listen, source_system=o.sysid, source_component=o.compid, heartbeat=None, tlog=o.log, name="sitl",
                            signing=signing)
        self.mav = self.link.mav
        self._lock = threading.Condition()  # guards the model, the server and the records; notified each cycle
        self._boot(0.0)
        self._worker = Worker(self._run, "sitl-sim")
        self._handlers: dict[str, Callable[[Any], None]] = {
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "MISSION_SET_CURRENT": self._on_mission_set_current,
        }

    def _boot(self, sim_time: float) -> None:
        o, p = self.options, self.profile
        self.server = MissionServer(behaviour=p.server, config=o.transfer, mav=self.mav, capacity=o.capacity,
                                    validate=p.validate)
        settings = FlightSettings(home=o.home, speed_mps=o.speed_mps, start_alt_m=o.start_alt_m,
                                  loiter_radius_m=o.loiter_radius_m, bank_deg=o.bank_deg, climb_mps=o.climb_mps,
                                  home_at_seq0=p.home_at_seq0, rtl_at_mission_end=p.rtl_at_mission_end)
        self.model = FlightModel(settings, self._stored_mission)
        self.model.time_s = sim_time
        self.px4 = Px4Side(self.model, self.mav, o.home, dict(o.params)) if p.navigator else None
        self._reached: list[int] = []
        self._next = {"heartbeat": sim_time, "position": sim_time, "current": sim_time, "home": sim_time}
        self._last_current: int | None = None
        self._position_interval_s = 1.0 / o.position_rate_hz

    def _stored_mission(self) -> tuple[Sequence[MissionItem], bool]:
        return self.server.plan(MissionType.MISSION), self.server.complete(MissionType.MISSION)

    # -- lifetime --
    def start(self) -> SitlVehicle:
        self.link.start()
        self._sub = self.link.subscribe()
        self._worker.start()
        log.info("SITL vehicle %d (%s) listening on %s", self.options.sysid, self.profile.name, self.listen_url)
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
            self._boot(self.model.time_s)
        log.info("SITL vehicle %d rebooted", self.options.sysid)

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

    def mission_complete(self) -> bool:
        """False while the stored mission is a partial write (an in-place upload under way or abandoned)."""
        with self._lock:
            return self.server.complete(MissionType.MISSION)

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
    def mode(self) -> str:
        """``auto``, ``hold`` or ``rtl``."""
        with self._lock:
            return self.model.mode

    def partial_spans(self) -> list[tuple[float, float]]:
        """Spans of simulated time (start, end; end = now for an open span) during which the vehicle
        flew, in AUTO, an item read from a partial mission."""
        with self._lock:
            now = self.model.time_s
            return [(a, min(b, now)) for a, b in self.model.partial_spans]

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
        tick = self.profile.tick_s
        next_input = 0.0     # simulated time of the next main-loop tick that reads input
        try:
            while not stopping.is_set():
                sim_now = (time.monotonic() - wall0) * speedup
                with self._lock:
                    if sim_now >= next_input:
                        for _ in range(1000):  # handle what arrived, bounded
                            msg = self._sub.get(0)
                            if msg is None:
                                break
                            self._handle(msg, sim_now)
                        if tick > 0:
                            next_input = (math.floor(sim_now / tick) + 1) * tick
                    self._send(self.server.poll(sim_now).send)
                    # catch simulated time up with the wall clock (bounded per cycle)
                    for _ in range(400):
                        if self.model.time_s + STEP_S > sim_now:
                            break
                        for seq in self.model.step():
                            self._reached.append(seq)
                            if self.px4 is not None:
                                self.px4.reached(seq)
                            self.link.send(self.mav.MAVLink_mission_item_reached_message(seq))
                        self._periodic()
                    self._lock.notify_all()
                    wake = self.model.time_s + STEP_S
                    if self.server.deadline is not None:
                        wake = min(wake, self.server.deadline)
                if tick > 0:
                    # the autopilot reads its input once per main-loop tick: sleep until the next one
                    stopping.wait(max(_MIN_WAIT_S, (min(wake, next_input) - sim_now) / speedup))
                    continue
                msg = self._sub.get(max(0.0, min((wake - sim_now) / speedup, 0.2)))
                if msg is not None:
                    with self._lock:
                        self._handle(msg, (time.monotonic() - wall0) * speedup)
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
        if self.px4 is not None and t >= nxt["home"]:
            nxt["home"] = t + HOME_INTERVAL_S
            self.link.send(self.px4.home_position())
        if t >= nxt["current"] or self.model.current != self._last_current:
            nxt["current"] = t + 1.0
            self._send_current()

    def _send_current(self) -> None:
        m = self.model
        count = len(self.server.plan(MissionType.MISSION))
        self._last_current = m.current
        if self.px4 is not None:
            msg = self.px4.mission_current(count)
            if self.profile.announces_plan_ids:      # PX4 names its plans (CRC32s) in MISSION_CURRENT
                msg = MissionCurrentWithIds(msg.seq, msg.total, msg.mission_state, msg.mission_mode,
                                            plan_id(self.server.plan(MissionType.MISSION)),
                                            plan_id(self.server.plan(MissionType.FENCE)), 0)
            return self.link.send(msg)
        total = max(count - 1, 0) if self.profile.total_excludes_home else count
        if not count:
            state = MISSION_STATE_NO_MISSION
        else:
            state = MISSION_STATE_COMPLETE if m.complete else MISSION_STATE_ACTIVE
        self.link.send(self.mav.MAVLink_mission_current_message(m.current, total, state, 0))

    def _heartbeat(self) -> Any:
        ap = self.profile.autopilot
        mode = {"auto": ap.auto, "hold": ap.hold, "rtl": ap.rtl}[self.model.mode]
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_SAFETY_ARMED
        if self.model.mode == "auto":
            base |= MAV_MODE_FLAG_AUTO_ENABLED
        return self.mav.MAVLink_heartbeat_message(MAV_TYPE_FIXED_WING, ap.mav_autopilot, base, mode.custom_mode,
                                                  MAV_STATE_ACTIVE, 3)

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

    # -- inbound --
    def _handle(self, msg: Any, now: float) -> None:
        try:
            step = self.server.receive(msg, now)
            self._send(step.send)
            for event in step.events:
                if getattr(event, "mission_type", None) is not MissionType.MISSION:
                    continue
                if isinstance(event, (PlanWritten, PlanAccepted)):
                    self._keep_home()
                if isinstance(event, PlanAccepted) and self.px4 is not None:
                    self._send(self.px4.mission_accepted(event.items))
                elif isinstance(event, PlanAccepted) and not self.profile.caches_active_item:
                    self.model.mission_replaced()
                elif isinstance(event, PlanAccepted) and self.model.active is None:
                    self.model.set_current(self.model.first_seq)   # a first mission: start flying it
                elif isinstance(event, PlanCleared):
                    self.model.mission_cleared()
                    if self.px4 is not None:
                        self.px4.mission_cleared()
                if isinstance(event, (PlanAccepted, PlanCleared, PlanWritten)) and self.px4 is None:
                    self._send_current()   # PX4 reports at 1 Hz, and at once only when the item changes
            handler = self._handlers.get(msg.get_type())
            if self.px4 is not None and msg.get_type() in ("PARAM_REQUEST_READ", "PARAM_SET"):
                self._send(self.px4.param(msg))
            elif handler is not None:
                handler(msg)
        except Exception:  # bad input is logged and dropped, never fatal
            log.exception("SITL: dropped %s", msg.get_type())

    def _keep_home(self) -> None:
        """ArduPilot ignores an uploaded seq 0 and keeps its own home there."""
        plan = self.server.plan(MissionType.MISSION)
        if self.options.home_seq0 and plan and plan[0] != self._home_item():
            self.server.set_plan(MissionType.MISSION, (self._home_item(),) + plan[1:])

    def _ack(self, msg: Any, result: int) -> None:
        self.link.send(self.mav.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command(self, msg: Any) -> None:
        cmd = int(msg.command)
        params = [float(getattr(msg, f"param{i}")) for i in range(1, 8)]
        used = {MAV_CMD_DO_SET_MISSION_CURRENT: 1, MAV_CMD_SET_MESSAGE_INTERVAL: 2, MAV_CMD_REQUEST_MESSAGE: 1,
                MAV_CMD_DO_SET_MODE: 3}.get(cmd, 0)
        if not all(math.isfinite(p) for p in params[:used]):
            return self._ack(msg, MAV_RESULT_FAILED)
        p1, p2, p3 = params[:3]
        if cmd == MAV_CMD_DO_SET_MISSION_CURRENT:
            if not self.options.set_current_command or not self.profile.autopilot.set_current_command:
                return self._ack(msg, MAV_RESULT_UNSUPPORTED)
            ok = self.model.set_current(int(p1))
            self._ack(msg, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
            if ok:
                self._send_current()
        elif cmd == MAV_CMD_DO_SET_MODE:
            mode = self._mode_for(p2, p3)
            if mode is None:
                return self._ack(msg, MAV_RESULT_DENIED)
            if mode == "auto" and self.px4 is not None and not self.px4.nav.valid:
                return self._ack(msg, MAV_RESULT_TEMPORARILY_REJECTED)   # no valid mission: no AUTO.MISSION
            self.model.set_mode(mode)
            self._ack(msg, MAV_RESULT_ACCEPTED)
            self.link.send(self._heartbeat())
        elif cmd == MAV_CMD_SET_MESSAGE_INTERVAL:
            if int(p1) != MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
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
            reply = {MAVLINK_MSG_ID_HOME_POSITION: self._home_position, MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._position,
                     MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version}.get(int(p1))
            if reply is None:
                return self._ack(msg, MAV_RESULT_UNSUPPORTED)
            self._ack(msg, MAV_RESULT_ACCEPTED)
            self.link.send(reply())
        elif cmd == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(msg, MAV_RESULT_ACCEPTED)
            self.link.send(self._autopilot_version())
        else:
            self._ack(msg, MAV_RESULT_UNSUPPORTED)

    def _mode_for(self, p2: float, p3: float) -> str | None:
        """The model's mode that DO_SET_MODE's (param2, param3) select on this autopilot."""
        ap = self.profile.autopilot
        for name, mode in (("auto", ap.auto), ("hold", ap.hold), ("rtl", ap.rtl)):
            if (round(p2), round(p3)) == (round(mode.set_mode_params[1]), round(mode.set_mode_params[2])):
                return name
        return None

    def _on_mission_set_current(self, msg: Any) -> None:
        if self.px4 is not None and self.server.uploading():
            return             # PX4: "WPM: IGN WP CURR CMD: Busy"
        if self.model.set_current(int(msg.seq)):
            self._send_current()

    def _autopilot_version(self) -> Any:
        return self.mav.MAVLink_autopilot_version_message(CAPABILITIES, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)


class MissionCurrentWithIds(_DIALECT.MAVLink_mission_current_message):  # type: ignore[misc, name-defined]
    """MISSION_CURRENT with the MAVLink 2 extension fields mission_id, fence_id and rally_points_id,
    which PX4 sends and lavlink's pinned pymavlink (2.4.50, whose common.xml predates them) cannot
    pack: the same message id and CRC extra (extensions do not enter it), three more uint32."""

    fieldnames = ["seq", "total", "mission_state", "mission_mode", "mission_id", "fence_id", "rally_points_id"]
    ordered_fieldnames = fieldnames
    unpacker = struct.Struct("<HHBBIII")

    def __init__(self, seq: int, total: int, mission_state: int, mission_mode: int, mission_id: int, fence_id: int,
                 rally_points_id: int) -> None:
        super().__init__(seq, total, mission_state, mission_mode)
        self.mission_id, self.fence_id, self.rally_points_id = mission_id, fence_id, rally_points_id

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.unpacker.pack(self.seq, self.total, self.mission_state,
                                                                 self.mission_mode, self.mission_id, self.fence_id,
                                                                 self.rally_points_id), force_mavlink1=force_mavlink1)


def plan_id(items: Sequence[MissionItem]) -> int:
    """A plan's id as PX4 reports it: a CRC32 of its items (0 for none)."""
    if not items:
        return 0
    data = b"".join(struct.pack("<HiifffffBB", it.command, it.lat_e7, it.lon_e7, float(it.alt_m), float(it.param1),
                                float(it.param2), float(it.param3), float(it.param4), it.frame, int(it.mission_type))
                    for it in items)
    return zlib.crc32(data) or 1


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
    p.add_argument("--autopilot", choices=tuple(PROFILES), default="ardupilot",
                   help="the autopilot to imitate (ideal: lavlink's forgiving vehicle, for unit tests)")
    p.add_argument("--sysid", type=int, default=1)
    p.add_argument("--log", type=Path, default=None, metavar="FILE.tlog")
    p.add_argument("-v", "--verbose", action="store_true")
    args = p.parse_args(join_option_values(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    options = VehicleOptions(listen=args.listen, home=args.home, speed_mps=args.speed, speedup=args.speedup, autopilot=args.autopilot, sysid=args.sysid, log=args.log)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        vehicle = SitlVehicle(options).start()
    except LinkError as exc:          # a bad URL, a port in use: one line, as lavlink's commands say it
        print(f"sim.vehicle: error: {exc}", file=sys.stderr)
        return 2
    try:
        # the first stdout line tells a parent process where to connect (useful with port 0)
        print(f"listening {vehicle.listen_url} connect {vehicle.url}", flush=True)
        while not stop.wait(0.5):
            if not vehicle.running:
                return 1
        return 0
    finally:
        vehicle.stop()


if __name__ == "__main__":
    sys.exit(main())
