"""Links as a user meets them: URLs, a port already taken, serial over a pty pair, TCP both ways,
and every bad URL refused in one line with exit status 2 by every command that takes one."""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest

from lavlink.cli import main
from lavlink.mavlink.dialect import load
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.link import Heartbeat, LinkAddress, LinkError, MavLink, parse_url
from lavlink.mavlink.operations import MissionLink

pytestmark = pytest.mark.e2e       # real UDP sockets on 127.0.0.1: part of `make test`, not of `make test-fast`

MAV = load()
REPO = Path(__file__).resolve().parent.parent


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# --- URLs -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("url, parsed", [
    ("udpin:0.0.0.0:14550", LinkAddress("udpin", "0.0.0.0", 14550)),
    ("udpin://127.0.0.1:0", LinkAddress("udpin", "127.0.0.1", 0)),
    ("udp://127.0.0.1:5", LinkAddress("udpin", "127.0.0.1", 5)),
    ("udpout:localhost:14560", LinkAddress("udpout", "localhost", 14560)),
    ("tcp://h:5760", LinkAddress("tcp", "h", 5760)),
    ("tcpin:0.0.0.0:5760", LinkAddress("tcpin", "0.0.0.0", 5760)),
    ("serial:/dev/ttyUSB0", LinkAddress("serial", device="/dev/ttyUSB0", baud=57600)),
    ("serial:///dev/ttyACM0:115200", LinkAddress("serial", device="/dev/ttyACM0", baud=115200)),
    ("/dev/ttyUSB0,921600", LinkAddress("serial", device="/dev/ttyUSB0", baud=921600)),
    ("/dev/ttyUSB0", LinkAddress("serial", device="/dev/ttyUSB0", baud=57600)),
])
def test_urls_parse(url: str, parsed: LinkAddress) -> None:
    assert parse_url(url) == parsed


@pytest.mark.parametrize("url, words", [
    ("bogus:127.0.0.1:5", "unknown link scheme 'bogus'"),
    ("127.0.0.1:14550", "unknown link scheme"),
    ("udpout:127.0.0.1:99999", "port 99999 is out of range"),
    ("udpin:127.0.0.1:port", "must be a number"),
    ("udpout:127.0.0.1:0", "port 0 can only be listened on"),
    ("tcp:5760", "expected tcp:HOST:PORT"),
    ("serial:/dev/ttyUSB0:fast", "unknown link scheme"),   # not a baud: the whole rest is a device...
    ("", "empty link URL"),
])
def test_bad_urls_are_one_line_errors(url: str, words: str) -> None:
    if url == "serial:/dev/ttyUSB0:fast":
        # ...which then does not exist (opening says so); parsing keeps the odd name
        assert parse_url(url).device == "/dev/ttyUSB0:fast"
        with pytest.raises(LinkError, match="no such device"):
            MavLink(url, heartbeat=None).start()
        return
    with pytest.raises(LinkError) as info:
        MavLink(url, heartbeat=None)
    assert words in str(info.value) and "\n" not in str(info.value)


# --- a fixed UDP port already bound -----------------------------------------------------------------

def test_a_fixed_udp_port_held_by_another_process_is_refused_at_start() -> None:
    port = free_port()
    # the way pymavlink (MAVProxy, a GCS, an older lavlink) binds: with SO_REUSEADDR, which on
    # Linux lets a second SO_REUSEADDR socket bind beside it silently and take the traffic
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    holder.bind(("127.0.0.1", port))
    try:
        with pytest.raises(LinkError, match=f"port {port} is already in use by another process"):
            MavLink(f"udpin:127.0.0.1:{port}", heartbeat=None).start()
    finally:
        holder.close()
    with MavLink(f"udpin:127.0.0.1:{port}", heartbeat=None) as first:     # free again: it binds
        assert first.local_address == ("127.0.0.1", port)
        # and nobody binds beside it, not even with SO_REUSEADDR, not even on the wildcard address
        with pytest.raises(LinkError, match="already in use"):
            MavLink(f"udpin:0.0.0.0:{port}", heartbeat=None).start()
        late = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        late.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        with pytest.raises(OSError):
            late.bind(("127.0.0.1", port))
        late.close()


def test_a_second_bridge_on_the_same_listen_port_exits_2_in_one_line(tmp_path: Path) -> None:
    port = free_port()
    with MavLink(f"udpin:127.0.0.1:{port}", heartbeat=None):
        proc = subprocess.run([sys.executable, "-m", "lavlink.cli", "bridge", "--vehicle", "udpout:127.0.0.1:9",
                               "--listen", f"udpin:127.0.0.1:{port}", "--duration", "1",
                               "--config", str(unsigned_config(tmp_path))],
                              capture_output=True, text=True, timeout=60, cwd=REPO,
                              env={**os.environ, "PYTHONWARNINGS": "ignore"})
    lines = [ln for ln in proc.stderr.splitlines() if "lavlink: error" in ln]
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert lines == [f"lavlink: error: udpin:127.0.0.1:{port}: port {port} is already in use by another process"]


# --- every bad URL in every command that takes one --------------------------------------------------

def bad_urls(tmp_path: Path) -> list[tuple[str, str]]:
    refused = free_port(socket.SOCK_STREAM)          # nothing listens there
    return [("bogus:1.2.3.4:5", "unknown link scheme"), ("udpout:127.0.0.1:99999", "out of range"),
            (f"tcp:127.0.0.1:{refused}", "connection refused"),
            (str(tmp_path / "ttyNONE"), "no such device"), ("udpout:no-such-host.invalid:5", "cannot resolve")]


def test_every_bad_url_is_one_line_and_exit_2_in_every_command(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    wpl = tmp_path / "m.waypoints"
    wpl.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.4\t8.5\t0\t1\n")
    for url, words in bad_urls(tmp_path):
        commands = [["mission", "download", "--connect", url, "--timeout", "0.2"],
                    ["mission", "upload", str(wpl), "--connect", url, "--timeout", "0.2"],
                    ["mission", "clear", "--connect", url, "--timeout", "0.2"],
                    ["bridge", "--vehicle", url, "--listen", "udpin:127.0.0.1:0", "--duration", "0"],
                    ["bridge", "--vehicle", "udpout:127.0.0.1:9", "--listen", url, "--duration", "0"]]
        if url.startswith(("udpout:", "tcp:")) and "99999" not in url:
            commands.pop()          # not a listen URL anyway: the two above cover it
        for argv in commands:
            if argv[0] == "bridge":
                argv += ["--config", str(unsigned_config(tmp_path))]
            assert main(argv) == 2, (argv, capsys.readouterr())
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and err[0].startswith("lavlink: error: ") and words in err[0], (argv, err)


def unsigned_config(tmp_path: Path) -> Path:
    path = tmp_path / "unsigned.toml"
    path.write_text("[security]\nsign_listen = false\n[fence]\nenabled = false\n")
    return path


def test_bad_ids_for_mission_commands_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["mission", "download", "--connect", "udpout:127.0.0.1:9", "--source-system", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "source_system" in err[0]


# --- serial over a pty pair -------------------------------------------------------------------------

@pytest.fixture
def pty_pair() -> Iterator[tuple[int, str]]:
    """(master fd, slave path): the slave is the "serial device", the test holds the other end."""
    master, slave = os.openpty()
    tty.setraw(master)
    name = os.ttyname(slave)
    os.close(slave)                 # the link opens it by name, as it would /dev/ttyUSB0
    try:
        yield master, name
    finally:
        os.close(master)


def read_frames(fd: int, want: int, timeout_s: float) -> list[object]:
    parser = MAV.MAVLink(None)
    parser.robust_parsing = True
    got: list[object] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < want and (left := deadline - time.monotonic()) > 0:
        ready, _, _ = select.select([fd], [], [], left)
        if ready:
            got += [m for m in parser.parse_buffer(os.read(fd, 4096)) or [] if m.get_type() != "BAD_DATA"]
    return got


def test_a_serial_link_sends_and_receives_over_a_pty(pty_pair: tuple[int, str]) -> None:
    master, name = pty_pair
    with MavLink(f"serial:{name}:115200", source_system=1, source_component=195,
                 heartbeat=Heartbeat(interval_s=0.05)) as link, link.subscribe() as sub:
        frames = read_frames(master, 2, 5.0)
        assert [f.get_type() for f in frames] == ["HEARTBEAT", "HEARTBEAT"]
        assert frames[0].get_srcSystem() == 1 and frames[0].get_srcComponent() == 195
        # frames split across reads, as a radio delivers them: the stream parser joins them
        sender = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
        data = b"".join(bytes(MAV.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(sender)) for _ in range(3))
        for i in range(0, len(data), 7):
            os.write(master, data[i:i + 7])
        got = [sub.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 5.0) for _ in range(3)]
        assert all(m is not None and m.get_srcSystem() == 1 for m in got)
        assert sub.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 0.2) is None  # 3, not more


class PtyToUdp:
    """What a telemetry radio pair does: the pty master's byte stream to and from a UDP peer
    (the SITL vehicle), split into whole frames for the datagrams."""

    def __init__(self, master: int, peer: tuple[str, int]) -> None:
        self.master, self.peer = master, peer
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(peer)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self) -> None:
        parser = MAV.MAVLink(None)
        parser.robust_parsing = True
        while not self.stop.is_set():
            ready, _, _ = select.select([self.master, self.sock], [], [], 0.05)
            if self.master in ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:          # EIO: nobody holds the slave end (yet, or any more)
                    self.stop.wait(0.02)
                    continue
                for m in parser.parse_buffer(data) or []:
                    if m.get_type() != "BAD_DATA":
                        self.sock.send(m.get_msgbuf())
            if self.sock in ready:
                try:
                    os.write(self.master, self.sock.recv(65535))
                except ConnectionRefusedError:
                    pass

    def __enter__(self) -> PtyToUdp:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(2.0)
        self.sock.close()


def test_a_mission_uploads_over_a_serial_link(pty_pair: tuple[int, str], sitl_vehicle) -> None:  # type: ignore[no-untyped-def]
    master, name = pty_pair
    items = [MissionItem.waypoint(i, 47.40 + 0.001 * i, 8.55, 100.0) for i in range(4)]
    with PtyToUdp(master, ("127.0.0.1", sitl_vehicle.port)), MavLink(name, source_system=255) as link:
        assert link.wait_heartbeat(10.0, system=1) is not None
        assert MissionLink(link).upload(items).result.name == "ACCEPTED"
    assert len(sitl_vehicle.mission()) == 4


def test_an_unplugged_serial_device_is_reported_not_spun_on() -> None:
    master, slave = os.openpty()
    name = os.ttyname(slave)
    os.close(slave)
    link = MavLink(f"serial:{name}", heartbeat=None).start()
    try:
        os.close(master)                         # the other end goes away, as an unplugged adapter
        deadline = time.monotonic() + 5.0
        while link.stream_ended == 0 and time.monotonic() < deadline:
            time.sleep(0.02)                     # polling the reader thread's counter
        assert link.stream_ended == 1            # noticed once; then reopened quietly every second
    finally:
        link.close()


# --- TCP --------------------------------------------------------------------------------------------

def test_tcp_client_and_server_talk_and_the_server_port_is_exclusive() -> None:
    with MavLink("tcpin:127.0.0.1:0", source_system=1, source_component=1,
                 heartbeat=Heartbeat(type=1, autopilot=3, interval_s=0.05)) as server:
        host, port = server.local_address
        with MavLink(f"tcp:{host}:{port}", source_system=255, heartbeat=Heartbeat(interval_s=0.05)) as client:
            assert client.wait_heartbeat(5.0, system=1) == (1, 1)
            assert server.wait_heartbeat(5.0, system=255, autopilot=False) is not None
        with pytest.raises(LinkError, match="already in use"):
            MavLink(f"tcpin:127.0.0.1:{port}", heartbeat=None).start()


def test_a_tcp_peer_that_goes_away_is_reconnected() -> None:
    port = free_port(socket.SOCK_STREAM)
    server = MavLink(f"tcpin:127.0.0.1:{port}", source_system=1, source_component=1,
                     heartbeat=Heartbeat(type=1, autopilot=3, interval_s=0.05)).start()
    client = MavLink(f"tcp:127.0.0.1:{port}", heartbeat=None).start()
    try:
        assert client.wait_heartbeat(5.0, system=1) is not None
        server.close()
        deadline = time.monotonic() + 5.0
        while client.stream_ended == 0 and time.monotonic() < deadline:
            time.sleep(0.02)        # polling the reader thread's counter
        assert client.stream_ended == 1
        with client.subscribe() as sub:
            server = MavLink(f"tcpin:127.0.0.1:{port}", source_system=1, source_component=1,
                             heartbeat=Heartbeat(type=1, autopilot=3, interval_s=0.05)).start()
            assert sub.wait(lambda m: m.get_type() == "HEARTBEAT", 5.0) is not None   # reconnected
    finally:
        client.close()
        server.close()
