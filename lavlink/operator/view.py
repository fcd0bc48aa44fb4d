"""What ``lavlink status`` and ``lavlink threat list`` print: plain text, and the ``--watch`` live view.

The live view uses ``rich`` (the ``operator`` extra) when it is installed and stdout is a terminal,
and otherwise reprints the plain text after each refresh (clearing the screen on a terminal), so
``--watch`` works in a pipe, a log and under ``tmux`` alike.

A bridge that stops answering never leaves its last figures on the screen as if they were current:
a refresh waits at most :data:`REFRESH_WAIT_S` for its answer, and once one went unanswered every
line of the last answer is marked stale under a header that says how long the bridge has been
silent (about 3 s after its last answer at the default interval of 1 s).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from lavlink.foundations.interrupts import interrupted
from lavlink.mavlink.autopilot import mode_name
from lavlink.operator.fleet_status import vehicle_table
from lavlink.operator.protocol import AUTOPILOTS, StatusInfo, ThreatInfo, status_json

REFRESH_WAIT_S = 2.0            # a refresh unanswered this long marks the figures shown stale
ORIGINS = {"--target": "from --target", "config": "from the config's [target]",
           "restored": "restored from the last run", "operator": "set by lavlink target"}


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


def target_line(t: dict[str, Any] | None) -> str:
    """The target, where it came from, and the last run's target when --target replaced it."""
    if t is None:
        return "target    none"
    line = f"target    {t['lat_deg']:.6f}, {t['lon_deg']:.6f}"
    origin = ORIGINS.get(t.get("origin") or "")
    saved = t.get("saved_not_used")
    if saved is not None:
        line += (f" ({origin or 'from --target'}; the last run's target {saved['lat_deg']:.6f}, "
                 f"{saved['lon_deg']:.6f} was NOT restored)")
    elif origin:
        line += f" ({origin})"
    return line


def vehicle_lines(v: dict[str, Any], links: dict[str, Any], target: dict[str, Any] | None,
                  plan: dict[str, Any] | None, autopilot: int, custom_mode: int) -> list[str]:
    """One vehicle's lines: its link, position, target and the plan it holds."""
    mode = mode_name(autopilot, custom_mode)
    age = links["heartbeat_age_s"]
    lines = [f"vehicle   link {'signed' if links['vehicle_signed'] else 'unsigned'}; heartbeat "
             + ("none yet" if age is None else f"{age:.1f} s ago") + ("  VEHICLE LOST" if links["vehicle_lost"] else "")]
    name = AUTOPILOTS.get(autopilot, str(autopilot))
    if v["lat_deg"] is not None:
        item = "" if v["mission_current"] is None else f", item {v['mission_current']}"
        lines.append(f"          {name} {mode}, {v['lat_deg']:.6f}, {v['lon_deg']:.6f}, {v['rel_alt_m']:.0f} m{item}")
    else:
        lines.append(f"          {name}, no position yet")
    lines.append(target_line(target))
    lines.append(f"plan      cycle {plan['cycle']}: {plan['items']} items, cost {_num(plan['cost'], '.1f')}" if plan
                 else "plan      none on the vehicle")
    return lines


def status_text(info: StatusInfo, connect: str) -> str:
    """``lavlink status`` in plain text: the bridge, the vehicle, threats, recent cycles, counters."""
    j = status_json(info, connect)
    b, counts = j["bridge"], j["counts"]
    f = info.fields
    lines = [f"bridge    {connect}: up {b['uptime_s']:.0f} s, {b['state']}, listen link "
             f"{'signed' if j['links']['listen_signed'] else 'UNSIGNED'}"
             f"{', mirroring threats into the fence' if b['fence_mirror'] else ''}"]
    if len(info.vehicles) > 1:          # a fleet: every vehicle, then the first one's details
        lines.append(f"vehicles  {len(info.vehicles)}")
        lines += ["  " + row for row in vehicle_table(info.vehicles).splitlines()]
    lines += vehicle_lines(j["vehicle"], j["links"], j["target"], j["plan"], int(f["autopilot"]), int(f["custom_mode"]))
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


def stale_text(text: str, silent_s: float, since_wall: float) -> str:
    """The last answer's ``text`` marked as what it is: figures from ``silent_s`` ago."""
    head = (f"STALE: the bridge has been silent for {silent_s:.0f} s (last answer at "
            f"{time.strftime('%H:%M:%S', time.localtime(since_wall))}); the figures below are from then, NOT current")
    return "\n".join([head, *(f"stale | {line}" for line in text.splitlines())])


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
    """Refresh the status every ``interval_s`` until Ctrl-C (or ``count`` refreshes). 0; 1 when the
    bridge never answered, or (with ``count``) stopped answering."""
    from lavlink.operator.client import BridgeTimeout, NoAnswer

    live = None if as_json else _rich_live()
    refreshed = 0
    last: tuple[str, float, float] | None = None      # the last answer's text, and when (monotonic, wall)
    failure = ""
    # one refresh waits at most this long (the bridge answers in milliseconds; a lost request is
    # sent again after a second), so that a silence shows as one within about 3 s
    wait_s = min(timeout_s, REFRESH_WAIT_S)
    try:
        if live is not None:
            live[0].start()
        while count is None or refreshed < count:
            started = time.monotonic()
            clock = time.strftime("%H:%M:%S")
            if failure:
                client.retry()
            try:
                info = client.status(wait_s)
            except (BridgeTimeout, NoAnswer) as exc:
                failure = str(exc)
                if count is not None:
                    print(f"{clock}  {failure}", file=sys.stderr)
                    return 1
                silent = time.monotonic() - last[1] if last is not None else 0.0
                if last is None:
                    text = json.dumps({"error": failure}) if as_json else f"{clock}  {failure}"
                elif as_json:
                    text = json.dumps({"stale": True, "silent_s": round(silent, 1), "error": failure})
                else:
                    text = f"{clock}  {stale_text(last[0], silent, last[2])}"
            else:
                failure = ""
                text = json.dumps(status_json(info, client.url)) if as_json else \
                    f"{clock}  lavlink status (every {interval_s:g} s, Ctrl-C ends)\n" + status_text(info, client.url)
                last = (text, time.monotonic(), time.time())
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
    except (KeyboardInterrupt, RuntimeError) as exc:     # Ctrl-C, also inside a lock's wait
        if not interrupted(exc):
            raise
        if last is None:
            if live is not None:
                live[0].stop()
                live = None
            print(f"lavlink: {failure or 'stopped before the bridge answered'}", file=sys.stderr)
            return 1
    finally:
        if live is not None:
            live[0].stop()
    return 0
