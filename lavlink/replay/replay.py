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

Position fixes, heartbeats and MISSION_CURRENT make up most of a log. In an aligned replay only the
latest of each before a mark matters: they are decoded at most every ``COALESCE_S`` of log time, and
always before any other message is (the world then holds what it held live). An unaligned replay
decodes every frame, since any of them may start the debounce.

Memory does not grow with the log: the reader streams it, the track is thinned, and a replan is
"settled" as soon as the log can tell nothing more about it (the next job mark; at once in an
unaligned replay): its comparison with the live plan is fixed and its problem and missions dropped.
What remains grows with the number of replans, a few kB each, and not with the bytes between them.
A bridge that restarted within one log (its cycle count begins again) is a new session: its job
marks are compared with its own cycles.
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.core import HOUSEKEEPING_S, BridgeCore, CycleOutcome, Job, PlanState, job_mission, plan_job
from lavlink.bridge.problem import PlanningProblem
from lavlink.bridge.world import HomeSet
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.dialects.lavlink_v20 import MAV_MISSION_TYPE_MISSION
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.statustext import StatusTextAssembler
from lavlink.mission.route import Mission
from lavlink.plan import PlanResult
from lavlink.replay.tlog_reader import Frame, ReadStats, TlogReader

log = logging.getLogger(__name__)

COALESCE_S = 0.5
SAME_MARK_S = 1.0       # a mark repeated within this is the same one, sent on the bridge's other link
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)
COALESCED = ("GLOBAL_POSITION_INT", "HEARTBEAT", "MISSION_CURRENT")
INGESTED = ("HEARTBEAT", "GLOBAL_POSITION_INT", "HOME_POSITION", "MISSION_CURRENT", "LAV_THREAT",
            "LAV_TARGET", "ADSB_VEHICLE")
FROM_BRIDGE = ("LAV_PLAN_STATUS", "STATUSTEXT", "MISSION_ITEM_INT", "MISSION_COUNT")
_REASONS = re.compile(r"^replan (\d+): .*\(([^()]*)\)$")


#: a mission as the replay keeps it: one row per item, the MISSION_ITEM_INT fields as numbers
MISSION_COLUMNS = ("seq", "command", "lat_e7", "lon_e7", "alt_m", "param1", "param2", "param3", "param4",
                   "frame", "current", "autocontinue", "mission_type")
_LAT, _LON = MISSION_COLUMNS.index("lat_e7"), MISSION_COLUMNS.index("lon_e7")
CompactMission = np.ndarray     # what compact_mission() returns


def compact_mission(items: Sequence[MissionItem]) -> CompactMission:
    """``items`` as a read-only float64 array (exact: the ints fit, alt and params are float32): a
    tenth of the memory of the MissionItem objects, which a long log's thousands of replans keep."""
    rows = np.array([[float(getattr(it, c)) for c in MISSION_COLUMNS] for it in items], dtype=np.float64)
    rows = rows.reshape(len(items), len(MISSION_COLUMNS))
    rows.setflags(write=False)
    return rows


@dataclass
class LiveCycle:
    """What the log says the live bridge did in one cycle."""

    cycle: int
    marked_s: float
    state: int | None = None
    cost: float = math.nan
    reasons: tuple[str, ...] | None = None
    items: dict[int, MissionItem] = field(default_factory=dict)
    count: int | None = None
    _complete: CompactMission | None = None

    def add_item(self, item: MissionItem) -> None:
        self.items[item.seq] = item
        if self.count is not None and len(self.items) >= self.count and \
                all(s in self.items for s in range(self.count)):
            self._complete = compact_mission([self.items[s] for s in range(self.count)])
            self.items = {}         # kept compact from here on

    def take_upload(self, upload: LiveCycle) -> None:
        """The mission of ``upload`` (collected as it went out) is this cycle's."""
        self.count, self.items, self._complete = upload.count, dict(upload.items), upload._complete

    def start_mission(self, count: int) -> None:
        self.count, self.items, self._complete = count, {}, None
        if count == 0:
            self._complete = compact_mission([])

    @property
    def mission(self) -> CompactMission | None:
        """The mission the bridge uploaded in this cycle (compact), once every item is in the log."""
        return self._complete


@dataclass(frozen=True, eq=False)
class Replan:
    """One replayed planning cycle."""

    method: str
    index: int
    log_time_s: float
    reasons: tuple[str, ...]
    threats: tuple[str, ...]
    problem: PlanningProblem | None
    result: PlanResult | None
    mission: CompactMission | None            # compact_mission() of the replayed plan's mission
    planning_ms: float
    note: str
    live: LiveCycle | None = None
    unit_m: float | None = None           # metres per map unit of the problem (waypoints are in map units)
    match: str | None = None              # live_match, fixed once the live cycle is over (settled)

    @property
    def live_match(self) -> str:
        """identical / nearly identical / different / no live plan / no live mission / no replayed
        mission (the replayed plan is infeasible: nothing to upload).

        "nearly identical": every item equal but for coordinates one 1e-7° unit (about 1 cm) apart.
        A moving threat is predicted to the job's time, which the log does not hold: the replay
        takes the time of the bridge's job mark, a millisecond or so from the live one.
        """
        if self.match is not None:
            return self.match
        if self.live is None:
            return "no live plan"
        live = self.live.mission
        if self.mission is None:
            return "no replayed mission"
        if live is None:
            return "no live mission"
        if live.shape != self.mission.shape:
            return "different"
        if np.array_equal(live, self.mission):
            return "identical"
        diff = np.abs(live - self.mission)
        others = [c for c in range(len(MISSION_COLUMNS)) if c not in (_LAT, _LON)]
        near = not diff[:, others].any() and diff[:, [_LAT, _LON]].max() <= 1
        return "nearly identical" if near else "different"

    def settled(self) -> Replan:
        """This replan once its live cycle is over (the log holds nothing more about it): the
        comparison with live fixed, and what only it needed dropped (the planning problem, both
        missions, the result's bounds and ordinates), so that a long log's thousands of replans
        keep a few kB each."""
        r = self.result
        return replace(self, match=self.live_match, problem=None, mission=None,
                       result=replace(r, ordinates=_EMPTY, bounds=_EMPTY) if r is not None else None,
                       live=replace(self.live, items={}, _complete=None) if self.live is not None else None)

    def to_json(self) -> dict[str, Any]:
        r = self.result
        live_cost = self.live.cost if self.live is not None else math.nan
        return {
            "method": self.method, "index": self.index, "log_time_s": self.log_time_s,
            "trigger": list(self.reasons), "threats": list(self.threats),
            "cost": r.cost if r else None, "threat_cost": r.threat_cost if r else None,
            "fuel_cost": r.fuel_cost if r else None, "feasible": r.feasible if r else None,
            "lower_bound": r.lower_bound if r and math.isfinite(r.lower_bound) else None,
            "gap_to_bound_pct": r.gap_to_bound_pct if r and math.isfinite(r.gap_to_bound_pct) else None,
            "free_path_exists": r.free_path_exists if r else None,
            "planning_ms": self.planning_ms, "note": self.note,
            "live_cycle": self.live.cycle if self.live else None,
            "live_trigger": list(self.live.reasons) if self.live and self.live.reasons is not None else None,
            "live_match": self.live_match,
            "cost_diff": (r.cost - live_cost) if r is not None and math.isfinite(live_cost) else None,
            "waypoints_m": (r.waypoints * self.unit_m).tolist() if r and self.unit_m else None,
        }


@dataclass(frozen=True, eq=False)
class ReplayRun:
    """Every replan of one method over one log."""

    method: str
    seed: int
    aligned: bool
    replans: tuple[Replan, ...]
    seconds: float
    log_span_s: float
    stats: ReadStats
    rejected: dict[str, int]
    track_en_m: tuple[tuple[float, float, float], ...]   # (t, east, north) of the vehicle
    threats_seen: tuple[tuple[str, float, float, float], ...]  # (key, east, north, radius) as last seen

    @property
    def speed(self) -> float:
        """Log time per second of replay (a multiple of real time)."""
        return self.log_span_s / self.seconds if self.seconds > 0 else math.inf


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


def scan_log(path: Path | str, config: BridgeConfig) -> LogScan:
    """One streaming pass, ending at the first job mark of a bridge log (other logs are read to the end)."""
    reader = TlogReader(path)
    status_id = reader.ids(["LAV_PLAN_STATUS"])
    target_id = reader.ids(["LAV_TARGET"])
    own = (config.ids.system, config.ids.component)
    valid = has_target = False
    for frame in reader.frames():
        mine = frame.source == own
        if frame.msg_id in status_id and mine:
            msg = reader.decode(frame)
            if msg is not None and msg.state == PlanState.PLANNING:
                return LogScan(aligned=True, has_target=has_target, has_frames=True)
            valid = valid or msg is not None
        elif frame.msg_id in target_id and not mine:
            if reader.decode(frame) is not None:
                valid = has_target = True
        elif not valid:
            valid = reader.decode(frame) is not None
    return LogScan(aligned=False, has_target=has_target, has_frames=valid)


def has_markers(path: Path | str, config: BridgeConfig) -> bool:
    """True when the log was written by a lavlink bridge (it marks each job)."""
    return scan_log(path, config).aligned


class _Track:
    """The vehicle's (t, east, north), thinned as it grows: at most ``limit`` points, evenly spread
    in log time, so a long log costs no more memory than a short one."""

    def __init__(self, limit: int = 4000) -> None:
        self.limit = limit
        self.points: list[tuple[float, float, float]] = []
        self.spacing_s = 0.0

    def add(self, t: float, e: float, n: float) -> None:
        if self.points and t - self.points[-1][0] < self.spacing_s:
            return
        self.points.append((t, e, n))
        if len(self.points) >= self.limit:
            del self.points[1::2]
            span = self.points[-1][0] - self.points[0][0]
            self.spacing_s = max(2 * self.spacing_s, span / len(self.points))


def replay_log(path: Path | str, config: BridgeConfig, *, method: str | None = None, seed: int | None = None,
               target: TargetConfig | None = None, realtime: bool = False,
               on_replan: Callable[[Replan], None] | None = None) -> ReplayRun:
    """Replay one log with one planning method (default: the config's).

    ``target`` stands in for a LAV_TARGET the log does not hold (a bridge started with
    ``--target``): a log whose own LAV_TARGET comes before its first job mark is replayed with that.
    Raises :class:`LogUnreadable` for a file without a single MAVLink frame.
    """
    cfg = replace(config, planner=replace(config.planner, method=method or config.planner.method,
                                          seed=config.planner.seed if seed is None else seed))
    scan = scan_log(path, cfg)
    if not scan.has_frames:
        raise LogUnreadable(path)
    aligned = scan.aligned
    if aligned and scan.has_target:
        target = None       # the live bridge planned with the log's own target, and so does the replay
    reader = TlogReader(path)
    ingest_ids = reader.ids(INGESTED)
    bridge_ids = reader.ids(FROM_BRIDGE)
    fix_id = next(iter(reader.ids(["GLOBAL_POSITION_INT"])))
    coalesced = reader.ids(COALESCED)
    own = (cfg.ids.system, cfg.ids.component)
    core = BridgeCore(cfg, target)
    texts = StatusTextAssembler()
    live: dict[int, LiveCycle] = {}
    replans: list[Replan] = []
    open_jobs: dict[int, tuple[Job, PlanningProblem | None, PlanResult | None, Mission | None]] = {}
    track = _Track()
    settled_upto = 0
    sessions = 1
    last_mark: LiveCycle | None = None
    upload = LiveCycle(-1, 0.0)             # the mission the bridge is uploading, until its outcome
    pending: dict[int, Frame] = {}
    flushed_t = -math.inf
    first_t: float | None = None
    last_t = 0.0
    next_housekeeping = -math.inf
    started = time.perf_counter()

    def run(job: Job, now: float, live_cycle: int | None) -> None:
        t0 = time.perf_counter()
        planned, result = plan_job(job, cfg, now)
        ms = 1000 * (time.perf_counter() - t0)
        problem = None if isinstance(planned, str) else planned
        built = None
        if problem is not None and result is not None and result.feasible:
            built = job_mission(job, problem, result, cfg)
        mission = compact_mission(built.items) if built is not None else None
        if result is not None:
            # what the replay reports needs neither the convergence history nor the search space,
            # and they are most of a result's memory: a long log keeps thousands of results
            result = replace(result, history=_EMPTY, history_nfev=_EMPTY, history_seconds=_EMPTY, space=None)
        record = Replan(method=cfg.planner.method, index=len(replans) + 1, log_time_s=now - (first_t or now),
                        reasons=job.reasons, threats=tuple(t.key for t in job.world.threats),
                        problem=problem, result=result, mission=mission, planning_ms=ms,
                        note=planned if isinstance(planned, str) else "",
                        live=live.get(live_cycle) if live_cycle is not None else None,
                        unit_m=problem.unit_m if problem is not None else None)
        replans.append(record)
        if on_replan is not None:
            on_replan(record)
        if not aligned:
            settle()                # nothing in the log will be compared with it
        if aligned and live_cycle is not None:
            open_jobs[live_cycle] = (job, problem, result, built)   # its outcome comes with the live one
        else:
            state = (PlanState.IDLE if problem is None or result is None else
                     PlanState.ACTIVE if result.feasible else PlanState.INFEASIBLE)
            core.on_outcome(CycleOutcome(job=job, state=state, problem=problem, result=result, mission=built,
                                         on_vehicle=state == PlanState.ACTIVE))

    def ingest(frame: Frame) -> None:
        msg = reader.decode(frame)
        if msg is None:
            return
        core.on_message(msg, frame.timestamp_s)
        if frame.msg_id == fix_id and core.world.home is None and core.world.vehicle is not None \
                and not aligned:
            # a GCS's log may hold no HOME_POSITION (the bridge asks for one; MAVProxy does not):
            # the first fix of the vehicle becomes the origin of the planning frame
            v = core.world.vehicle
            core.on_update(HomeSet(LocalFrame(v.lat_deg, v.lon_deg, msg.alt / 1000.0)))
        if frame.msg_id == fix_id and core.world.home is not None and core.world.vehicle is not None:
            v = core.world.vehicle
            e, n = core.world.home.to_enu(v.lat_deg, v.lon_deg)
            track.add(frame.timestamp_s, float(e), float(n))
        if not aligned:
            job = core.poll(frame.timestamp_s)
            if job is not None:
                run(job, frame.timestamp_s, None)

    def flush() -> None:
        for frame in sorted(pending.values(), key=lambda f: f.timestamp_s):
            ingest(frame)
        pending.clear()

    def settle(before: int | None = None) -> None:
        """The replans whose live cycle is over are final: those of the cycles before ``before``
        (all of them when None). Replans come in cycle order, so these are a prefix."""
        nonlocal settled_upto
        i = settled_upto
        while i < len(replans):
            live_ = replans[i].live
            if before is not None and live_ is not None and live_.cycle >= before:
                break
            replans[i] = replans[i].settled()
            i += 1
        settled_upto = i

    def new_session(t: float) -> None:
        """The bridge restarted (its cycle count began again): the cycles of the last session are
        over. The replay's world carries on: a log shows a restart only at the new session's first
        job mark, after that session's first messages were ingested."""
        nonlocal live, open_jobs, sessions, upload
        settle()
        live, open_jobs, upload = {}, {}, LiveCycle(-1, t)
        sessions += 1
        log.info("bridge session %d begins at %.1f s of the log", sessions, t - (first_t or t))

    for frame in reader.frames():
        t = frame.timestamp_s
        if first_t is None:
            first_t, next_housekeeping = t, t
        if realtime:
            lag = (t - first_t) - (time.perf_counter() - started)
            if lag > 0:
                time.sleep(min(lag, 1.0))   # the recorded pace, one bounded nap at a time
        last_t = t
        from_bridge = frame.source == own
        if aligned and frame.msg_id in coalesced and not from_bridge:
            # decisions come from the marks, so what lies between them only needs its latest state
            pending[frame.msg_id] = frame
            if t - flushed_t < COALESCE_S:
                continue
        if pending:
            flushed_t = t
            flush()
        while t >= next_housekeeping:
            core.housekeeping(next_housekeeping)
            next_housekeeping += HOUSEKEEPING_S
        if not aligned and math.isfinite(core.wake_in(t)):
            # the debounce expiring between two messages, as the live loop's timed wake-up sees it
            job = core.poll(t)
            if job is not None:
                run(job, t, None)
        if frame.msg_id in ingest_ids and not from_bridge:
            ingest(frame)
        elif frame.msg_id in bridge_ids and from_bridge:
            msg = reader.decode(frame)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "LAV_PLAN_STATUS":
                count = msg.replan_count
                if msg.state == PlanState.PLANNING and aligned:
                    if last_mark is not None and (count < last_mark.cycle or (
                            count == last_mark.cycle and t - last_mark.marked_s > SAME_MARK_S)):
                        new_session(t)
                    elif count in live:
                        continue            # the same mark, sent on the other link too
                    last_mark = live[count] = LiveCycle(count, t)
                    job = core.poll(t, force=True)
                    if job is not None:
                        run(job, t, count)
                    else:
                        log.warning("live replan %d at %.3f s: the replay saw no trigger", count, t - first_t)
                elif msg.state != PlanState.PLANNING:
                    # the bridge's mission thread runs one cycle at a time, uploads before it reports,
                    # and reports cycles in order; a new job's mark may come before that (the world
                    # thread sends it), so an upload belongs to the outcome that follows it
                    uploaded = msg.state in (PlanState.ACTIVE, PlanState.ERROR, PlanState.HOLDING)
                    cycle = live.get(count)
                    if cycle is not None:
                        cycle.state, cycle.cost = msg.state, float(msg.cost)
                        if uploaded and upload.count is not None:
                            cycle.take_upload(upload)
                    if uploaded:
                        upload = LiveCycle(-1, t)
                    pending_job = open_jobs.pop(count, None)
                    if pending_job is not None:
                        job, problem, result, built = pending_job
                        core.on_outcome(CycleOutcome(job=job, state=msg.state, problem=problem, result=result,
                                                     mission=built, on_vehicle=msg.state == PlanState.ACTIVE))
                    if cycle is not None:
                        # everything about the cycles before this one is in the log now
                        settle(before=count)
                        for old in [c for c in live if c < count]:
                            del live[old]
                        for old in [c for c in open_jobs if c < count]:
                            del open_jobs[old]      # superseded live: no outcome, as live
            elif kind == "STATUSTEXT":
                text = texts.add(msg)
                if text and (m := _REASONS.match(text)) and int(m.group(1)) in live:
                    live[int(m.group(1))].reasons = tuple(r.strip() for r in m.group(2).split(",") if r.strip())
            elif kind in ("MISSION_COUNT", "MISSION_ITEM_INT") and live and msg.mission_type == MAV_MISSION_TYPE_MISSION:
                if kind == "MISSION_COUNT":
                    upload.start_mission(msg.count)
                else:
                    upload.add_item(MissionItem.from_message(msg))
    flush()
    if last_mark is not None and last_mark.mission is None and upload.mission is not None:
        last_mark.take_upload(upload)       # the log ends between an upload and its outcome
    settle()
    seconds = time.perf_counter() - started
    world = core.world
    seen = []
    if world.home is not None:
        for t_ in world.threats:
            e, n = world.home.to_enu(t_.lat_deg, t_.lon_deg)
            seen.append((t_.key, float(e), float(n), t_.radius_m))
    return ReplayRun(method=cfg.planner.method, seed=cfg.planner.seed, aligned=aligned, replans=tuple(replans),
                     seconds=seconds, log_span_s=(last_t - first_t) if first_t is not None else 0.0,
                     stats=reader.stats, rejected=dict(core.ingestor.rejected), track_en_m=tuple(track.points),
                     threats_seen=tuple(seen))


def replay_methods(path: Path | str, config: BridgeConfig, methods: Sequence[str], **kwargs: Any
                   ) -> list[ReplayRun]:
    """The same log replayed once per method, for a side-by-side comparison."""
    return [replay_log(path, config, method=m, **kwargs) for m in methods]


def replay_method_task(task: tuple[str, BridgeConfig, str, int | None, TargetConfig | None, bool]) -> ReplayRun:
    """``(path, config, method, seed, target, realtime)`` replayed: one method of a single-log replay
    as a task of :func:`lavlink.foundations.parallel.map_tasks`."""
    path, config, method, seed, target, realtime = task
    return replay_log(path, config, method=method, seed=seed, target=target, realtime=realtime)
