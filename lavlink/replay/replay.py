"""Re-running the bridge's planning on a recorded flight.

The log's messages go, in order and with their recorded times, through the same
:class:`~lavlink.bridge.core.BridgeCore` the live bridge runs: the same ingestion, world model,
triggers and debounce. Each job is planned with :func:`~lavlink.bridge.core.plan_job` and turned into
a mission with :func:`~lavlink.bridge.core.job_mission`, as live.

A log written by the bridge marks each of its jobs with a LAV_PLAN_STATUS(planning) right after the
messages that job saw; the replay then takes its snapshots at those marks ("aligned"), compares its
trigger reasons with those the bridge reported in STATUSTEXT, and its missions with the
MISSION_ITEM_INTs the bridge sent. Any other log (MAVProxy's, a GCS's) is replayed on its timestamps
alone, the debounce measured in log time; without a HOME_POSITION in it, the vehicle's first position
fix is the origin of the planning frame.

A replay has two halves. This module is the reading half: the frames in file order (the
streaming :class:`~lavlink.replay.tlog_reader.TlogReader`), which of them to decode and when.
:class:`~lavlink.replay.core_driver.CoreDriver` is the half that drives the core (ingestion, polls,
the job marks and the live-cycle bookkeeping) and plans; its time is reported apart
(:class:`ReplayTiming`): reading and filtering, and the planning cycles themselves.

Position fixes, heartbeats and MISSION_CURRENT make up most of a log. Where only the latest of
each matters (between the job marks of an aligned replay; while an unaligned one has no target:
:meth:`~lavlink.replay.core_driver.CoreDriver.telemetry_matters`), the latest frame of each kind
from each source is held back and decoded only when something needs the world: a message the core
ingests, a job mark, the core's once-a-second housekeeping, or ``COALESCE_S`` of log time gone by.
The world then holds what it held live at that point: every decision sees the same world as a
replay that decodes every frame (a corrupt latest frame gives way to the one before it). Anywhere
else every frame is decoded, since any of them may start the debounce.

Memory does not grow with the log: the reader streams it, the track is thinned, and a replan is
"settled" as soon as the log can tell nothing more about it (the next job mark; at once in an
unaligned replay): its comparison with the live plan is fixed and its problem and missions dropped,
and beyond a few thousand the settled replans wait in a temporary file
(:class:`~lavlink.replay.replans.ReplanStore`). A bridge that restarted within one log (its cycle
count begins again) is a new session: its job marks are compared with its own cycles.

A fleet bridge's log (the config declares several vehicles, or the job marks name several) is
driven by a :class:`~lavlink.replay.fleet_driver.FleetDriver` instead: one fleet core for every
vehicle's frames, one driver per vehicle, its rounds planned in the fleet's order. It is read the
same way; each received frame also tells the fleet driver that the round of job marks before it is
over.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.core import PlanState
from lavlink.bridge.fleet import declared_vehicles
from lavlink.replay.core_driver import CoreDriver
from lavlink.replay.core_driver import Track as _Track  # noqa: F401  (the replay's track, as tests know it)
from lavlink.replay.replans import (  # noqa: F401  (where they were defined before)
    MISSION_COLUMNS,
    CompactMission,
    LiveCycle,
    Replan,
    compact_mission,
)
from lavlink.replay.fast_decode import V2_PLAIN
from lavlink.replay.tlog_reader import STX_V2, Frame, ReadStats, TlogReader

COALESCE_S = 0.5
FLEET_SCAN_S = 120.0    # how long after the first job mark the scan looks for a second vehicle's marks
COALESCED = ("GLOBAL_POSITION_INT", "HEARTBEAT", "MISSION_CURRENT")
INGESTED = ("HEARTBEAT", "GLOBAL_POSITION_INT", "HOME_POSITION", "MISSION_CURRENT", "LAV_THREAT",
            "LAV_TARGET", "ADSB_VEHICLE")
FROM_BRIDGE = ("LAV_PLAN_STATUS", "STATUSTEXT", "MISSION_ITEM_INT", "MISSION_COUNT")


@dataclass(frozen=True)
class ReplayTiming:
    """Where a replay's time went: reading and filtering the log, and the planning cycles.

    ``decode_s`` and ``ingest_s`` (pymavlink decoding; the core's ingestion, housekeeping and polls)
    are measured with ``profile`` only: timing each call costs a little.
    """

    scan_s: float                  # the first pass: is it a bridge's log, does it hold a target
    loop_s: float                  # the replay pass, planning cycles included
    planning_s: float              # the planning cycles themselves (plan_job, job_mission)
    cycles: int
    cpu_s: float = math.nan        # the CPU time of both passes (the machine may be shared: wall time is not all ours)
    planning_cpu_s: float = math.nan
    decode_s: float = math.nan
    ingest_s: float = math.nan

    @property
    def reading_s(self) -> float:
        """Reading and filtering frames: both passes but for the planning cycles."""
        return self.scan_s + self.loop_s - self.planning_s

    @property
    def total_s(self) -> float:
        return self.scan_s + self.loop_s

    @property
    def reading_cpu_s(self) -> float:
        return self.cpu_s - self.planning_cpu_s


@dataclass(frozen=True, eq=False)
class ReplayRun:
    """Every replan of one method over one log."""

    method: str
    seed: int
    aligned: bool
    replans: Sequence[Replan]       # a ReplanStore: in memory, or beyond a few thousand in a temporary file
    seconds: float
    log_span_s: float
    stats: ReadStats
    rejected: dict[str, int]
    track_en_m: tuple[tuple[float, float, float], ...]   # (t, east, north) of the vehicle
    threats_seen: tuple[tuple[str, float, float, float], ...]  # (key, east, north, radius) as last seen
    timing: ReplayTiming | None = None
    vehicles: tuple[int, ...] = ()       # a fleet's vehicles (empty: a single vehicle's log)
    tracks_en_m: dict[int, tuple[tuple[float, float, float], ...]] | None = None   # a fleet's, per vehicle

    @property
    def fleet(self) -> bool:
        return bool(self.vehicles)

    @property
    def speed(self) -> float:
        """Log time per second of replay (a multiple of real time)."""
        return self.log_span_s / self.seconds if self.seconds > 0 else math.inf

    @property
    def frames_per_s(self) -> float:
        """Frames read and filtered per second of that (the planning cycles' time left out)."""
        t = self.timing
        return self.stats.frames / t.reading_s if t is not None and t.reading_s > 0 else math.nan


class LogUnreadable(ValueError):
    """A file that holds no MAVLink frame at all (empty, random, text): one line naming it."""

    def __init__(self, path: Path | str, why: str = "no MAVLink frames found") -> None:
        self.path = Path(path)
        super().__init__(f"{path}: {why}")


@dataclass(frozen=True)
class LogScan:
    """What a first pass over a log tells before replaying it."""

    aligned: bool          # written by a lavlink bridge: it marks each job with LAV_PLAN_STATUS(planning)
    has_target: bool       # a LAV_TARGET from outside the bridge, before the first job mark
    has_frames: bool       # at least one frame that decodes (valid CRC)
    vehicles: frozenset[int] = frozenset()   # the vehicles the job marks name (0: a dialect without the field)

    @property
    def fleet(self) -> bool:
        """The marks name more than one vehicle: a fleet bridge's log."""
        return len(self.vehicles - {0}) > 1


def scan_log(path: Path | str, config: BridgeConfig) -> LogScan:
    """A streaming pass, ending at the first job mark of a bridge log (other logs are read to the
    end): the first frame that decodes, then only the frames of the two kinds that tell."""
    reader = TlogReader(path)
    valid = any(reader.decode(frame) is not None for frame in reader.frames())   # stops at the first
    if not valid:
        return LogScan(aligned=False, has_target=False, has_frames=False)
    status_id = reader.ids(["LAV_PLAN_STATUS"])
    target_id = reader.ids(["LAV_TARGET"])
    own = (config.ids.system, config.ids.component)
    has_target = False
    first_mark_s: float | None = None
    vehicles: set[int] = set()
    for frame in reader.frames(only=status_id | target_id):
        mine = frame.source == own
        if first_mark_s is not None and frame.timestamp_s - first_mark_s > FLEET_SCAN_S:
            break
        if frame.msg_id in status_id and mine:
            msg = reader.decode(frame)
            if msg is not None and msg.state == PlanState.PLANNING:
                # the marks name their vehicles: a few more of them tell a fleet's log from one
                # vehicle's (a fleet's vehicles all plan soon after the start)
                first_mark_s = frame.timestamp_s if first_mark_s is None else first_mark_s
                vehicles.add(int(getattr(msg, "vehicle", 0) or 0))
                if len(vehicles - {0}) > 1:
                    break
        elif frame.msg_id in target_id and not mine and not has_target and first_mark_s is None:
            has_target = reader.decode(frame) is not None
    return LogScan(aligned=first_mark_s is not None, has_target=has_target, has_frames=True,
                   vehicles=frozenset(vehicles))


def has_markers(path: Path | str, config: BridgeConfig) -> bool:
    """True when the log was written by a lavlink bridge (it marks each job)."""
    return scan_log(path, config).aligned


def replay_log(path: Path | str, config: BridgeConfig, *, method: str | None = None, seed: int | None = None,
               target: TargetConfig | None = None, realtime: bool = False,
               on_replan: Callable[[Replan], None] | None = None, profile: bool = False,
               progress: Callable[[str], None] | None = None, fleet: bool | None = None) -> ReplayRun:
    """Replay one log with one planning method (default: the config's).

    ``target`` stands in for a LAV_TARGET the log does not hold (a bridge started with
    ``--target``): a log whose own LAV_TARGET comes before its first job mark is replayed with that.
    ``profile`` also times decoding and ingestion (:class:`ReplayTiming`); ``progress`` is told
    how far the replay has got after every MiB of the log. ``fleet``: drive a fleet core, one
    driver per vehicle (:mod:`lavlink.replay.fleet_driver`); by default when the config declares
    several vehicles or the log's job marks name several.
    Raises :class:`LogUnreadable` for a file without a single MAVLink frame.

    This function is the reading half of a replay: frames in file order, which of them to decode
    and when; :class:`~lavlink.replay.core_driver.CoreDriver` is the half that drives the core.
    """
    cfg = replace(config, planner=replace(config.planner, method=method or config.planner.method,
                                          seed=config.planner.seed if seed is None else seed))
    started, cpu_started = time.perf_counter(), time.process_time()
    scan = scan_log(path, cfg)
    scan_s = time.perf_counter() - started
    if not scan.has_frames:
        raise LogUnreadable(path)
    aligned = scan.aligned
    if aligned and scan.has_target:
        target = None       # the live bridge planned with the log's own target, and so does the replay
    size = max(1, Path(path).stat().st_size)

    def advanced(done: int) -> None:
        if progress is not None:
            progress(f"{100 * done / size:3.0f} % of {size / 1e6:.0f} MB, {driver.count} replans, "
                     f"{time.perf_counter() - started:.0f} s")

    reader = TlogReader(path, on_chunk=advanced if progress is not None else None)
    ingest_ids = frozenset(reader.ids(INGESTED))
    bridge_ids = frozenset(reader.ids(FROM_BRIDGE))
    coalesced = frozenset(reader.ids(COALESCED))
    if fleet is None:
        fleet = len(declared_vehicles(cfg)) > 1 or scan.fleet
    if fleet:
        from lavlink.replay.fleet_driver import FleetDriver

        driver: Any = FleetDriver(cfg, target, aligned=aligned, on_replan=on_replan, profile=profile)
    else:
        driver = CoreDriver(cfg, target, aligned=aligned, on_replan=on_replan, profile=profile)
    own = driver.own[0] << 8 | driver.own[1]
    decode, skip, stats = reader.decode, reader.skip, reader.stats
    crc, extras = reader.crc_check()
    decode_s = 0.0
    # the latest frame of each coalesced kind from each source (msg_id << 16 | system << 8 |
    # component), until something needs the world ...
    pending: dict[int, Frame] = {}
    earlier: dict[int, Frame] = {}      # ... and the latest intact one before it
    flushed_t = -math.inf
    first_t: float | None = None
    last_t = 0.0
    loop_started = time.perf_counter()

    def flush() -> None:
        """Ingest what is pending, in log order: of each kind and source the latest frame, or the
        latest intact one before it if that is corrupt (the live bridge had that one)."""
        nonlocal decode_s
        if profile:
            t0 = time.perf_counter()
        chosen = []
        for key, frame in pending.items():
            msg = decode(frame)
            if msg is None and key in earlier:
                frame = earlier[key]
                msg = decode(frame)
            if msg is not None:
                chosen.append((frame.timestamp_s, msg))
        if profile:
            decode_s += time.perf_counter() - t0
        if len(chosen) > 1:
            chosen.sort(key=lambda c: c[0])
        for t_, msg in chosen:
            driver.ingest(msg, t_)
        pending.clear()
        earlier.clear()

    coalescing = not driver.telemetry_matters()
    next_tick = math.inf
    for frame in reader.frames():
        t, msg_id, data = frame
        if first_t is None:
            first_t = t
            driver.start(t)
            next_tick = driver.next_housekeeping_s
        if realtime:
            lag = (t - first_t) - (time.perf_counter() - loop_started)
            if lag > 0:
                time.sleep(min(lag, 1.0))   # the recorded pace, one bounded nap at a time
        last_t = t
        source = data[5] << 8 | data[6] if data[0] == STX_V2 else data[3] << 8 | data[4]
        from_bridge = source == own
        if fleet and not from_bridge:
            driver.received(t)        # the world thread took it in: the round of marks before it is over
        if t >= next_tick:
            # the core's housekeeping sees the world as it was live at its tick: everything before
            if pending:
                flushed_t = t
                flush()
            driver.housekeeping(t)
            next_tick = driver.next_housekeeping_s
            coalescing = not driver.telemetry_matters()
        if coalescing and msg_id in coalesced and not from_bridge:
            # what lies between the decisions only needs its latest state: decoded when something
            # needs the world, or every COALESCE_S of log time
            key = msg_id << 16 | source
            before = pending.get(key)
            if before is not None:
                # not decoded, but its CRC checked: the damage counted is the log's, and the
                # fallback for a corrupt latest frame an intact one
                b = before[2]
                extra = extras.get(msg_id)
                if extra is not None and b[0] == STX_V2 and not b[2] and len(b) == b[1] + V2_PLAIN:
                    intact = crc(extra, crc(b[1:-2], 0xFFFF)) == (b[-2] | b[-1] << 8)
                    if not intact:
                        stats.corrupt += 1
                else:
                    intact = skip(before)
                if intact:
                    earlier[key] = before
            pending[key] = frame
            if t - flushed_t >= COALESCE_S:
                flushed_t = t
                flush()
                coalescing = not driver.telemetry_matters()
            continue
        if not aligned:
            driver.wake(t)
        if from_bridge:
            if msg_id not in bridge_ids:
                continue
        elif msg_id not in ingest_ids:
            continue
        elif pending:
            flushed_t = t
            flush()
        if profile:
            t0 = time.perf_counter()
        msg = decode(frame)
        if profile:
            decode_s += time.perf_counter() - t0
        if msg is None:
            continue
        if from_bridge:
            if pending and driver.needs_world(msg):     # a job mark plans with the world of now
                flushed_t = t
                flush()
            driver.from_bridge(msg, t)
        else:
            driver.ingest(msg, t)
        coalescing = not driver.telemetry_matters()
    flush()
    replans = driver.finish()
    loop_s = time.perf_counter() - loop_started
    timing = ReplayTiming(scan_s=scan_s, loop_s=loop_s, planning_s=driver.planning_s, cycles=driver.count,
                          cpu_s=time.process_time() - cpu_started, planning_cpu_s=driver.planning_cpu_s,
                          decode_s=decode_s if profile else math.nan,
                          ingest_s=driver.ingest_s if profile else math.nan)
    span = (last_t - first_t) if first_t is not None else 0.0
    if fleet:
        return ReplayRun(method=cfg.planner.method, seed=cfg.planner.seed, aligned=aligned, replans=replans,
                         seconds=timing.total_s, log_span_s=span, stats=reader.stats, rejected=driver.rejected(),
                         track_en_m=(), threats_seen=driver.threats_seen(), timing=timing,
                         vehicles=tuple(sorted(driver.drivers)), tracks_en_m=driver.tracks())
    return ReplayRun(method=cfg.planner.method, seed=cfg.planner.seed, aligned=aligned, replans=replans,
                     seconds=timing.total_s, log_span_s=span,
                     stats=reader.stats, rejected=dict(driver.core.ingestor.rejected),
                     track_en_m=driver.track.en_points(), threats_seen=driver.threats_seen(), timing=timing)


def replay_methods(path: Path | str, config: BridgeConfig, methods: Sequence[str], **kwargs: Any
                   ) -> list[ReplayRun]:
    """The same log replayed once per method, for a side-by-side comparison."""
    return [replay_log(path, config, method=m, **kwargs) for m in methods]


def replay_method_task(task: tuple[str, BridgeConfig, str, int | None, TargetConfig | None, bool]) -> ReplayRun:
    """``(path, config, method, seed, target, realtime)`` replayed: one method of a single-log replay
    as a task of :func:`lavlink.foundations.parallel.map_tasks`."""
    path, config, method, seed, target, realtime = task
    return replay_log(path, config, method=method, seed=seed, target=target, realtime=realtime)
