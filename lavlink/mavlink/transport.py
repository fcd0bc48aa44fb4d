"""Link URLs and the byte transports under :class:`~lavlink.mavlink.link.MavLink`.

lavlink opens its sockets and serial ports itself instead of through ``pymavlink.mavutil``:

- **One clear line for every bad URL.** :func:`parse_url` accepts ``udpin:HOST:PORT``,
  ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, ``serial:DEVICE[:BAUD]`` (and the
  MAVSDK spellings ``udpin://…``, ``serial:///dev/ttyUSB0:57600``, and a bare ``/dev/…[,BAUD]``)
  and raises :class:`LinkError` (a ``ValueError`` whose text is one line naming the URL and the
  problem) for anything else: an unknown scheme, a port outside 0..65535, a missing device; opening
  raises it for a refused or timed-out TCP connection, a port in use, an unknown host.
- **A fixed UDP port is exclusive.** pymavlink binds ``udpin`` with ``SO_REUSEADDR``; on Linux a
  second process doing the same binds the same port without an error and takes the traffic. Bound
  without it, a port held by anyone else is refused at start (``EADDRINUSE``), and nobody can later
  bind it beside us. Port 0 gets a port of its own for the same reason.
- **Answered peers** (``udpin``): a sender's address is answered only once :meth:`UdpIn.admit`
  was called for it, which the link does after one of its frames passed the signature check (on a
  signed link) or parsed (on an unsigned one); at most ``max_peers`` learned addresses, the most
  recently admitted kept, plus the configured ``answer`` addresses, which are answered from the
  start and never pushed out. pymavlink records every sender before any check, so a flood of
  unsigned datagrams from many ports pushed a signed ground station out of its table.
- ``udpout`` sockets are connected to their destination: the kernel drops datagrams from anyone
  else, so a stranger who guesses our ephemeral port cannot inject on the vehicle link.
- **Streams** (TCP, serial) that end (the peer closed, the USB adapter was unplugged) are reported
  by :meth:`Transport.read` returning None; the link logs it once and calls :meth:`Transport.reopen`
  every second until it works again.
- Serial ports need pyserial (a dependency of lavlink); the device is opened non-blocking at the
  given baud rate (default 57600, the usual telemetry radio rate).
"""

from __future__ import annotations

import errno
import logging
import os
import re
import socket
from dataclasses import dataclass
from typing import Any

log = logging.getLogger(__name__)

DEFAULT_BAUD = 57600
UDP_MAX_DATAGRAM = 65535
STREAM_CHUNK = 4096
_FORMS = ("udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or serial:DEVICE[:BAUD]")
_SCHEMES = ("udpin", "udpout", "udp", "tcpin", "tcp", "serial")
_BAUD_MAX = 20_000_000


class LinkError(ValueError):
    """A link that cannot be opened; the text is one line naming the URL and what is wrong."""


@dataclass(frozen=True)
class LinkAddress:
    """A parsed link URL: ``scheme`` udpin | udpout | tcp | tcpin | serial."""

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.scheme}:{self.host}:{self.port}"


def _port(url: str, text: str, *, zero_ok: bool) -> int:
    if not re.fullmatch(r"\d{1,6}", text):
        raise LinkError(f"{url}: the port must be a number 0..65535, not {text!r}")
    port = int(text)
    if port > 65535:
        raise LinkError(f"{url}: port {port} is out of range (0..65535)")
    if port == 0 and not zero_ok:
        raise LinkError(f"{url}: port 0 can only be listened on (udpin, tcpin); give the peer's port")
    return port


def parse_host_port(text: str, *, what: str = "address", zero_ok: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` as (host, port); :class:`LinkError` otherwise."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise LinkError(f"{text}: expected {what} as HOST:PORT")
    return host, _port(text, port, zero_ok=zero_ok)


def _baud(url: str, text: str) -> int:
    if not text.isdigit() or not 0 < int(text) <= _BAUD_MAX:
        raise LinkError(f"{url}: the baud rate must be a positive integer, not {text!r}")
    return int(text)


def parse_url(url: str) -> LinkAddress:
    """The link that ``url`` names, or :class:`LinkError`."""
    if not isinstance(url, str) or not url.strip():
        raise LinkError(f"{url!r}: empty link URL (expected {_FORMS})")
    text = url.strip()
    if text.startswith("/"):                       # pymavlink/MAVProxy style: /dev/ttyUSB0[,57600]
        device, _, baud = text.partition(",")
        if not baud and re.search(r":\d+$", device):
            device, _, baud = device.rpartition(":")
        return LinkAddress("serial", device=device, baud=_baud(url, baud) if baud else DEFAULT_BAUD)
    scheme, sep, rest = text.partition(":")
    if not sep or scheme not in _SCHEMES:
        raise LinkError(f"{url}: unknown link scheme {scheme!r} (expected {_FORMS})")
    if rest.startswith("//"):                      # MAVSDK style: udpin://0.0.0.0:14540
        rest = rest[2:]
    if scheme == "serial":
        device, baud = rest, ""
        if re.search(r":\d+$", rest):
            device, _, baud = rest.rpartition(":")
        if not device:
            raise LinkError(f"{url}: expected serial:DEVICE[:BAUD], e.g. serial:/dev/ttyUSB0:57600")
        return LinkAddress("serial", device=device, baud=_baud(url, baud) if baud else DEFAULT_BAUD)
    if scheme == "udp":                            # pymavlink's and MAVSDK's legacy spelling of udpin
        scheme = "udpin"
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise LinkError(f"{url}: expected {scheme}:HOST:PORT")
    return LinkAddress(scheme, host=host, port=_port(url, port, zero_ok=scheme in ("udpin", "tcpin")))


def normalise_url(url: str) -> str:
    """Accept MAVSDK-style ``udpin://host:port`` as well as pymavlink's ``udpin:host:port``."""
    for scheme in ("udpin", "udpout", "udp", "tcpin", "tcp"):
        if url.startswith(scheme + "://"):
            return scheme + ":" + url[len(scheme) + 3 :]
    return url


def _resolve(url: str, host: str, port: int) -> tuple[str, int]:
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET)
    except socket.gaierror as exc:
        raise LinkError(f"{url}: cannot resolve host {host!r} ({exc.strerror})") from None
    return infos[0][4][:2]


def _os_error(url: str, exc: OSError, address: tuple[str, int] | None = None) -> LinkError:
    where = f"{address[0]}:{address[1]}" if address else ""
    if exc.errno == errno.EADDRINUSE:
        return LinkError(f"{url}: port {address[1] if address else '?'} is already in use by another process")
    if exc.errno == errno.EADDRNOTAVAIL:
        return LinkError(f"{url}: {where} is not an address of this machine")
    if exc.errno in (errno.EACCES, errno.EPERM):
        return LinkError(f"{url}: permission denied (ports below 1024 need privileges)")
    if isinstance(exc, ConnectionRefusedError):
        return LinkError(f"{url}: connection refused (nothing listens on {where})")
    if isinstance(exc, (TimeoutError, socket.timeout)):
        return LinkError(f"{url}: no answer from {where} (connection timed out)")
    return LinkError(f"{url}: {exc.strerror or exc}")


class Transport:
    """Bytes in and out of one socket or serial port. ``write`` is what pymavlink's ``MAVLink``
    object calls with each packed frame (it is that object's ``file``)."""

    datagram = False          # one read is one datagram of whole frames
    answers_peers = False     # udpin: whom to answer is decided by admit()

    def __init__(self, url: str) -> None:
        self.url = url
        self.port: Any = None  # the socket or serial.Serial (the name pymavlink's connections use)
        self.mav: Any = None   # the dialect's MAVLink object, set by the link

    def fileno(self) -> int:
        return int(self.port.fileno())

    def read(self) -> tuple[bytes, Any] | None:
        """(data, sender) waiting now, (b"", None) when nothing is, None when the stream ended."""
        raise NotImplementedError

    def write(self, buf: bytes) -> None:
        raise NotImplementedError

    def reopen(self) -> bool:
        """Try to re-establish an ended stream; True when it is back."""
        return False

    def local_address(self) -> tuple[str, int]:
        return tuple(self.port.getsockname()[:2])  # type: ignore[return-value]

    def close(self) -> None:
        if self.port is not None:
            try:
                self.port.close()
            except OSError:
                pass


def _udp_socket(url: str, host: str, port: int, *, bind: bool) -> tuple[socket.socket, tuple[str, int]]:
    """A non-blocking UDP socket bound to (``bind``) or connected to the address, and the address;
    :class:`LinkError` if the system refuses."""
    address = _resolve(url, host, port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        (sock.bind if bind else sock.connect)(address)
    except OSError as exc:
        sock.close()
        raise _os_error(url, exc, address) from None
    sock.setblocking(False)
    return sock, address


class UdpIn(Transport):
    """A bound UDP socket answering the admitted peers and the configured ``answer`` addresses."""

    datagram = True
    answers_peers = True

    def __init__(self, url: str, host: str, port: int, *, max_peers: int, answer: tuple[tuple[str, int], ...] = ()) -> None:
        super().__init__(url)
        # bound deliberately without SO_REUSEADDR: the port is ours alone
        self.port, _ = _udp_socket(url, host, port, bind=True)
        self.max_peers = max_peers
        # as recvfrom reports senders (numeric), so that a configured GCS that speaks is not added twice
        self.pinned = tuple(dict.fromkeys(_resolve(url, h, p) for h, p in answer))
        self._peers: dict[tuple[str, int], None] = {}   # admitted senders, oldest first
        self.evicted = 0

    @property
    def clients(self) -> set[tuple[str, int]]:
        """Every address a frame is sent to (the name pymavlink uses)."""
        return {*self.pinned, *self._peers}

    def read(self) -> tuple[bytes, Any] | None:
        try:
            return self.port.recvfrom(UDP_MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return b"", None
        except ConnectionRefusedError:      # an ICMP "port unreachable" for an earlier send
            return b"", None

    def admit(self, address: tuple[str, int]) -> None:
        """Answer ``address`` from now on (the most recent ``max_peers`` are kept)."""
        if address in self.pinned:
            return
        self._peers.pop(address, None)
        self._peers[address] = None
        while len(self._peers) > self.max_peers:
            del self._peers[next(iter(self._peers))]
            self.evicted += 1

    def write(self, buf: bytes) -> None:
        for address in (*self.pinned, *self._peers):
            try:
                self.port.sendto(buf, address)
            except OSError as exc:           # one unreachable peer must not stop the others
                log.debug("%s: send to %s failed: %s", self.url, address, exc)


class UdpOut(Transport):
    """A UDP socket connected to its destination (datagrams from anyone else are dropped)."""

    datagram = True

    def __init__(self, url: str, host: str, port: int) -> None:
        super().__init__(url)
        self.port, self.destination = _udp_socket(url, host, port, bind=False)

    def read(self) -> tuple[bytes, Any] | None:
        try:
            return self.port.recv(UDP_MAX_DATAGRAM), self.destination
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return b"", None

    def write(self, buf: bytes) -> None:
        try:
            self.port.send(buf)
        except ConnectionRefusedError:      # the peer is not up yet: UDP, so just keep sending
            pass


class _TcpStream(Transport):
    """What the TCP client and server share: one connected socket in ``port`` (None without one)."""

    def _recv(self) -> bytes | None:
        """What the socket holds (b"": the peer closed or reset it), or None when nothing waits."""
        assert self.port is not None
        try:
            return bytes(self.port.recv(STREAM_CHUNK))
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            return b""

    def write(self, buf: bytes) -> None:
        if self.port is None:
            return
        try:
            self.port.sendall(buf)
        except (BlockingIOError, InterruptedError):
            log.debug("%s: send buffer full, frame dropped", self.url)
        except OSError:
            pass                              # read() notices the broken connection


class TcpClient(_TcpStream):
    """A TCP connection to HOST:PORT, opened within ``timeout_s``."""

    def __init__(self, url: str, host: str, port: int, *, timeout_s: float) -> None:
        super().__init__(url)
        self.address = _resolve(url, host, port)
        self.timeout_s = timeout_s
        self._connect()

    def _connect(self) -> None:
        try:
            sock = socket.create_connection(self.address, timeout=self.timeout_s)
        except OSError as exc:
            raise _os_error(self.url, exc, self.address) from None
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.port = sock

    def read(self) -> tuple[bytes, Any] | None:
        if self.port is None:
            return None
        data = self._recv()
        if data is None:
            return b"", None
        if not data:                          # the peer closed or reset the connection
            self.close()
            self.port = None
            return None
        return data, self.address

    def fileno(self) -> int:
        return -1 if self.port is None else int(self.port.fileno())

    def reopen(self) -> bool:
        try:
            self._connect()
        except LinkError:
            return False
        return True


class TcpServer(_TcpStream):
    """A TCP listening socket serving one client at a time (as pymavlink's ``tcpin``)."""

    def __init__(self, url: str, host: str, port: int) -> None:
        super().__init__(url)
        address = _resolve(url, host, port)
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # for TCP, SO_REUSEADDR only lets a restarted server bind past old connections in TIME_WAIT;
        # two listeners on one port are still refused (EADDRINUSE)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind(address)
            listener.listen(1)
        except OSError as exc:
            listener.close()
            raise _os_error(url, exc, address) from None
        listener.setblocking(False)
        self.listener = listener
        self.port = None
        self.peer: Any = None

    def fileno(self) -> int:
        return int((self.port or self.listener).fileno())

    def local_address(self) -> tuple[str, int]:
        return tuple(self.listener.getsockname()[:2])  # type: ignore[return-value]

    def read(self) -> tuple[bytes, Any] | None:
        if self.port is None:
            try:
                sock, self.peer = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return b"", None
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.port = sock
            log.info("%s: client %s:%s connected", self.url, *self.peer[:2])
            return b"", None
        data = self._recv()
        if data is None:
            return b"", None
        if not data:                          # the client left: wait for the next one
            log.info("%s: client %s:%s disconnected", self.url, *self.peer[:2])
            self.port.close()
            self.port = None
            return b"", None
        return data, self.peer

    def close(self) -> None:
        super().close()
        self.listener.close()


class SerialPort(Transport):
    """A serial device (a telemetry radio, a USB-connected autopilot) through pyserial."""

    def __init__(self, url: str, device: str, baud: int) -> None:
        super().__init__(url)
        self.device, self.baud = device, baud
        self._open()

    def _open(self) -> None:
        try:
            import serial
        except ImportError:
            raise LinkError(f"{self.url}: serial links need pyserial (pip install pyserial)") from None
        if not os.path.exists(self.device):
            raise LinkError(f"{self.url}: no such device {self.device}")
        try:
            # write_timeout=0: never block the sender; a full output buffer drops the frame instead
            self.port = serial.Serial(self.device, self.baud, timeout=0, write_timeout=0,
                                      rtscts=False, dsrdtr=False, xonxoff=False)
        except (serial.SerialException, OSError, ValueError) as exc:
            text = getattr(exc, "strerror", None) or str(exc).split("\n")[0]
            raise LinkError(f"{self.url}: cannot open {self.device}: {text}") from None

    def read(self) -> tuple[bytes, Any] | None:
        if self.port is None:
            return None
        try:
            data = self.port.read(max(self.port.in_waiting, 1))
        except OSError:                      # serial.SerialException: unplugged, or the other end left
            data = None
        if data is None:
            self.close()
            self.port = None
            return None
        return bytes(data), self.device

    def write(self, buf: bytes) -> None:
        if self.port is None:
            return
        try:
            self.port.write(bytes(buf))
        except OSError as exc:               # SerialTimeoutException (buffer full) included
            log.debug("%s: write failed: %s", self.url, exc)

    def fileno(self) -> int:
        return -1 if self.port is None else int(self.port.fileno())

    def local_address(self) -> tuple[str, int]:
        return self.device, 0

    def reopen(self) -> bool:
        try:
            self._open()
        except LinkError:
            return False
        return True


def open_transport(address: LinkAddress, url: str, *, max_peers: int, answer: tuple[tuple[str, int], ...] = (),
                   connect_timeout_s: float = 5.0) -> Transport:
    """Open the transport ``address`` names (``url`` is how the user wrote it, for messages)."""
    if address.scheme == "udpin":
        return UdpIn(url, address.host, address.port, max_peers=max_peers, answer=answer)
    if address.scheme == "udpout":
        return UdpOut(url, address.host, address.port)
    if address.scheme == "tcp":
        return TcpClient(url, address.host, address.port, timeout_s=connect_timeout_s)
    if address.scheme == "tcpin":
        return TcpServer(url, address.host, address.port)
    return SerialPort(url, address.device, address.baud)
