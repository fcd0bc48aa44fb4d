"""What an operator is told when things go wrong, against a real bridge over UDP on 127.0.0.1 (no
vehicle: the bridge answers its desk without one): a restart with ``--target``, a bridge that dies
under ``status --watch``, no bridge or another key, Ctrl-C and closed pipes, threat files without
ids, and a second bridge on a busy port."""

from __future__ import annotations

import json
import logging
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink import cli
from lavlink.cli import main
from lavlink.mavlink.signing import generate_key
from lavlink.mavlink.transport import LinkError
from tests.bridge_helpers import make_config

pytestmark = pytest.mark.e2e   # real UDP sockets and child processes

T_SAVED = (47.40, 10.50)        # the target an operator set during the last run
T_TYPED = (47.40, 8.94)         # the --target of the restart


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def signed_config(key: Path, state: Path, **security: object) -> BridgeConfig:
    base = make_config()
    return replace(base, security=replace(base.security, sign_listen=True, key_file=str(key), state_dir=str(state),
                                          **security))


def no_vehicle() -> str:
    return f"udpout:127.0.0.1:{free_udp_port()}"


def target(lat_lon: tuple[float, float]) -> TargetConfig:
    return TargetConfig(lat_lon[0], lat_lon[1], 120.0, 300.0)


def lavlink(*argv: str, **kw: object) -> subprocess.Popen[str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    kw = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, **kw}
    return subprocess.Popen([sys.executable, "-m", "lavlink.cli", *argv], text=True, env=env,
                            **kw)  # type: ignore[call-overload]


def finish(proc: subprocess.Popen[str], timeout_s: float = 20.0) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


@pytest.fixture
def key(tmp_path: Path) -> Path:
    path = tmp_path / "bridge.key"
    generate_key(path)
    return path


@pytest.fixture
def bridge(key: Path, tmp_path: Path) -> Iterator[tuple[Bridge, str]]:
    with Bridge(signed_config(key, tmp_path / "state"), no_vehicle(), "udpin:127.0.0.1:0",
                target=target(T_TYPED)) as b:
        host, port = b.listen_link.local_address
        yield b, f"udpout:{host}:{port}"


def args(connect: str, key: Path, *words: str) -> list[str]:
    return [*words, "--connect", connect, "--key", str(key)]


# --- 1. a restart and the target ----------------------------------------------------------------

def test_an_explicit_target_wins_over_the_saved_one_and_the_bridge_and_status_say_so(
        key: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]) -> None:
    state = tmp_path / "state"
    config = signed_config(key, state)
    with Bridge(config, no_vehicle(), "udpin:127.0.0.1:0", target=target(T_TYPED)) as first:
        host, port = first.listen_link.local_address
        assert main(args(f"udpout:{host}:{port}", key, "target", f"{T_SAVED[0]}", f"{T_SAVED[1]}")) == 0
        assert first.world.target is not None and first.world.target.lon_deg == pytest.approx(T_SAVED[1])
    # a clean stop saved the operator's target; the restart names another with --target: that one wins
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="lavlink"):
        with Bridge(config, no_vehicle(), "udpin:127.0.0.1:0", target=target(T_TYPED)) as second:
            assert second.world.target is not None and second.world.target.lon_deg == pytest.approx(T_TYPED[1])
            said = [r.getMessage() for r in caplog.records]
            line = next(m for m in said if "NOT restored" in m)
            assert "target 47.400000,8.940000 from --target" in line and "47.400000,10.500000" in line
            assert any("restored the threat picture of the last run" in m for m in said)
            host, port = second.listen_link.local_address
            capsys.readouterr()
            assert main(args(f"udpout:{host}:{port}", key, "status", "--json")) == 0
            j = json.loads(capsys.readouterr().out)
            assert j["target"]["origin"] == "--target"
            assert j["target"]["saved_not_used"] == {"lat_deg": pytest.approx(T_SAVED[0]),
                                                     "lon_deg": pytest.approx(T_SAVED[1])}
            assert main(args(f"udpout:{host}:{port}", key, "status")) == 0
            assert "the last run's target 47.400000, 10.500000 was NOT restored" in capsys.readouterr().out
    # without --target, the saved target is restored, and said to be
    with Bridge(config, no_vehicle(), "udpin:127.0.0.1:0") as third:
        assert third.world.target is not None and third.world.target.lon_deg == pytest.approx(T_TYPED[1])
        host, port = third.listen_link.local_address
        capsys.readouterr()
        assert main(args(f"udpout:{host}:{port}", key, "status", "--json")) == 0
        assert json.loads(capsys.readouterr().out)["target"]["origin"] == "restored"


def test_a_second_bridge_on_a_busy_port_fails_before_it_says_it_restored_anything(
        bridge: tuple[Bridge, str], key: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from lavlink.bridge.persist import WorldFile
    from lavlink.bridge.world import Target, World

    first, _ = bridge
    port = first.listen_link.local_address[1]
    other = signed_config(key, tmp_path / "other")
    WorldFile(tmp_path / "other" / "world.json").save(World(), {0: Target(*T_SAVED, 120.0, 300.0)},
                                                       0.0, time.time())      # a picture to restore
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="lavlink"):
        with pytest.raises(LinkError, match="already in use"):
            Bridge(other, no_vehicle(), f"udpin:127.0.0.1:{port}").start()
    assert not any("restored" in r.getMessage() for r in caplog.records)


# --- 2. status --watch and a bridge that stops ---------------------------------------------------

def test_watch_marks_the_figures_of_a_silent_bridge_stale_within_about_3_s(key: Path, tmp_path: Path) -> None:
    b = Bridge(signed_config(key, tmp_path / "state"), no_vehicle(), "udpin:127.0.0.1:0", target=target(T_TYPED)).start()
    host, port = b.listen_link.local_address
    proc = lavlink(*args(f"udpout:{host}:{port}", key, "status", "--watch", "--interval", "0.5"))
    try:
        assert proc.stdout is not None
        lines: list[str] = []
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not any(ln.startswith("plan ") for ln in lines):
            lines.append(proc.stdout.readline())
        stopped = time.monotonic()
        b.stop()
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if "STALE: the bridge has been silent for" in line:
                break
            assert "heartbeat" not in line or time.monotonic() - stopped < 2.5, line   # never old figures as current
        else:
            pytest.fail("no STALE line")
        assert time.monotonic() - stopped < 4.0
        marked = [proc.stdout.readline() for _ in range(3)]              # every old line is marked
        assert all(ln.startswith("stale | ") for ln in marked) and any("stale | bridge " in ln for ln in marked)
        proc.send_signal(signal.SIGINT)                                   # Ctrl-C ends a watch: exit 0
        code, _, err = finish(proc)
        assert code == 0 and "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
        b.stop()


def test_ctrl_c_on_a_watch_that_never_got_an_answer_exits_1_with_the_reason(key: Path) -> None:
    proc = lavlink(*args(f"udpout:127.0.0.1:{free_udp_port()}", key, "status", "--watch"))
    assert proc.stdout is not None
    assert "nothing listens on that port" in proc.stdout.readline()     # the watch has begun (and goes on)
    proc.send_signal(signal.SIGINT)
    code, _, err = finish(proc)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and "nothing listens on that port" in lines[0], err


# --- 5. no bridge, another key -------------------------------------------------------------------

def test_every_operator_command_against_no_bridge_exits_1_within_3_s_with_one_line(
        key: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    closed = f"udpout:127.0.0.1:{free_udp_port()}"
    threats = tmp_path / "t.csv"
    threats.write_text("id,lat,lon,radius_m\n1,47.4,8.6,500\n")
    for words in (["threat", "add", "1", "47.4", "8.6", "500"], ["threat", "move", "1", "47.4", "8.6"],
                  ["threat", "remove", "1"], ["threat", "clear"], ["threat", "list"], ["threat", "list", "--json"],
                  ["threat", "load", str(threats)], ["target", "47.4", "8.6"], ["status"], ["status", "--json"],
                  ["status", "--watch", "--count", "1"]):
        started = time.monotonic()
        assert main(args(closed, key, *words)) == 1, words
        assert time.monotonic() - started < 3.0, words
        out, err = capsys.readouterr()
        assert out == "" and len(err.strip().splitlines()) == 1 and "connection refused" in err, (words, err)
    # the installed command (its start-up time is measured in the notes, not asserted here)
    code, out, err = finish(lavlink(*args(closed, key, "threat", "add", "1", "47.4", "8.6", "500")))
    assert code == 1 and out == "" and len(err.strip().splitlines()) == 1 and "connection refused" in err


def test_another_key_is_named_when_the_bridges_frames_show_it_and_suspected_when_they_cannot(
        bridge: tuple[Bridge, str], key: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    b, connect = bridge
    wrong = tmp_path / "wrong.key"
    generate_key(wrong)
    # a signed bridge answers nobody whose frames fail its key: silence, but something listens there
    started = time.monotonic()
    assert main(args(connect, wrong, "threat", "list")) == 1
    assert time.monotonic() - started < 3.0
    err = capsys.readouterr().err
    assert "something listens there but ignores us" in err and "is --key the bridge's key?" in err
    assert b.snapshot().signing["listen"].wrong_key >= 1
    # a bridge that sends to us (our address in its security.gcs_addresses): its frames fail our key
    port = free_udp_port()
    config = signed_config(key, tmp_path / "pinned", gcs_addresses=(f"127.0.0.1:{port}",))
    with Bridge(config, no_vehicle(), "udpin:127.0.0.1:0"):
        started = time.monotonic()
        assert main(args(f"udpin:127.0.0.1:{port}", wrong, "status")) == 1
        assert time.monotonic() - started < 3.0
        err = capsys.readouterr().err
        assert "answers, but its frames are signed with another key" in err and len(err.strip().splitlines()) == 1


# --- 6. Ctrl-C and closed pipes ------------------------------------------------------------------

def _interrupted_inside_a_queue_wait() -> None:
    """What Ctrl-C does to ``queue.Queue.get`` when it lands while the wait takes its lock again: the
    ``with`` block's exit releases a lock it does not hold (the traceback of the field)."""
    waiting: queue.Queue[int] = queue.Queue()
    with waiting.not_empty:
        waiting.mutex.release()           # the wait let the lock go ...
        raise KeyboardInterrupt           # ... and Ctrl-C came before it had it again


def test_a_ctrl_c_that_lands_in_a_locks_wait_ends_in_the_one_line_of_any_ctrl_c(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(RuntimeError, match="release unlocked lock") as raised:
        _interrupted_inside_a_queue_wait()
    assert isinstance(raised.value.__context__, KeyboardInterrupt)     # the shape main() must recognise
    monkeypatch.setattr(cli, "_main", lambda words: _interrupted_inside_a_queue_wait())
    assert main(["status"]) == 130
    assert capsys.readouterr().err == "lavlink: interrupted\n"
    # an error of our own, with no Ctrl-C behind it, is still a traceback for a bug report
    monkeypatch.setattr(cli, "_main", lambda words: threading.Lock().release())
    with pytest.raises(RuntimeError, match="release unlocked lock"):
        main(["status"])


class _AnswersOnceThenInterrupted:
    """A bridge client for the watch: one status answer, then Ctrl-C inside the wait for the next."""
    url = "udpout:127.0.0.1:9"

    def __init__(self, first: object) -> None:
        self._first = first

    def retry(self) -> None:
        pass

    def status(self, timeout_s: float) -> object:
        if self._first is None:
            _interrupted_inside_a_queue_wait()
        first, self._first = self._first, None
        return first


def test_a_watch_ended_by_a_ctrl_c_inside_a_locks_wait_ends_as_after_any_ctrl_c(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from lavlink.operator import view

    shown = iter(["first answer", "second answer"])
    monkeypatch.setattr(view, "status_text", lambda info, connect: next(shown))
    assert view.watch(_AnswersOnceThenInterrupted(first=object()), 0.0, 1.0) == 0    # it had answered
    out = capsys.readouterr().out
    assert "first answer" in out and "second answer" not in out

def test_ctrl_c_during_a_wait_and_a_closed_pipe_end_in_one_line_without_a_traceback(
        bridge: tuple[Bridge, str], key: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:     # listens, never answers
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        for words in (["threat", "add", "1", "47.4", "8.6", "500"], ["status"]):   # commands, requests
            silent.setblocking(False)
            while True:                       # what an earlier command sent is not this one's
                try:
                    silent.recv(4096)
                except BlockingIOError:
                    break
            silent.settimeout(15.0)
            proc = lavlink(*args(f"udpout:127.0.0.1:{port}", key, *words))
            silent.recv(4096)                 # its first datagram: it is waiting for an answer now
            proc.send_signal(signal.SIGINT)
            code, _, err = finish(proc)
            assert code == 130 and err.strip() == "lavlink: interrupted", (words, err)
    _, connect = bridge
    for words in (["status"], ["--help"]):
        read, write = os.pipe()
        os.close(read)                                                       # `| head` that already left
        proc = lavlink(*(args(connect, key, *words) if words != ["--help"] else words), stdout=write)
        os.close(write)
        code, _, err = finish(proc)
        assert code in ((0, 141) if words == ["--help"] else (141,)), (words, code, err)
        assert "Traceback" not in err and "Broken pipe" not in err and "BrokenPipe" not in err, (words, err)


# --- 7. threat files without ids -------------------------------------------------------------------

def test_geojson_features_without_ids_get_new_ids_and_never_overwrite_the_operators(
        bridge: tuple[Bridge, str], key: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    b, connect = bridge
    assert main(args(connect, key, "threat", "add", "1", "47.41", "8.61", "700")) == 0
    path = tmp_path / "t.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [8.70, 47.45]}, "properties": {"radius_m": 900}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [8.80, 47.46]}, "properties": {"radius": 400}}]}))
    capsys.readouterr()
    assert main(args(connect, key, "threat", "load", str(path))) == 0
    out = capsys.readouterr().out
    assert "2 threats without an id get new ids 2, 3" in out
    one = b.world.threat("lav:255:1")
    assert one is not None and (one.lat_deg, one.radius_m) == (pytest.approx(47.41), 700.0)    # untouched
    assert b.world.threat("lav:255:2") is not None and b.world.threat("lav:255:3") is not None
