"""Measurements behind the README's fleet and replay figures: ``python -m lavlink.replay.bench …``.

``scaling DIR``
    the fleet replay of DIR sequentially and on an embedded LocalCluster of 1 and 2 workers,
    repeated and interleaved (side by side, so machine noise hits all alike); the cluster's start-up,
    the per-task cost and the per-task overhead, measured (no-op tasks, and the real tasks' wall time
    against their own sum); what that predicts for a larger cluster. Writes ``scaling.json``,
    ``scaling.md`` and ``scaling.png``.
``long-log OUT --size-mb 200 SOURCES…``
    a long log made of real ones: the sources end to end, again and again, each copy's timestamps
    moved to follow the last; ``--gcs`` drops the bridge's own frames (a ground station's log,
    replayed on log time, every frame decoded).
``rss LOG``
    ``lavlink replay LOG`` in a child process and its peak resident memory (``wait4`` rusage);
    ``--code DIR`` runs another checkout's lavlink (the "before" figure).

Every timing is printed with the machine's load average (``os.getloadavg``): the machine is shared.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from lavlink.mavlink.tlog import record

log = logging.getLogger(__name__)


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load {one:.2f}/{five:.2f}"


# --- scaling --------------------------------------------------------------------------------------


def _noop(x: int) -> int:
    return x


def _warm(_: int) -> str:
    """Import what a replay task imports, so the first real task on a worker does not pay it."""
    import lavlink.replay.fleet  # noqa: F401

    return f"{os.getpid()}"


def scaling(folder: Path, out: Path, *, methods: Sequence[str], workers: Sequence[int] = (1, 2),
            repeats: int = 3, noop_tasks: int = 300, target: tuple[float, float] | None = None,
            report: Callable[[str], Any] | None = None) -> dict[str, Any]:
    """Measure the fleet replay of ``folder`` (see the module docstring); ``report`` receives one
    line per measured run."""
    say = report or (lambda text: log.info("%s", text))
    from lavlink.bridge.config import BridgeConfig, TargetConfig
    from lavlink.foundations.parallel import dask_client, map_on_client
    from lavlink.replay.fleet import find_logs, fleet_tasks, replay_task

    config = BridgeConfig()
    tgt = TargetConfig(target[0], target[1], config.mission.altitude_m, config.mission.loiter_radius_m) \
        if target else None
    tasks = fleet_tasks(find_logs([folder]), config, methods, target=tgt)
    runs: dict[str, list[dict[str, Any]]] = {"sequential": [], **{f"{w} workers": [] for w in workers}}
    for rep in range(repeats):
        load_before = load()
        t0 = time.perf_counter()
        logs = [replay_task(t) for t in tasks]
        runs["sequential"].append({"wall_s": time.perf_counter() - t0, "startup_s": 0.0,
                                   "map_s": time.perf_counter() - t0,
                                   "task_s": [lr.seconds for lr in logs], "load": load_before})
        say(f"[scaling {rep + 1}/{repeats}] sequential {runs['sequential'][-1]['wall_s']:.1f} s ({load_before})")
        for w in workers:
            load_before = load()
            t0 = time.perf_counter()
            with dask_client(workers=w) as client:
                client.wait_for_workers(w, timeout=60)
                map_on_client(client, _warm, list(range(w * 4)))      # imports on every worker
                up = time.perf_counter()
                logs = map_on_client(client, replay_task, tasks)
                mapped = time.perf_counter()
                noop_t0 = time.perf_counter()
                map_on_client(client, _noop, list(range(noop_tasks)))
                noop_s = (time.perf_counter() - noop_t0) / noop_tasks
            record = {"wall_s": mapped - t0, "startup_s": up - t0, "map_s": mapped - up,
                      "task_s": [lr.seconds for lr in logs], "noop_ms": 1000 * noop_s, "load": load_before,
                      "processes": len({lr.ran_on for lr in logs})}
            runs[f"{w} workers"].append(record)
            say(f"[scaling {rep + 1}/{repeats}] {w} workers: start {record['startup_s']:.1f} s + map "
                  f"{record['map_s']:.1f} s, no-op {record['noop_ms']:.2f} ms/task ({load_before})")
    result = summarise_scaling(runs, len(tasks), methods, workers)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scaling.json").write_text(json.dumps({"summary": result, "runs": runs}, indent=1) + "\n")
    (out / "scaling.md").write_text(scaling_markdown(result) + "\n")
    scaling_figure(result, out / "scaling.png")
    return result


def summarise_scaling(runs: dict[str, list[dict[str, Any]]], n_tasks: int, methods: Sequence[str],
                      workers: Sequence[int]) -> dict[str, Any]:
    med = statistics.median
    seq = runs["sequential"]
    task_median = med([med(r["task_s"]) for r in seq])
    task_sum = med([sum(r["task_s"]) for r in seq])
    task_cost = task_sum / n_tasks          # the mean: what n tasks cost in all
    longest = med([max(r["task_s"]) for r in seq])
    rows = [{"engine": "sequential", "workers": 0, "wall_s": med([r["wall_s"] for r in seq]), "startup_s": 0.0,
             "map_s": med([r["map_s"] for r in seq]), "speedup": 1.0, "task_s_sum": task_sum,
             "task_slowdown": 1.0, "overhead_ms_per_task": 0.0, "noop_ms_per_task": None,
             "loads": [r["load"] for r in seq]}]
    for w in workers:
        rs = runs[f"{w} workers"]
        map_s = med([r["map_s"] for r in rs])
        # what w workers spent beyond the tasks' own time, per task (scheduling, transfer, idle tail)
        overhead = med([(w * r["map_s"] - sum(r["task_s"])) / n_tasks for r in rs])
        rows.append({"engine": "LocalCluster", "workers": w, "wall_s": med([r["wall_s"] for r in rs]),
                     "startup_s": med([r["startup_s"] for r in rs]), "map_s": map_s,
                     "speedup": rows[0]["wall_s"] / med([r["wall_s"] for r in rs]),
                     "map_speedup": rows[0]["map_s"] / map_s,
                     "task_s_sum": med([sum(r["task_s"]) for r in rs]),
                     # the same tasks in a worker: a thread beside its event loop, one BLAS thread
                     "task_slowdown": med([sum(r["task_s"]) for r in rs]) / task_sum,
                     "overhead_ms_per_task": 1000 * overhead,
                     "noop_ms_per_task": med([r["noop_ms"] for r in rs]), "loads": [r["load"] for r in rs]})
    noop_ms = min(r["noop_ms_per_task"] for r in rows[1:])
    startup = max(r["startup_s"] for r in rows[1:])
    # a worker with a core of its own (1 worker here); 2 workers on these 2 shared cores also
    # compete with the scheduler, this process and the machine's other users
    slowdown = min(r["task_slowdown"] for r in rows[1:])
    predictions = []
    for n in (n_tasks, 1000):
        for w in (1, 2, 4, 8, 16, 32, 64, 128):
            p = predict(n, task_cost * slowdown, w, startup, noop_ms / 1000, longest * slowdown)
            # speed-up and efficiency against the sequential run in one process
            p["speedup"] = n * task_cost / p["wall_s"]
            p["efficiency"] = p["speedup"] / w
            predictions.append({"logs": n, "workers": w, **p})
    return {"tasks": n_tasks, "methods": list(methods), "task_s_median": task_median, "task_s_mean": task_cost,
            "task_s_sum": task_sum, "task_s_max": longest,
            "task_slowdown": slowdown,
            "rows": rows, "noop_ms_per_task": noop_ms, "startup_s": startup, "predictions": predictions,
            "cores": os.cpu_count()}


def predict(n: int, task_s: float, workers: int, startup_s: float, serial_s_per_task: float,
            longest_s: float = 0.0) -> dict[str, float]:
    """Wall time of ``n`` tasks of ``task_s`` (mean) on ``workers``: start-up, then whichever bounds
    the rest: the tasks in ``ceil(n/w)`` rounds, the longest task alone, or the scheduler handing
    out tasks one at a time (the no-op round trip per task)."""
    wall = startup_s + max(math.ceil(n / workers) * task_s, longest_s, n * serial_s_per_task)
    return {"wall_s": wall, "speedup": (n * task_s) / wall, "efficiency": (n * task_s) / (wall * workers)}


def scaling_markdown(s: dict[str, Any]) -> str:
    from lavlink.bench.report import markdown_table

    head = (f"{s['tasks']} logs × methods {', '.join(s['methods'])}; one task per log, median task "
            f"{s['task_s_median']:.2f} s, mean {s['task_s_mean']:.2f} s, {s['task_s_sum']:.1f} s of tasks in all; "
            f"{s['cores']} cores, shared "
            f"(load averages per run in scaling.json). Medians of the repeats, run side by side.")
    rows = [{**r, "loads": ", ".join(r["loads"])} for r in s["rows"]]
    table = markdown_table(rows, ["engine", "workers", "wall_s", "startup_s", "map_s", "speedup", "map_speedup",
                                  "task_s_sum", "task_slowdown", "overhead_ms_per_task", "noop_ms_per_task",
                                  "loads"])
    pred = markdown_table([p for p in s["predictions"] if p["logs"] == 1000],
                          ["logs", "workers", "wall_s", "speedup", "efficiency"])
    return (f"{head}\n\n{table}\n\nPredicted for 1000 such logs: start-up {s['startup_s']:.1f} s, then "
            f"ceil(1000 / workers) rounds of {s['task_s_mean']:.2f} s × {s['task_slowdown']:.2f} (a task in a "
            f"worker with a core of its own against one in this process), bounded below by the longest task "
            f"({s['task_s_max']:.2f} s) and by the scheduler's {s['noop_ms_per_task']:.2f} ms per task; speed-up "
            f"against the sequential run:\n\n{pred}")


def scaling_figure(s: dict[str, Any], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, pr) = plt.subplots(1, 2, figsize=(13, 4.8))
    labels = [("sequential" if r["workers"] == 0 else f"{r['workers']} worker{'s' if r['workers'] > 1 else ''}")
              for r in s["rows"]]
    x = range(len(labels))
    ax.bar(x, [r["startup_s"] for r in s["rows"]], color="tab:gray", label="cluster start-up")
    ax.bar(x, [r["map_s"] for r in s["rows"]], bottom=[r["startup_s"] for r in s["rows"]], color="tab:blue",
           label="replaying the logs")
    for i, r in enumerate(s["rows"]):
        ax.annotate(f"{r['wall_s']:.1f} s", (i, r["wall_s"]), ha="center", va="bottom", fontsize=9)
    ax.set_xticks(list(x), labels)
    ax.set_ylabel("wall time (s)")
    ax.set_title(f"fleet replay of {s['tasks']} logs on this machine ({s['cores']} cores, shared)")
    ax.legend()
    ax.grid(alpha=0.3, axis="y")
    for n, color in ((s["tasks"], "tab:blue"), (1000, "tab:orange")):
        ps = [p for p in s["predictions"] if p["logs"] == n]
        pr.plot([p["workers"] for p in ps], [p["wall_s"] for p in ps], "o-", color=color, label=f"{n} logs, predicted")
        pr.plot([p["workers"] for p in ps], [n * s["task_s_mean"] / p["workers"] for p in ps],
                ":", color=color, lw=0.8, label=f"{n} logs, ideal")
    measured = [r for r in s["rows"] if r["workers"] > 0]
    pr.plot([r["workers"] for r in measured], [r["wall_s"] for r in measured], "k*", ms=11,
            label=f"{s['tasks']} logs, measured")
    pr.set_xscale("log", base=2)
    pr.set_yscale("log")
    pr.set_xlabel("workers")
    pr.set_ylabel("wall time (s)")
    pr.set_title("what the measured costs predict for a larger cluster")
    pr.grid(alpha=0.3, which="both")
    pr.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=95, bbox_inches="tight")
    plt.close(fig)


# --- long logs and peak memory ----------------------------------------------------------------------


def long_log(out: Path, sources: Sequence[Path], size_bytes: int, *, gcs: bool = False,
             bridge: tuple[int, int] = (1, 195), vehicle: tuple[int, int] | None = None,
             bridge_once: bool = False) -> dict[str, Any]:
    """Write ``out``: the sources' frames end to end until ``size_bytes``, each copy shifted in time
    to begin 1 s after the previous one ended (so the log is one long, monotonic recording).

    ``gcs`` drops the bridge's own frames (a ground station's log); ``vehicle`` keeps only the
    frames of that (system, component) (its telemetry alone: nothing to plan); ``bridge_once``
    keeps the bridge's frames in the first copy only (a flight that replanned at the start and then
    flew on for hours: nothing to plan between cycles)."""
    from lavlink.replay.tlog_reader import TlogReader

    flights = []
    for src in sources:
        reader = TlogReader(src)
        frames = [(int(round(f.timestamp_s * 1e6)), f.data, f.source == bridge) for f in reader.frames()
                  if not (gcs and f.source == bridge) and (vehicle is None or f.source == vehicle)]
        if frames:
            flights.append(frames)
    if not flights:
        raise ValueError("no frames in the sources")
    written, copies, offset_us, frames_written = 0, 0, 0, 0
    first_us = flights[0][0][0]
    with out.open("wb") as fh:
        while written < size_bytes:
            frames = flights[copies % len(flights)]
            shift = first_us + offset_us - frames[0][0]
            kept = [record(data, t + shift) for t, data, own in frames if not (own and bridge_once and copies)]
            chunk = b"".join(kept)
            fh.write(chunk)
            written += len(chunk)
            frames_written += len(kept)
            offset_us += frames[-1][0] - frames[0][0] + 1_000_000
            copies += 1
    return {"path": str(out), "bytes": written, "frames": frames_written, "copies": copies,
            "sources": [str(s) for s in sources], "gcs": gcs, "vehicle": vehicle, "bridge_once": bridge_once,
            "span_h": offset_us / 3.6e9}


def peak_rss(log: Path, *, code: Path | None = None, extra: Sequence[str] = (),
             read_out: Callable[[Path], dict[str, Any]] | None = None, prelude: str = "") -> dict[str, Any]:
    """``lavlink replay LOG`` in a child process: its peak RSS (MB), CPU and wall time and output;
    ``read_out`` is given the replay's output folder (a temporary one) before it goes, and what it
    returns joins the result; ``prelude`` is Python run in the child before the command (its
    working directory is that folder)."""
    script = prelude + "\nimport sys; from lavlink.cli import main; sys.exit(main())"
    if code is not None:
        # an editable install's import hook would find this checkout's lavlink first: drop it, and
        # put the other checkout at the front of the path
        script = ("import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in "
                  f"getattr(f, '__module__', '') and 'editable' not in repr(f)]; sys.path.insert(0, {str(code)!r})\n"
                  + script)
    with tempfile.TemporaryDirectory(prefix="lavlink-rss-") as tmp:
        cmd = [sys.executable, "-c", script, "replay", str(log), "--out", tmp, *extra]
        load_before = load()
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, cwd=tmp)
        stdout = proc.stdout.read().decode(errors="replace") if proc.stdout is not None else ""
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t0
        more = read_out(Path(tmp)) if read_out is not None and proc.returncode == 0 else {}
    return {"log": str(log), "log_mb": log.stat().st_size / 1e6, "peak_rss_mb": usage.ru_maxrss / 1024,
            "wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "exit": proc.returncode,
            "code": str(code) if code else "this checkout", "load": load_before,
            "stdout": stdout.strip().splitlines(), **more}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lavlink.replay.bench", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    s = sub.add_parser("scaling")
    s.add_argument("folder", type=Path)
    s.add_argument("--out", type=Path, default=Path("bench-out"))
    s.add_argument("--method", default="efwa-pk")
    s.add_argument("--repeats", type=int, default=3)
    s.add_argument("--target", default=None, metavar="LAT,LON")
    g = sub.add_parser("long-log")
    g.add_argument("out", type=Path)
    g.add_argument("sources", type=Path, nargs="+")
    g.add_argument("--size-mb", type=float, default=200.0)
    g.add_argument("--gcs", action="store_true", help="drop the bridge's frames")
    g.add_argument("--vehicle-only", action="store_true", help="keep only the vehicle's (1/1) telemetry")
    g.add_argument("--bridge-once", action="store_true", help="the bridge's frames in the first copy only")
    r = sub.add_parser("rss")
    r.add_argument("log", type=Path)
    r.add_argument("--code", type=Path, default=None, help="a checkout whose lavlink to run instead")
    r.add_argument("--json", type=Path, default=None, help="append the result to this JSON-lines file")
    args, extra = p.parse_known_args(argv)
    if args.what == "scaling":
        target = tuple(float(v) for v in args.target.split(",")) if args.target else None
        scaling(args.folder, args.out, methods=args.method.split(","), repeats=args.repeats,
                target=target, report=print)  # type: ignore[arg-type]
        print((args.out / "scaling.md").read_text())
    elif args.what == "long-log":
        print(json.dumps(long_log(args.out, args.sources, int(args.size_mb * 1e6), gcs=args.gcs,
                                  vehicle=(1, 1) if args.vehicle_only else None, bridge_once=args.bridge_once)))
    else:
        result = peak_rss(args.log, code=args.code, extra=extra)
        print(json.dumps(result, indent=1))
        if args.json:
            with args.json.open("a") as fh:
                fh.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
