"""The operator's client: a signed link to the bridge's listen link, and blocking calls that drive
the exchanges of :mod:`lavlink.operator.protocol` over it.

``OperatorClient(url, key)`` signs every frame with the bridge's key and accepts only frames signed
with it: an answer that does not verify is not believed. When nothing answers, :meth:`diagnose`
says what the link saw (the bridge's frames failing our key, unsigned frames, nothing at all).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import MAV_COMP_ID_MISSIONPLANNER
from lavlink.mavlink.link import Heartbeat, MavLink
from lavlink.operator.protocol import (
    AckInfo,
    Command,
    CommandExchange,
    Exchange,
    ListExchange,
    StatusExchange,
    StatusInfo,
    ThreatInfo,
)
from lavlink.mavlink.signing import SigningConfig

log = logging.getLogger(__name__)

DEFAULT_CONNECT = "udpout:127.0.0.1:14560"     # the bridge's documented listen port (README)
DEFAULT_SYSID = 255
DEFAULT_COMPID = MAV_COMP_ID_MISSIONPLANNER
OPERATOR_LINK_ID = 7                           # our signing link id (streams are per link id, system, component)
_POLL_S = 0.05


class BridgeTimeout(RuntimeError):
    """The bridge did not answer in time."""


@dataclass(frozen=True)
class CommandResult:
    """What became of one command."""

    command: Command
    ack: AckInfo | None
    report: Any                 # CycleInfo | None
    ok: bool

    @property
    def timed_out(self) -> bool:
        return self.ack is None or (self.ack.accepted and self.report is None)


class OperatorClient:
    """A connection to one bridge; use as a context manager."""

    def __init__(self, url: str = DEFAULT_CONNECT, key: bytes | None = None, *, sysid: int = DEFAULT_SYSID,
                 compid: int = DEFAULT_COMPID, resend_s: float = 1.0) -> None:
        signing = SigningConfig(key, link_id=OPERATOR_LINK_ID) if key is not None else None
        self.url = url
        self.resend_s = resend_s
        self.link = MavLink(url, source_system=sysid, source_component=compid, heartbeat=Heartbeat(),
                            name="operator", signing=signing)
        self.mav = self.link.mav
        self._sub: Any = None

    def __enter__(self) -> OperatorClient:
        self.link.start()
        self._sub = self.link.subscribe()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._sub is not None:
            self._sub.close()
        self.link.close()

    # --- driving exchanges ---------------------------------------------------------------------------

    def run(self, exchanges: Sequence[Exchange], timeout_s: float,
            on_message: Callable[[Any], None] | None = None) -> bool:
        """Drive ``exchanges`` until all are done or ``timeout_s`` passed; True if all are done."""
        deadline = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            for ex in exchanges:
                self.link.send_all(ex.poll(now).send)
            if all(ex.done for ex in exchanges):
                return True
            if now >= deadline:
                return False
            wake = min([deadline, *(ex.deadline for ex in exchanges)])
            msg = self._sub.get(max(0.0, min(wake - now, _POLL_S * 10)))
            if msg is None:
                continue
            if on_message is not None:
                on_message(msg)
            for ex in exchanges:
                ex.receive(msg, time.monotonic())

    def commands(self, commands: Sequence[Command], timeout_s: float,
                 on_ack: Callable[[Command, AckInfo], None] | None = None) -> list[CommandResult]:
        """Send ``commands`` one after the other (each once acknowledged or given up within its share of
        the time), then wait for every cycle report; results in order."""
        exchanges = [CommandExchange(c, self.mav, resend_s=self.resend_s,
                                     on_ack=(lambda a, c=c: on_ack(c, a)) if on_ack else None) for c in commands]
        deadline = time.monotonic() + timeout_s
        for ex in exchanges:
            # acknowledged one by one: paced by the bridge, never a burst past its rate limit
            self.run([ex], max(0.0, min(deadline - time.monotonic(), 5 * self.resend_s)))
            if ex.ack is None:
                break
        self.run([ex for ex in exchanges if ex.ack is not None], max(0.0, deadline - time.monotonic()))
        return [CommandResult(ex.command, ex.ack, ex.report, ex.ok) for ex in exchanges]

    def command(self, command: Command, timeout_s: float) -> CommandResult:
        return self.commands([command], timeout_s)[0]

    def threats(self, timeout_s: float) -> list[ThreatInfo]:
        ex = ListExchange(self.mav, resend_s=self.resend_s)
        if not self.run([ex], timeout_s):
            raise BridgeTimeout(self.no_answer(timeout_s))
        return ex.threats

    def status(self, timeout_s: float, with_threats: bool = True) -> StatusInfo:
        ex = StatusExchange(self.mav, resend_s=self.resend_s, with_threats=with_threats)
        if not self.run([ex], timeout_s):
            raise BridgeTimeout(self.no_answer(timeout_s))
        info = ex.info
        assert info is not None
        return info

    # --- when nothing answers ----------------------------------------------------------------------

    def diagnose(self) -> str:
        """What the link saw, for a message after a time-out."""
        st = self.link.signing_stats()
        if st is not None and st.wrong_key:
            return (f"{st.wrong_key} frames from the bridge failed the signature check: the key is not the "
                    "bridge's, and the bridge drops our frames the same way")
        if st is not None and st.unsigned_rejected:
            return (f"{st.unsigned_rejected} unsigned frames arrived: is this the bridge's unsigned local link? "
                    "(connect there with --unsigned)")
        if self.link.received == 0 and self.link.bad == 0:
            # a signed bridge answers only senders whose frames pass its signature check (and its
            # security.gcs_addresses): a wrong key looks exactly like no bridge at all
            return ("nothing at all came back: either no bridge listens there, or our frames fail its "
                    "signature check (a wrong key: a bridge answers only senders that sign with its key)")
        return "the bridge's frames arrived but none answered us"

    def no_answer(self, timeout_s: float) -> str:
        return f"no answer from the bridge at {self.url} within {timeout_s:g} s: {self.diagnose()}"


def read_key(path: Path | str) -> bytes:
    """The bridge's key file, checked as the bridge checks it (32 bytes or 64 hex digits, mode 0600)."""
    from lavlink.mavlink.signing import load_key

    return load_key(Path(path).expanduser())
