"""The values of the lavlink dialect's operator enums (``lavlink/mavlink/dialects/lavlink.xml``),
shared by the bridge's desk and the operator's tools, under the short names they use. Every number
is the generated dialect's own, so none can drift from the XML. The module imports only the
generated dialect (no pymavlink, no planner: the CLI must start fast)."""

from __future__ import annotations

from lavlink.mavlink.dialects.lavlink_v20 import (
    LAV_COUNTER_GROUP_DROPPED,
    LAV_COUNTER_GROUP_REJECTED,
    LAV_COUNTER_GROUP_SIGNING,
    LAV_CYCLE_KIND_CYCLE,
    LAV_CYCLE_KIND_NO_REPLAN,
    LAV_CYCLE_KIND_NO_RESULT,
    LAV_CYCLE_KIND_NOT_READY,
    LAV_REASON_ACTION,
    LAV_REASON_ALTITUDE,
    LAV_REASON_DEGREE,
    LAV_REASON_NONE,
    LAV_REASON_NOT_FINITE,
    LAV_REASON_OTHER,
    LAV_REASON_POSITION,
    LAV_REASON_RADIUS,
    LAV_REASON_SOURCE_NOT_ALLOWED,
    LAV_REASON_SPEED,
    LAV_REASON_TOO_MANY,
    LAV_REASON_TTL,
    LAV_REASON_UNKNOWN_THREAT,
    LAV_RESULT_ACCEPTED,
    LAV_RESULT_REJECTED,
    LAV_THREAT_ACTION_ADD_OR_UPDATE,
    LAV_THREAT_ACTION_CLEAR_ALL,
    LAV_THREAT_ACTION_MOVE,
    LAV_THREAT_ACTION_REMOVE,
    LAV_THREAT_SOURCE_ADSB,
    LAV_THREAT_SOURCE_FENCE,
    LAV_THREAT_SOURCE_LAV,
    MAVLINK_MSG_ID_LAV_TARGET,
    MAVLINK_MSG_ID_LAV_THREAT,
    MAVLINK_MSG_ID_LAV_ZONE,
)

MSG_LAV_THREAT, MSG_LAV_TARGET, MSG_LAV_ZONE = MAVLINK_MSG_ID_LAV_THREAT, MAVLINK_MSG_ID_LAV_TARGET, MAVLINK_MSG_ID_LAV_ZONE

# LAV_THREAT_ACTION
ADD_OR_UPDATE, REMOVE, CLEAR_ALL, MOVE = (LAV_THREAT_ACTION_ADD_OR_UPDATE, LAV_THREAT_ACTION_REMOVE,
                                          LAV_THREAT_ACTION_CLEAR_ALL, LAV_THREAT_ACTION_MOVE)
# LAV_RESULT
ACCEPTED, REJECTED = LAV_RESULT_ACCEPTED, LAV_RESULT_REJECTED
# LAV_CYCLE_KIND
KIND_CYCLE, KIND_NO_REPLAN, KIND_NOT_READY, KIND_NO_RESULT = (LAV_CYCLE_KIND_CYCLE, LAV_CYCLE_KIND_NO_REPLAN,
                                                              LAV_CYCLE_KIND_NOT_READY, LAV_CYCLE_KIND_NO_RESULT)
KIND_NAMES = ("cycle", "no replan", "not ready", "no result")
# LAV_THREAT_SOURCE
SOURCE_LAV, SOURCE_ADSB, SOURCE_FENCE = LAV_THREAT_SOURCE_LAV, LAV_THREAT_SOURCE_ADSB, LAV_THREAT_SOURCE_FENCE
SOURCE_NAMES = ("lav", "adsb", "fence")
# LAV_COUNTER_GROUP
GROUP_REJECTED, GROUP_DROPPED, GROUP_SIGNING = (LAV_COUNTER_GROUP_REJECTED, LAV_COUNTER_GROUP_DROPPED,
                                                LAV_COUNTER_GROUP_SIGNING)
GROUP_NAMES = ("rejected", "dropped", "signing")
# LAV_PLAN_STATE
PLAN_STATES = ("idle", "planning", "uploading", "active", "infeasible", "error", "holding")
# Sentinels of lavlink's own, in fields whose enum has no such entry (the XML documents them):
NO_UPLOAD = 255                 # LAV_CYCLE.upload (MAV_MISSION_RESULT) when the cycle sent no mission
AUTOPILOT_UNKNOWN = 255         # LAV_STATUS.autopilot (MAV_AUTOPILOT) before any vehicle HEARTBEAT

#: LAV_REASON codes of the ingestion's rejection reasons (lavlink/bridge/ingest.py)
REASON_CODES = {
    "source not allowed": LAV_REASON_SOURCE_NOT_ALLOWED,
    "position not integer degE7": LAV_REASON_POSITION, "latitude out of range": LAV_REASON_POSITION,
    "longitude out of range": LAV_REASON_POSITION,
    "non-finite field": LAV_REASON_NOT_FINITE,
    "radius out of range": LAV_REASON_RADIUS, "loiter radius out of range": LAV_REASON_RADIUS,
    "degree out of range": LAV_REASON_DEGREE,
    "speed out of range": LAV_REASON_SPEED,
    "too many threats": LAV_REASON_TOO_MANY,
    "unknown action": LAV_REASON_ACTION,
    "altitude out of range": LAV_REASON_ALTITUDE,
    "ttl out of range": LAV_REASON_TTL,
    "unknown threat id": LAV_REASON_UNKNOWN_THREAT,
}
REASON_NONE, REASON_OTHER = LAV_REASON_NONE, LAV_REASON_OTHER
REASON_NAMES = {LAV_REASON_NONE: "NONE", LAV_REASON_SOURCE_NOT_ALLOWED: "SOURCE_NOT_ALLOWED",
                LAV_REASON_POSITION: "POSITION", LAV_REASON_NOT_FINITE: "NOT_FINITE", LAV_REASON_RADIUS: "RADIUS",
                LAV_REASON_DEGREE: "DEGREE", LAV_REASON_SPEED: "SPEED", LAV_REASON_TOO_MANY: "TOO_MANY",
                LAV_REASON_ACTION: "ACTION", LAV_REASON_ALTITUDE: "ALTITUDE", LAV_REASON_TTL: "TTL",
                LAV_REASON_UNKNOWN_THREAT: "UNKNOWN_THREAT", LAV_REASON_OTHER: "OTHER"}
