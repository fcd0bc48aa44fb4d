"""The fleet, sans-IO: every vehicle's world model, one shared threat picture, who gives way to whom.

A bridge serves up to ``fleet.max_vehicles`` vehicles. A vehicle is a (link, system id) pair: it is
declared in the config (``[[vehicle]]`` tables; without any, the ``[ids]`` vehicle of a
single-vehicle bridge) or found from its autopilot's HEARTBEAT on a vehicle link
(``fleet.discover``). Each vehicle has its own :class:`~lavlink.bridge.core.BridgeCore` (world
model, triggers, debounce, link watch) built with the vehicle's own settings
(:func:`vehicle_settings`: its ids, cruise altitude, loiter radius); the planning cycles are counted
once for the whole fleet.

What is shared: threats (LAV_THREAT, ADS-B tracks, every vehicle's geofence circles) go into every
vehicle's world; a LAV_TARGET goes to the vehicle it names, or to all. Messages from a vehicle
(HEARTBEAT, GLOBAL_POSITION_INT, HOME_POSITION, MISSION_CURRENT) go to that vehicle's core only. A
system id heard on a second link is refused there, with one clear line: two autopilots with one id
cannot be told apart.

World versions are counted for the fleet: whenever a vehicle's world changes in a way the planner
cares about (threats, target, home), it takes the fleet's next version number, so that a cycle of
any vehicle that planned version ``v`` has seen every change up to ``v`` (the operator's desk matches
commands to cycles by it).

Who gives way: vehicles are ordered by ``priority`` (higher first), then by system id (lower
first). A vehicle's plan keeps clear of the trajectories of every vehicle before it
(:mod:`lavlink.bridge.intent`), and of every vehicle that cannot give way (:meth:`FleetVehicle.stuck`:
one that flies no plan and has none coming). :meth:`FleetCore.separation_check` re-predicts every
pair from the latest fixes and makes the vehicle that gives way plan again: the later one, unless it
is stuck, or unless it already found no way round: then the earlier one keeps clear of it instead
(:meth:`FleetCore.yields`).
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from lavlink.bridge.config import BridgeConfig, TargetConfig, VehicleConfig
from lavlink.bridge.core import BridgeCore, CycleOutcome, Job, vehicle_autopilot
from lavlink.bridge.ingest import Ingestor, Outcome, Rejected
from lavlink.bridge.intent import Intent, Separation, boxes_meet, closest, intent_of, reach_box
from lavlink.bridge.world import (Target, TargetSet, ThreatTrack, ThreatUpsert, Update, World, ZoneTrack, ZoneUpsert,
                                  apply, expire)
from lavlink.foundations.ratelog import CountingLog
from lavlink.mavlink.dialects.lavlink_v20 import MAV_AUTOPILOT_INVALID, MAV_TYPE_GCS
from lavlink.mission.route import Mission

log = logging.getLogger(__name__)

SHARED = ("LAV_THREAT", "LAV_TARGET", "ADSB_VEHICLE", "LAV_ZONE")
GIVE_WAY_AGAIN_S = 3.0        # a vehicle that gave way is not asked again sooner (its new plan is on its way)
NO_WORSE_M = 50.0             # a known shortfall is not replanned for unless it grows by more than this


def vehicle_settings(config: BridgeConfig, vehicle: VehicleConfig) -> BridgeConfig:
    """The bridge's settings as one vehicle's core sees them: its ids, altitude and loiter radius."""
    m = config.mission
    return replace(config, ids=replace(config.ids, vehicle_system=vehicle.system, vehicle_component=vehicle.component),
                   mission=replace(m, altitude_m=vehicle.altitude_m or m.altitude_m,
                                   loiter_radius_m=vehicle.loiter_radius_m or m.loiter_radius_m))


def declared_vehicles(config: BridgeConfig) -> tuple[VehicleConfig, ...]:
    """The ``[[vehicle]]`` tables, or the one vehicle of ``[ids]`` when there are none."""
    if config.vehicle:
        return config.vehicle
    ids = config.ids
    return (VehicleConfig(system=ids.vehicle_system, component=ids.vehicle_component),)


@dataclass
class FleetVehicle:
    """One vehicle of the fleet, owned by the world thread."""

    declared: VehicleConfig
    config: BridgeConfig              # the bridge's settings with this vehicle's own
    core: BridgeCore
    link: int | None                  # index of the vehicle link it is on (None: not heard yet)
    planned: Intent | None = None     # a plan made for it and on its way to the vehicle, as made ...
    planned_cycle: int = 0            # ... in this cycle
    gave_way_s: float = -math.inf
    known_short: dict[int, float] = field(default_factory=dict)   # its plan in force is this short of each (m)
    yields_to: set[int] = field(default_factory=set)   # later vehicles it keeps clear of: they found no way round it
    # the latest re-prediction of its approach to every vehicle whose reach it shares, and when it was made
    predicted: tuple[Separation, ...] = ()
    predicted_s: float | None = None

    @property
    def system(self) -> int:
        return self.declared.system

    @property
    def order(self) -> tuple[int, int]:
        """Sort key: who plans first (the others give way to it)."""
        return -self.declared.priority, self.declared.system

    def stuck(self, intent: Intent | None) -> bool:
        """It flies no plan of the bridge's and none is coming (its target is unreachable, it is
        lost, it holds): it cannot give way, so the others keep clear of it whatever their priority."""
        return intent is not None and not intent.flying_plan and self.planned is None and not self.core.busy()

    def intent(self) -> Intent | None:
        """Where it will be: a plan on its way, as the planner made it (so that every later round
        sees the same trajectory whenever its post arrived), else the plan in force from its fix."""
        if self.planned is not None:
            return self.planned
        world = self.core.world
        return intent_of(self.system, world, self.core.plan_in_force, vehicle_autopilot(world, self.config), self.config)


def _target(config: TargetConfig | None, vehicle: VehicleConfig, base: BridgeConfig) -> TargetConfig | None:
    if vehicle.target:
        alt = config.alt_m if config is not None else base.mission.altitude_m
        radius = vehicle.loiter_radius_m or (config.loiter_radius_m if config is not None else base.mission.loiter_radius_m)
        return TargetConfig(vehicle.target[0], vehicle.target[1], alt, radius)
    return config


class FleetCore:
    """The vehicles' cores and the shared picture (see the module docstring). Single-threaded."""

    def __init__(self, config: BridgeConfig, target: TargetConfig | None = None,
                 links: Sequence[str] = ("vehicle",)) -> None:
        self.config = config
        self.target = target or config.target
        self.links = tuple(links)
        self.shared = Ingestor(config)
        self.picture = World()           # the shared threats and zones (and nothing else)
        self.vehicles: dict[int, FleetVehicle] = {}
        self._cycles = itertools.count(1)
        self._version = 0
        self._refusals = CountingLog(log)
        self._said: set[tuple[int, int]] = set()
        for declared in declared_vehicles(config):
            link = declared.link - 1 if declared.link else (0 if len(self.links) == 1 else None)
            if link is not None and link >= len(self.links):
                from lavlink.foundations.settings import ConfigError

                raise ConfigError("bridge config", f"vehicle (system {declared.system}).link",
                                  f"a vehicle link 1..{len(self.links)} (there are {len(self.links)} --vehicle links)",
                                  declared.link)
            self._add(declared, link)

    # --- the vehicles --------------------------------------------------------------------------------

    def _add(self, declared: VehicleConfig, link: int | None) -> FleetVehicle:
        config = vehicle_settings(self.config, declared)
        core = BridgeCore(config, _target(self.target, declared, self.config), cycles=self._cycles)
        if self.picture.threats or self.picture.zones:   # a vehicle found later sees the picture as it stands
            core.world = replace(core.world, threats=self.picture.threats, zones=self.picture.zones)
        vehicle = FleetVehicle(declared, config, core, link)
        self.vehicles[declared.system] = vehicle
        self._stamp([vehicle], -1)
        return vehicle

    def _stamp(self, vehicles: Sequence[FleetVehicle], before: int | dict[int, int]) -> None:
        """Give the worlds that changed (their version is not ``before``) the fleet's next version."""
        changed = [v for v in vehicles
                   if v.core.world.version != (before if isinstance(before, int) else before[v.system])]
        if changed:
            self._version += 1
            for v in changed:
                v.core.world = replace(v.core.world, version=self._version)

    def ordered(self) -> list[FleetVehicle]:
        """The vehicles in planning order: the first plans first, the others give way to it."""
        return sorted(self.vehicles.values(), key=lambda v: v.order)

    @property
    def world(self) -> World:
        """The first vehicle's world (a single-vehicle bridge's world)."""
        return self.primary.core.world

    def world_for(self, msg: Any) -> World:
        """The world a command changes, as the operator's desk describes it: the vehicle a LAV_TARGET
        names, else the first vehicle's (threats are in every world alike)."""
        system = int(getattr(msg, "vehicle", 0) or 0) if msg.get_type() == "LAV_TARGET" else 0
        vehicle = self.vehicles.get(system) or self.primary
        return vehicle.core.world

    @property
    def in_flight(self) -> Job | None:
        """The newest job in flight of any vehicle (the one that planned the newest world)."""
        flying = [v.core.in_flight for v in self.vehicles.values() if v.core.in_flight is not None]
        return max(flying, key=lambda j: j.world.version) if flying else None

    @property
    def primary(self) -> FleetVehicle:
        """The first vehicle (of a single-vehicle bridge: the vehicle)."""
        return self.ordered()[0]

    def homes(self) -> list[Any]:
        return [v.core.world.home for v in self.vehicles.values() if v.core.world.home is not None]

    def _admit(self, msg: Any, link: int, now: float) -> FleetVehicle | None:
        """A HEARTBEAT from an autopilot the fleet does not know yet: a new vehicle, if there is room."""
        system = msg.get_srcSystem()
        if not self.config.fleet.discover or msg.autopilot == MAV_AUTOPILOT_INVALID or msg.type == MAV_TYPE_GCS:
            return None
        if len(self.vehicles) >= self.config.fleet.max_vehicles:
            self._refusals.count("more vehicles than fleet.max_vehicles", now,
                                 f"vehicle {system} on link {link + 1} ({self.links[link]}) refused: the bridge serves "
                                 f"fleet.max_vehicles = {self.config.fleet.max_vehicles} vehicles already")
            return None
        vehicle = self._add(VehicleConfig(system=system, component=msg.get_srcComponent()), link)
        log.info("vehicle %d found on link %d (%s)", system, link + 1, self.links[link])
        return vehicle

    # --- inputs --------------------------------------------------------------------------------------

    def on_message(self, msg: Any, now: float, link: int | None = 0) -> Outcome:
        """Ingest one message that arrived on vehicle link ``link`` (None: a listen link, where only
        threats and targets are taken)."""
        kind = msg.get_type()
        if kind in SHARED:
            return self._shared(msg, now)
        if link is None:
            return None
        system = msg.get_srcSystem()
        vehicle = self.vehicles.get(system)
        if vehicle is None:
            if kind != "HEARTBEAT":
                return None
            vehicle = self._admit(msg, link, now)
            if vehicle is None:
                return None
        if vehicle.link is None:
            vehicle.link = link
        elif vehicle.link != link:
            return self._two_links(vehicle, link, kind, now)
        before = vehicle.core.world.version
        outcome = vehicle.core.on_message(msg, now)
        self._stamp([vehicle], before)
        return outcome

    def _two_links(self, vehicle: FleetVehicle, link: int, kind: str, now: float) -> Rejected:
        reason = "system id on two links"
        self._refusals.count(reason, now,
                             f"vehicle {vehicle.system} is heard on link {link + 1} ({self.links[link]}) as well as on "
                             f"link {vehicle.link + 1} ({self.links[vehicle.link]}): two autopilots with one system id "
                             "cannot be told apart, so its frames on the second link are ignored (give each autopilot "
                             "its own system id: SYSID_THISMAV on ArduPilot, MAV_SYS_ID on PX4)")  # type: ignore[operator]
        return Rejected(reason, kind)

    def _shared(self, msg: Any, now: float) -> Outcome:
        outcome = self.shared.ingest(msg, self.picture, now, homes=self.homes())
        if outcome is None or isinstance(outcome, Rejected):
            return outcome
        self.on_update(outcome)
        return outcome

    def on_update(self, update: Update) -> None:
        """A world update for the fleet: threats and fences to every vehicle, a target to the one
        it names (or all)."""
        before = {v.system: v.core.world.version for v in self.vehicles.values()}
        if isinstance(update, TargetSet):
            for v in self.vehicles.values():
                if update.system in (0, v.system):
                    v.core.on_update(update)
        else:
            self.picture = apply(self.picture, update)
            for v in self.vehicles.values():
                v.core.on_update(update)
        self._stamp(list(self.vehicles.values()), before)

    def restore(self, threats: tuple[ThreatTrack, ...], targets: dict[int, Target],
                zones: tuple[ZoneTrack, ...] = ()) -> None:
        """The threat picture, zones and targets of an earlier run (see :mod:`lavlink.bridge.persist`)."""
        for track in threats:
            self.on_update(ThreatUpsert(track))
        for zone in zones:
            self.on_update(ZoneUpsert(zone))
        for system, target in targets.items():
            self.on_update(TargetSet(target, system))

    def on_outcome(self, outcome: CycleOutcome) -> None:
        vehicle = self.vehicles.get(outcome.job.system)
        if vehicle is None:
            return
        if outcome.job.cycle >= vehicle.planned_cycle:
            vehicle.planned = None       # on the vehicle (plan_in_force), or not: it flies the old one
        if outcome.on_vehicle:
            vehicle.known_short = {s.system: s.margin_m for s in outcome.separation if not s.kept}
            # what it yielded to and now keeps clear of needs no more yielding
            vehicle.yields_to -= {s.system for s in outcome.separation if s.kept}
        vehicle.core.on_outcome(outcome)

    def on_planned(self, system: int, cycle: int, mission: Mission | None, intent: Intent | None) -> None:
        """Cycle ``cycle`` made a plan (``mission``, flown as ``intent``) for ``system`` that goes to
        the vehicle now: until its outcome, the others predict the vehicle on it."""
        if (vehicle := self.vehicles.get(system)) is not None and cycle >= vehicle.planned_cycle:
            vehicle.planned, vehicle.planned_cycle = intent, cycle

    def demand(self, system: int, reason: str, now: float) -> None:
        if (vehicle := self.vehicles.get(system)) is not None:
            vehicle.core.demand(reason, now)

    # --- outputs -------------------------------------------------------------------------------------

    def poll(self, now: float) -> list[Job]:
        """The jobs due now, in planning order."""
        return [job for v in self.ordered() if (job := v.core.poll(now)) is not None]

    def housekeeping(self, now: float) -> list[tuple[int, str]]:
        """Once a second, for every vehicle: (system, what to do) — "request home", "link lost"."""
        todo = []
        for v in self.ordered():
            before = v.core.world.version
            todo += [(v.system, what) for what in v.core.housekeeping(now)]
            self._stamp([v], before)           # stale ADS-B tracks expired
        self.picture = expire(self.picture, now, self.config.adsb.stale_s)
        return todo

    def refusals(self) -> dict[str, int]:
        """Vehicles refused (beyond fleet.max_vehicles, a system id on two links), by reason."""
        return dict(self._refusals.counts())

    def quiet(self) -> bool:
        return all(v.core.quiet() for v in self.vehicles.values())

    def wake_in(self, now: float) -> float:
        return min((v.core.wake_in(now) for v in self.vehicles.values()), default=math.inf)

    def intents(self) -> dict[int, Intent]:
        """Every vehicle's predicted trajectory, from its latest fix."""
        return {v.system: i for v in self.vehicles.values() if (i := v.intent()) is not None}

    def separation_check(self, now: float) -> list[tuple[int, int, Separation]]:
        """Every pair whose predicted separation broke; the later vehicle of each is made to plan
        again (unless it is planning already, or gave way a moment ago). Returns (gives way, to,
        the broken separation)."""
        if self.config.fleet.separation_m <= 0:
            return []
        intents = self.intents()
        order = self.ordered()
        homes = self.homes()
        if not homes:
            return []
        frame = homes[0]        # one frame for every pair: each intent is projected once
        boxes = {s: reach_box(i, frame, now, self.config) for s, i in intents.items()}
        predicted: dict[int, list[Separation]] = {v.system: [] for v in order}
        broken = []
        for i, first in enumerate(order):
            a = intents.get(first.system)
            if a is None:
                continue
            for later in order[i + 1:]:
                b = intents.get(later.system)
                if b is None or not boxes_meet(boxes[first.system], boxes[later.system]):
                    continue
                s = closest(b, a, self.config, frame, now)
                predicted[later.system].append(s)
                predicted[first.system].append(replace(s, system=later.system))
                if s.kept:
                    continue
                gives, to = (first, later) if later.stuck(b) and not first.stuck(a) else (later, first)
                broken.append((gives.system, to.system, s))
                known = gives.known_short.get(to.system)
                if known is not None and s.margin_m >= known - NO_WORSE_M:
                    # it found no way round: asking it again would only upload the same shortfall.
                    # The other one gives way to it this time (prioritised planning's usual remedy:
                    # the blocked vehicle goes first)
                    gives, to = to, gives
                    if to.system in gives.yields_to or to.system in gives.known_short:
                        continue
                    gives.yields_to.add(to.system)
                if not gives.core.busy() and now - gives.gave_way_s >= GIVE_WAY_AGAIN_S \
                        and gives.core.plan_in_force is not None:
                    gives.gave_way_s = now
                    gives.core.demand(f"separation from vehicle {to.system}", now)
        for v in order:
            v.predicted, v.predicted_s = tuple(predicted[v.system]), now
        return broken

    def yields(self) -> dict[int, frozenset[int]]:
        """Per vehicle, the vehicles after it in the order that it keeps clear of all the same:
        they could find no way round it."""
        return {v.system: frozenset(v.yields_to) for v in self.vehicles.values() if v.yields_to}

    def stuck_systems(self, intents: dict[int, Intent]) -> frozenset[int]:
        """The vehicles that cannot give way now (see :meth:`FleetVehicle.stuck`)."""
        return frozenset(v.system for v in self.vehicles.values() if v.stuck(intents.get(v.system)))

