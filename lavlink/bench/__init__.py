"""Benchmarks behind ``lavlink bench EXPERIMENT``.

Each experiment is a module of this package exposing ``run(options: BenchOptions) -> list[dict]``.
It writes its own figures into ``options.out``; the caller writes ``results.json`` and ``results.md``
from the rows it returns (see :mod:`lavlink.bench.report`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

# experiment name -> module under lavlink.bench; "all" runs the planning experiments in this order.
EXPERIMENTS: dict[str, str] = {
    "table2": "table2",
    "static": "static",
    "dynamic": "dynamic",
    "mission": "mission",
    "bridge": "bridge",
    "fuzz": "fuzz",
    "soak": "soak",
    "tune": "tune",
    "fleet": "fleet",
    "replay": "replay",
    "zones": "zones",
}
ALL: tuple[str, ...] = ("table2", "static", "dynamic")


@dataclass(frozen=True)
class BenchOptions:
    """What every experiment is told: how much to run, and where to write."""

    quick: bool = False
    seeds: int | None = None
    out: Path = Path("bench-out")
    minutes: float | None = None
    evaluations: int | None = None   # planner budget override (smoke runs)
    steps: int | None = None         # replanning steps override (dynamic)
    autopilot: str = "ardupilot"     # the SITL profile the vehicle benches run against (sim.profiles)
    vehicle: str | None = None       # bench mission: an external vehicle's URL instead (a real ArduPlane SITL)
    workers: int | None = None       # run the tasks on this many worker processes (lavlink.foundations.parallel)
    scheduler: str | None = None     # ... or on this existing cluster (tcp://HOST:PORT)
