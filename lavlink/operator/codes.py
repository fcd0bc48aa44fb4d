"""The values of the lavlink dialect's operator enums (``lavlink/mavlink/dialects/lavlink.xml``),
shared by the bridge's desk and the operator's tools. A leaf module: importing it costs nothing
(the CLI must start fast; the bridge's modules pull in the planner)."""

from __future__ import annotations

MSG_LAV_THREAT, MSG_LAV_TARGET = 43000, 43001

# LAV_THREAT_ACTION
ADD_OR_UPDATE, REMOVE, CLEAR_ALL, MOVE = 0, 1, 2, 3
# LAV_RESULT
ACCEPTED, REJECTED = 0, 1
# LAV_CYCLE_KIND
KIND_CYCLE, KIND_NO_REPLAN, KIND_NOT_READY, KIND_NO_RESULT = 0, 1, 2, 3
KIND_NAMES = ("cycle", "no replan", "not ready", "no result")
# LAV_THREAT_SOURCE
SOURCE_LAV, SOURCE_ADSB, SOURCE_FENCE = 0, 1, 2
SOURCE_NAMES = ("lav", "adsb", "fence")
# LAV_COUNTER_GROUP
GROUP_REJECTED, GROUP_DROPPED, GROUP_SIGNING = 0, 1, 2
GROUP_NAMES = ("rejected", "dropped", "signing")
# LAV_PLAN_STATE
PLAN_STATES = ("idle", "planning", "uploading", "active", "infeasible", "error", "holding")
NO_UPLOAD = 255                 # LAV_CYCLE.upload when the cycle sent no mission
MAV_AUTOPILOT_UNKNOWN = 255

#: LAV_REASON codes of the ingestion's rejection reasons (lavlink/bridge/ingest.py)
REASON_CODES = {
    "source not allowed": 1,
    "position not integer degE7": 2, "latitude out of range": 2, "longitude out of range": 2,
    "non-finite field": 3,
    "radius out of range": 4, "loiter radius out of range": 4,
    "degree out of range": 5,
    "speed out of range": 6,
    "too many threats": 7,
    "unknown action": 8,
    "altitude out of range": 9,
    "ttl out of range": 10,
    "unknown threat id": 11,
}
REASON_OTHER = 255
REASON_NAMES = {0: "NONE", 1: "SOURCE_NOT_ALLOWED", 2: "POSITION", 3: "NOT_FINITE", 4: "RADIUS", 5: "DEGREE",
                6: "SPEED", 7: "TOO_MANY", 8: "ACTION", 9: "ALTITUDE", 10: "TTL", 11: "UNKNOWN_THREAT", 255: "OTHER"}
