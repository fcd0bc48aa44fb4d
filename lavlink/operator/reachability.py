"""Whether the bridge answers at all, and the one line that says why not, within seconds.

A signed bridge answers only senders whose frames pass its signature check: to an operator with no
bridge, with a wrong key or with a stopped bridge, every one of these looks like silence. What the
operator's link can still tell apart:

- **Nothing listens.** A UDP datagram to a port on which nothing listens makes the host answer with
  ICMP "port unreachable", which a *connected* UDP socket reports as ``ECONNREFUSED`` on its next
  call (Linux ``udp(7)``, "ERRORS"). :class:`RefusalProbe` sends empty datagrams on a connected socket
  of its own (the bridge's reader takes an empty datagram for "nothing to read") and watches for it.
  On the loopback interface that answer always comes, in microseconds.
- **The bridge answers, with another key**: its frames arrive and fail our signature check.
- **The bridge answers unsigned** while we sign: its ``local_listen`` link, or ``sign_listen = false``.
- **Something listens, but says nothing** (no refusal, no frame): on this machine, a signed bridge
  whose key is not ours (it drops our frames and never answers them).
- **It stopped answering**: frames came, then none for :data:`LOST_S` (the bridge sends us its
  heartbeat every second once it has accepted one of our frames).

:class:`Reachability` is sans-IO: it is told when we first sent, when we heard the bridge, and what
the link counted, and it says when to give up and why (:meth:`Reachability.verdict`). The CLI's
blocking client and the MAVProxy module's idle task drive the same one.
"""

from __future__ import annotations

import errno
import ipaddress
import socket
from dataclasses import dataclass

FIRST_ANSWER_S = 2.0     # a bridge answers its first frame from us in milliseconds; this is generous
LOST_S = 5.0             # five missed heartbeats (1 Hz): the bridge stopped, or the link is down
PROBE_EVERY_S = 0.25


@dataclass(frozen=True)
class Seen:
    """What the operator's link counted so far."""

    wrong_key: int = 0            # the bridge's frames that failed our signature check
    unsigned: int = 0             # unsigned frames refused by our signed link
    refused: bool = False         # the host said nothing listens on the port


class NoAnswer(RuntimeError):
    """The bridge does not answer; the message says why, in one line."""


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return host == "localhost"


class Reachability:
    """The verdict on one link to a bridge at ``url`` (``host``: where it should listen)."""

    def __init__(self, url: str, host: str | None, *, signed: bool, first_answer_s: float = FIRST_ANSWER_S,
                 lost_s: float = LOST_S, key_option: str = "--key", unsigned_option: str = "--unsigned") -> None:
        self.url = url
        self.key, self.unsigned = key_option, unsigned_option
        self.host = host
        self.signed = signed
        self.first_answer_s = first_answer_s
        self.lost_s = lost_s
        self.first_sent_s: float | None = None
        self.heard_s: float | None = None

    def sent(self, now: float) -> None:
        if self.first_sent_s is None:
            self.first_sent_s = now

    def heard(self, now: float) -> None:
        self.heard_s = now

    def silent_s(self, now: float) -> float:
        """How long nothing came from the bridge (since our first frame, before any answer)."""
        since = self.heard_s if self.heard_s is not None else self.first_sent_s
        return 0.0 if since is None else max(0.0, now - since)

    def verdict(self, now: float, seen: Seen) -> str | None:
        """Why to give up now (one line), or None to keep waiting."""
        if seen.wrong_key:
            return (f"the bridge at {self.url} answers, but its frames are signed with another key "
                    f"({seen.wrong_key} failed our signature check): {self.key} is not the bridge's key")
        if seen.unsigned and self.signed and self.heard_s is None:
            return (f"the bridge at {self.url} answers UNSIGNED ({seen.unsigned} frames): is this its "
                    f"security.local_listen link? connect there {self.unsigned}")
        if seen.refused:
            return (f"no bridge at {self.url}: nothing listens on that port (connection refused); "
                    "is the bridge running, and is this its --listen port?")
        if self.first_sent_s is None:
            return None
        if self.heard_s is not None:
            if now - self.heard_s >= self.lost_s:
                return (f"the bridge at {self.url} stopped answering {now - self.heard_s:.0f} s ago "
                        "(stopped, or the link is down)")
            return None
        if now - self.first_sent_s < self.first_answer_s:
            return None
        waited = f"within {now - self.first_sent_s:.1f} s"
        if self.host is not None and _loopback(self.host):
            if self.signed:
                return (f"no answer from {self.url} {waited}: something listens there but ignores us; a signed "
                        f"bridge answers only frames signed with its key: is {self.key} the bridge's key?")
            return (f"no answer from {self.url} {waited}: something listens there but ignores our unsigned "
                    f"frames; a signed bridge answers only frames signed with its key: give {self.key}")
        return (f"no answer from {self.url} {waited}: no bridge there, a firewall dropping UDP, or our frames "
                f"fail its signature check (is {self.key} the bridge's key?)")


class RefusalProbe:
    """Empty datagrams on a connected UDP socket of our own to ``(host, port)``; :attr:`refused`
    once the host said that nothing listens there. Non-blocking: :meth:`poll` never waits."""

    def __init__(self, host: str, port: int) -> None:
        self.refused = False
        self._next_s = -1.0
        self._sock: socket.socket | None = None
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except OSError:
            return
        try:
            sock.connect((host, port))
            sock.setblocking(False)
        except OSError:
            sock.close()
            return
        self._sock = sock

    def poll(self, now: float) -> bool:
        """Send a probe when one is due, read the socket's error; True once refused."""
        sock = self._sock
        if sock is None or self.refused:
            return self.refused
        try:
            sock.recv(1)
        except BlockingIOError:
            pass
        except OSError as exc:
            if exc.errno == errno.ECONNREFUSED:
                self.refused = True
                return True
        if now >= self._next_s:
            self._next_s = now + PROBE_EVERY_S
            try:
                sock.send(b"")
            except OSError as exc:
                if exc.errno == errno.ECONNREFUSED:
                    self.refused = True
        return self.refused

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def probe_for(url: str) -> RefusalProbe | None:
    """A probe for a ``udpout:HOST:PORT`` link (other kinds of link say so themselves, or cannot)."""
    from lavlink.mavlink.transport import parse_url

    address = parse_url(url)
    if address.scheme != "udpout" or not address.host:
        return None
    try:     # as the link resolves it (IPv4)
        host = socket.getaddrinfo(address.host, address.port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
    except OSError:
        return None
    return RefusalProbe(str(host), address.port)


def host_of(url: str) -> str | None:
    from lavlink.mavlink.transport import parse_url

    return parse_url(url).host or None
