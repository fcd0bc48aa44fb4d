"""How fast, and in how much memory, ``lavlink replay`` streams long logs: ``lavlink bench replay``,
or ``python -m lavlink.replay.stream_bench`` for every option.

The logs are made from one bridge log (``--base``: the demo's ``demo-out/bridge.tlog``, say; by
default one flight recorded here with :func:`lavlink.replay.record.record_one`, seed 0) by
:func:`lavlink.replay.bench.long_log`, each copy's timestamps following the last:

``bridge``
    the base end to end to ``--bridge-mb`` (200 MB): a bridge's log, replayed on its job marks;
``bridge-small``
    the same at 2 MB: what start-up and imports cost, against which the long log's memory is seen;
``telemetry``
    the vehicle's telemetry alone (HEARTBEAT, GLOBAL_POSITION_INT, MISSION_CURRENT …) to
    ``--telemetry-mb`` (19 MB): nothing to plan, replayed on log time.

Each log is replayed by ``lavlink replay LOG --profile`` in a child process, and by the code of
another checkout (``--before DIR``, e.g. ``git archive`` of the branch point) side by side,
interleaved, ``--repeats`` times: the peak resident memory of the child (``wait4``), its wall and
CPU time, and from the profile the two kinds of a replay's time, reading and filtering frames and
the planning cycles. Code without ``--profile`` is timed from what it prints ("replay X s"); its
planning cycles are timed as this code times them (a job mark's poll, ``plan_job``,
``job_mission``) by wrapping those three where the replay module of that code finds them
(:data:`TIMED_PLANNING`); failing that, from ``replans.jsonl`` (the sum of ``planning_ms``, which
leaves out the marks and the missions: reading is then overstated). The machine's load average is
recorded with every run: the machine may be shared. Writes ``stream.json``, ``stream.md`` and
``stream.png``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import statistics
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from lavlink.replay.bench import load, long_log, peak_rss

log = logging.getLogger(__name__)

RSS_GOAL_MB = 250.0
FRAMES_GOAL_PER_S = 100_000.0
_REPLAY_S = re.compile(r"replay ([0-9.]+) s")
#: run before the replay command of a checkout without --profile: its planning cycles, timed
TIMED_PLANNING = r"""
import atexit, json, time
_timed = {"planning_s": 0.0, "cycles": 0}
def _wrap(f, count):
    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            _timed["planning_s"] += time.perf_counter() - t0
            _timed["cycles"] += count
    return timed
try:
    import lavlink.bridge.core as _core
    import lavlink.replay.replay as _replay
    _replay.plan_job = _wrap(_replay.plan_job, 1)
    _replay.job_mission = _wrap(_replay.job_mission, 0)
    _poll = _core.BridgeCore.poll
    def _marked_poll(self, now, force=False):
        return _wrap(_poll, 0)(self, now, force=True) if force else _poll(self, now)
    _core.BridgeCore.poll = _marked_poll
    atexit.register(lambda: open("planning.json", "w").write(json.dumps(_timed)))
except (ImportError, AttributeError):
    pass
"""


def make_logs(folder: Path, base: Path, *, bridge_mb: float = 200.0, telemetry_mb: float = 19.0,
              small_mb: float = 2.0) -> dict[str, dict[str, Any]]:
    """The benchmark's logs in ``folder`` (see the module docstring): name -> what long_log wrote."""
    folder.mkdir(parents=True, exist_ok=True)
    specs = (("bridge", bridge_mb, {}), ("bridge-small", small_mb, {}),
             ("telemetry", telemetry_mb, {"vehicle": (1, 1)}))
    return {name: long_log(folder / f"{name}.tlog", [base], int(mb * 1e6), **kw) for name, mb, kw in specs}


def record_base(folder: Path) -> Path:
    """One flight recorded here (SITL vehicle, bridge, threat feed; seed 0): the default base."""
    from lavlink.replay.record import RecordOptions, record_one

    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="lavlink-keys-") as keys:
        rec = record_one(folder / "base.tlog", 0, RecordOptions(count=1), Path(keys))
    return folder / rec.path


def _read_out(profiled: bool) -> Callable[[Path], dict[str, Any]]:
    def read(out: Path) -> dict[str, Any]:
        got: dict[str, Any] = {}
        profile = out / "profile.json"
        if profiled and profile.exists():
            doc = json.loads(profile.read_text())
            run = doc["runs"][0]
            got.update(frames=doc["frames"], reading_s=run["reading_s"], planning_s=run["planning_s"],
                       cycles=run["cycles"], replay_s=run["total_s"], replans=run["replans"], split="profile")
        replans = out / "replans.jsonl"
        timed = out / "planning.json"
        if "reading_s" not in got and replans.exists():
            rows = [json.loads(line) for line in replans.read_text().splitlines() if line.strip()]
            got.update(planning_s=sum(r["planning_ms"] for r in rows) / 1000, replans=len(rows), split="estimated")
            if timed.exists():
                got.update(planning_s=json.loads(timed.read_text())["planning_s"], split="timed")
        return got
    return read


def measure(log_path: Path, code: Path | None, profiled: bool) -> dict[str, Any]:
    """One child replay of ``log_path`` by this checkout (``code`` None) or another's."""
    r = peak_rss(log_path, code=code, extra=("--profile",) if profiled else (), read_out=_read_out(profiled),
                 prelude="" if profiled else TIMED_PLANNING)
    if "replay_s" not in r:
        m = next((_REPLAY_S.search(line) for line in r["stdout"] if _REPLAY_S.search(line)), None)
        r["replay_s"] = float(m.group(1)) if m else math.nan
        frames = next((int(line.split()[1]) for line in r["stdout"] if line.startswith("log: ")), 0)
        r["frames"] = frames
        r["reading_s"] = r["replay_s"] - r.get("planning_s", 0.0)
    r.pop("stdout", None)
    return r


def stream_bench(out: Path, logs: dict[str, dict[str, Any]], codes: dict[str, Path | None], *, repeats: int = 1,
                 report: Callable[[str], Any] | None = None) -> dict[str, Any]:
    """Every log by every code, ``repeats`` times, interleaved; writes the three outputs."""
    say = report or (lambda text: log.info("%s", text))
    runs: list[dict[str, Any]] = []
    for rep in range(repeats):
        for name, info in logs.items():
            for label, code in codes.items():
                r = measure(Path(info["path"]), code, profiled=code is None)
                r.update(name=name, label=label, repeat=rep)
                runs.append(r)
                say(f"[replay {rep + 1}/{repeats}] {name} ({r['log_mb']:.0f} MB) by {label}: exit {r['exit']}, "
                    f"{r['wall_s']:.1f} s wall, reading {r.get('reading_s', math.nan):.1f} s, planning "
                    f"{r.get('planning_s', math.nan):.1f} s, peak RSS {r['peak_rss_mb']:.0f} MB ({r['load']})")
    rows = summarise(runs, logs, list(codes))
    out.mkdir(parents=True, exist_ok=True)
    (out / "stream.json").write_text(json.dumps({"rows": rows, "runs": runs, "logs": logs}, indent=1) + "\n")
    (out / "stream.md").write_text(markdown(rows) + "\n")
    figure(rows, out / "stream.png")
    return {"rows": rows, "runs": runs}


def summarise(runs: Sequence[dict[str, Any]], logs: dict[str, dict[str, Any]], labels: Sequence[str]
              ) -> list[dict[str, Any]]:
    """One row per (log, code): medians over the repeats, the worst peak memory."""
    med = statistics.median
    rows = []
    for name, info in logs.items():
        for label in labels:
            rs = [r for r in runs if r["name"] == name and r["label"] == label and r["exit"] == 0]
            if not rs:
                rows.append({"log": name, "code": label, "runs": 0})
                continue
            frames = rs[0]["frames"]
            reading = med([r["reading_s"] for r in rs])
            rows.append({
                "log": name, "log_mb": info["bytes"] / 1e6, "frames": frames, "code": label, "runs": len(rs),
                "wall_s": med([r["wall_s"] for r in rs]), "cpu_s": med([r["cpu_s"] for r in rs]),
                "replay_s": med([r["replay_s"] for r in rs]), "reading_s": reading,
                "planning_s": med([r["planning_s"] for r in rs]), "replans": rs[0].get("replans"),
                "frames_per_s": frames / reading if reading > 0 else math.nan,
                "frames_per_s_overall": frames / med([r["replay_s"] for r in rs]),
                "peak_rss_mb": max(r["peak_rss_mb"] for r in rs),
                "split": rs[0].get("split", "estimated"),
                "loads": ", ".join(r["load"] for r in rs),
            })
    return rows


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    from lavlink.bench.report import markdown_table

    head = (f"`lavlink replay LOG` in a child process per run, {os.cpu_count()} cores (shared: load averages "
            f"per run). frames_per_s: frames read and filtered per second of that (the planning cycles' time "
            f"left out); frames_per_s_overall: per second of the whole replay. Goals: peak RSS < {RSS_GOAL_MB:.0f} MB, "
            f">= {FRAMES_GOAL_PER_S:,.0f} frames/s.")
    return head + "\n\n" + markdown_table(rows, ["log", "log_mb", "frames", "code", "runs", "wall_s", "cpu_s",
                                                 "replay_s", "reading_s", "planning_s", "replans", "frames_per_s",
                                                 "frames_per_s_overall", "peak_rss_mb", "split", "loads"])


def figure(rows: Sequence[dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if r.get("runs")]
    names = list(dict.fromkeys(r["log"] for r in rows))
    labels = list(dict.fromkeys(r["code"] for r in rows))
    fig, (sp, mem) = plt.subplots(1, 2, figsize=(13, 4.8))
    width = 0.8 / max(1, len(labels))
    for i, label in enumerate(labels):
        xs = [names.index(r["log"]) + (i - (len(labels) - 1) / 2) * width for r in rows if r["code"] == label]
        sp.bar(xs, [r["frames_per_s"] / 1000 for r in rows if r["code"] == label], width, label=label)
        mem.bar(xs, [r["peak_rss_mb"] for r in rows if r["code"] == label], width, label=label)
    sp.axhline(FRAMES_GOAL_PER_S / 1000, color="k", ls=":", lw=1, label="goal")
    mem.axhline(RSS_GOAL_MB, color="k", ls=":", lw=1, label="goal")
    for ax, title, unit in ((sp, "reading and filtering", "thousand frames/s"), (mem, "peak resident memory", "MB")):
        ax.set_xticks(range(len(names)), [f"{n}\n{next(r['log_mb'] for r in rows if r['log'] == n):.0f} MB"
                                          for n in names])
        ax.set_ylabel(unit)
        ax.set_title(title)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=95, bbox_inches="tight")
    plt.close(fig)


def merge(outputs: Sequence[Path], out: Path) -> list[dict[str, Any]]:
    """The rows of several runs (their ``stream.json``) in one table and one figure; a log is
    named after its base when the runs made it of different ones."""
    rows: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    for folder in outputs:
        doc = json.loads((folder / "stream.json").read_text())
        for r in doc["rows"]:
            base = Path(doc["logs"][r["log"]]["sources"][0]).stem
            rows.append({**r, "log": f"{r['log']} ({base})"})
        runs += doc["runs"]
    out.mkdir(parents=True, exist_ok=True)
    (out / "stream.json").write_text(json.dumps({"rows": rows, "runs": runs}, indent=1) + "\n")
    (out / "stream.md").write_text(markdown(rows) + "\n")
    figure(rows, out / "stream.png")
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lavlink.replay.stream_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--base", type=Path, default=None, help="the bridge log the long logs are made of "
                   "(default: one flight recorded here)")
    p.add_argument("--logs", type=Path, default=None, help="folder for the generated logs (default: a temporary one)")
    p.add_argument("--keep-logs", action="store_true", help="keep the generated logs in --logs")
    p.add_argument("--bridge-mb", type=float, default=200.0)
    p.add_argument("--telemetry-mb", type=float, default=19.0)
    p.add_argument("--before", type=Path, default=None, metavar="DIR", help="a checkout to compare with")
    p.add_argument("--only", default=None, help="comma-separated log names (bridge, bridge-small, telemetry)")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("bench-out/replay"))
    p.add_argument("--merge", type=Path, nargs="+", default=None, metavar="DIR",
                   help="only merge the stream.json of earlier runs into one table and figure in --out")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.merge:
        merge(args.merge, args.out)
        print((args.out / "stream.md").read_text())
        return 0
    with tempfile.TemporaryDirectory(prefix="lavlink-stream-", dir=args.logs) as tmp:
        folder = args.logs if args.keep_logs and args.logs is not None else Path(tmp)
        base = args.base or record_base(folder)
        logs = make_logs(folder, base, bridge_mb=args.bridge_mb, telemetry_mb=args.telemetry_mb)
        if args.only:
            logs = {k: v for k, v in logs.items() if k in args.only.split(",")}
        codes: dict[str, Path | None] = {"this checkout": None}
        if args.before is not None:
            codes = {"before": args.before, "after": None}
        print(f"logs made from {base} ({load()}): " + ", ".join(f"{k} {v['bytes'] / 1e6:.0f} MB {v['frames']} frames"
                                                                for k, v in logs.items()))
        stream_bench(args.out, logs, codes, repeats=args.repeats, report=print)
    print((args.out / "stream.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
