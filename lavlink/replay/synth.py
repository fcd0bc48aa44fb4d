"""Seeded vehicle telemetry written straight to a tlog, for tests and benchmarks of the replay.

:func:`telemetry_log` writes what an ArduPlane-like vehicle (system 1, component 1) streams while
it flies: HEARTBEAT and MISSION_CURRENT once a second, GLOBAL_POSITION_INT at ``position_hz``,
HOME_POSITION at the start, with the timestamps of a recording. The flight is a seeded random walk
of the heading at ``speed_mps``, so the same seed writes the same bytes. ``gaps`` silences the
link for a while (a lost link: no frame at all), which the bridge's housekeeping notices and its
core answers with a resync. Nothing in it can be planned without a target: it is the "telemetry
alone" kind of log, in any length, without a recording; :func:`lavlink.replay.bench.long_log`
makes long logs from real recordings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lavlink.foundations.geo import EARTH_RADIUS_M
from lavlink.mavlink.dialect import load
from lavlink.mavlink.dialects.lavlink_v20 import MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_FIXED_WING
from lavlink.mavlink.tlog import record

START_US = 1_700_000_000 * 10**6        # the first frame's timestamp (November 2023)
AUTO_MODE = 10                          # ArduPlane's AUTO


def telemetry_log(path: Path, *, seed: int, duration_s: float, position_hz: float = 5.0,
                  home: tuple[float, float, float] = (47.397742, 8.545594, 488.0), speed_mps: float = 30.0,
                  gaps: Sequence[tuple[float, float]] = (), start_us: int = START_US) -> dict[str, Any]:
    """Write ``duration_s`` of the vehicle's telemetry to ``path`` (see the module docstring),
    beginning at ``start_us`` (µs since the epoch); ``gaps`` are (start_s, length_s) without any
    frame. Returns what was written."""
    mav = load().MAVLink(None, srcSystem=1, srcComponent=1)
    rng = np.random.default_rng(seed)
    lat0, lon0, alt0 = home
    step_s = 1.0 / position_hz
    n = int(duration_s * position_hz)
    headings = float(rng.uniform(0.0, 2 * math.pi)) + np.cumsum(rng.normal(0.0, 0.02, size=n))
    east = np.cumsum(speed_mps * step_s * np.sin(headings))
    north = np.cumsum(speed_mps * step_s * np.cos(headings))
    # a sphere's small-distance approximation: the track only has to be smooth and repeatable
    lats = lat0 + np.degrees(north / EARTH_RADIUS_M)
    lons = lon0 + np.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    frames = 0
    chunks: list[bytes] = []

    def put(msg: Any, t_s: float) -> None:
        nonlocal frames
        chunks.append(record(msg.pack(mav), start_us + round(t_s * 1e6)))
        frames += 1

    def silent(t_s: float) -> bool:
        return any(a <= t_s < a + n for a, n in gaps)

    put(mav.home_position_encode(round(lat0 * 1e7), round(lon0 * 1e7), round(alt0 * 1000), 0.0, 0.0, 0.0,
                                 [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0), 0.0)
    with path.open("wb") as fh:
        for i in range(n):
            t = i * step_s
            heading = float(headings[i])
            if silent(t):
                continue
            if i % max(1, round(position_hz)) == 0:
                put(mav.heartbeat_encode(MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA, 217, AUTO_MODE, 4), t)
                put(mav.mission_current_encode(1 + i // max(1, round(60 * position_hz)), 8), t + 0.001)
            lat, lon = lats[i], lons[i]
            vn, ve = speed_mps * math.cos(heading), speed_mps * math.sin(heading)
            put(mav.global_position_int_encode(round(t * 1000), round(float(lat) * 1e7), round(float(lon) * 1e7),
                                               round((alt0 + 120.0) * 1000), 120_000, round(vn * 100),
                                               round(ve * 100), 0, round(math.degrees(heading) % 360 * 100)),
                t + 0.002)
            if len(chunks) >= 4096:
                fh.write(b"".join(chunks))
                chunks.clear()
        fh.write(b"".join(chunks))
    return {"path": str(path), "frames": frames, "bytes": path.stat().st_size, "seed": seed,
            "duration_s": duration_s, "gaps": [list(g) for g in gaps]}
