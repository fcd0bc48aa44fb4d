"""Replaying a fleet's logs at once: one task per log, run through :func:`lavlink.foundations.parallel.map_tasks`.

A task replays one log with every method asked for (:func:`~lavlink.replay.replay.replay_methods`)
and returns what the fleet report needs, as plain picklable values: each replan's JSON row (the
rows of ``replans.jsonl``), the log's damage and what ingestion rejected. A log that cannot be
replayed (no MAVLink frame in it, unreadable, or anything the replay raises on it) comes back as a
:class:`LogReplay` with ``error`` set: one bad log never stops a fleet.

Every task carries the config and seed, so the rows do not depend on where a task ran; only the
timing fields (:data:`TIMING`) do. :func:`without_timing` is what two runs are compared on.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.foundations.parallel import is_sequential, map_tasks
from lavlink.replay.replay import LogUnreadable, replay_methods

log = logging.getLogger(__name__)

LOG_SUFFIX = ".tlog"
#: fields that measure time where a task ran; everything else is the same wherever it ran
TIMING = frozenset({"planning_ms", "seconds", "speed_x", "ran_on"})


@dataclass(frozen=True)
class FleetTask:
    """One log to replay, with everything needed to do it on another machine."""

    path: str
    name: str                        # as the report names it (relative to the folder it was found in)
    config: BridgeConfig
    methods: tuple[str, ...]
    seed: int | None = None
    target: TargetConfig | None = None


@dataclass(frozen=True)
class MethodReplay:
    """One method over one log."""

    method: str
    seed: int
    replans: tuple[dict[str, Any], ...]     # Replan.to_json() rows
    seconds: float
    speed_x: float


@dataclass(frozen=True)
class LogReplay:
    """One log of the fleet: its replays, or why it has none."""

    name: str
    path: str
    bytes: int
    error: str | None = None
    aligned: bool | None = None
    frames: int = 0
    span_s: float = 0.0
    damage: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    methods: tuple[MethodReplay, ...] = ()
    seconds: float = 0.0
    ran_on: str = ""                 # host:pid of the process that replayed it

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class FleetReplay:
    """Every log of a fleet replay, in the order they were given."""

    logs: tuple[LogReplay, ...]
    methods: tuple[str, ...]
    seconds: float
    engine: str


def find_logs(paths: Sequence[Path | str]) -> list[tuple[Path, str]]:
    """``(path, name)`` of every log: files as given, folders searched for ``*.tlog`` (sorted,
    recursively; named relative to the folder). Raises FileNotFoundError for a path that does not
    exist."""
    found: list[tuple[Path, str]] = []
    for given in map(Path, paths):
        if given.is_dir():
            found += [(p, p.relative_to(given).as_posix()) for p in sorted(given.rglob(f"*{LOG_SUFFIX}"))
                      if p.is_file()]
        elif given.exists():
            found.append((given, given.name))
        else:
            raise FileNotFoundError(str(given))
    names = [name for _, name in found]
    # the same file name in two places: name those by their path, so no row is ambiguous
    return [(p, str(p) if names.count(name) > 1 else name) for p, name in found]


def fleet_tasks(logs: Sequence[tuple[Path, str]], config: BridgeConfig, methods: Sequence[str], *,
                seed: int | None = None, target: TargetConfig | None = None) -> list[FleetTask]:
    return [FleetTask(path=str(p), name=name, config=config, methods=tuple(methods), seed=seed, target=target)
            for p, name in logs]


def replay_task(task: FleetTask) -> LogReplay:
    """Replay one log with every method of the task (the unit of work of a fleet replay)."""
    started = time.perf_counter()
    ran_on = f"{socket.gethostname()}:{os.getpid()}"
    try:
        size = os.path.getsize(task.path)
    except OSError:
        size = 0
    try:
        runs = replay_methods(task.path, task.config, task.methods, seed=task.seed, target=task.target)
    except LogUnreadable:
        error = "no MAVLink frames found"
    except OSError as exc:
        error = f"cannot read: {exc.strerror or exc}"
    except Exception as exc:  # noqa: BLE001 - one log's failure is reported in the fleet report, never fatal
        log.exception("replay of %s failed", task.path)
        error = f"replay failed: {type(exc).__name__}: {exc}"
    else:
        first = runs[0]
        return LogReplay(
            name=task.name, path=task.path, bytes=size, aligned=first.aligned, frames=first.stats.frames,
            span_s=first.log_span_s, damage=first.stats.damage(), rejected=dict(first.rejected),
            methods=tuple(MethodReplay(method=r.method, seed=r.seed, replans=tuple(rp.to_json() for rp in r.replans),
                                       seconds=r.seconds, speed_x=r.speed) for r in runs),
            seconds=time.perf_counter() - started, ran_on=ran_on)
    return LogReplay(name=task.name, path=task.path, bytes=size, error=error,
                     seconds=time.perf_counter() - started, ran_on=ran_on)


def _task_failed(task: FleetTask, exc: BaseException) -> LogReplay:
    """A task that failed outside the replay (its worker died, say): reported like an unreadable log."""
    return LogReplay(name=task.name, path=task.path, bytes=0, error=f"task failed: {type(exc).__name__}: {exc}")


def engine_name(workers: int | None, scheduler: str | None) -> str:
    if scheduler is not None:
        return f"Dask cluster at {scheduler}"
    if is_sequential(workers, scheduler):
        return "sequential, in this process"
    return f"embedded Dask LocalCluster, {workers} worker process{'es' if workers != 1 else ''}"


def replay_fleet(tasks: Sequence[FleetTask], *, workers: int | None = None, scheduler: str | None = None,
                 progress: Callable[[], Any] | None = None) -> FleetReplay:
    """Every task replayed (in this process, on an embedded cluster, or on ``scheduler``), in order."""
    started = time.perf_counter()
    logs = map_tasks(replay_task, list(tasks), workers=workers, scheduler=scheduler, progress=progress,
                     on_error=_task_failed)
    methods = tasks[0].methods if tasks else ()
    return FleetReplay(logs=tuple(logs), methods=methods, seconds=time.perf_counter() - started,
                       engine=engine_name(workers, scheduler))


def without_timing(fleet: FleetReplay) -> list[dict[str, Any]]:
    """The fleet's results minus what measures time: equal for equal inputs, wherever they ran."""
    out = []
    for lr in fleet.logs:
        methods = [{"method": m.method, "seed": m.seed,
                    "replans": [{k: v for k, v in row.items() if k not in TIMING} for row in m.replans]}
                   for m in lr.methods]
        out.append({"name": lr.name, "bytes": lr.bytes, "error": lr.error, "aligned": lr.aligned,
                    "frames": lr.frames, "span_s": lr.span_s, "damage": lr.damage, "rejected": lr.rejected,
                    "methods": methods})
    return out


# --- summaries ------------------------------------------------------------------------------------


def _pct(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def _median(values: Sequence[float]) -> float:
    return float(np.median(values)) if len(values) else math.nan


def _matches(rows: Sequence[dict[str, Any]]) -> dict[str, int]:
    kinds = [r["live_match"] for r in rows]
    compared = {"identical_to_live": kinds.count("identical"), "nearly_identical": kinds.count("nearly identical"),
                "different_from_live": kinds.count("different")}
    return {**compared, "not_compared": len(kinds) - sum(compared.values())}


def method_rows(fleet: FleetReplay) -> list[dict[str, Any]]:
    """One row per method over the whole fleet: replans, agreement with live, cost and time spread."""
    rows = []
    for method in fleet.methods:
        replays = [m for lr in fleet.logs for m in lr.methods if m.method == method]
        rows_ = [r for m in replays for r in m.replans]
        costs = [r["cost"] for r in rows_ if r["cost"] is not None]
        ms = [r["planning_ms"] for r in rows_]
        diffs = [r["cost_diff"] for r in rows_ if r["cost_diff"] is not None]
        feasible = [bool(r["feasible"]) for r in rows_ if r["feasible"] is not None]
        rows.append({
            "method": method, "logs": len(replays), "replans": len(rows_), **_matches(rows_),
            "feasible_rate": float(np.mean(feasible)) if feasible else math.nan,
            "cost_p5": _pct(costs, 5), "cost_p25": _pct(costs, 25), "cost_median": _median(costs),
            "cost_p75": _pct(costs, 75), "cost_p95": _pct(costs, 95),
            "cost_diff_median": _median(diffs), "cost_diff_max": max(diffs) if diffs else math.nan,
            "planning_ms_median": _median(ms), "planning_ms_p95": _pct(ms, 95),
            "planning_ms_max": max(ms) if ms else math.nan,
        })
    return rows


def log_rows(fleet: FleetReplay) -> list[dict[str, Any]]:
    """One row per (log, method), and one per unreadable log."""
    rows: list[dict[str, Any]] = []
    for lr in fleet.logs:
        base = {"log": lr.name, "bytes": lr.bytes, "ran_on": lr.ran_on}
        if not lr.ok:
            rows.append({**base, "method": "-", "error": lr.error})
            continue
        d = lr.damage
        base |= {"frames": lr.frames, "span_s": lr.span_s, "aligned": lr.aligned,
                 "corrupt": d["corrupt_frames"], "unknown": d["unknown_frames"], "garbage_b": d["garbage_bytes"],
                 "truncated_b": d["truncated_bytes"], "rejected": sum(lr.rejected.values())}
        for m in lr.methods:
            costs = [r["cost"] for r in m.replans if r["cost"] is not None]
            rows.append({**base, "method": m.method, "replans": len(m.replans), **_matches(m.replans),
                         "cost_median": _median(costs),
                         "planning_ms_median": _median([r["planning_ms"] for r in m.replans]),
                         "replay_s": m.seconds})
    return rows


def overall(fleet: FleetReplay) -> dict[str, Any]:
    """The fleet in one record: logs, frames, log time, damage found, wall time."""
    ok = [lr for lr in fleet.logs if lr.ok]
    damage = {k: sum(lr.damage[k] for lr in ok) for k in
              ("corrupt_frames", "unknown_frames", "garbage_bytes", "truncated_bytes")}
    return {
        "logs": len(fleet.logs), "replayed": len(ok), "unreadable": len(fleet.logs) - len(ok),
        "bytes": sum(lr.bytes for lr in fleet.logs), "frames": sum(lr.frames for lr in ok),
        "log_hours": sum(lr.span_s for lr in ok) / 3600, "aligned_logs": sum(bool(lr.aligned) for lr in ok),
        "damaged_logs": sum(any(lr.damage.values()) for lr in ok), **damage,
        "rejected": sum(sum(lr.rejected.values()) for lr in ok),
        "replans": sum(len(m.replans) for lr in ok for m in lr.methods),
        "wall_s": fleet.seconds, "task_s_sum": sum(lr.seconds for lr in fleet.logs), "engine": fleet.engine,
        "processes": len({lr.ran_on for lr in fleet.logs}),
    }
