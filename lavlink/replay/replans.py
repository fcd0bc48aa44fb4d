"""What a replay finds: each replayed planning cycle (:class:`Replan`), what the log says the live
bridge did in it (:class:`LiveCycle`), and where a long replay keeps them (:class:`ReplanStore`).

A replan is "settled" once the log can tell nothing more about it (see
:meth:`Replan.settled`): its comparison with the live plan fixed, what only the comparison needed
dropped. A day of logs holds tens of thousands of them, a few kB each: the store keeps the first
:data:`IN_MEMORY` as objects and the rest pickled in an unnamed temporary file (gone when the
store is), so that a replay's memory does not grow with the number of its replans either.
"""

from __future__ import annotations

import math
import pickle
import tempfile
from array import array
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import IO, TYPE_CHECKING, Any, overload

import numpy as np

from lavlink.mavlink.items import MissionItem

if TYPE_CHECKING:
    from lavlink.bridge.problem import PlanningProblem
    from lavlink.plan import PlanResult

IN_MEMORY = 2000                    # settled replans a store holds as objects before it writes them to its file
# LAV_PLAN_STATUS carries the cost as a float32: the live cost as the log has it is this close
COST_TOLERANCE = 1e-6
# the certificate is made against the other vehicles' intents predicted from their fixes, which the
# log stamps when the world thread wrote them, a few ms (tens of ms of a sped-up clock) from the
# clock reading the live bridge stamped them with: at 25 m/s a metre or two
SEPARATION_TOLERANCE_M = 5.0
#: the cost axis of the replay figures: the planner's objective, which is not a length
COST_LABEL = "plan cost J (the planner's objective: k·threat + (1−k)·length)"

_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)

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


def lean_result(result: PlanResult) -> PlanResult:
    """``result`` without its convergence history and search space: what the replay reports needs
    neither, and they are most of a result's memory."""
    return replace(result, history=_EMPTY, history_nfev=_EMPTY, history_seconds=_EMPTY, space=None)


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
    # the live plan's separation certificate, its tightest entry: (distance m, to system, at +s,
    # required m), from LAV_PLAN_STATUS (a fleet's cycles only)
    separation: tuple[float, int, float, float] | None = None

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
    vehicle: int | None = None            # a fleet's vehicle (None: the one vehicle of a log)
    separation: tuple[float, int, float, float] | None = None   # the replayed certificate's tightest entry, as LiveCycle's
    origin_en_m: tuple[float, float] | None = None   # the planning frame's origin in a fleet figure's frame
    # a fleet's job marked while the live planner was busy: the world thread's clock reading for it
    # may precede its mark (see lavlink.replay.fleet_driver), so its plan may differ slightly
    queued_busy: bool = False

    def cost_matches(self, tolerance: float = COST_TOLERANCE) -> bool:
        """The replayed plan's cost is the live one's, within ``tolerance`` (relative)."""
        r, live = self.result, self.live
        if r is None or live is None or not math.isfinite(live.cost) or not math.isfinite(r.cost):
            return False
        return abs(r.cost - live.cost) <= tolerance * max(1.0, abs(live.cost))

    def separation_matches(self, tolerance_m: float = SEPARATION_TOLERANCE_M) -> bool:
        """The replayed certificate names the live one's vehicle at the live distance (within
        ``tolerance_m``); both empty (no other vehicle near) matches too."""
        live = self.live.separation if self.live is not None else None
        mine = self.separation
        live_none = live is None or not math.isfinite(live[0])
        if mine is None or live_none:
            return mine is None and live_none
        return mine[1] == live[1] and abs(mine[0] - live[0]) <= tolerance_m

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
        } | (self._fleet_json() if self.vehicle is not None else {})

    def _fleet_json(self) -> dict[str, Any]:
        """A fleet replan's own columns: its vehicle and both separation certificates."""
        def sep(s: tuple[float, int, float, float] | None) -> dict[str, Any] | None:
            if s is None or not math.isfinite(s[0]):
                return None
            return {"distance_m": s[0], "to": s[1], "at_s": s[2], "required_m": s[3]}

        return {"vehicle": self.vehicle, "separation": sep(self.separation),
                "live_separation": sep(self.live.separation if self.live is not None else None),
                "cost_matches": self.cost_matches(), "separation_matches": self.separation_matches(),
                "queued_busy": self.queued_busy,
                "origin_en_m": list(self.origin_en_m) if self.origin_en_m is not None else None}


class ReplanStore(Sequence[Replan]):
    """The settled replans of one replay in order, in memory up to ``in_memory`` of them and in an
    unnamed temporary file beyond (see the module docstring). A sequence like a tuple: ``len``,
    indexing, slicing (a list), iteration; pickled (to another process) it becomes a tuple."""

    def __init__(self, replans: Sequence[Replan] = (), *, in_memory: int | None = None) -> None:
        self.in_memory = max(0, IN_MEMORY if in_memory is None else in_memory)
        self._head: list[Replan] = []
        self._file: IO[bytes] | None = None
        self._offsets = array("q")            # where each replan beyond the head begins in the file
        for r in replans:
            self.append(r)

    def append(self, replan: Replan) -> None:
        if len(self._head) < self.in_memory and self._file is None:
            self._head.append(replan)
            return
        if self._file is None:
            self._file = tempfile.TemporaryFile(prefix="lavlink-replans-")
        self._file.seek(0, 2)
        self._offsets.append(self._file.tell())
        pickle.dump(replan, self._file, protocol=pickle.HIGHEST_PROTOCOL)

    @property
    def spilled(self) -> int:
        """How many of the replans are in the file."""
        return len(self._offsets)

    def __len__(self) -> int:
        return len(self._head) + len(self._offsets)

    def _load(self, offset: int) -> Replan:
        assert self._file is not None
        self._file.seek(offset)
        replan: Replan = pickle.load(self._file)
        return replan

    @overload
    def __getitem__(self, i: int) -> Replan: ...

    @overload
    def __getitem__(self, i: slice) -> list[Replan]: ...

    def __getitem__(self, i: int | slice) -> Replan | list[Replan]:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError("replan index out of range")
        if i < len(self._head):
            return self._head[i]
        return self._load(self._offsets[i - len(self._head)])

    def __iter__(self) -> Iterator[Replan]:
        yield from self._head
        for offset in self._offsets:
            yield self._load(offset)

    def __reduce__(self) -> tuple[Any, ...]:
        return (tuple, (tuple(self),))

    def close(self) -> None:
        """Drop the file (the replans beyond the head are gone with it)."""
        if self._file is not None:
            self._file.close()
            self._file = None
            self._offsets = array("q")
