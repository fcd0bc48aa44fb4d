"""Helpers for the tests of the sans-IO transfer machines: messages as if sent by either side."""

from __future__ import annotations

from typing import Any

from lavlink.mavlink.client import MissionClient
from lavlink.mavlink.dialect import load
from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.transfer import Step, TransferConfig, TransferDone
from lavlink.testing.plugin import from_peer

mav = load()
GCS = (255, 190)
VEHICLE = (1, 1)
CFG = TransferConfig(timeout_s=1.0, item_timeout_s=0.2, retries=3)


def items(n: int, mission_type: MissionType = MissionType.MISSION, lat0: int = 470000000) -> list[MissionItem]:
    return [MissionItem(i, 16, lat0 + i * 1000, 80000000 + i, 100.0 + i, mission_type=mission_type) for i in range(n)]


def v(msg: Any) -> Any:
    """A message as if sent by the vehicle."""
    return from_peer(msg, *VEHICLE)


def g(msg: Any) -> Any:
    """A message as if sent by the GCS."""
    return from_peer(msg, *GCS)


def types(step: Step) -> list[str]:
    return [m.get_type() for m in step.send]


def done(step: Step) -> TransferDone:
    finished = [e for e in step.events if isinstance(e, TransferDone)]
    assert len(finished) == 1, step.events
    return finished[0]


def finished(step: Step) -> list[TransferDone]:
    return [e for e in step.events if isinstance(e, TransferDone)]


def client(config: TransferConfig = CFG) -> MissionClient:
    return MissionClient(*VEHICLE, config=config, mav=mav)


def request(seq: int, mission_type: int = 0, legacy: bool = False) -> Any:
    cls = mav.MAVLink_mission_request_message if legacy else mav.MAVLink_mission_request_int_message
    return v(cls(GCS[0], GCS[1], seq, mission_type))


def ack(code: int, mission_type: int = 0) -> Any:
    return v(mav.MAVLink_mission_ack_message(GCS[0], GCS[1], code, mission_type))


def count(n: int, mission_type: int = 0) -> Any:
    return v(mav.MAVLink_mission_count_message(GCS[0], GCS[1], n, mission_type))


def command_ack(command: int, result: int) -> Any:
    return v(mav.MAVLink_command_ack_message(command, result, 0, 0, GCS[0], GCS[1]))


def mission_current(seq: int) -> Any:
    return v(mav.MAVLink_mission_current_message(seq))


def item_msg(item: MissionItem) -> Any:
    return v(item.to_message(mav, *GCS))
