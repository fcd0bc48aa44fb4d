"""``lavlink bench replay``: the replay of long logs, its speed and its peak memory.

One flight is recorded here (the SITL vehicle, the bridge, a seeded threat feed), and long logs are
made of it: a bridge's log of 200 MB (20 with ``--quick``), the same at 2 MB, and the vehicle's
telemetry alone at 19 MB (5). Each is replayed by ``lavlink replay --profile`` in a child process
(``--seeds`` times, interleaved): peak RSS, frames read and filtered per second, the planning
cycles apart. :mod:`lavlink.replay.stream_bench` has every option (another base log, a checkout to
compare with side by side).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from lavlink.bench import BenchOptions
from lavlink.bench.report import write_results
from lavlink.replay.stream_bench import make_logs, markdown, record_base, stream_bench


def run(options: BenchOptions) -> list[dict[str, Any]]:
    bridge_mb, telemetry_mb = (20.0, 5.0) if options.quick else (200.0, 19.0)
    with tempfile.TemporaryDirectory(prefix="lavlink-bench-replay-") as tmp:
        logs = make_logs(Path(tmp), record_base(Path(tmp)), bridge_mb=bridge_mb, telemetry_mb=telemetry_mb)
        result = stream_bench(options.out / "replay", logs, {"this checkout": None}, repeats=options.seeds or 1,
                              report=print)
    rows = [{"experiment": "replay", **r} for r in result["rows"]]
    md = "## replay: long logs streamed (speed and peak memory)\n\n" + markdown(result["rows"])
    print(md)
    write_results(options.out, rows, md)
    return rows
