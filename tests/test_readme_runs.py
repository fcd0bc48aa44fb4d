"""The README's operator's quick start and CLI tour, run as written.

Each ``sh`` block of the two sections is read from README.md and run line by line with bash, in a
folder that looks like a clone (``configs``, ``sim`` and ``tests/data`` beside it), against lavlink's
SITL vehicle. What a reader types stays as written, with two changes a test must make: the
documented ports (14550, 14551, 14560, 14570) become free ephemeral ports, and ``0.0.0.0`` and
``GCS_HOST`` become 127.0.0.1 (tests talk to 127.0.0.1 only).

- A line ending in ``&``, and ``lavlink bridge`` and ``mavproxy.py`` (which run until Ctrl-C, "the
  rest in another terminal"), run in the background until their block ends; the next line waits
  until they are up (the vehicle's "listening", the bridge's first replan, MAVProxy's "online").
- ``status --watch`` runs until its first refresh and is then ended with Ctrl-C, as a reader would.
- ``MAV>`` lines are typed into MAVProxy; the lines after them that start with ``lav:`` or
  ``lavlink:`` are the output the README promises, checked by their first words.
- The operator's commands find the bridge on the documented port by default; the test points that
  default at the bridge's port with ``LAVLINK_CONNECT`` (which an operator uses the same way).
- ``pip install lavlink`` is not run: the test runs in the environment that command makes (a
  package index and a second install are no part of a test).
- A block that needs a vehicle it does not start itself (behind MAVProxy) is given one.

Every command must exit 0 without a traceback; the bridge and MAVProxy must end cleanly on Ctrl-C.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from lavlink.foundations.polling import wait_until

pytestmark = pytest.mark.e2e   # child processes, real UDP on 127.0.0.1, the SITL vehicle

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PASSPHRASE = "correct-horse-battery-staple-readme"       # "type ONE long word"
PORTS = re.compile(r"\b14[5-9]\d\d\b")
UP_S = 40.0                                            # bound on a background process coming up


def section_blocks(heading: str) -> list[list[str]]:
    """The ``sh`` blocks under ``## heading``, each as its lines."""
    text = README.read_text()
    start = text.index(f"## {heading}\n")
    end = text.find("\n## ", start + 1)
    body = text[start:end if end >= 0 else len(text)]
    return [b.splitlines() for b in re.findall(r"```sh\n(.*?)```", body, re.S)]


def logical_lines(lines: list[str]) -> list[str]:
    """Lines with their ``\\`` continuations joined."""
    out: list[str] = []
    for line in lines:
        if out and out[-1].endswith("\\"):
            out[-1] = out[-1][:-1] + " " + line.strip()
        else:
            out.append(line.rstrip())
    return out


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Output:
    """A child's stdout and stderr, line by line, read on threads (bounded waits on them)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: list[str] = []
        self._lock = threading.Lock()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream: object) -> None:
        for line in stream:  # type: ignore[attr-defined]
            with self._lock:
                self.lines.append(line.rstrip("\n"))

    def text(self) -> str:
        with self._lock:
            return "\n".join(self.lines)

    def wait_for(self, words: str, timeout_s: float = UP_S) -> bool:
        return wait_until(lambda: words in self.text() or self.proc.poll() is not None, timeout_s) and words in self.text()


@dataclass
class Session:
    """One reader's shell: a folder like a clone, the venv's commands first on PATH."""

    folder: Path
    ports: dict[str, str]
    env: dict[str, str]
    background: list[tuple[str, Output]] = field(default_factory=list)
    mavproxy: Output | None = None
    timings: list[tuple[float, str]] = field(default_factory=list)    # seconds per line (shown with -s)

    def line(self, text: str) -> str:
        text = PORTS.sub(lambda m: self.ports.setdefault(m.group(0), str(free_port(socket.SOCK_DGRAM))), text)
        return text.replace("0.0.0.0", "127.0.0.1").replace("GCS_HOST", "127.0.0.1")

    def start(self, text: str) -> Output:
        proc = subprocess.Popen(["bash", "-c", f"exec {text}"], cwd=self.folder, env=self.env, text=True,
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)
        out = Output(proc)
        self.background.append((text, out))
        return out

    def run(self, text: str) -> subprocess.CompletedProcess[str]:
        stdin = f"{PASSPHRASE}\n" if "--passphrase" in text else ""
        done = subprocess.run(["bash", "-c", text], cwd=self.folder, env=self.env, text=True, input=stdin,
                              capture_output=True, timeout=180)
        assert done.returncode == 0 and "Traceback" not in done.stderr, (text, done.stdout, done.stderr)
        return done

    def watch(self, text: str) -> str:
        """``status --watch``: its first refresh, then Ctrl-C."""
        proc = subprocess.Popen(["bash", "-c", f"exec {text}"], cwd=self.folder, env=self.env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        out = Output(proc)
        assert out.wait_for("plan      cycle", 30.0), (text, out.text())
        proc.send_signal(signal.SIGINT)
        # how fast Ctrl-C ends it is test_operator_trust's: here only that it ends cleanly
        assert proc.wait(timeout=30) == 0 and "Traceback" not in out.text(), (text, out.text())
        return out.text()

    def stop(self) -> None:
        """Ctrl-C to every background process, newest first; each must end cleanly."""
        failures = []
        for text, out in reversed(self.background):
            proc = out.proc
            if proc.poll() is None:
                if proc.stdin is not None and text.startswith("mavproxy.py"):
                    proc.stdin.close()           # MAVProxy ends at the end of its input
                else:
                    proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
                    failures.append(f"{text}: did not stop")
            if "Traceback" in out.text():
                failures.append(f"{text}: {out.text()[-2000:]}")
            if text.startswith("lavlink bridge") and proc.returncode != 0:
                failures.append(f"{text}: exit {proc.returncode}: {out.text()[-2000:]}")
        self.background.clear()
        self.mavproxy = None
        assert not failures, failures


@pytest.fixture
def session(tmp_path: Path) -> Iterator[Session]:
    folder = tmp_path / "clone"
    folder.mkdir()
    for name in ("configs", "sim"):
        (folder / name).symlink_to(ROOT / name)
    (folder / "tests").mkdir()
    (folder / "tests" / "data").symlink_to(ROOT / "tests" / "data")
    home = tmp_path / "home"
    home.mkdir()
    venv_bin = str(Path(sys.executable).parent)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(PATH=f"{venv_bin}:{env.get('PATH', '')}", HOME=str(home), MAVLINK20="1")
    s = Session(folder, {}, env)
    env["LAVLINK_CONNECT"] = s.line("udpout:127.0.0.1:14560")      # the documented port, as mapped
    try:
        yield s
    finally:
        print("".join(f"\n{t:6.1f} s  {line[:100]}" for t, line in s.timings))
        s.stop()


def play(session: Session, lines: list[str]) -> dict[str, str]:
    """Run one block as a reader would; returns what each command printed (by its line)."""
    printed: dict[str, str] = {}
    expected: list[str] = []
    for raw in logical_lines(lines):
        line = re.sub(r"\s+#.*$", "", raw.strip())          # a trailing comment is the reader's
        if not line or line.startswith("#"):
            continue
        if line.startswith("pip install"):
            continue        # see the module's docstring
        text = session.line(line)
        started = time.monotonic()
        if text.startswith("MAV> "):
            assert session.mavproxy is not None and session.mavproxy.proc.stdin is not None
            session.mavproxy.proc.stdin.write(text[len("MAV> "):] + "\n")
            session.mavproxy.proc.stdin.flush()
            continue
        if text.startswith(("lav:", "lavlink:")):
            # the promised line's first words; its figures (the cycle number among them) may differ
            expected.append(r"\s+".join(r"\S+" if any(c.isdigit() for c in w) else re.escape(w)
                                        for w in text.split()[:4]))
            continue
        background = text.endswith("&") or text.startswith(("lavlink bridge", "mavproxy.py"))
        if background:
            out = session.start(text.rstrip(" &"))
            if "sim.vehicle" in text:
                assert out.wait_for("listening"), out.text()
            elif text.startswith("lavlink bridge"):
                assert out.wait_for("replan 1:") and wait_until(lambda: "ACCEPTED" in out.text(), 10.0), out.text()
            else:
                session.mavproxy = out
                assert out.wait_for("online system"), out.text()
            session.timings.append((time.monotonic() - started, line))
            continue
        printed[line] = session.watch(text) if "status --watch" in text else session.run(text).stdout
        session.timings.append((time.monotonic() - started, line))
    if expected:
        console = session.mavproxy
        assert console is not None
        for words in expected:
            assert wait_until(lambda: re.search(words, console.text()) is not None, 30.0), \
                (words, console.text()[-3000:])
    return printed


def test_the_quick_start_beside_qgroundcontrol_runs_as_written(session: Session) -> None:
    prelude, beside, _behind = section_blocks("Operator's quick start")
    play(session, prelude)
    printed = play(session, beside)
    added = next(out for line, out in printed.items() if "threat add" in line)
    assert "accepted: threat lav:255:1 added" in added and "the vehicle ACCEPTED the new plan" in added
    assert "lav:255:1" in next(out for line, out in printed.items() if "threat list" in line)
    assert "threat lav:255:1 removed" in next(out for line, out in printed.items() if "threat remove" in line)
    bridge = session.background[-1][1].text()
    assert "target 47.400000,8.940000 from --target" in bridge and "state files" in bridge


def test_the_quick_start_behind_mavproxy_runs_as_written(session: Session) -> None:
    from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

    prelude, _beside, behind = section_blocks("Operator's quick start")
    play(session, prelude)
    port = int(session.line("14570"))
    with SitlVehicle(VehicleOptions(listen=f"udpin:127.0.0.1:{port}", speedup=10.0)):   # the block's autopilot
        play(session, behind)
        session.stop()


def test_the_cli_tour_runs_as_written(session: Session) -> None:
    (tour,) = section_blocks("A tour of the CLI")
    printed = play(session, tour)
    assert (session.folder / "plan.png").exists() and (session.folder / "vehicle.waypoints").exists()
    assert "accepted: threat lav:255:1 added" in next(out for line, out in printed.items() if "threat add" in line)
    assert (session.folder / "replay-out" / "summary.md").exists()
    session.stop()
    assert (session.folder / "flight.tlog").stat().st_size > 0
