"""What the bridge says about a cycle: the STATUSTEXT line and the LAV_PLAN_STATUS fields.

Pure functions of an outcome and what was in force: the vehicle's runtime sends them
(:mod:`lavlink.bridge.vehicle`), the replay reads them back (the "replan N: … (reasons)" line carries
the triggers). In a fleet each line names its vehicle ("replan 7: vehicle 2: …") and a plan's
separation certificate ("sep 412 m to 3 at +45 s"); a single vehicle's lines read as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from lavlink.bridge.core import CycleOutcome, PlanState
from lavlink.bridge.px4_rules import refused
from lavlink.bridge.texts import ms_text
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
)


@dataclass(frozen=True)
class PlanStatus:
    """The fields of one LAV_PLAN_STATUS."""

    cycle: int
    state: int
    cost: float
    planning_ms: float
    items: int
    feasible: bool
    lower_bound: float = math.nan
    gap_pct: float = math.nan
    free_path: bool = False
    vehicle: int = 0
    separation_m: float = math.nan
    separation_system: int = 0
    separation_s: float = math.nan
    separation_required_m: float = math.nan
    refused: bool = False
    queued_age_s: float = math.nan      # a PLANNING mark: how long ago its job was queued

    def message(self, mav: Any) -> Any:
        return mav.MAVLink_lav_plan_status_message(
            self.cycle, self.state, float(self.cost), float(self.planning_ms), self.items, int(self.feasible),
            float(self.lower_bound), float(self.gap_pct), int(self.free_path), self.vehicle,
            float(self.separation_m), self.separation_system, float(self.separation_s),
            float(self.separation_required_m), int(self.refused),
            float(self.queued_age_s))


def nearest(separation: tuple[Any, ...]) -> Any | None:
    """The tightest entry of a separation certificate (smallest margin), or None."""
    finite = [s for s in separation if math.isfinite(s.distance_m)]
    return min(finite, key=lambda s: s.margin_m) if finite else None


def plan_status(outcome: CycleOutcome, in_force: CycleOutcome | None, vehicle: int) -> PlanStatus:
    """LAV_PLAN_STATUS of a cycle that ended: its plan's figures, or those of the plan in force."""
    r = outcome.result
    cost = r.cost if r is not None else (in_force.result.cost if in_force is not None and in_force.result else math.nan)
    items = len(in_force.mission.items) if in_force is not None and in_force.mission is not None else 0
    sep = nearest(outcome.separation)
    return PlanStatus(outcome.job.cycle, outcome.state, cost, outcome.planning_ms, items,
                      bool(r is not None and r.feasible), r.lower_bound if r is not None else math.nan,
                      r.gap_to_bound_pct if r is not None else math.nan, bool(r is not None and r.free_path_exists),
                      vehicle, *(separation_fields(sep)), refused=refused(outcome))


def separation_fields(sep: Any | None) -> tuple[float, int, float, float]:
    if sep is None:
        return math.nan, 0, math.nan, math.nan
    return sep.distance_m, sep.system, sep.at_s, sep.required_m


def separation_text(separation: tuple[Any, ...]) -> str:
    """ "sep 412 m to 3 at +45 s" (the tightest), with "SHORT" when below what is required."""
    sep = nearest(separation)
    if sep is None:
        return ""
    short = "" if sep.kept else f" SHORT of {sep.required_m:.0f} m"
    return f"sep {sep.distance_m:.0f} m to {sep.system} at +{sep.at_s:.0f} s{short}"


def cycle_line(outcome: CycleOutcome, vehicle: str = "") -> tuple[str, int] | None:
    """(STATUSTEXT line, severity) of a cycle that ended; None for an INFEASIBLE repeat the caller
    decides to keep quiet (it passes ``vehicle`` as a prefix such as "vehicle 2: ")."""
    r = outcome.result
    threats = len(outcome.job.world.threats)
    head = f"replan {outcome.job.cycle}: {vehicle}"
    if outcome.note.startswith("restored"):
        text, severity = f"{vehicle}vehicle mission changed: {outcome.note}", MAV_SEVERITY_WARNING
    elif outcome.state in (PlanState.ACTIVE, PlanState.HOLDING) and r is not None and outcome.mission is not None \
            and outcome.on_vehicle:
        m = outcome.mission
        bound = f" (bound +{r.gap_to_bound_pct:.1f} %)" if math.isfinite(r.gap_to_bound_pct) else ""
        sep = separation_text(outcome.separation)
        text = (f"{head}{threats} threats, cost {r.cost:.1f}{bound}, {ms_text(outcome.planning_ms)}{len(m.items)} items "
                f"({m.coded_points + m.first_seq} coded) ACCEPTED{', ' + sep if sep else ''}")
        if outcome.note:
            text += f"; {outcome.note}"
        severity = MAV_SEVERITY_INFO if outcome.state == PlanState.ACTIVE else MAV_SEVERITY_WARNING
    elif outcome.state == PlanState.INFEASIBLE:
        text, severity = f"{head}{threats} threats, INFEASIBLE: {outcome.note or 'last plan kept'}", MAV_SEVERITY_WARNING
        if r is not None and r.infeasible_but_free_path_exists:
            text += f"; a threat-free path exists (bound {r.lower_bound:.1f}): the planner missed it"
    elif outcome.state == PlanState.HOLDING:
        text, severity = f"{head}{outcome.note}", MAV_SEVERITY_CRITICAL
    elif outcome.state == PlanState.ERROR:
        what = outcome.note or (outcome.upload.name if outcome.upload is not None else "error")
        text, severity = f"{head}{what}", MAV_SEVERITY_CRITICAL if refused(outcome) else MAV_SEVERITY_WARNING
    else:
        text, severity = f"{head}{outcome.note}", MAV_SEVERITY_NOTICE
    return f"{text} ({', '.join(outcome.job.reasons)})", severity
