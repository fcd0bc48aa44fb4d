"""Outcomes of a mission transfer: every MAV_MISSION_RESULT plus the ones only a local side can see."""

from __future__ import annotations

import enum


class MissionResult(enum.IntEnum):
    """Result of an upload, download, clear or set-current.

    Values 0-15 are MAV_MISSION_RESULT (the peer's ACK code); values from 100 on never travel on
    the wire, they are what this side concluded.
    """

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15
    # local outcomes
    TIMEOUT = 100
    CANCELLED = 101
    PROTOCOL_ERROR = 102
    NO_ITEMS = 103
    BUSY = 104

    @classmethod
    def from_ack(cls, code: int) -> MissionResult:
        """The result for a MISSION_ACK type; an unknown code is a protocol error."""
        try:
            result = cls(code)
        except ValueError:
            return cls.PROTOCOL_ERROR
        return result if code < 100 else cls.PROTOCOL_ERROR
