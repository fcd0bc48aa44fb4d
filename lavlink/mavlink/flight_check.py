"""After an ACCEPTED upload: will the vehicle fly the plan? Sans-IO, for autopilots that check a
mission again after accepting it (PX4).

PX4's mission manager (``src/modules/mavlink/mavlink_mission.cpp``) ACKs an upload as soon as every
item is stored, and only then does its navigator check the mission
(``MissionBase::check_mission_valid`` -> ``MissionFeasibilityChecker``): a fixed-wing whose
airframe defaults set ``MIS_TKO_LAND_REQ 2`` (``ROMFS/px4fmu_common/init.d/rc.fw_defaults``)
refuses a mission without a landing, a landing steeper than ``FW_LND_ANG``, and more. The
verdict is heard three ways:

- ``MISSION_CURRENT.mission_state`` (``MavlinkMissionManager::update_mission_state``):
  ``NO_MISSION`` while the stored mission is not valid, although ``total`` counts its items;
  ``NOT_STARTED``, ``ACTIVE``, ``PAUSED`` or ``COMPLETE`` once the navigator took it. PX4
  streams MISSION_CURRENT at 1 Hz and when the current item changes; the state is refreshed
  only when ``vehicle_status`` is, so a report sent right after the ACK may still describe the
  previous mission: only a report sent ``settle_s`` after the ACK counts.
- the events protocol: an EVENT naming the refusal (:data:`~lavlink.mavlink.px4_wire.MISSION_REFUSALS`),
  sent on every link;
- STATUSTEXT ``Mission rejected: …``: PX4's feasibility checker sends none (its
  ``_mavlink_log_pub`` is never set: ``FeasibilityChecker::setMavlinkLogPub`` has no caller, so
  ``mavlink_log_critical`` only prints on PX4's console); other autopilots or versions may.

One quirk of ``update_mission_state``: outside AUTO.MISSION, a valid mission whose current item is
not 0 and of which no item was reached leaves the state as it was. After a refusal (NO_MISSION),
such a mission goes on reporting NO_MISSION although PX4 took it (seen on PX4 SITL). So when the
mission before was refused (``prior_refused``), NO_MISSION at an item other than 0 without a
refusal EVENT proves nothing: the verdict is UNCONFIRMED.

:class:`FlightCheck` is fed the vehicle's messages from the ACK on and ends with a
:class:`FlightVerdict`: ``FLOWN`` (the navigator took it), ``REFUSED`` (with PX4's reason
when an EVENT or STATUSTEXT gave one), or ``UNCONFIRMED`` when no MISSION_CURRENT with a state
came within ``timeout_s`` (an older autopilot that reports no state: nothing speaks against the
plan, and nothing for it).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import MISSION_STATE_NO_MISSION, MISSION_STATE_UNKNOWN
from lavlink.mavlink.px4_wire import decode_event

REFUSAL_PREFIX = "Mission rejected"


class Verdict(enum.Enum):
    FLOWN = "the vehicle's navigator took the plan"
    REFUSED = "the vehicle holds the plan but refuses to fly it"
    UNCONFIRMED = "the vehicle said nothing about the plan"


@dataclass(frozen=True)
class FlightVerdict:
    verdict: Verdict
    reason: str = ""              # PX4's words, when it gave any
    seq: int | None = None        # the current item the deciding MISSION_CURRENT reported
    decided_s: float | None = None


class FlightCheck:
    """Waits for the vehicle's verdict on an upload of ``count`` items ACCEPTED at ``accepted_s``."""

    def __init__(self, system: int, component: int, count: int, accepted_s: float, *,
                 settle_s: float = 0.5, timeout_s: float = 3.0, prior_refused: bool = False) -> None:
        self.system, self.component, self.count = system, component, count
        self.prior_refused = prior_refused
        self.accepted_s = accepted_s
        self.settle_s, self.timeout_s = settle_s, timeout_s
        self.reasons: list[str] = []
        self.result: FlightVerdict | None = None

    @property
    def deadline(self) -> float | None:
        return None if self.result is not None else self.accepted_s + self.timeout_s

    def receive(self, msg: Any, now: float) -> FlightVerdict | None:
        """Feed one message from the vehicle; the verdict once it is decided."""
        if self.result is not None or msg is None:
            return self.result
        kind = msg.get_type()
        if kind.startswith("UNKNOWN_"):
            event = decode_event(msg)           # pymavlink leaves an unknown frame's ids unset
            if event is not None and event.source == (self.system, self.component) and event.refusal is not None:
                self._reason(event.refusal[1])
            return None
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (self.system, self.component):
            return None
        if kind == "STATUSTEXT":
            text = str(msg.text).rstrip("\0").strip()
            if text.startswith(REFUSAL_PREFIX):
                self._reason(text.rstrip("."))
        elif kind == "MISSION_CURRENT" and now - self.accepted_s >= self.settle_s:
            state = int(getattr(msg, "mission_state", MISSION_STATE_UNKNOWN))
            if state == MISSION_STATE_UNKNOWN or int(msg.total) != self.count:
                return None      # no state reported, or not yet about this upload
            verdict = Verdict.REFUSED if state == MISSION_STATE_NO_MISSION else Verdict.FLOWN
            if (verdict is Verdict.REFUSED and not self.reasons and self.prior_refused
                    and int(msg.seq) != 0):
                verdict = Verdict.UNCONFIRMED        # maybe the earlier refusal, still reported
            self.result = FlightVerdict(verdict, "; ".join(self.reasons) if verdict is Verdict.REFUSED else "",
                                        int(msg.seq), now)
        return self.result

    def poll(self, now: float) -> FlightVerdict | None:
        if self.result is None and now >= self.accepted_s + self.timeout_s:
            verdict = Verdict.REFUSED if self.reasons else Verdict.UNCONFIRMED
            self.result = FlightVerdict(verdict, "; ".join(self.reasons), None, now)
        return self.result

    def _reason(self, text: str) -> None:
        if text not in self.reasons:
            self.reasons.append(text)
