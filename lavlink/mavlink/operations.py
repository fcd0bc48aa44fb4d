"""Operations on one vehicle over a :class:`~lavlink.mavlink.link.MavLink`.

:func:`drive` pumps any sans-IO machine (``receive``/``poll``/``deadline``/``cancel``) over a link:
it sends what the machine says, feeds it what arrives and its deadlines, and returns the event that
ends it. :class:`MissionLink` uses it for the :class:`~lavlink.mavlink.client.MissionClient` of one
target vehicle: blocking ``upload``, ``download``, ``clear``, ``set_current``, ``command``, and
``run`` for a composite machine (the bridge's upload cycle), one at a time (transfers to one
vehicle must never interleave), with a short pause between two transfers (:data:`SETTLE_S`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any, Protocol

from lavlink.mavlink.client import MissionClient
from lavlink.mavlink.dialects.lavlink_v20 import MAV_COMP_ID_AUTOPILOT1
from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import Step, TransferConfig, TransferDone, TransferProgress

log = logging.getLogger(__name__)

_CANCEL_POLL_S = 0.05  # a machine without a deadline is still polled this often, and cancels noticed

#: The pause between two mission transfers to one vehicle. The mission protocol has no transaction
#: id, so the vehicle's late answers to the last transfer (to duplicated or reordered frames:
#: ArduPilot answers a late copy of an upload's last item with MISSION_ACK ERROR) would be read as
#: answers to the next one and end it. What arrives in the pause reaches no operation. Measured on
#: the SITL behind a proxy that duplicates and reorders 30 % of frames (30 ms), 40 uploads each
#: followed at once by a download: without the pause 14 to 21 uploads and 5 to 11 downloads were
#: accepted, with it 37 and 40.
SETTLE_S = 0.2


class Machine(Protocol):
    """What :func:`drive` needs of a sans-IO machine."""

    @property
    def deadline(self) -> float | None: ...

    def receive(self, msg: Any, now: float) -> Step: ...

    def poll(self, now: float) -> Step: ...

    def cancel(self, now: float) -> Step: ...


def drive(link: MavLink, machine: Machine, start: Callable[[float], Step], finished: Callable[[Any], bool], *,
          limit_s: float, cancel: threading.Event | None = None,
          on_event: Callable[[Any], None] | None = None) -> Any:
    """Run ``machine`` over ``link`` until one of its events satisfies ``finished``; return that event.

    ``start(now)`` gives the first step (called once the link is subscribed, so no answer is
    missed). ``cancel`` being set, or ``limit_s`` passing (a hard bound, whatever the peer does),
    cancels the machine, whose cancel step must contain a finishing event. Every other event goes to
    ``on_event``.
    """
    with link.subscribe() as sub:
        now = time.monotonic()
        hard_stop = now + limit_s
        step = start(now)
        for _ in range(10_000_000):  # bounded by hard_stop in practice
            link.send_all(step.send)
            for event in step.events:
                if finished(event):
                    return event
                if on_event is not None:
                    on_event(event)
            now = time.monotonic()
            if (cancel is not None and cancel.is_set()) or now >= hard_stop:
                if now >= hard_stop:
                    log.warning("%s: operation stopped at its hard limit of %.0f s", link.name, limit_s)
                step = machine.cancel(now)
                if not any(finished(e) for e in step.events):
                    raise RuntimeError("a cancelled machine must finish")
                continue
            deadline = machine.deadline if machine.deadline is not None else now + _CANCEL_POLL_S
            wait = min(deadline, hard_stop) - now
            if cancel is not None:
                wait = min(wait, _CANCEL_POLL_S)  # notice a cancel request promptly
            msg = sub.get(max(wait, 0.0))
            now = time.monotonic()
            step = machine.receive(msg, now) if msg is not None else Step()
            step = step + machine.poll(now)
    raise RuntimeError("unreachable: machine loop exceeded its bound")


class MissionLink:
    """Mission operations on one target vehicle over a :class:`MavLink` (blocking, one at a time)."""

    def __init__(self, link: MavLink, target_system: int = 1, target_component: int = MAV_COMP_ID_AUTOPILOT1,
                 config: TransferConfig | None = None, settle_s: float = SETTLE_S) -> None:
        self.link = link
        self.target_system = target_system
        self.target_component = target_component
        self.config = config or TransferConfig()
        self.settle_s = settle_s
        self._op_lock = threading.Lock()
        self._ended: float | None = None      # when the last transfer ended (monotonic), under _op_lock

    def client(self) -> MissionClient:
        """A fresh transfer client for this vehicle (for composite machines run with :meth:`run`)."""
        return MissionClient(self.target_system, self.target_component, config=self.config, mav=self.link.mav)

    def limit_s(self, items: int) -> float:
        """A hard bound on one operation of ``items`` items, whatever the peer does (a peer could
        keep re-requesting for ever): every item may use the whole retry budget."""
        cfg = self.config
        return (cfg.retries + 2) * (cfg.timeout_s * (items + 2) + cfg.item_timeout_s * items)

    def upload(
        self,
        items: Sequence[MissionItem],
        mission_type: MissionType | None = None,
        *,
        on_progress: Callable[[TransferProgress], None] | None = None,
        cancel: threading.Event | None = None,
    ) -> TransferDone:
        items = tuple(items)
        return self._op(lambda c, now: c.upload(items, now, mission_type), len(items), on_progress, cancel)

    def download(self, mission_type: MissionType = MissionType.MISSION, *, on_progress: Callable[[TransferProgress], None] | None = None, cancel: threading.Event | None = None) -> TransferDone:
        return self._op(lambda c, now: c.download(mission_type, now), 1000, on_progress, cancel)

    def clear(self, mission_type: MissionType = MissionType.MISSION) -> TransferDone:
        return self._op(lambda c, now: c.clear(mission_type, now), 0, None, None)

    def set_current(self, seq: int) -> TransferDone:
        return self._op(lambda c, now: c.set_current(seq, now), 0, None, None, transfer=False)

    def command(self, command: int, params: Sequence[float]) -> TransferDone:
        """One COMMAND_LONG to the vehicle, until its COMMAND_ACK (result ACCEPTED, DENIED, …)."""
        return self._op(lambda c, now: c.command(command, params, now), 0, None, None, transfer=False)

    def run(self, machine: Machine, start: Callable[[float], Step], finished: Callable[[Any], bool], *,
            limit_s: float, cancel: threading.Event | None = None,
            on_event: Callable[[Any], None] | None = None, transfer: bool = True) -> Any:
        """:func:`drive` a composite machine that talks to this vehicle, serialised with the other
        operations. A ``transfer`` (one that reads MISSION_* answers) waits out the pause after the
        last one; a command, answered by its own COMMAND_ACK or MISSION_CURRENT, need not."""
        with self._op_lock:
            if transfer:
                self._settle(cancel)
            try:
                return drive(self.link, machine, start, finished, limit_s=limit_s, cancel=cancel,
                             on_event=on_event)
            finally:
                if transfer:
                    self._ended = time.monotonic()

    def wait_settled(self) -> None:
        """Return once the pause after the last transfer (:data:`SETTLE_S`) is over: for a caller
        that times the next one and wants its own time alone."""
        with self._op_lock:
            self._settle(None)

    def _settle(self, cancel: threading.Event | None) -> None:
        if self._ended is None:
            return
        pause = self._ended + self.settle_s - time.monotonic()
        if pause <= 0:
            return
        if cancel is None:
            time.sleep(pause)
        else:
            cancel.wait(pause)

    def _op(self, start: Callable[[MissionClient, float], Step], items: int,
            on_progress: Callable[[TransferProgress], None] | None, cancel: threading.Event | None,
            transfer: bool = True) -> TransferDone:
        client = self.client()

        def progress(event: Any) -> None:
            if isinstance(event, TransferProgress) and on_progress is not None:
                on_progress(event)

        done = self.run(client, lambda now: start(client, now), lambda e: isinstance(e, TransferDone),
                        limit_s=self.limit_s(items), cancel=cancel, on_event=progress, transfer=transfer)
        assert isinstance(done, TransferDone)
        if done.result is MissionResult.CANCELLED and not (cancel is not None and cancel.is_set()):
            return replace(done, result=MissionResult.TIMEOUT)   # stopped at the hard limit
        return done
