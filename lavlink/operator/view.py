"""What ``lavlink status`` and ``lavlink threat list`` print: plain text, and the ``--watch`` live view.

The live view uses ``rich`` (the ``operator`` extra) when it is installed and stdout is a terminal,
and otherwise reprints the plain text after each refresh (clearing the screen on a terminal), so
``--watch`` works in a pipe, a log and under ``tmux`` alike.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import MAV_AUTOPILOT_ARDUPILOTMEGA
from lavlink.operator.protocol import AUTOPILOTS, StatusInfo, ThreatInfo, status_json

#: HEARTBEAT.custom_mode names by autopilot (ArduPlane's mode numbers: not in the common dialect)
MODES = {MAV_AUTOPILOT_ARDUPILOTMEGA: {0: "MANUAL", 5: "FBWA", 10: "AUTO", 11: "RTL", 12: "LOITER", 15: "GUIDED"}}


def _num(value: float | None, fmt: str, unit: str = "", none: str = "-") -> str:
    if value is None or not math.isfinite(value):
        return none
    return f"{format(value, fmt)}{unit}"


def threat_table(threats: Sequence[ThreatInfo]) -> str:
    """The threat picture as a table (or a line saying it is empty)."""
    if not threats:
        return "no threats"
    head = ("KEY", "LAT", "LON", "RADIUS_M", "DEGREE", "VEL_N,E_MPS", "AGE", "EXPIRES_IN")
    rows = [head] + [(t.key, f"{t.lat_deg:.6f}", f"{t.lon_deg:.6f}", f"{t.radius_m:.0f}", f"{t.degree:g}",
                      f"{t.vel_north_mps:g},{t.vel_east_mps:g}", _num(t.age_s, ".0f", " s"),
                      _num(t.expires_in_s, ".0f", " s", "never")) for t in threats]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def status_text(info: StatusInfo, connect: str) -> str:
    """``lavlink status`` in plain text: links, vehicle, threats, the plan, the recent cycles, counters."""
    j = status_json(info, connect)
    b, links, v, counts = j["bridge"], j["links"], j["vehicle"], j["counts"]
    f = info.fields
    ap = int(f["autopilot"])
    mode = MODES.get(ap, {}).get(int(f["custom_mode"]), f"mode {int(f['custom_mode'])}")
    lines = [f"bridge    {connect}: up {b['uptime_s']:.0f} s, {b['state']}"
             f"{', mirroring threats into the fence' if b['fence_mirror'] else ''}",
             f"links     listen {'signed' if links['listen_signed'] else 'UNSIGNED'}, vehicle "
             f"{'signed' if links['vehicle_signed'] else 'unsigned'}; vehicle heartbeat "
             + ("none yet" if links["heartbeat_age_s"] is None else f"{links['heartbeat_age_s']:.1f} s ago")
             + ("  VEHICLE LOST" if links["vehicle_lost"] else "")]
    if v["lat_deg"] is not None:
        item = "" if v["mission_current"] is None else f", item {v['mission_current']}"
        lines.append(f"vehicle   {AUTOPILOTS.get(ap, str(ap))} {mode}, {v['lat_deg']:.6f}, {v['lon_deg']:.6f}, "
                     f"{v['rel_alt_m']:.0f} m{item}")
    else:
        lines.append(f"vehicle   {AUTOPILOTS.get(ap, str(ap))}, no position yet")
    t = j["target"]
    lines.append(f"target    {t['lat_deg']:.6f}, {t['lon_deg']:.6f}" if t else "target    none")
    p = j["plan"]
    lines.append(f"plan      cycle {p['cycle']}: {p['items']} items, cost {_num(p['cost'], '.1f')}" if p
                 else "plan      none on the vehicle")
    threats = info.threats or ()
    lines.append(f"threats   {len(threats)}")
    if threats:
        lines += ["  " + row for row in threat_table(threats).splitlines()]
    lines.append(f"cycles    {counts['cycles']} ({counts['uploads_accepted']} accepted, {counts['uploads_failed']} failed "
                 f"uploads, {counts['infeasible']} infeasible, {counts['errors']} errors, {counts['holds']} holds, "
                 f"{counts['mission_restores']} restores)")
    for c in info.cycles:
        timing = f"plan {_num(c.planning_ms, '.0f', ' ms')}, upload {_num(c.upload_ms, '.0f', ' ms')}"
        lines.append(f"  {c.text}  [{timing}; {c.age_s:.0f} s ago]")
    for group in ("rejected", "dropped", "signing"):
        values = j["counters"][group]
        shown = {k: n for k, n in values.items() if n or group != "signing"}
        if shown:
            lines.append(f"{group:<9} " + ", ".join(f"{k} {n}" for k, n in shown.items()))
    return "\n".join(lines)


def _rich_live() -> Any:
    try:
        from rich.console import Console
        from rich.live import Live
        from rich.text import Text
    except ImportError:
        return None
    console = Console()
    if not console.is_terminal:
        return None
    return Live(Text(""), console=console, auto_refresh=False), Text


def watch(client: Any, interval_s: float, timeout_s: float, *, count: int | None = None,
          as_json: bool = False) -> int:
    """Refresh the status every ``interval_s`` until Ctrl-C (or ``count`` refreshes); 0, or 1 when the
    bridge stopped answering."""
    from lavlink.operator.client import BridgeTimeout

    live = None if as_json else _rich_live()
    refreshed = 0
    try:
        if live is not None:
            live[0].start()
        while count is None or refreshed < count:
            started = time.monotonic()
            try:
                info = client.status(timeout_s)
            except BridgeTimeout as exc:
                text = f"{time.strftime('%H:%M:%S')}  {exc}"
                if count is not None:
                    print(text, file=sys.stderr)
                    return 1
            else:
                text = json.dumps(status_json(info, client.url)) if as_json else \
                    f"{time.strftime('%H:%M:%S')}  lavlink status (every {interval_s:g} s, Ctrl-C ends)\n" + \
                    status_text(info, client.url)
            if live is not None:
                live[0].update(live[1](text), refresh=True)
            else:
                if not as_json and sys.stdout.isatty():
                    sys.stdout.write("\x1b[H\x1b[2J")
                print(text, flush=True)
            refreshed += 1
            if count is not None and refreshed >= count:
                break
            time.sleep(max(0.0, interval_s - (time.monotonic() - started)))
    except KeyboardInterrupt:
        pass
    finally:
        if live is not None:
            live[0].stop()
    return 0
