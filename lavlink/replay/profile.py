"""``lavlink replay LOG --profile``: where one replay's time and memory went.

The phases of the command, each with its wall time and the process's peak resident memory when it
ended (``getrusage`` ``ru_maxrss``, which only grows): the interpreter and lavlink's start-up up to
the replay command (the process's age, from ``/proc``), the command's own imports and config, the
replay, split as :class:`~lavlink.replay.replay.ReplayTiming` splits it (the first pass over the
log; reading and filtering frames, with decoding and the core's ingestion inside it; the planning
cycles), and writing the report. Printed as a table and written to ``profile.json``, which
``lavlink bench replay`` reads.
"""

from __future__ import annotations

import json
import math
import os
import resource
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from lavlink.replay.replay import ReplayRun


def peak_rss_mb() -> float:
    """The peak resident memory of this process so far (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def process_age_s() -> float:
    """Seconds since this process started (NaN where ``/proc`` cannot tell)."""
    try:
        with open("/proc/self/stat") as fh:
            after_name = fh.read().rsplit(")", 1)[1].split()
        started_ticks = int(after_name[19])      # field 22, starttime, in clock ticks after boot
        with open("/proc/uptime") as fh:
            uptime_s = float(fh.read().split()[0])
        return uptime_s - started_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return math.nan


class Stopwatch:
    """Laps of wall time, each with the peak memory when it ended; it starts with the process's age."""

    def __init__(self) -> None:
        self.before_s = process_age_s()
        self.started = time.perf_counter()
        self.laps: list[tuple[str, float, float]] = []      # (name, seconds, peak RSS MB at its end)
        self._last = self.started
        self.rss_at_start_mb = peak_rss_mb()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps.append((name, now - self._last, peak_rss_mb()))
        self._last = now

    def seconds(self, name: str) -> float:
        return next((s for n, s, _ in self.laps if n == name), math.nan)

    def rss(self, name: str) -> float:
        return next((r for n, _, r in self.laps if n == name), math.nan)


def profile_rows(runs: Sequence[ReplayRun], watch: Stopwatch) -> list[dict[str, Any]]:
    """One row per phase (see the module docstring)."""
    rows: list[dict[str, Any]] = [
        {"phase": "interpreter and lavlink start-up", "seconds": watch.before_s, "frames_per_s": None,
         "peak_rss_mb": watch.rss_at_start_mb},
        {"phase": "the replay command's imports and config", "seconds": watch.seconds("start-up"),
         "frames_per_s": None, "peak_rss_mb": watch.rss("start-up")},
    ]
    for run in runs:
        t = run.timing
        if t is None:
            continue
        frames = run.stats.frames
        tag = f"{run.method}: "
        rows += [
            {"phase": tag + "first pass (bridge log? target?)", "seconds": t.scan_s, "frames_per_s": None,
             "peak_rss_mb": None},
            {"phase": tag + "reading and filtering frames", "seconds": t.reading_s,
             "frames_per_s": frames / t.reading_s if t.reading_s > 0 else math.nan, "peak_rss_mb": None},
            {"phase": tag + "… decoding", "seconds": t.decode_s, "frames_per_s": None, "peak_rss_mb": None},
            {"phase": tag + "… the core's ingestion and polls", "seconds": t.ingest_s, "frames_per_s": None,
             "peak_rss_mb": None},
            {"phase": tag + f"planning cycles ({t.cycles})", "seconds": t.planning_s, "frames_per_s": None,
             "peak_rss_mb": None},
        ]
    rows += [
        {"phase": "replay (all methods)", "seconds": watch.seconds("replay"), "frames_per_s": None,
         "peak_rss_mb": watch.rss("replay")},
        {"phase": "report (replans.jsonl, summary.md, replay.png)", "seconds": watch.seconds("report"),
         "frames_per_s": None, "peak_rss_mb": watch.rss("report")},
        {"phase": "in all", "seconds": watch.before_s + sum(s for _, s, _ in watch.laps), "frames_per_s": None,
         "peak_rss_mb": peak_rss_mb()},
    ]
    return rows


def profile_table(log: Path, runs: Sequence[ReplayRun], watch: Stopwatch) -> str:
    from lavlink.bench.report import markdown_table

    st = runs[0].stats
    load = os.getloadavg()
    head = (f"profile of the replay of {log} ({log.stat().st_size / 1e6:.1f} MB, {st.frames} frames, "
            f"{st.decoded} decoded); load average {load[0]:.2f}/{load[1]:.2f} on {os.cpu_count()} cores")
    return head + "\n\n" + markdown_table(profile_rows(runs, watch), ["phase", "seconds", "frames_per_s",
                                                                      "peak_rss_mb"])


def _finite(value: Any) -> Any:
    """``value`` with NaN and infinities as None (JSON has neither)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def write_profile(out: Path, log: Path, runs: Sequence[ReplayRun], watch: Stopwatch) -> Path:
    st = runs[0].stats
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"log": str(log), "log_mb": log.stat().st_size / 1e6, "frames": st.frames, "decoded": st.decoded,
           "load": list(os.getloadavg()), "cores": os.cpu_count(), "peak_rss_mb": peak_rss_mb(),
           "phases": profile_rows(runs, watch),
           "runs": [{"method": r.method, "frames_per_s": r.frames_per_s, "replans": len(r.replans),
                     **({k: getattr(r.timing, k) for k in ("scan_s", "loop_s", "planning_s", "cycles", "decode_s",
                                                             "ingest_s", "reading_s", "total_s")}
                        if r.timing is not None else {})} for r in runs]}
    out.write_text(json.dumps(_finite(doc), indent=1) + "\n")
    return out
