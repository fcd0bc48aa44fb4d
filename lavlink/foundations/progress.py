"""Progress lines on stderr for long work: rewritten in place on a terminal, sparse lines elsewhere.

Logs and CI output stay readable: off a terminal a counted task prints a line every 10 % and a
status line at most every ``every_s`` seconds. A wait that usually ends at once (an operator
command waiting for the bridge) says nothing for its first ``after_s`` seconds, and ``clear()``
takes its line away when it ends, so a quick answer leaves only the answer on the screen.
"""

from __future__ import annotations

import sys
import time


class StatusLine:
    """A line that describes the current state (time, position, counters …)."""

    def __init__(self, every_s: float = 10.0, tty_every_s: float = 0.2, after_s: float = 0.0) -> None:
        self._tty = sys.stderr.isatty()
        self._every = tty_every_s if self._tty else every_s
        self._last = -float("inf")
        self._quiet_until = time.monotonic() + after_s
        self._open = False

    @property
    def tty(self) -> bool:
        return self._tty

    def show(self, text: str, force: bool = False) -> None:
        now = time.monotonic()
        if now < self._quiet_until or (not force and now - self._last < self._every):
            return
        self._last = now
        if self._tty:
            sys.stderr.write("\r" + text + "\x1b[K")
            self._open = True
        else:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()

    def close(self) -> None:
        """End the line (it stays on the screen)."""
        if self._open:
            sys.stderr.write("\n")
            self._open = False

    def clear(self) -> None:
        """Take the line away (a terminal's only: elsewhere what was printed stays)."""
        if self._open:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()
            self._open = False


class Progress:
    """``done/total`` of a counted task, with the elapsed time."""

    def __init__(self, label: str, total: int) -> None:
        self.label, self.total, self.done = label, total, 0
        self.started = time.perf_counter()
        self._line = StatusLine()
        self._next_tenth = 1

    def step(self, note: str = "") -> None:
        self.done += 1
        text = f"[{self.label}] {self.done}/{self.total} {note} {time.perf_counter() - self.started:6.1f} s"
        finished = self.done >= self.total
        if self._line.tty:
            self._line.show(text, force=finished)
        elif self.done * 10 >= self._next_tenth * self.total:
            self._line.show(text, force=True)
            self._next_tenth = self.done * 10 // self.total + 1
        if finished:
            self._line.close()
