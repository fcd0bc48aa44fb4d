"""The desk in the running bridge: the glue between :class:`~lavlink.bridge.desk.Desk`
(sans-IO) and the bridge's links and world thread.

The bridge calls it from a few one-line hooks: ``start``/``stop``, ``tick`` at every world-thread
turn, ``message`` after ingestion, ``outcome`` after a cycle ended, ``send_local`` beside every
report. Everything runs on the world thread except ``start``/``stop``.

It owns the optional fence mirror (``fence.mirror``, :class:`FenceMirrorRuntime`) and the optional
**local unsigned listen link** (``security.local_listen``): a second
listen link without signing, for tools that cannot sign (MAVSDK-Python). It must be ``udpin`` on a
loopback address, so that only processes on the bridge's machine reach it; frames arriving there
go through the same filters, rate limits and ingestion as the signed link's.
"""

from __future__ import annotations

import ipaddress
import logging
import math
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any, Protocol

from lavlink.bridge.core import vehicle_autopilot
from lavlink.bridge.desk import (
    Answer,
    BridgeView,
    CoreView,
    Desk,
    REQUESTS,
    not_ready_reason,
)
from lavlink.bridge.desk_wire import to_mavlink
from lavlink.bridge.world import ThreatRemove, World
from lavlink.mavlink.link import MavLink, normalise_url
from lavlink.foundations.settings import ConfigError

log = logging.getLogger(__name__)

COMMANDS = ("LAV_THREAT", "LAV_TARGET", "LAV_ZONE")
LISTEN_TAGS = ("listen", "local")
MAX_ADDRESSES = 256


def local_listen_url(url: str) -> str:
    """``security.local_listen`` checked: ``udpin:`` on a loopback address (anything else would let
    other machines inject threats without a signature)."""
    url = normalise_url(url)
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    problem = None
    if scheme != "udpin":
        problem = f"a udpin: URL (got {scheme or url!r})"
    else:
        try:
            if not ipaddress.ip_address(host.strip("[]")).is_loopback:
                problem = f"a loopback address such as 127.0.0.1 (got {host})"
        except ValueError:
            problem = f"a numeric loopback address such as 127.0.0.1 (got {host!r})"
    if problem is None and not port.isdigit():
        problem = f"a port number (got {port!r})"
    if problem is not None:
        raise ConfigError("bridge config", "security.local_listen",
                            f"{problem}: the local listen link is unsigned, so it must stay on this machine")
    return url


class DeskHost(Protocol):
    """What the desk needs of the bridge around it (the bridge is the one that builds the desk)."""

    config: Any
    clock: Any
    listen_link: MavLink
    tlog: Any
    fleet: Any               # lavlink.bridge.fleet.FleetCore: world, in_flight, wake_in, on_update
    vehicle_link: Any

    @property
    def missions(self) -> Any: ...          # the first vehicle's MissionLink (None until it is heard)

    @property
    def last_good(self) -> Any: ...

    def post(self, tag: str, item: Any) -> None: ...

    def inbox_subscription(self, link: MavLink, tag: str) -> Any: ...

    def snapshot(self) -> Any: ...

    def vehicle_views(self, now: float) -> Any: ...


class DeskRuntime:
    """The desk of one :class:`~lavlink.bridge.bridge.Bridge`."""

    def __init__(self, bridge: DeskHost) -> None:
        self.bridge = bridge
        config = bridge.config
        self.desk = Desk(config)
        self.enabled = config.desk.answer
        self._started_s = bridge.clock()
        self._where: OrderedDict[tuple[int, int], str] = OrderedDict()   # requester -> link tag
        self._sub: Any = None
        self.mirror = FenceMirrorRuntime(bridge) if config.fence.mirror else None
        self.local_link: MavLink | None = None
        if config.security.local_listen:
            url = local_listen_url(config.security.local_listen)
            log.warning("SECURITY: the local listen link %s is UNSIGNED: any process on this machine can inject "
                        "threats and targets there (security.local_listen)", url)
            link = bridge.listen_link
            self.local_link = MavLink(url, source_system=link.source_system, source_component=link.source_component,
                                      heartbeat=link.heartbeat, tlog=bridge.tlog, tlog_received=False, name="local",
                                      max_peers=config.limits.peers)

    # --- lifetime (the bridge's start/stop) ---------------------------------------------------------

    def start(self) -> None:
        self._started_s = self.bridge.clock()
        if self.local_link is not None:     # first: a port in use fails the start before any thread runs
            self.local_link.start()
            self._sub = self.bridge.inbox_subscription(self.local_link, "local")
        if self.mirror is not None:
            self.mirror.start()

    def stop(self) -> None:
        if self.mirror is not None:          # before the links close: it restores the operator's fence
            self.mirror.stop()
        if self._sub is not None:
            self._sub.close()
        if self.local_link is not None:
            self.local_link.close()

    # --- the world thread ---------------------------------------------------------------------------

    def tick(self, now: float) -> None:
        """Expire threats whose ttl ran out; answer commands no cycle will carry."""
        core = self.bridge.fleet
        for key in self.desk.expired(core.world, now):
            log.info("threat %s expired (its ttl ran out): removed", key)
            core.on_update(ThreatRemove(key))
        if self.mirror is not None:
            self.mirror.tick(core.world)
        if not self.desk.pending:
            return
        world = core.world
        in_flight = core.in_flight
        view = CoreView(world=world, in_flight_version=in_flight.world.version if in_flight is not None else None,
                        replan_pending=math.isfinite(core.wake_in(now)),
                        not_ready=not_ready_reason(world, vehicle_autopilot(world, self.bridge.config) is not None))
        answers = self.desk.tick(view, now)
        if self.enabled:
            self._send(answers)

    def message(self, tag: str, msg: Any, outcome: Any, before: World, now: float) -> None:
        """A message from link ``tag`` was ingested (``outcome``); ``before`` is the world before it."""
        if tag not in LISTEN_TAGS:
            return          # commands over the vehicle link are ingested as before, not answered
        kind = msg.get_type()
        if kind not in COMMANDS and kind not in REQUESTS:
            return
        self._where[(msg.get_srcSystem(), msg.get_srcComponent())] = tag
        self._where.move_to_end((msg.get_srcSystem(), msg.get_srcComponent()))
        while len(self._where) > MAX_ADDRESSES:
            self._where.popitem(last=False)
        if kind in COMMANDS:
            answers = self.desk.on_command(msg, outcome, before, self.bridge.fleet.world_for(msg), now)
        elif self._for_us(msg):
            answers = self.desk.on_request(msg, self.view(now), now)
        else:
            answers = []
        if self.enabled:
            self._send(answers)

    def fence_in(self, fence: Any) -> Any:
        """The downloaded fence's threats without the mirror's own circles."""
        return self.mirror.fence_in(fence) if self.mirror is not None else fence

    def outcome(self, outcome: Any, now: float) -> None:
        answers = self.desk.on_outcome(outcome, now)
        if self.enabled:
            self._send(answers)

    def view(self, now: float) -> BridgeView:
        b = self.bridge
        return BridgeView(world=b.fleet.world, stats=b.snapshot(), last_good=b.last_good, vehicles=b.vehicle_views(now),
                          uptime_s=now - self._started_s, listen_signed=b.listen_link.signed,
                          vehicle_signed=b.vehicle_link.signed, fence_mirror=b.config.fence.mirror)

    def _for_us(self, msg: Any) -> bool:
        ids = self.bridge.config.ids
        return msg.target_system in (0, ids.system) and msg.target_component in (0, ids.component)

    # --- sending ------------------------------------------------------------------------------------

    def _send(self, answers: Sequence[Answer]) -> None:
        b = self.bridge
        for answer in answers:
            tag = self._where.get(answer.target, "listen")
            link = self.local_link if tag == "local" and self.local_link is not None else b.listen_link
            link.send(to_mavlink(answer, link.mav))

    def send_local(self, msgs: Sequence[Any]) -> None:
        """The bridge's reports (STATUSTEXT, LAV_PLAN_STATUS) on the local link too."""
        if self.local_link is not None:
            self.local_link.send_all(msgs)


class FenceMirrorRuntime:
    """``fence.mirror``: keeps the vehicle's geofence = the operator's fence + the threat circles
    (:mod:`lavlink.bridge.fence_mirror`), on a thread of its own (a fence transfer blocks; MissionLink
    serialises it with the mission uploads), and puts the operator's fence back at stop.

    It never uploads before it has downloaded the operator's fence: a failed download is retried, and
    the vehicle's fence stays as it was meanwhile."""

    RETRY_S = 2.0

    def __init__(self, bridge: DeskHost) -> None:
        import threading

        self.bridge = bridge
        self.operator_items: tuple[Any, ...] | None = None
        self.uploaded: tuple[Any, ...] | None = None     # the circles of the last accepted upload
        self.own: tuple[Any, ...] = ()                   # every circle the mirror may have on the vehicle
        self.uploads = 0
        self._threats: Any = None
        self._zones: Any = None
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        import threading

        self._thread = threading.Thread(target=self._run, name="bridge-fence-mirror", daemon=True)
        self._thread.start()

    def tick(self, world: World) -> None:
        if world.threats is not self._threats or world.zones is not self._zones:   # what is mirrored
            self._threats, self._zones = world.threats, world.zones
            self._wake.set()

    def fence_in(self, fence: Any) -> Any:
        from lavlink.bridge.fence_mirror import strip_own_tracks

        with self._lock:
            own = self.own
        return strip_own_tracks(fence, own) if own else fence

    def _run(self) -> None:
        import time as _time

        from lavlink.bridge.fence_mirror import mirror_fence, same_circles, strip_own
        from lavlink.mavlink.items import MissionType
        from lavlink.mavlink.result import MissionResult

        check_s = self.bridge.config.mission.check_interval_s or 30.0
        next_check = 0.0
        while not self._stopping.is_set():
            missions = self.bridge.missions
            if missions is None:                # the first vehicle is not heard yet
                self._stopping.wait(self.RETRY_S)
                continue
            now = _time.monotonic()
            if self.operator_items is None or now >= next_check:
                done = missions.download(MissionType.FENCE)
                if done.result is not MissionResult.ACCEPTED:
                    log.warning("fence mirror: fence download %s; trying again", done.result.name)
                    self._stopping.wait(self.RETRY_S)
                    continue
                with self._lock:
                    own = self.own
                theirs = strip_own(done.items, own)
                if self.operator_items is not None and [_key(i) for i in theirs] != \
                        [_key(i) for i in self.operator_items]:
                    log.warning("fence mirror: the vehicle's fence was changed behind the bridge: its %d "
                                "items are the operator's fence now", len(theirs))
                    self.uploaded = None
                elif len(done.items) - len(theirs) != sum(shape.items for shape in self.uploaded or ()):
                    self.uploaded = None        # our circles are not all there (a reboot?): upload again
                self.operator_items = theirs
                next_check = now + check_s
            world = self.bridge.fleet.world
            fence = mirror_fence(self.operator_items, world, self.bridge.config.limits.mission_items)
            if self.uploaded is None or not same_circles(fence.circles, self.uploaded):
                with self._lock:
                    self.own = tuple({*self.own, *fence.circles})   # both the old circles and the new
                done = missions.upload(fence.items, MissionType.FENCE)
                if done.result is MissionResult.ACCEPTED:
                    self.uploaded = fence.circles
                    self.uploads += 1
                    with self._lock:
                        self.own = fence.circles
                    log.info("fence mirror: %d operator items + %d threat circles on the vehicle%s",
                             len(self.operator_items), len(fence.circles),
                             f" ({len(fence.skipped)} not mirrored: {', '.join(fence.skipped)})" if fence.skipped
                             else "")
                else:
                    log.warning("fence mirror: fence upload %s; trying again", done.result.name)
                    self._stopping.wait(self.RETRY_S)
                    continue
            self._wake.wait(1.0)
            self._wake.clear()

    def stop(self) -> None:
        from lavlink.bridge.fence_mirror import restore_items
        from lavlink.mavlink.items import MissionType
        from lavlink.mavlink.result import MissionResult

        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=30.0)
        if self.operator_items is None or not self.uploads:
            return
        missions = self.bridge.missions
        if missions is None:
            return
        done = missions.upload(restore_items(self.operator_items), MissionType.FENCE)
        if done.result is MissionResult.ACCEPTED:
            log.info("fence mirror: the operator's fence (%d items) restored", len(self.operator_items))
        else:
            log.error("fence mirror: restoring the operator's fence FAILED (%s): the vehicle still holds the "
                      "bridge's threat circles", done.result.name)


def _key(item: Any) -> tuple[int, int, int, float]:
    """A fence item by meaning (autopilots report other frame codes on download)."""
    return item.command, item.lat_e7, item.lon_e7, round(float(item.param1), 1)
