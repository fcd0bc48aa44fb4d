"""What the sans-IO mission-transfer machines share: their settings, their outputs and their events.

The machines — :class:`lavlink.mavlink.client.MissionClient` (the GCS/bridge side) and
:class:`lavlink.mavlink.server.MissionServer` (the vehicle side) — never touch a socket or a clock,
in the manner of h11. Each call takes the received message (a pymavlink ``MAVLink_*_message``) or
nothing, and the current time in seconds, and returns a :class:`Step`: the messages to send, in
order, and the events that happened. The caller also calls ``poll(now)`` once ``deadline`` has
passed; timeouts and retries live there.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import MAV_MISSION_TYPE_MISSION
from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.result import MissionResult


@dataclass(frozen=True)
class TransferConfig:
    """Timeouts and retries (defaults from the MAVLink mission protocol).

    - ``timeout_s``: the wait for an answer that the vehicle owes us (the first request after
      MISSION_COUNT, the count after MISSION_REQUEST_LIST, the ACK of a clear or a command) and,
      inside an upload, for the vehicle's next request. An upload never resends an item unasked:
      the vehicle drives the upload and re-requests what it misses (ArduPilot every 1 s), so this
      wait must be longer than the vehicle's re-request interval.
    - ``item_timeout_s``: inside a download, which this side drives, the wait before an item is
      requested again.
    - ``retries``: waits without progress before a transfer gives up with TIMEOUT.
    """

    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5

    def __post_init__(self) -> None:
        if not (self.timeout_s > 0 and self.item_timeout_s > 0 and self.retries >= 0):
            raise ValueError(f"bad transfer config {self}")


class Operation(enum.Enum):
    UPLOAD = "upload"
    DOWNLOAD = "download"
    CLEAR = "clear"
    SET_CURRENT = "set_current"
    COMMAND = "command"


@dataclass(frozen=True)
class TransferProgress:
    """``done`` of ``total`` items confirmed (monotone within one transfer)."""

    operation: Operation
    mission_type: MissionType
    done: int
    total: int


@dataclass(frozen=True)
class TransferDone:
    """A client operation finished; ``items`` is the downloaded plan for a successful download."""

    operation: Operation
    mission_type: MissionType
    result: MissionResult
    items: tuple[MissionItem, ...] = ()


@dataclass(frozen=True)
class PlanAccepted:
    """Server: an upload completed and was acknowledged ACCEPTED."""

    mission_type: MissionType
    items: tuple[MissionItem, ...]
    peer: tuple[int, int]


@dataclass(frozen=True)
class PlanWritten:
    """Server (in-place autopilots): the stored plan changed during an upload that is not complete
    (truncated at MISSION_COUNT, or one item written); ``items`` is what is stored now."""

    mission_type: MissionType
    items: tuple[MissionItem, ...]


@dataclass(frozen=True)
class PlanCleared:
    """Server: the plan of this type was cleared (MISSION_CLEAR_ALL or a count of 0)."""

    mission_type: MissionType
    peer: tuple[int, int]


@dataclass(frozen=True)
class UploadAborted:
    """Server: an upload ended without completing (on an in-place autopilot the stored plan may be
    partial: see :attr:`~lavlink.mavlink.server.MissionServer.complete`)."""

    mission_type: MissionType
    result: MissionResult
    peer: tuple[int, int]


Event = TransferProgress | TransferDone | PlanAccepted | PlanWritten | PlanCleared | UploadAborted


@dataclass(frozen=True)
class Step:
    """What one call produced: messages to send (in order) and events."""

    send: tuple[Any, ...] = ()
    events: tuple[Event, ...] = ()

    def __add__(self, other: Step) -> Step:
        return Step(self.send + other.send, self.events + other.events)


NOTHING = Step()


def default_mav() -> Any:
    """The lavlink dialect module (imported on first use: it may be generated then)."""
    from lavlink.mavlink.dialect import load

    return load()


def mission_type_of(msg: Any) -> int:
    return int(getattr(msg, "mission_type", MAV_MISSION_TYPE_MISSION))     # absent from MAVLink 1 frames


def peer_of(msg: Any) -> tuple[int, int]:
    return int(msg.get_srcSystem()), int(msg.get_srcComponent())
