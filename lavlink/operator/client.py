"""The operator's client: a signed link to the bridge's listen link, and blocking calls that drive
the exchanges of :mod:`lavlink.operator.protocol` over it.

``OperatorClient(url, key)`` signs every frame with the bridge's key and accepts only frames signed
with it: an answer that does not verify is not believed. It gives up within seconds when the bridge
cannot be answering (nothing listens on the port, its frames carry another key, it never answered,
it stopped answering): :class:`~lavlink.operator.reachability.NoAnswer`, with the reason in one line
(:mod:`lavlink.operator.reachability`). Otherwise it waits up to the caller's time-out for a settled
answer, calling ``on_tick`` on the way (the CLI shows progress with it).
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
from lavlink.mavlink.signing import SigningConfig
from lavlink.operator.defaults import DEFAULT_CONNECT, DEFAULT_SYSID, OPERATOR_LINK_ID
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
from lavlink.operator.reachability import NoAnswer, Reachability, RefusalProbe, Seen, host_of, probe_for

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_CONNECT", "DEFAULT_SYSID", "OPERATOR_LINK_ID", "BridgeTimeout", "CommandResult", "NoAnswer",
           "OperatorClient", "read_key"]

DEFAULT_COMPID = MAV_COMP_ID_MISSIONPLANNER
ACK_WAIT_S = 5.0        # a bridge that answers us acknowledges a command in milliseconds
_POLL_S = 0.05


class BridgeTimeout(RuntimeError):
    """The bridge answers, but what was asked did not settle in time (the message says what)."""


@dataclass(frozen=True)
class CommandResult:
    """What became of one command (``note``: why it has no acknowledgement or no report)."""

    command: Command
    ack: AckInfo | None
    report: Any                 # CycleInfo | None
    ok: bool
    note: str = ""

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
        self.reach = Reachability(url, host_of(url), signed=key is not None)
        self._probe: RefusalProbe | None = None
        self._sub: Any = None

    def __enter__(self) -> OperatorClient:
        self.link.start()
        self._sub = self.link.subscribe()
        self._probe = probe_for(self.url)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._probe is not None:
            self._probe.close()
        if self._sub is not None:
            self._sub.close()
        self.link.close()

    def retry(self) -> None:
        """Judge the link afresh, for a caller that goes on asking after a failure (``status
        --watch``): a refusal and the old silence are forgotten, the bridge may be back."""
        if self._probe is not None:
            self._probe.refused = False
        self.reach.first_sent_s = self.reach.heard_s = None

    def seen(self) -> Seen:
        """What the link counted: the bridge's frames failing our key, unsigned ones, a refusal."""
        st = self.link.signing_stats()
        return Seen(wrong_key=st.wrong_key if st is not None else 0,
                    unsigned=st.unsigned_rejected if st is not None else 0,
                    refused=self._probe.refused if self._probe is not None else False)

    # --- driving exchanges ---------------------------------------------------------------------------

    def run(self, exchanges: Sequence[Exchange], timeout_s: float,
            on_message: Callable[[Any], None] | None = None,
            on_tick: Callable[[float], None] | None = None) -> bool:
        """Drive ``exchanges`` until all are done (True) or ``timeout_s`` passed (False);
        :class:`NoAnswer` as soon as the bridge cannot be answering (``on_tick(now)`` every turn)."""
        deadline = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            for ex in exchanges:
                sent = ex.poll(now).send
                if sent:
                    self.reach.sent(now)
                    self.link.send_all(sent)
            if all(ex.done for ex in exchanges):
                return True
            if self._probe is not None and self.reach.heard_s is None:
                self._probe.poll(now)
            why = self.reach.verdict(now, self.seen())
            if why is not None:
                raise NoAnswer(why)
            if now >= deadline:
                return False
            if on_tick is not None:
                on_tick(now)
            wake = min([deadline, *(ex.deadline for ex in exchanges)])
            msg = self._sub.get(max(0.0, min(wake - now, _POLL_S)))
            if msg is None:
                continue
            self.reach.heard(time.monotonic())
            if on_message is not None:
                on_message(msg)
            for ex in exchanges:
                ex.receive(msg, time.monotonic())

    def commands(self, commands: Sequence[Command], timeout_s: float,
                 on_ack: Callable[[Command, AckInfo], None] | None = None,
                 on_tick: Callable[[float], None] | None = None) -> list[CommandResult]:
        """Send ``commands`` one after the other (each once acknowledged), then wait for every cycle
        report; results in order. :class:`NoAnswer` when the bridge answered none of them; when it
        stops answering later, the results say so in their ``note``."""
        exchanges = [CommandExchange(c, self.mav, resend_s=self.resend_s,
                                     on_ack=(lambda a, c=c: on_ack(c, a)) if on_ack else None) for c in commands]
        started = time.monotonic()
        deadline = started + timeout_s
        note = ""
        try:
            for ex in exchanges:
                # acknowledged one by one: paced by the bridge, never a burst past its rate limit
                wait_s = max(0.0, min(deadline - time.monotonic(), ACK_WAIT_S))
                self.run([ex], wait_s, on_tick=on_tick)
                if ex.ack is None:
                    note = (f"not acknowledged within {wait_s:.1f} s, although the bridge answers (its heartbeat "
                            "arrives): does its security.sources, rate limit or desk.answer = false drop our "
                            "commands? (lavlink status: counters)")
                    break
            acked = [ex for ex in exchanges if ex.ack is not None]
            if not self.run(acked, max(0.0, deadline - time.monotonic()), on_tick=on_tick):
                note = note or f"no report of its cycle within {time.monotonic() - started:.0f} s (--timeout)"
        except NoAnswer as exc:
            if not any(ex.ack is not None for ex in exchanges):
                raise
            note = str(exc)
        return [CommandResult(ex.command, ex.ack, ex.report, ex.ok, "" if ex.done else note) for ex in exchanges]

    def command(self, command: Command, timeout_s: float) -> CommandResult:
        return self.commands([command], timeout_s)[0]

    def no_answer(self, timeout_s: float) -> str:
        """What to say when an exchange the bridge has begun to answer did not end within ``timeout_s``."""
        return f"the bridge at {self.url} answers, but not all of this within {timeout_s:g} s (frames lost on the way?)"

    def threats(self, timeout_s: float, on_tick: Callable[[float], None] | None = None) -> list[ThreatInfo]:
        ex = ListExchange(self.mav, resend_s=self.resend_s)
        if not self.run([ex], timeout_s, on_tick=on_tick):
            raise BridgeTimeout(f"the bridge at {self.url} answers, but its threat picture did not arrive complete "
                                f"within {timeout_s:g} s (frames lost on the way?)")
        return ex.threats

    def status(self, timeout_s: float, with_threats: bool = True,
               on_tick: Callable[[float], None] | None = None) -> StatusInfo:
        ex = StatusExchange(self.mav, resend_s=self.resend_s, with_threats=with_threats)
        if not self.run([ex], timeout_s, on_tick=on_tick):
            raise BridgeTimeout(f"the bridge at {self.url} answers, but its status did not arrive complete within "
                                f"{timeout_s:g} s (frames lost on the way?)")
        info = ex.info
        assert info is not None
        return info


def read_key(path: Path | str) -> bytes:
    """The bridge's key file, checked as the bridge checks it (32 bytes or 64 hex digits, mode 0600)."""
    from lavlink.mavlink.signing import load_key

    return load_key(Path(path).expanduser())
