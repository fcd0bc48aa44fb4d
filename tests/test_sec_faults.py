"""The signing faults found in review, each reproduced over real UDP on 127.0.0.1 and shown fixed.

- A frame accepted just before a ``kill -9`` is a replay after the restart (the state is written
  before a frame is acted on, not every 5 s).
- One correctly signed frame dated a day ahead is refused, moves no clock and is never saved; new
  senders still get in; a state file poisoned by it (older versions) is repaired on load.
- An unsigned flood from 40 source ports does not push a signed ground station out of the
  addresses the link answers.
- A stream can be reset (``lavlink signing reset``), never while a link holds the state.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from lavlink.bridge.config import load_bridge_config
from lavlink.cli import main
from lavlink.mavlink.dialect import load
from lavlink.mavlink.link import Heartbeat, LinkError, MavLink
from lavlink.foundations.polling import wait_until
from lavlink.mavlink.signing import (
    TICKS_PER_S,
    LinkSigning,
    SigningConfig,
    SigningState,
    reset_streams,
    signed_frame,
    stream_filter,
    wall_ticks,
)

pytestmark = pytest.mark.e2e       # real UDP sockets on 127.0.0.1: part of `make test`, not of `make test-fast`

MAV = load()
KEY = bytes(range(32))
DAY = 86_400 * TICKS_PER_S


def threat(tid: int) -> object:
    return MAV.MAVLink_lav_threat_message(0, tid, 0, 475_000_000, 86_000_000, 800.0, 1.0, 0.0, 0.0)


@pytest.fixture
def rx(tmp_path: Path) -> Iterator[MavLink]:
    link = MavLink("udpin:127.0.0.1:0", source_system=1, source_component=195, heartbeat=None, name="rx",
                   signing=SigningConfig(KEY, state_file=tmp_path / "rx.signing.json")).start()
    try:
        yield link
    finally:
        link.close()


# --- kill -9 ----------------------------------------------------------------------------------------

RECEIVER = r"""
import json, sys, time
from pathlib import Path
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.signing import SigningConfig

link = MavLink("udpin:127.0.0.1:0", source_system=1, source_component=195, heartbeat=None,
               signing=SigningConfig(bytes(range(32)), state_file=Path(sys.argv[1]))).start()
sub = link.subscribe()
print(json.dumps({"port": link.local_address[1]}), flush=True)
last = None
while True:
    msg = sub.get(0.02)
    if msg is not None and msg.get_type() == "LAV_THREAT":
        print(json.dumps({"accepted": msg.threat_id}), flush=True)
    st = link.signing_stats()
    if st != last:
        last = st
        print(json.dumps({"replayed": st.replayed, "good": st.good}), flush=True)
"""


class Receiver:
    """A signed udpin link in its own process, reporting on stdout what it accepts."""

    def __init__(self, state: Path) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", RECEIVER, str(state)], stdout=subprocess.PIPE,
                                     bufsize=0, cwd=Path(__file__).resolve().parent.parent)
        self.lines: list[dict[str, int]] = []
        self._pending = b""
        self.port = int(self.next(lambda d: "port" in d, 30.0)["port"])

    def next(self, predicate, timeout_s: float) -> dict[str, int]:  # type: ignore[no-untyped-def]
        """The first stdout line (from now on) for which ``predicate`` holds. The pipe is read here,
        unbuffered: lines that arrive together are all seen (a buffered reader would keep the later
        ones where select cannot see them)."""
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + timeout_s
        while True:
            while b"\n" in self._pending:
                line, self._pending = self._pending.split(b"\n", 1)
                data = json.loads(line)
                self.lines.append(data)
                if predicate(data):
                    return data
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                break
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            self._pending += chunk
        raise AssertionError(f"no such line within {timeout_s} s; saw {self.lines[-5:]}")

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)
        assert self.proc.stdout is not None
        self.proc.stdout.close()


def test_a_frame_accepted_just_before_kill_9_is_a_replay_after_the_restart(tmp_path: Path) -> None:
    state = tmp_path / "rx.signing.json"
    first = Receiver(state)
    frame = signed_frame(MAV, threat(5), KEY, (250, 190))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.sendto(frame, ("127.0.0.1", first.port))
            first.next(lambda d: d.get("accepted") == 5, 10.0)
        finally:
            first.kill()                        # at once: well inside any periodic save interval
        second = Receiver(state)
        try:
            s.sendto(frame, ("127.0.0.1", second.port))     # the attacker replays the captured frame
            second.next(lambda d: d.get("replayed", 0) >= 1, 10.0)
            assert not any("accepted" in d for d in second.lines)
        finally:
            second.kill()


def test_the_state_is_on_disk_before_the_frame_is_handed_on(rx: MavLink, tmp_path: Path) -> None:
    state = tmp_path / "rx.signing.json"
    with rx.subscribe() as sub, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for k in range(3):
            ts = wall_ticks() + k
            s.sendto(signed_frame(MAV, threat(k), KEY, (250, 190), timestamp=ts), rx.local_address)
            assert sub.wait(lambda m: m.get_type() == "LAV_THREAT" and m.threat_id == k, 3.0) is not None
            on_disk = SigningState.read(state).streams[(1, 250, 190)]
            assert on_disk >= ts                    # read when the message arrived, not after a save
    # one write reserved the next 5 s of the stream: three frames did not cost three writes
    stats = rx.signing_stats()
    assert stats is not None and stats.good == 3 and stats.state_writes == 1


def test_after_a_crash_the_stream_resumes_once_past_its_reservation(tmp_path: Path) -> None:
    clock = [1_700_000_000.0]
    state = tmp_path / "s.json"
    before = LinkSigning(SigningConfig(KEY, state_file=state, save_interval_s=5.0), "before", clock=lambda: clock[0])
    parser = MAV.MAVLink(None)
    parser.robust_parsing = True            # as a link parses: rejected frames come back as BAD_DATA
    before.attach(parser)
    accepted = signed_frame(MAV, threat(1), KEY, (250, 190), timestamp=wall_ticks(clock[0]))
    assert parser.parse_buffer(accepted)[0].get_type() == "LAV_THREAT"
    crashed = tmp_path / "at-the-crash.json"
    crashed.write_bytes(state.read_bytes())       # what a kill -9 now leaves on disk

    after = LinkSigning(SigningConfig(KEY, state_file=crashed, save_interval_s=5.0), "after", clock=lambda: clock[0])
    restarted = MAV.MAVLink(None)
    restarted.robust_parsing = True
    after.attach(restarted)
    clock[0] += 1.0
    early = signed_frame(MAV, threat(2), KEY, (250, 190), timestamp=wall_ticks(clock[0]))
    assert restarted.parse_buffer(early)[0].get_type() == "BAD_DATA"       # inside the reservation
    clock[0] += 5.0
    late = signed_frame(MAV, threat(3), KEY, (250, 190), timestamp=wall_ticks(clock[0]))
    assert restarted.parse_buffer(late)[0].get_type() == "LAV_THREAT"      # at most 5 s of refusals
    assert after.stats().replayed == 1
    before.close()
    after.close()


# --- the day-ahead frame ----------------------------------------------------------------------------

def test_a_frame_dated_a_day_ahead_is_refused_and_new_senders_still_get_in(rx: MavLink, tmp_path: Path) -> None:
    with rx.subscribe() as sub, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(signed_frame(MAV, threat(1), KEY, (250, 190), timestamp=wall_ticks() + DAY), rx.local_address)
        assert wait_until(lambda: rx.signing_stats().future == 1, 3.0)        # type: ignore[union-attr]
        # a genuine sender that starts now, on a stream never seen before
        s.sendto(signed_frame(MAV, threat(2), KEY, (251, 190)), rx.local_address)
        assert sub.wait(lambda m: m.get_type() == "LAV_THREAT" and m.threat_id == 2, 3.0) is not None
    state = rx.signing_state()
    assert state is not None and state.timestamp < wall_ticks() + 10 * TICKS_PER_S   # our clock unmoved
    assert (1, 250, 190) not in state.streams
    rx.close()
    saved = SigningState.read(tmp_path / "rx.signing.json")
    assert max([saved.timestamp, *saved.streams.values()]) < wall_ticks() + 10 * TICKS_PER_S


def test_a_peer_clock_within_the_bound_never_moves_ours(rx: MavLink) -> None:
    with rx.subscribe() as sub, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(signed_frame(MAV, threat(3), KEY, (250, 190), timestamp=wall_ticks() + 45 * TICKS_PER_S),
                 rx.local_address)
        assert sub.wait(lambda m: m.get_type() == "LAV_THREAT", 3.0) is not None   # 45 s ahead: allowed
    state = rx.signing_state()
    assert state is not None and state.timestamp < wall_ticks() + 5 * TICKS_PER_S


def test_the_future_bound_is_configurable() -> None:
    signing = LinkSigning(SigningConfig(KEY, max_future_s=10.0))
    parser = MAV.MAVLink(None)
    parser.robust_parsing = True
    signing.attach(parser)
    now = wall_ticks()
    ahead = [signed_frame(MAV, threat(k), KEY, (250 + k, 190), timestamp=now + s * TICKS_PER_S)
             for k, s in enumerate((5, 30))]
    assert [parser.parse_buffer(f)[0].get_type() for f in ahead] == ["LAV_THREAT", "BAD_DATA"]
    assert signing.stats().future == 1
    with pytest.raises(ValueError, match="max_future_s"):
        SigningConfig(KEY, max_future_s=0.0)


def test_a_state_file_poisoned_by_a_day_ahead_frame_is_repaired_on_load(tmp_path: Path) -> None:
    state = tmp_path / "rx.signing.json"
    now = wall_ticks()
    SigningState(now + DAY, {(1, 250, 190): now + DAY, (1, 252, 190): now - TICKS_PER_S}).write(state)
    with MavLink("udpin:127.0.0.1:0", source_system=1, source_component=195, heartbeat=None,
                 signing=SigningConfig(KEY, state_file=state)) as link, link.subscribe() as sub, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        loaded = link.signing_state()
        assert loaded is not None and loaded.timestamp < now + 10 * TICKS_PER_S
        assert set(loaded.streams) == {(1, 252, 190)}
        for src in ((250, 190), (251, 190)):     # the poisoned stream and a new one both get in
            s.sendto(signed_frame(MAV, threat(src[0]), KEY, src), link.local_address)
        assert sub.wait(lambda m: m.get_type() == "LAV_THREAT" and m.threat_id == 250, 3.0) is not None
        assert sub.wait(lambda m: m.get_type() == "LAV_THREAT" and m.threat_id == 251, 3.0) is not None


# --- the unsigned flood from 40 ports ---------------------------------------------------------------

def test_an_unsigned_flood_from_40_ports_does_not_cut_off_a_signed_gcs() -> None:
    rx = MavLink("udpin:127.0.0.1:0", source_system=1, source_component=195, name="rx", max_peers=16,
                 heartbeat=Heartbeat(interval_s=0.05), signing=SigningConfig(KEY)).start()
    gcs = MavLink(f"udpout:127.0.0.1:{rx.local_address[1]}", source_system=250, source_component=190,
                  heartbeat=None, name="gcs", signing=SigningConfig(KEY)).start()
    flood = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(40)]
    try:
        with gcs.subscribe() as sub:
            gcs.send(threat(1))                          # one signed frame: the GCS is answered
            assert sub.wait(lambda m: m.get_type() == "HEARTBEAT", 3.0) is not None
            unsigned = signed_frame(MAV, MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), None, (66, 190))
            for _ in range(5):
                for s in flood:
                    s.sendto(unsigned, rx.local_address)
            assert wait_until(lambda: rx.signing_stats().unsigned_rejected >= 150, 5.0)  # type: ignore[union-attr]
            sub.drain()
            # the link still answers the GCS after the flood, although the GCS sent nothing since
            assert sub.wait(lambda m: m.get_type() == "HEARTBEAT", 2.0) is not None
        assert rx.answered == {("127.0.0.1", gcs.local_address[1])}
    finally:
        for s in flood:
            s.close()
        gcs.close()
        rx.close()


def test_configured_addresses_are_answered_before_they_speak_and_never_pushed_out() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        gcs.settimeout(3.0)
        gcs_addr = f"localhost:{gcs.getsockname()[1]}"
        with MavLink("udpin:127.0.0.1:0", heartbeat=Heartbeat(interval_s=0.05), max_peers=1,
                     answer=[gcs_addr]) as link, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
            data = gcs.recv(300)                        # a heartbeat, though the GCS never sent anything
            assert MAV.MAVLink(None).parse_buffer(data)[0].get_type() == "HEARTBEAT"
            other.sendto(signed_frame(MAV, threat(1), None, (250, 190)), link.local_address)  # unsigned link
            gcs.sendto(signed_frame(MAV, threat(2), None, (251, 190)), link.local_address)    # it speaks too
            assert wait_until(lambda: link.received >= 2, 3.0)
            # the pinned GCS once (not again as a learned peer), and the one learned peer allowed
            assert link.answered == {("127.0.0.1", gcs.getsockname()[1]), ("127.0.0.1", other.getsockname()[1])}
    with pytest.raises(LinkError, match="only apply to udpin"):
        MavLink("udpout:127.0.0.1:5", answer=["127.0.0.1:6"])
    with pytest.raises(LinkError, match="HOST:PORT"):
        MavLink("udpin:127.0.0.1:0", answer=["nowhere"])


# --- one process per state file; resetting a stream -------------------------------------------------

def test_a_second_link_on_the_same_state_file_refuses_to_start(rx: MavLink, tmp_path: Path) -> None:
    second = MavLink("udpin:127.0.0.1:0", heartbeat=None, signing=SigningConfig(KEY, state_file=tmp_path / "rx.signing.json"))
    with pytest.raises(LinkError, match="in use by another running link"):
        second.start()


def test_reset_forgets_the_chosen_streams_and_refuses_while_a_link_runs(tmp_path: Path) -> None:
    state = tmp_path / "s.json"
    now = wall_ticks()
    SigningState(now, {(1, 250, 190): now, (1, 250, 191): now, (1, 251, 190): now}).write(state)
    assert reset_streams(state, stream_filter(system=250, component=191)) == ((1, 250, 191),)
    assert set(SigningState.read(state).streams) == {(1, 250, 190), (1, 251, 190)}
    with MavLink("udpin:127.0.0.1:0", heartbeat=None, signing=SigningConfig(KEY, state_file=state)):
        from lavlink.mavlink.signing import SigningStateError
        with pytest.raises(SigningStateError, match="in use"):
            reset_streams(state, stream_filter())


def test_signing_reset_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    key = tmp_path / "bridge.key"
    assert main(["keygen", str(key)]) == 0
    config = tmp_path / "bridge.toml"
    config.write_text('[security]\nkey_file = "bridge.key"\n')
    # no state_dir in the file: the state is in the user's state folder for this key
    listen = Path(load_bridge_config(config).security.state_dir) / "bridge.key.listen.signing.json"
    listen.parent.mkdir(parents=True)
    now = wall_ticks()
    SigningState(now, {(1, 250, 190): now + DAY // 2, (1, 251, 190): now}).write(listen)
    capsys.readouterr()
    assert main(["signing", "show", "--config", str(config)]) == 0
    shown = capsys.readouterr().out
    assert "system 250 component 190" in shown and "system 251" in shown and str(listen) in shown
    assert main(["signing", "reset", "--config", str(config), "--system", "250"]) == 0
    assert "system 250 component 190" in capsys.readouterr().out
    assert set(SigningState.read(listen).streams) == {(1, 251, 190)}
    assert main(["signing", "reset", "--config", str(config)]) == 2          # nothing chosen
    assert "--all" in capsys.readouterr().err
    assert main(["signing", "reset", "--config", str(config), "--all"]) == 0
    assert SigningState.read(listen).streams == {}
    assert main(["signing", "show", "--config", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err
    assert os.stat(listen).st_mode & 0o077 == 0


def test_a_state_dir_that_cannot_be_written_refuses_the_link_in_one_line(tmp_path: Path) -> None:
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    link = MavLink("udpin:127.0.0.1:0", heartbeat=None,
                   signing=SigningConfig(KEY, state_file=blocker / "s.signing.json"))
    with pytest.raises(LinkError, match="security.state_dir must be a writable folder") as info:
        link.start()
    assert "\n" not in str(info.value)
