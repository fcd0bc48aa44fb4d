"""The vehicles of a fleet bridge as the operator sees them: each LAV_VEHICLE_STATUS of a status
answer read into a :class:`VehicleInfo`, its ``lavlink status --json`` entry and the table
``lavlink status`` prints (one row per vehicle).

A bridge of one vehicle sends one LAV_VEHICLE_STATUS too; a bridge of dialect version 3 sends
none (``LAV_STATUS.vehicles_sent`` is then 0 and the list is empty).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from lavlink.mavlink.autopilot import mode_name
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_GENERIC,
    MAV_AUTOPILOT_INVALID,
    MAV_AUTOPILOT_PX4,
)
from lavlink.mavlink.lav_codes import AUTOPILOT_UNKNOWN, PLAN_STATES

#: HEARTBEAT.autopilot as the operator reads it (lavlink.operator.protocol's status uses it too)
AUTOPILOTS = {MAV_AUTOPILOT_GENERIC: "generic", MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot", MAV_AUTOPILOT_INVALID: "none",
              MAV_AUTOPILOT_PX4: "PX4", AUTOPILOT_UNKNOWN: "unknown"}
_NOT_FIELDS = ("target_system", "target_component", "request_id", "index", "count")


def _nan(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


@dataclass(frozen=True)
class VehicleInfo:
    """One LAV_VEHICLE_STATUS: a vehicle of the bridge, its plan and its separation certificate."""

    fields: dict[str, Any]

    @classmethod
    def of(cls, msg: Any) -> VehicleInfo:
        return cls({name: getattr(msg, name) for name in msg.get_fieldnames() if name not in _NOT_FIELDS})

    @property
    def system(self) -> int:
        return int(self.fields["system"])

    def to_json(self) -> dict[str, Any]:
        """Its entry of ``lavlink status --json``'s ``"vehicles"`` (fields: docs/operator.md)."""
        f = self.fields
        pos, target = bool(f["position_valid"]), bool(f["target_valid"])
        autopilot, custom = int(f["autopilot"]), int(f["custom_mode"])
        state = int(f["state"])
        sep = _nan(float(f["separation"]))
        return {
            "system": self.system,
            "link": int(f["link"]) or None,
            "autopilot": AUTOPILOTS.get(autopilot, str(autopilot)),
            "mode": mode_name(autopilot, custom),
            "custom_mode": custom,
            "lost": bool(f["lost"]),
            "heartbeat_age_s": _nan(float(f["heartbeat_age"])),
            "position": ({"lat_deg": f["lat"] / 1e7, "lon_deg": f["lon"] / 1e7, "rel_alt_m": float(f["rel_alt"]),
                          "ground_speed_mps": float(f["ground_speed"]), "age_s": _nan(float(f["position_age"]))}
                         if pos else None),
            "mission_current": int(f["mission_current"]) if int(f["mission_current"]) >= 0 else None,
            "state": PLAN_STATES[state] if 0 <= state < len(PLAN_STATES) else str(state),
            "plan": ({"cycle": int(f["plan_cycle"]), "items": int(f["plan_items"]),
                      "cost": _nan(float(f["plan_cost"]))} if int(f["plan_cycle"]) else None),
            "last_cycle": ({"cycle": int(f["last_cycle"]), "age_s": _nan(float(f["last_cycle_age"]))}
                           if int(f["last_cycle"]) else None),
            "separation": ({"distance_m": sep, "system": int(f["separation_system"]),
                            "at_s": _nan(float(f["separation_time"])),
                            "required_m": _nan(float(f["separation_required"]))} if sep is not None else None),
            "priority": int(f["priority"]),
            "altitude_m": float(f["altitude"]),
            "target": {"lat_deg": f["target_lat"] / 1e7, "lon_deg": f["target_lon"] / 1e7} if target else None,
            "counts": {"cycles": int(f["cycles"]), "uploads_accepted": int(f["uploads_accepted"]),
                       "uploads_failed": int(f["uploads_failed"]), "mission_restores": int(f["mission_restores"])},
        }


def _age(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds:.1f} s"


def vehicle_table(vehicles: Sequence[VehicleInfo]) -> str:
    """``lavlink status``'s vehicles: system id, autopilot, mode, position age, plan, last cycle and
    the smallest predicted separation (SHORT when below what is required)."""
    head = ("SYS", "AUTOPILOT", "MODE", "POS_AGE", "PLAN", "LAST_CYCLE", "SEPARATION")
    rows = [head]
    for v in sorted(vehicles, key=lambda v: v.system):
        j = v.to_json()
        pos = j["position"]
        plan = j["plan"]
        last = j["last_cycle"]
        sep = j["separation"]
        if sep is None:
            sep_text = "-"
        else:
            short = sep["required_m"] is not None and sep["distance_m"] < sep["required_m"]
            sep_text = (f"{sep['distance_m']:.0f} m to {sep['system']}"
                        + (f" at +{sep['at_s']:.0f} s" if sep["at_s"] is not None else "")
                        + (f" SHORT of {sep['required_m']:.0f} m" if short else ""))
        rows.append((str(v.system), j["autopilot"], j["mode"] + (" LOST" if j["lost"] else ""),
                     _age(pos["age_s"]) if pos else "none",
                     f"cycle {plan['cycle']}, {plan['items']} items" if plan else "none",
                     f"{last['cycle']} ({_age(last['age_s'])} ago), {j['state']}" if last else "none",
                     sep_text))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)
