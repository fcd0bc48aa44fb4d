"""lavlink inside MAVProxy: ``module load lavlink.operator.mavproxy`` (after ``pip install lavlink``).

MAVProxy's loader (``MAVProxy/mavproxy.py``, ``MPState.load_module``) imports
``MAVProxy.modules.mavproxy_NAME`` and, failing that, ``NAME`` itself as a dotted module path, and
calls its ``init(mpstate)``: so this module loads from any installed lavlink by its own dotted
path, with nothing copied into MAVProxy's folder.

Commands (the arguments of ``lavlink threat|target|status``, without the link options)::

    lav threat add ID LAT LON RADIUS_M [--degree D] [--vel N,E] [--ttl S]
    lav threat move ID LAT LON | remove ID | clear | list | load FILE
    lav zone add ID LAT,LON LAT,LON LAT,LON ... [--inclusion] | remove ID | clear | list | load FILE
    lav target LAT LON [--alt M] [--loiter-radius M]
    lav status
    lav set connect URL | keyfile FILE | sysid N | relay 0/1 | wp_refresh 0/1 | timeout S | fwd_guard 0/1
    lav connect [URL]
    lav                       (this list, and the settings in use)

A change of ``connect``, ``keyfile`` or ``sysid`` takes effect at once: an open link to the bridge
is opened again with it, and the module says so.

The module keeps **its own link to the bridge's listen link** (``connect``, default
``udpout:127.0.0.1:14560``), signed with the bridge's key: ``keyfile``, or else the key of
MAVProxy's signing module (``signing key PASSPHRASE``: the key ``lavlink keygen --passphrase``
writes), or else unsigned (for a bridge's ``security.local_listen``). MAVProxy's own links are not
used for it: MAVProxy signs its master links only, and forwards nothing from one output to another.

On the console it prints the answers to its commands, the bridge's STATUSTEXT lines and its
LAV_PLAN_STATUS changes. A bridge that cannot be answering (nothing listens on the port, another
key, silence) is said within seconds, with the reason (:mod:`lavlink.operator.reachability`).

**MAVProxy's signing and the bridge.** With a signed master (``signing key WORD``, ``signing
setup``), MAVProxy 1.8 re-packs every unsigned frame an output sends before it forwards it to the
master (``mavfwd_signing``, in ``MAVProxy/mavproxy.py``'s slave forwarding). It cannot pack a
message its dialect does not know, such as the bridge's LAV_PLAN_STATUS on the vehicle link: its
main loop dies (``NotImplementedError: MAVLink_message cannot be serialized directly``), the bridge
reports VEHICLE LOST and MAVProxy hangs. With ``fwd_guard`` on (the default) the module sees the
master signing while ``mavfwd_signing`` is on, sets ``mavfwd_signing 0`` and says why: frames from
the outputs then reach the vehicle unsigned, so a vehicle that *requires* signing needs the bridge's
vehicle link to sign itself (``security.sign_vehicle = true`` with the vehicle's key). With ``relay`` on (the default) it copies the bridge's STATUSTEXT and
LAV_PLAN_STATUS to MAVProxy's outputs (``--out``), unsigned and with the bridge's ids, so that a GCS
behind MAVProxy sees the bridge's reports. With ``wp_refresh`` on (the default) a replan the vehicle
ACCEPTED makes MAVProxy download the mission again (``wp list``), so its map and ``wp`` show the
new plan. When a map module is loaded, the threats are drawn as circles and the vehicle's mission
(the bridge's plan) as a line (:class:`MapDrawer`; MAVProxy's ``SlipCircle``/``SlipPolygon``).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import (
    LAV_PLAN_STATE_ACTIVE,
    LAV_PLAN_STATE_HOLDING,
    LAV_PLAN_STATE_PLANNING,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_LOITER_TO_ALT,
    MAV_CMD_NAV_LOITER_TURNS,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
)
from lavlink.mavlink.statustext import StatusTextAssembler
from lavlink.operator.defaults import DEFAULT_CONNECT, DEFAULT_SYSID, OPERATOR_LINK_ID
from lavlink.operator.reachability import Reachability, Seen, host_of, probe_for
from lavlink.operator.protocol import (
    CommandExchange,
    ListExchange,
    PlanExchange,
    StatusExchange,
    ThreatInfo,
)
from lavlink.operator.zone_cli import ZoneMapLayer, start_in_mavproxy, start_loaded_zones

log = logging.getLogger(__name__)

MODULE_COMPID = 191            # the module's link: another component than the CLI's (190)
THREAT_LAYER, PLAN_LAYER = "LavlinkThreats", "LavlinkPlan"
THREAT_COLOUR, PLAN_COLOUR = (255, 64, 0), (255, 0, 255)
#: one colour per vehicle of a fleet (by system id, in turn)
ROUTE_COLOURS = ((255, 0, 255), (0, 200, 255), (255, 200, 0), (0, 255, 100), (255, 120, 120), (160, 120, 255))
MAP_REFRESH_S = 2.0            # the threat picture is asked for this often while a map is loaded
EXCHANGE_TIMEOUT_S = 30.0
GUARD_EVERY_S = 0.5            # how often the forwarding guard looks at MAVProxy's signing
USAGE = """lav: the lavlink bridge (module lavlink.operator.mavproxy)
  lav threat add ID LAT LON RADIUS_M [--degree D] [--vel NORTH,EAST] [--ttl S]   (degrees, metres, m/s, s)
  lav threat move ID LAT LON | remove ID | clear | list | load FILE
  lav target LAT LON [--alt M] [--loiter-radius M]
  lav status
  lav set connect URL | keyfile FILE | sysid N | relay 0|1 | wp_refresh 0|1 | timeout S | fwd_guard 0|1
  lav connect [URL]          (re)open the link to the bridge; set connect/keyfile/sysid do it too"""
MAX_PER_IDLE = 200             # messages handled per idle task call: MAVProxy's loop must keep turning
NAV_COMMANDS = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_LOITER_TURNS, MAV_CMD_NAV_LOITER_TIME,
                MAV_CMD_NAV_LAND, MAV_CMD_NAV_LOITER_TO_ALT)    # the points of the route


class MapDrawer:
    """Threat circles and the plan line on MAVProxy map modules (anything with ``add_object`` and
    ``remove_object``, as ``MPSlipMap`` has). Redraws only what changed."""

    def __init__(self, maps: Callable[[], Sequence[Any]]) -> None:
        self.maps = maps
        self._threats: dict[str, tuple[float, float, float]] = {}
        self._plan: tuple[tuple[float, float], ...] = ()
        self._routes: dict[int, tuple[tuple[float, float], ...]] = {}

    def draw_threats(self, threats: Sequence[ThreatInfo]) -> None:
        from MAVProxy.modules.mavproxy_map.mp_slipmap_util import SlipCircle

        want = {f"lav-threat:{t.key}": (t.lat_deg, t.lon_deg, t.radius_m) for t in threats}
        for m in self.maps():
            for key in self._threats.keys() - want.keys():
                m.remove_object(key)
            for key, (lat, lon, r) in want.items():
                if self._threats.get(key) != (lat, lon, r):
                    m.add_object(SlipCircle(key, THREAT_LAYER, (lat, lon), r, THREAT_COLOUR, linewidth=2))
        self._threats = want

    def draw_plan(self, points: Sequence[tuple[float, float]]) -> None:
        from MAVProxy.modules.mavproxy_map.mp_slipmap_util import SlipPolygon

        points = tuple(points)
        if points == self._plan:
            return
        for m in self.maps():
            if len(points) >= 2:
                m.add_object(SlipPolygon("lav-plan", list(points), PLAN_LAYER, PLAN_COLOUR, 2, arrow=True))
            else:
                m.remove_object("lav-plan")
        self._plan = points

    def draw_routes(self, routes: dict[int, tuple[int, list[tuple[float, float]]]]) -> None:
        """Every vehicle's plan (:class:`lavlink.operator.protocol.PlanExchange`'s routes) as one line
        each, ``lav-plan:<system>``, in the vehicle's colour; a vehicle without a plan loses its line."""
        from MAVProxy.modules.mavproxy_map.mp_slipmap_util import SlipPolygon

        want = {s: tuple(pts) for s, (_, pts) in routes.items() if len(pts) >= 2}
        for m in self.maps():
            for s in self._routes.keys() - want.keys():
                m.remove_object(f"lav-plan:{s}")
            for s, pts in want.items():
                if self._routes.get(s) != pts:
                    colour = ROUTE_COLOURS[(s - 1) % len(ROUTE_COLOURS)]
                    m.add_object(SlipPolygon(f"lav-plan:{s}", list(pts), PLAN_LAYER, colour, 2, arrow=True))
        self._routes = want


def plan_points(wploader: Any, home_at_seq0: bool = True) -> list[tuple[float, float]]:
    """The route of a MAVProxy ``MAVWPLoader`` mission: its navigation items' (lat, lon)."""
    pts = []
    for i in range(1 if home_at_seq0 else 0, wploader.count()):
        w = wploader.wp(i)
        if w is None or w.command not in NAV_COMMANDS:
            continue
        lat, lon = (w.x / 1e7, w.y / 1e7) if isinstance(w.x, int) and abs(w.x) > 1000 else (w.x, w.y)
        if lat or lon:
            pts.append((float(lat), float(lon)))
    return pts


def _module_class() -> type:
    """The module's class, built here because it subclasses MAVProxy's ``MPModule`` (MAVProxy is
    imported only inside MAVProxy, never by lavlink itself)."""
    from MAVProxy.modules.lib import mp_module, mp_settings

    class Module(mp_module.MPModule):  # type: ignore[misc]
        def __init__(self, mpstate: Any) -> None:
            super().__init__(mpstate, "lavlink", "lavlink bridge: threats, target, status", public=True)
            self.lav_settings = mp_settings.MPSettings([
                ("connect", str, DEFAULT_CONNECT), ("keyfile", str, ""), ("sysid", int, DEFAULT_SYSID),
                ("relay", bool, True), ("wp_refresh", bool, True), ("timeout", float, EXCHANGE_TIMEOUT_S),
                ("fwd_guard", bool, True)])
            self.lav_settings.set_callback(self._setting_changed)
            self.add_command("lav", self.cmd_lav, "lavlink bridge: lav threat|target|status|set|connect",
                             ["<threat|target|status|set|connect>"])
            self.link: Any = None
            self._sub: Any = None
            self._reach: Any = None
            self._probe: Any = None
            self._guard_due = 0.0
            self._last_why: str | None = None
            self._quiet_settings = False
            self._map_list: Any = None       # the map's own threat list request, if one waits
            self._exchanges: list[tuple[Any, float, Callable[[Any], None]]] = []
            self._texts = StatusTextAssembler()
            self._last_plan: tuple[int, int] | None = None
            self._last_cycle = 0
            self._plan_vehicles: set[int] = set()     # the vehicles LAV_PLAN_STATUS named: several is a fleet
            self._list_due = 0.0
            self._wp_change = None
            self.drawer = MapDrawer(lambda: [m.map for m in self.module_matching("map*") if hasattr(m, "map")])
            self.zone_layer = ZoneMapLayer()           # the bridge's zones on the map
            self._parser = _parser()

        # --- the link to the bridge -----------------------------------------------------------------

        def _key(self) -> bytes | None:
            from lavlink.mavlink.signing import load_key

            if self.lav_settings.keyfile:
                return load_key(self.lav_settings.keyfile)
            signing = self.module("signing")
            return getattr(signing, "saved_key", None)

        def connect(self) -> bool:
            from lavlink.mavlink.link import MavLink
            from lavlink.mavlink.signing import SigningConfig, SigningKeyError

            self.disconnect()
            try:
                key = self._key()
            except SigningKeyError as exc:
                self._say(f"lav: {exc}")
                return False
            signing = SigningConfig(key, link_id=OPERATOR_LINK_ID) if key is not None else None
            try:
                with _dialect_kept():
                    self.link = MavLink(self.lav_settings.connect, source_system=self.lav_settings.sysid,
                                        source_component=MODULE_COMPID, name="mavproxy-lav", signing=signing).start()
            except Exception as exc:   # a bad URL or a busy port: say so, keep MAVProxy running
                self._say(f"lav: cannot open {self.lav_settings.connect}: {exc}")
                self.link = None
                return False
            self._sub = self.link.subscribe()
            self._reach = Reachability(self.lav_settings.connect, host_of(self.lav_settings.connect),
                                       signed=key is not None, key_option="the keyfile (or MAVProxy's signing key)",
                                       unsigned_option="with no keyfile and no signing key")
            self._probe = probe_for(self.lav_settings.connect)
            how = "signed with " + (self.lav_settings.keyfile or "MAVProxy's signing key") if key is not None \
                else "UNSIGNED: only a bridge local_listen link will answer"
            self._say(f"lav: bridge link {self.lav_settings.connect} ({how})")
            return True

        def _setting_changed(self, setting: Any) -> None:
            if setting.name not in ("connect", "keyfile", "sysid") or self._quiet_settings:
                return
            if self.link is not None:
                self._say(f"lav: {setting.name} is now {setting.value!r}: opening the link to the bridge again")
                self.connect()
            else:
                self._say(f"lav: {setting.name} is now {setting.value!r} (the next lav command connects with it)")

        def disconnect(self) -> None:
            if self._probe is not None:
                self._probe.close()
                self._probe = None
            if self._sub is not None:
                self._sub.close()
                self._sub = None
            if self.link is not None:
                self.link.close()
                self.link = None

        def unload(self) -> None:
            self.disconnect()
            super().unload()

        # --- commands -------------------------------------------------------------------------------

        def cmd_lav(self, args: list[str]) -> None:
            if not args or args[0] in ("help", "-h", "--help"):
                self._say(USAGE)
                self._say(f"  now: connect {self.lav_settings.connect}, keyfile {self.lav_settings.keyfile or '-'}"
                          f" (else MAVProxy's signing key), sysid {self.lav_settings.sysid}, "
                          f"{'connected' if self.link is not None else 'not connected'}")
                return
            if args[0] == "set":
                self.lav_settings.command(args[1:])
                return
            if args[0] == "connect":
                self._quiet_settings = True         # this very command says what it connects to
                try:
                    if len(args) > 1:
                        self.lav_settings.set("connect", args[1])
                finally:
                    self._quiet_settings = False
                self.connect()
                return
            try:
                ns = self._parser.parse_args(args)
            except SystemExit:      # argparse printed the problem in one line
                return
            if self.link is None and not self.connect():
                return
            self._start(ns)

        def _start(self, ns: argparse.Namespace) -> None:
            from lavlink.operator.protocol import ADD, CLEAR, MOVE, REMOVE, TargetCommand, ThreatCommand

            mav = self.link.mav
            if ns.command == "zone":                # lav zone ...: lavlink.operator.zone_cli
                return start_in_mavproxy(self, ns)
            if ns.command == "status":
                self._add(StatusExchange(mav), lambda ex: self._say(_status_text(ex, self.lav_settings.connect)))
                return
            if ns.command == "target":
                cmds: list[Any] = [TargetCommand(ns.lat, ns.lon, ns.alt, ns.loiter_radius)]
            elif ns.threat_command == "list":
                self._add(ListExchange(mav), lambda ex: self._say(_table(ex.threats)))
                return
            elif ns.threat_command == "add":
                cmds = [ThreatCommand(ADD, ns.id, ns.lat, ns.lon, ns.radius_m, ns.degree, ns.vel[0], ns.vel[1], ns.ttl)]
            elif ns.threat_command == "move":
                cmds = [ThreatCommand(MOVE, ns.id, ns.lat, ns.lon)]
            elif ns.threat_command == "remove":
                cmds = [ThreatCommand(REMOVE, ns.id)]
            elif ns.threat_command == "clear":
                cmds = [ThreatCommand(CLEAR)]
            else:
                from lavlink.foundations.settings import ConfigError
                from lavlink.operator.files import load_threats, unnumbered

                try:
                    cmds = start_loaded_zones(self, list(load_threats(ns.file)))   # its polygons are zones
                except ConfigError as exc:
                    self._say(f"lav: {exc}")
                    return
                if unnumbered(cmds):     # new ids, among those this sender does not use at the bridge
                    self._add(ListExchange(mav), lambda ex: self._send_numbered(ns.file, cmds, ex.threats))
                    return
            self._send_commands(cmds)

        def _send_numbered(self, file: Any, cmds: list[Any], picture: Any) -> None:
            from lavlink.operator.files import number_threats

            cmds, given = number_threats(cmds, picture, self.lav_settings.sysid)
            self._say(f"lav: {file}: {len(given)} threats without an id get new ids {', '.join(map(str, given))}")
            self._send_commands(cmds)

        def _send_commands(self, cmds: list[Any]) -> None:
            for c in cmds:
                what = c.describe()
                ex = CommandExchange(c, self.link.mav, on_ack=lambda a, what=what: self._say(
                    f"lav: {what}: " + (f"accepted: {a.text}" if a.accepted else f"REJECTED: {a.explanation} ({a.reason})")))
                self._add(ex, lambda ex: ex.report is not None and self._say(f"lav:   {ex.report.line()}"))

        def _add(self, ex: Any, done: Callable[[Any], None]) -> None:
            self._exchanges.append((ex, time.monotonic() + self.lav_settings.timeout, done))

        # --- the idle task (MAVProxy's main loop) ---------------------------------------------------

        def idle_task(self) -> None:
            now = time.monotonic()
            if now >= self._guard_due:
                self._guard_due = now + GUARD_EVERY_S
                self._guard_forwarding()
            if self.link is None:
                return
            for _ in range(MAX_PER_IDLE):
                msg = self._sub.get(0)
                if msg is None:
                    break
                self._reach.heard(now)
                self._last_why = None
                self._on_bridge(msg)
                for ex, _, _ in self._exchanges:
                    ex.receive(msg, now)
            if self._exchanges and self._unreachable(now):
                return
            keep = []
            for ex, deadline, done in self._exchanges:
                sent = ex.poll(now).send
                if sent:
                    self._reach.sent(now)
                    self.link.send_all(sent)
                if ex.done:
                    done(ex)
                elif now > deadline:
                    what = ex.command.describe() if isinstance(ex, CommandExchange) else \
                        "the threat list" if isinstance(ex, ListExchange) else "the status"
                    self._say(f"lav: the bridge at {self.lav_settings.connect} answers, but {what} did not settle "
                              f"within {self.lav_settings.timeout:g} s (lav set timeout S)")
                else:
                    keep.append((ex, deadline, done))
            self._exchanges = keep
            self._refresh_map(now)

        def _unreachable(self, now: float) -> bool:
            """The bridge cannot be answering: say why (once), drop what waits for it."""
            if self._probe is not None and self._reach.heard_s is None:
                self._probe.poll(now)
            st = self.link.signing_stats()
            seen = Seen(wrong_key=st.wrong_key if st is not None else 0,
                        unsigned=st.unsigned_rejected if st is not None else 0,
                        refused=self._probe.refused if self._probe is not None else False)
            why = self._reach.verdict(now, seen)
            if why is None:
                return False
            asked = any(ex is not self._map_list for ex, _, _ in self._exchanges)
            if asked or why != self._last_why:       # the map's own refreshes say it once
                self._say(f"lav: {why}")
            self._last_why = why
            self._exchanges = []
            # the next command is judged afresh: the bridge may be up by then
            self._reach.first_sent_s = self._reach.heard_s = None
            if self._probe is not None:
                self._probe.refused = False
            return True

        def _guard_forwarding(self) -> None:
            """``set mavfwd_signing 0`` while MAVProxy signs its master (see the module's docstring)."""
            settings = self.mpstate.settings
            if not self.lav_settings.fwd_guard or not getattr(settings, "mavfwd_signing", False):
                return
            masters = getattr(self.mpstate, "mav_master", None) or []
            if not any(getattr(getattr(m.mav, "signing", None), "sign_outgoing", False) for m in masters):
                return
            settings.set("mavfwd_signing", False)
            self._say("lav: MAVProxy now signs its master link, and with mavfwd_signing on it would re-sign the "
                      "bridge's frames from its --out and die on LAV_PLAN_STATUS (a message it cannot pack): "
                      "set mavfwd_signing 0. Frames from the outputs now reach the vehicle unsigned; a vehicle "
                      "that requires signing needs the bridge's security.sign_vehicle = true (lav set fwd_guard 0 "
                      "turns this guard off)")

        def _on_bridge(self, msg: Any) -> None:
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                line = self._texts.add(msg)
                if line is not None:
                    self._say(f"lavlink: {line}")
                self._relay(msg)
            elif kind == "LAV_PLAN_STATUS":
                self._relay(msg)
                state = int(msg.state)
                if state == LAV_PLAN_STATE_PLANNING:    # the marker of each job: not news
                    return
                if (msg.replan_count, state) != self._last_plan:
                    self._last_plan = (msg.replan_count, state)
                    from lavlink.mavlink.lav_codes import PLAN_STATES

                    name = PLAN_STATES[state] if state < len(PLAN_STATES) else str(state)
                    cost = f"cost {msg.cost:.1f}, " if math.isfinite(msg.cost) else ""
                    self._say(f"lavlink plan: cycle {msg.replan_count} {name}, {cost}{msg.items} items")
                    self._plan_vehicles.add(int(getattr(msg, "vehicle", 0) or 0))
                    if state in (LAV_PLAN_STATE_ACTIVE, LAV_PLAN_STATE_HOLDING) and msg.replan_count > self._last_cycle:
                        self._last_cycle = msg.replan_count
                        self._plan_changed()

        @property
        def _fleet(self) -> bool:
            return len(self._plan_vehicles - {0}) > 1

        def _plan_changed(self) -> None:
            self._list_due = 0.0            # redraw the threats now
            if self._fleet:
                # MAVProxy's wp module holds one vehicle's mission: the bridge gives every vehicle's route
                if not any(isinstance(ex, PlanExchange) for ex, _, _ in self._exchanges):
                    self._add(PlanExchange(self.link.mav), lambda ex: self.drawer.draw_routes(ex.routes))
                return
            if self.lav_settings.wp_refresh and self.mpstate.master() is not None and self.module("wp") is not None:
                self.mpstate.functions.process_stdin("wp list")

        def _relay(self, msg: Any) -> None:
            """The bridge's report to MAVProxy's outputs (a GCS there never hears the bridge)."""
            outputs = getattr(self.mpstate, "mav_outputs", [])
            if not self.lav_settings.relay or not outputs:
                return
            data = _repack(msg, self.link.mav)
            for out in outputs:
                try:
                    out.write(data)
                except OSError:
                    pass

        def _refresh_map(self, now: float) -> None:
            if not self.drawer.maps():
                return
            self.zone_layer.refresh(self, now)
            if now >= self._list_due and not any(isinstance(ex, ListExchange) for ex, _, _ in self._exchanges):
                self._list_due = now + MAP_REFRESH_S
                self._map_list = ListExchange(self.link.mav)
                self._exchanges.append((self._map_list, now + MAP_REFRESH_S,
                                        lambda ex: self.drawer.draw_threats(ex.threats)))
                if self._fleet:               # and every vehicle's route, in case a cycle's news was missed
                    self._exchanges.append((PlanExchange(self.link.mav), now + MAP_REFRESH_S,
                                            lambda ex: self.drawer.draw_routes(ex.routes)))
            wp = self.module("wp")
            if self._fleet:
                self.drawer.draw_plan([])       # the routes are drawn per vehicle (_plan_changed)
            elif wp is not None and getattr(wp.wploader, "last_change", None) != self._wp_change:
                self._wp_change = wp.wploader.last_change
                self.drawer.draw_plan(plan_points(wp.wploader))

        def _say(self, text: str) -> None:
            self.mpstate.console.writeln(text)

    return Module


@contextlib.contextmanager
def _dialect_kept() -> Iterator[None]:
    """Keep MAVProxy's dialect: ``mavutil.mavlink_connection(dialect=...)``, which lavlink's link
    layer calls, sets pymavlink's *process-wide* dialect, and MAVProxy (ardupilotmega: RADIO,
    RADIO_STATUS, ...) must not find itself speaking lavlink's. The link keeps its own parser."""
    from pymavlink import mavutil

    previous = mavutil.current_dialect
    try:
        yield
    finally:
        if mavutil.current_dialect != previous:
            mavutil.set_dialect(previous)


def _repack(msg: Any, mav: Any) -> bytes:
    """``msg`` packed afresh, unsigned, with its sender's ids (pymavlink's MAVLink packer)."""
    packer = mav.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent())
    return bytes(msg.pack(packer, force_mavlink1=False))


def _parser() -> argparse.ArgumentParser:
    """``lav``'s arguments: the operator commands' parsers, and ``set``/``connect``/``help`` so that
    an unknown command is answered with the whole list (those three are handled before parsing)."""
    from lavlink.operator.cli import _one_line, add_operator_parsers

    root = _one_line(argparse.ArgumentParser(prog="lav", add_help=False))
    sub = root.add_subparsers(dest="command", required=True)
    add_operator_parsers(sub, common=argparse.ArgumentParser(add_help=False))
    sub.add_parser("set", help="a module setting: connect, keyfile, sysid, relay, wp_refresh, timeout, fwd_guard")
    sub.add_parser("connect", help="(re)open the link to the bridge")
    sub.add_parser("help", help="the commands and the settings in use")
    return root


def _table(threats: Sequence[ThreatInfo]) -> str:
    from lavlink.operator.view import threat_table

    return threat_table(threats)


def _status_text(ex: Any, connect: str) -> str:
    from lavlink.operator.view import status_text

    return status_text(ex.info, connect)


def init(mpstate: Any) -> Any:
    """MAVProxy's module entry point (``module load lavlink.operator.mavproxy``)."""
    return _module_class()(mpstate)
