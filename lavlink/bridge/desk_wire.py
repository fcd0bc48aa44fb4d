"""The desk's answers on the wire: each :class:`lavlink.bridge.desk.Answer` as its MAVLink message.

Kept apart from the desk's logic so that the desk decides what to answer and this module alone
knows the message layouts (fixed-size strings, NaN for a figure that does not exist, degE7).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from lavlink.bridge.desk import Ack, Answer, CounterItem, CycleReport, StatusAnswer, ThreatItem
from lavlink.bridge.desk_fleet import PlanPointItem, VehicleItem, vehicle_message
from lavlink.bridge.zone_desk import ZoneItem
from lavlink.mavlink.items import deg_to_e7


def _text(text: str, size: int) -> bytes:
    return text.encode("ascii", "replace")[:size]


def _f(value: float) -> float:
    return float(value)


def to_mavlink(answer: Answer, mav: Any) -> Any:
    """``answer`` as a message of the lavlink dialect module ``mav``."""
    a = answer
    ts, tc = a.target
    if isinstance(a, Ack):
        return mav.MAVLink_lav_ack_message(ts, tc, a.command, a.seq & 0xFF, a.threat_id, a.action, a.result, a.reason,
                                           int(a.changed), _text(a.text, 50), _text(a.detail, 100))
    if isinstance(a, CycleReport):
        return mav.MAVLink_lav_cycle_message(ts, tc, a.command, a.seq & 0xFF, a.threat_id, a.request_id & 0xFFFF,
                                             a.index, a.count, a.kind, a.cycle, max(a.state, 0), a.upload,
                                             int(a.on_vehicle), min(a.items, 0xFFFF), min(a.threats, 0xFFFF),
                                             _f(a.cost), _f(a.planning_ms), _f(a.upload_ms), _f(a.age_s),
                                             _text(a.text, 80))
    if isinstance(a, ThreatItem):
        return mav.MAVLink_lav_threat_item_message(ts, tc, a.request_id & 0xFFFF, a.index, a.count, a.threat_id,
                                                   a.source, a.source_system, deg_to_e7(a.lat_deg),
                                                   deg_to_e7(a.lon_deg), _f(a.radius_m), _f(a.degree),
                                                   _f(a.vel_north_mps), _f(a.vel_east_mps), _f(a.age_s),
                                                   _f(a.expires_in_s))
    if isinstance(a, StatusAnswer):
        return mav.MAVLink_lav_status_message(
            ts, tc, a.request_id & 0xFFFF, _f(a.uptime_s), a.state, a.cycles, a.uploads_accepted, a.uploads_failed,
            a.infeasible, a.errors, a.holds, a.mission_restores, min(a.threats, 0xFFFF), int(a.vehicle_lost),
            _f(a.heartbeat_age_s), a.autopilot & 0xFF, a.custom_mode & 0xFFFFFFFF, deg_to_e7(a.lat_deg),
            deg_to_e7(a.lon_deg), _f(a.rel_alt_m), int(a.position_valid), _f(a.position_age_s),
            max(-1, min(a.mission_current, 0x7FFF)), deg_to_e7(a.target_lat_deg), deg_to_e7(a.target_lon_deg),
            int(a.target_valid), a.plan_cycle, min(a.plan_items, 0xFFFF), _f(a.plan_cost),
            a.rejected & 0xFFFFFFFF, a.dropped & 0xFFFFFFFF, a.signing_rejected & 0xFFFFFFFF, int(a.listen_signed),
            int(a.vehicle_signed), int(a.fence_mirror), a.cycles_sent, a.counters_sent, a.vehicles_sent,
            a.target_origin, deg_to_e7(a.saved_target_lat_deg), deg_to_e7(a.saved_target_lon_deg),
            int(a.saved_target_unused))
    if isinstance(a, VehicleItem):
        return vehicle_message(a, mav)
    if isinstance(a, CounterItem):
        return mav.MAVLink_lav_counter_message(ts, tc, a.request_id & 0xFFFF, a.index, a.count, a.group,
                                               a.value & 0xFFFFFFFF, _text(a.name, 48))
    if isinstance(a, (ZoneItem, PlanPointItem)):
        return a.to_mavlink(mav)
    raise TypeError(f"not a desk answer: {a!r}")


def answers_for(answers: Iterable[Answer], mav: Any) -> list[Any]:
    return [to_mavlink(a, mav) for a in answers]
