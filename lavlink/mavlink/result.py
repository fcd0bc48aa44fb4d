"""Outcomes of a mission transfer: every MAV_MISSION_RESULT plus the ones only a local side can see."""

from __future__ import annotations

import enum

from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_DENIED,
    MAV_MISSION_ERROR,
    MAV_MISSION_INVALID,
    MAV_MISSION_INVALID_PARAM1,
    MAV_MISSION_INVALID_PARAM2,
    MAV_MISSION_INVALID_PARAM3,
    MAV_MISSION_INVALID_PARAM4,
    MAV_MISSION_INVALID_PARAM5_X,
    MAV_MISSION_INVALID_PARAM6_Y,
    MAV_MISSION_INVALID_PARAM7,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_NO_SPACE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_UNSUPPORTED,
    MAV_MISSION_UNSUPPORTED_FRAME,
)


class MissionResult(enum.IntEnum):
    """Result of an upload, download, clear or set-current.

    Values 0-15 are MAV_MISSION_RESULT (the peer's ACK code); values from 100 on never travel on
    the wire, they are what this side concluded.
    """

    ACCEPTED = MAV_MISSION_ACCEPTED
    ERROR = MAV_MISSION_ERROR
    UNSUPPORTED_FRAME = MAV_MISSION_UNSUPPORTED_FRAME
    UNSUPPORTED = MAV_MISSION_UNSUPPORTED
    NO_SPACE = MAV_MISSION_NO_SPACE
    INVALID = MAV_MISSION_INVALID
    INVALID_PARAM1 = MAV_MISSION_INVALID_PARAM1
    INVALID_PARAM2 = MAV_MISSION_INVALID_PARAM2
    INVALID_PARAM3 = MAV_MISSION_INVALID_PARAM3
    INVALID_PARAM4 = MAV_MISSION_INVALID_PARAM4
    INVALID_PARAM5_X = MAV_MISSION_INVALID_PARAM5_X
    INVALID_PARAM6_Y = MAV_MISSION_INVALID_PARAM6_Y
    INVALID_PARAM7 = MAV_MISSION_INVALID_PARAM7
    INVALID_SEQUENCE = MAV_MISSION_INVALID_SEQUENCE
    DENIED = MAV_MISSION_DENIED
    OPERATION_CANCELLED = MAV_MISSION_OPERATION_CANCELLED
    # local outcomes
    TIMEOUT = 100
    CANCELLED = 101
    PROTOCOL_ERROR = 102
    NO_ITEMS = 103
    BUSY = 104
    REFUSED = 105       # the vehicle ACCEPTED the upload, then its navigator refused to fly it (PX4)

    @classmethod
    def from_ack(cls, code: int) -> MissionResult:
        """The result for a MISSION_ACK type; an unknown code is a protocol error."""
        try:
            result = cls(code)
        except ValueError:
            return cls.PROTOCOL_ERROR
        return result if code < 100 else cls.PROTOCOL_ERROR
