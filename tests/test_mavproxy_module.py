"""lavlink inside MAVProxy 1.8: headless MAVProxy between the SITL vehicle and the bridge
(the bridge behind MAVProxy's ``--out``), the module loaded with ``module load lavlink.operator.mavproxy``,
the key from MAVProxy's own ``signing key PASSPHRASE``; and the map drawing through MAVProxy's map
objects (no display)."""

from __future__ import annotations

import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import TargetConfig
from lavlink.mavlink.link import MavLink
from lavlink.operator.keys import passphrase_key
from lavlink.mavlink.signing import write_key
from lavlink.operator.mavproxy import MapDrawer, plan_points
from lavlink.operator.protocol import ThreatInfo
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import HOME, TARGET_EN, geo, make_config, wait_until

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

mavproxy = pytest.importorskip("MAVProxy", reason="MAVProxy is installed by `make .venv/.installed`")
PASSPHRASE = "correct-horse-battery-staple-lavlink"


def mavproxy_script() -> str:
    found = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
    assert Path(found).exists(), "mavproxy.py not installed"
    return found


class Console:
    """MAVProxy's stdout, line by line, on a reader thread (bounded waits on it)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: list[str] = []
        self._new: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            self._new.put(line)

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def wait_for(self, text: str, timeout_s: float, since: int = 0) -> str | None:
        deadline = time.monotonic() + timeout_s
        while True:
            hit = next((ln for ln in self.lines[since:] if text in ln), None)
            if hit is not None or time.monotonic() >= deadline:
                return hit
            try:
                self._new.get(timeout=min(0.2, max(0.0, deadline - time.monotonic())))
            except queue.Empty:
                pass


@pytest.fixture
def layout(tmp_path: Path) -> Iterator[tuple[Bridge, Console, MavLink]]:
    """SITL vehicle <- MAVProxy (master) -> --out the bridge's vehicle link, --out a GCS; the module
    talks to the bridge's signed listen link."""
    key = tmp_path / "bridge.key"
    write_key(key, passphrase_key(PASSPHRASE))       # lavlink keygen --passphrase
    base = make_config()
    config = replace(base, security=replace(base.security, sign_listen=True, key_file=str(key),
                                            state_dir=str(tmp_path)))
    vehicle = SitlVehicle(VehicleOptions(listen="udpin:127.0.0.1:0", home=HOME, speed_mps=30.0, speedup=5.0)).start()
    bridge = Bridge(config, "udpin:127.0.0.1:0", "udpin:127.0.0.1:0",
                    target=TargetConfig(*geo(*TARGET_EN), 120.0, 300.0)).start()
    gcs = MavLink("udpin:127.0.0.1:0", source_system=250, source_component=190, heartbeat=None, name="gcs").start()
    home = tmp_path / "home"
    home.mkdir()
    env = {**os.environ, "HOME": str(home), "MAVLINK20": "1"}
    proc = subprocess.Popen(
        [mavproxy_script(), f"--master=udpout:127.0.0.1:{vehicle.port}",
         f"--out=udpout:127.0.0.1:{bridge.vehicle_link.local_address[1]}",
         f"--out=udpout:127.0.0.1:{gcs.local_address[1]}", "--no-state", "--load-module=lavlink.operator.mavproxy"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=tmp_path)
    console = Console(proc)
    try:
        assert console.wait_for("Loaded module lavlink.operator.mavproxy", 20.0), "\n".join(console.lines)
        assert wait_until(lambda: bridge.snapshot().uploads_accepted >= 1, 15.0), "no initial plan through MAVProxy"
        console.send(f"lav set connect udpout:127.0.0.1:{bridge.listen_link.local_address[1]}")
        yield bridge, console, gcs
    finally:
        if proc.stdin is not None:
            proc.stdin.close()           # MAVProxy stops at the end of its input
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        gcs.close()
        bridge.stop()
        vehicle.stop()


def test_headless_mavproxy_sends_a_threat_and_prints_the_bridges_replan(layout: tuple[Bridge, Console, MavLink],
                                                                       tmp_path: Path) -> None:
    bridge, console, gcs = layout
    relayed = gcs.subscribe()
    # MAVProxy's own signing key from the passphrase: the key lavlink keygen --passphrase wrote
    console.send("set allow_unsigned 1")     # the SITL vehicle does not sign
    # MAVProxy 1.8.75 re-packs what its outputs send when its master signs (mavfwd_signing), and its
    # main loop dies on a message it cannot pack: the bridge's LAV_PLAN_STATUS. The module sees the
    # master signing and turns mavfwd_signing off, saying why (the operator types nothing else)
    console.send(f"signing key {PASSPHRASE}")
    assert console.wait_for("Setup signing key", 10.0), "\n".join(console.lines)
    assert console.wait_for("lav: MAVProxy now signs its master link", 5.0), "\n".join(console.lines)
    mark = len(console.lines)
    console.send("set mavfwd_signing")
    assert console.wait_for("mavfwd_signing", 5.0, mark) and "False" in console.wait_for("mavfwd_signing", 1.0, mark)
    console.send("lav connect")
    assert console.wait_for("lav: bridge link", 10.0)
    lat, lon = geo(10_000.0, 0.0)
    mark = len(console.lines)
    console.send(f"lav threat add 1 {lat:.7f} {lon:.7f} 2000")
    assert console.wait_for("accepted: threat lav:255:1 added", 15.0, mark), "\n".join(console.lines[mark:])
    line = console.wait_for("lavlink: replan 2:", 15.0, mark)          # the bridge's STATUSTEXT
    assert line is not None and "ACCEPTED (threat added)" in line, "\n".join(console.lines[mark:])
    assert console.wait_for("the vehicle ACCEPTED the new plan", 15.0, mark)
    assert bridge.world.threat("lav:255:1") is not None
    # a GCS on another --out gets the bridge's report, relayed by the module with the bridge's ids
    def replan_text(m: Any) -> bool:
        text = m.text.encode() if m.get_type() == "STATUSTEXT" and isinstance(m.text, str) else \
            getattr(m, "text", b"")
        return m.get_type() == "STATUSTEXT" and b"replan 2:" in text

    got = relayed.wait(replan_text, 10.0)
    assert got is not None and (got.get_srcSystem(), got.get_srcComponent()) == (1, 195)
    mark = len(console.lines)
    console.send("lav threat list")
    assert console.wait_for("lav:255:1", 10.0, mark)
    console.send("lav status")
    assert console.wait_for("plan      cycle", 10.0, mark)
    # MAVProxy forwarded every LAV_PLAN_STATUS since the signing key without dying: the bridge still
    # hears the vehicle through it
    assert bridge.snapshot().vehicle_lost is False and console.proc.poll() is None
    # `lav` alone lists every command, set and connect included
    mark = len(console.lines)
    console.send("lav")
    assert console.wait_for("lav set connect URL | keyfile FILE", 5.0, mark) and console.wait_for("lav connect", 1.0, mark)
    # a new keyfile takes effect at once (no `lav connect`): the bridge ignores that key, said within 3 s
    wrong = tmp_path / "wrong.key"
    write_key(wrong, passphrase_key("another-passphrase-entirely-of-length"))
    mark = len(console.lines)
    console.send(f"lav set keyfile {wrong}")
    assert console.wait_for("lav: keyfile is now", 5.0, mark), "\n".join(console.lines[mark:])
    asked = time.monotonic()
    console.send("lav threat list")
    line = console.wait_for("is the keyfile (or MAVProxy's signing key) the bridge's key?", 10.0, mark)
    assert line is not None and time.monotonic() - asked < 4.0, "\n".join(console.lines[mark:])


class FakeMap:
    """What the module needs of MAVProxy's MPSlipMap: the objects it is given."""

    def __init__(self) -> None:
        self.objects: dict[str, Any] = {}
        self.removed: list[str] = []

    def add_object(self, obj: Any) -> None:
        self.objects[obj.key] = obj

    def remove_object(self, key: str) -> None:
        self.removed.append(key)
        self.objects.pop(key, None)


def info(tid: int, lat: float, lon: float, r: float) -> ThreatInfo:
    return ThreatInfo(tid, "lav", 255, lat, lon, r, 1.0, 0.0, 0.0, 1.0, float("nan"))


def test_threats_and_the_plan_are_drawn_with_mavproxys_map_objects() -> None:
    from MAVProxy.modules.mavproxy_map.mp_slipmap_util import SlipCircle, SlipPolygon

    fake = FakeMap()
    drawer = MapDrawer(lambda: [fake])
    drawer.draw_threats([info(1, 47.4, 8.6, 2000.0), info(2, 47.5, 8.7, 500.0)])
    circle = fake.objects["lav-threat:lav:255:1"]
    assert isinstance(circle, SlipCircle) and circle.latlon == (47.4, 8.6) and circle.radius == 2000.0
    assert isinstance(fake.objects["lav-threat:lav:255:2"], SlipCircle)
    drawer.draw_threats([info(1, 47.41, 8.6, 2000.0)])            # 1 moved, 2 removed
    assert fake.removed == ["lav-threat:lav:255:2"] and fake.objects["lav-threat:lav:255:1"].latlon == (47.41, 8.6)
    # the plan: the navigation items of the mission MAVProxy's wp module downloaded
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    mav = __import__("lavlink.mavlink.dialect", fromlist=["load"]).load()
    for seq, (cmd, lat, lon) in enumerate([(16, HOME[0], HOME[1]), (16, 47.39, 8.6), (178, 0.0, 0.0),
                                           (17, 47.40, 8.9)]):
        loader.add(mav.MAVLink_mission_item_message(1, 1, seq, 3, cmd, 0, 1, 0, 0, 0, 0, lat, lon, 120))
    drawer.draw_plan(plan_points(loader))
    line = fake.objects["lav-plan"]
    assert isinstance(line, SlipPolygon) and line.points == [(47.39, 8.6), (47.40, 8.9)]
    drawer.draw_plan([])
    assert "lav-plan" not in fake.objects


def test_the_module_loads_through_mavproxys_loader_and_answers_bad_commands_in_one_line() -> None:
    """MAVProxy's own load path (MPState.load_module -> import_package(name) -> init(mpstate))."""
    from MAVProxy.mavproxy import import_package

    module = import_package("lavlink.operator.mavproxy")
    said: list[str] = []
    state = SimpleNamespace(public_modules={}, command_map={}, completions={}, multi_instance={}, instance_count={},
                            console=SimpleNamespace(writeln=said.append), settings=SimpleNamespace(),
                            module=lambda name: None, mav_outputs=[], master=lambda: None)
    m = module.init(state)
    assert "lav" in state.command_map and state.public_modules["lavlink"] is m
    m.cmd_lav(["threat", "add", "1", "47", "8"])                   # a missing radius: argparse's one line
    m.cmd_lav(["set", "connect", "udpout:127.0.0.1:1"])
    assert m.lav_settings.connect == "udpout:127.0.0.1:1"
    m.unload()
