"""The bridge's words for people: why a cycle found no path, timings that may be missing, the
summary at shutdown, and what a restart restored. Pure functions of the values they describe.

Each text is read by an operator under stress, in a log line, a STATUSTEXT or ``lavlink status``:
it names the thing (``lav:255:3``, ``limits.area_km``), gives the figure, and never a Python repr.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any

from lavlink.mavlink.lav_codes import ORIGIN_COMMAND_LINE, ORIGIN_CONFIG, ORIGIN_RESTORED

NO_PATH = "no feasible path"


def infeasible_reason(problem: Any, margin_m: float) -> str:
    """Why a cycle found no feasible path, when the problem shows it: the target inside a threat
    (as planned: ``margin_m`` larger than reported). Otherwise :data:`NO_PATH`."""
    scenario = problem.scenario
    target = scenario.target
    inside = []
    for key, threat in zip(problem.keys, scenario.threats):
        distance_m = math.dist(threat.position, target) * problem.unit_m
        radius_m = threat.radius * problem.unit_m
        if distance_m < radius_m:
            inside.append((distance_m - radius_m, key, distance_m, radius_m))
    if not inside:
        return NO_PATH
    _, key, distance_m, radius_m = min(inside)
    if distance_m < radius_m - margin_m:
        return f"the target lies inside {key}"
    return f"the target lies within planner.margin_m = {margin_m:g} m of {key}"


def ms_text(ms: float) -> str:
    """``"14 ms, "`` for a figure, nothing for a step that did not happen (a resynchronised cycle
    does not plan: NaN)."""
    return f"{ms:.0f} ms, " if math.isfinite(ms) else ""


def counted(counts: Mapping[str, int]) -> str:
    """``radius out of range 2, beyond the planning area 1`` (largest first), or ``none``."""
    shown = sorted(((n, k) for k, n in counts.items() if n), key=lambda nk: (-nk[0], nk[1]))
    return ", ".join(f"{k} {n}" for n, k in shown) or "none"


def shutdown_summary(stats: Any, vehicles: int = 1) -> str:
    """The bridge's last log line: what it did, what it refused, dropped and how its links' signature
    checks went (``stats``: a :class:`lavlink.bridge.bridge.BridgeStats` snapshot, summed over the
    ``vehicles`` of a fleet)."""
    s = stats
    signing = "; ".join(f"{link} link good {v.good}, unsigned {v.unsigned_rejected}, wrong key {v.wrong_key}, "
                        f"replayed {v.replayed}, future {v.future}" for link, v in sorted(s.signing.items()))
    fleet = f"{vehicles} vehicles, " if vehicles > 1 else ""
    return (f"{fleet}{s.cycles} cycles, {s.uploads_accepted} uploads accepted, {s.uploads_failed} failed, {s.errors} errors, "
            f"{s.mission_restores} mission restores; rejected: {counted(s.rejected)}; dropped: {counted(s.dropped)}; "
            f"signing: {signing or 'off'}")


def _at(target: Any) -> str:
    return f"{target.lat_deg:.6f},{target.lon_deg:.6f}"


def restart_lines(folder: str, path: Any, restored: Any, choice: Any, legacy: Any = None,
                  vehicles: Mapping[int, Any] | None = None) -> list[tuple[int, str]]:
    """What a starting bridge says about its state and its target, as (logging level, text):
    where its state files are (and ``legacy``: where an earlier default left some), what it
    restored, which target it flies to and why (``choice``: a
    :class:`lavlink.bridge.persist.TargetChoice`), and a saved target it did not restore. A fleet
    (``vehicles``: each vehicle's choice by system id) has one target line per vehicle."""
    lines: list[tuple[int, str]] = []
    if not folder:
        lines.append((logging.WARNING, "the threat picture is not persisted: set security.state_dir (a crash "
                                       "would forget every threat)"))
    else:
        lines.append((logging.INFO, f"state files (signing timestamps, the threat picture) in {folder}"))
    if legacy is not None:
        lines.append((logging.WARNING, f"state files of an earlier run lie beside the key in {legacy} (the old default) "
                                       f"and are not used: set security.state_dir = \"{legacy}\" to keep them, "
                                       f"or move them to {folder}"))
    if restored is not None:
        lines.append((logging.WARNING, f"restored the threat picture of the last run from {path}: "
                                       f"{len(restored.threats)} threats"
                                       + (f" ({restored.forgotten} stale ADS-B tracks forgotten)"
                                          if restored.forgotten else "")))
    if vehicles and len(vehicles) > 1:
        lines += [target_line(c, path, f"vehicle {system}: ") for system, c in vehicles.items()]
    else:
        lines.append(target_line(choice, path))
    return lines


def target_line(choice: Any, path: Any, who: str = "") -> tuple[int, str]:
    """(level, text) on the target a starting bridge flies to (``who``: "vehicle 2: " in a fleet)."""
    t = choice.target
    if choice.origin == ORIGIN_COMMAND_LINE and choice.saved_unused is not None:
        return logging.WARNING, (f"{who}target {_at(t)} from --target; the last run's target "
                                 f"{_at(choice.saved_unused)} (saved in {path}) is NOT restored: --target wins")
    if choice.origin == ORIGIN_COMMAND_LINE:
        return logging.INFO, f"{who}target {_at(t)} from --target"
    if choice.origin == ORIGIN_RESTORED:
        return logging.WARNING, f"{who}target {_at(t)} restored from the last run ({path}); give --target to fly to another"
    if choice.origin == ORIGIN_CONFIG:
        return logging.INFO, f"{who}target {_at(t)} from the config"
    return logging.INFO, f"{who}no target yet: the bridge plans once one arrives (lavlink target LAT LON)"
