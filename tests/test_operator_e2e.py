"""The operator's commands against the SITL vehicle and a bridge with a signed listen link, over real
UDP on 127.0.0.1: ``lavlink threat add`` returns once the vehicle ACCEPTED an
avoiding plan, ``threat list`` shows the threat, a wrong key is refused and changes nothing,
``threat remove`` brings back the direct route, ``status --json`` has the documented fields."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.bridge.desk_runtime import local_listen_url
from lavlink.cli import main
from lavlink.foundations.settings import ConfigError
from lavlink.mavlink.signing import generate_key
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import HOME, TARGET_EN, avoids, geo, make_config, wait_until

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

THREAT_EN, THREAT_R = (10_000.0, 0.0), 2000.0      # across the straight route to TARGET_EN


@dataclass
class Signed:
    vehicle: SitlVehicle
    bridge: Bridge
    key: Path
    connect: str

    def args(self, *words: str, key: Path | None = None, timeout: float = 15.0) -> list[str]:
        return [*words, "--connect", self.connect, "--key", str(key or self.key), "--timeout", f"{timeout:g}"]

    def route_en(self) -> np.ndarray:
        good = self.bridge.last_good
        assert good is not None and good.mission is not None
        v = self.vehicle.position()
        from tests.bridge_helpers import FRAME

        pts = [FRAME.to_enu(v[0], v[1])] + [FRAME.to_enu(it.lat_deg, it.lon_deg) for it in good.mission.items[1:]]
        return np.array([[float(c) for c in p] for p in pts])


def signed_config(key: Path, **security: object) -> BridgeConfig:
    base = make_config()
    return replace(base, security=replace(base.security, sign_listen=True, key_file=str(key),
                                          state_dir=str(key.parent), **security))


@pytest.fixture
def signed(tmp_path: Path) -> Iterator[Signed]:
    key = tmp_path / "bridge.key"
    generate_key(key)
    vehicle = SitlVehicle(VehicleOptions(listen="udpin:127.0.0.1:0", home=HOME, speed_mps=30.0, speedup=5.0)).start()
    bridge = Bridge(signed_config(key, local_listen="udpin:127.0.0.1:0"), vehicle.url, "udpin:127.0.0.1:0",
                    target=TargetConfig(*geo(*TARGET_EN), 120.0, 300.0)).start()
    try:
        assert wait_until(lambda: bridge.snapshot().uploads_accepted >= 1, 10.0), "no initial plan"
        host, port = bridge.listen_link.local_address
        yield Signed(vehicle, bridge, key, f"udpout:{host}:{port}")
    finally:
        bridge.stop()
        vehicle.stop()


def lavlink(*argv: str) -> subprocess.CompletedProcess[str]:
    """The installed command, as an operator runs it."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-m", "lavlink.cli", *argv], capture_output=True, text=True, timeout=60,
                          env=env, cwd=Path(__file__).parent)


def test_threat_add_list_wrong_key_and_remove_as_an_operator_runs_them(signed: Signed, tmp_path: Path,
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    bridge = signed.bridge
    direct = bridge.last_good
    assert direct is not None and direct.mission is not None
    lat, lon = geo(*THREAT_EN)
    # add: returns after the vehicle ACCEPTED an avoiding plan, and prints that cycle
    done = lavlink("threat", "add", "1", f"{lat:.7f}", f"{lon:.7f}", f"{THREAT_R:g}",
                   *signed.args())
    assert done.returncode == 0, done.stdout + done.stderr
    good = bridge.last_good
    assert good is not None and good.mission is not None and good.job.world.threat("lav:255:1") is not None
    assert f"replan {good.job.cycle}: active" in done.stdout and "the vehicle ACCEPTED the new plan" in done.stdout
    assert "threat lav:255:1 added" in done.stdout
    assert avoids(signed.route_en(), THREAT_EN, THREAT_R)
    from lavlink.mavlink.items import same_mission

    assert same_mission(signed.vehicle.mission(), good.mission.items, home_at_seq0=True)
    # list: the bridge's picture, with its source and age
    assert main(signed.args("threat", "list", "--json")) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [(t["key"], t["radius_m"], t["expires_in_s"]) for t in listed] == [("lav:255:1", THREAT_R, None)]
    assert listed[0]["lat_deg"] == pytest.approx(lat, abs=1e-6) and listed[0]["age_s"] >= 0
    # a wrong key: refused (exit 1, saying what it may mean), and nothing changes; the bridge does
    # not even answer a sender whose frames fail its signature check
    wrong = tmp_path / "wrong.key"
    generate_key(wrong)
    cycles, threats = bridge.snapshot().cycles, bridge.world.threats
    started = time.monotonic()
    assert main(signed.args("threat", "add", "2", f"{lat:.5f}", f"{lon + 0.05:.5f}", "900", key=wrong)) == 1
    assert time.monotonic() - started < 3.0                        # not the 30 s of --timeout
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "something listens there but ignores us" in err[0] and "is --key the bridge's key?" in err[0]
    assert bridge.world.threats == threats and bridge.snapshot().cycles == cycles
    assert bridge.snapshot().signing["listen"].wrong_key >= 1
    # remove: back to the direct route
    assert main(signed.args("threat", "remove", "1")) == 0
    out = capsys.readouterr().out
    assert "threat lav:255:1 removed" in out and "the vehicle ACCEPTED the new plan" in out
    back = bridge.last_good
    assert back is not None and back.mission is not None and back.result is not None
    assert back.result.threat_cost == 0 and len(back.mission.items) == len(direct.mission.items)
    assert same_mission(signed.vehicle.mission(), back.mission.items, home_at_seq0=True)


def test_rejections_moves_loads_targets_and_expiry(signed: Signed, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    lat, lon = geo(*THREAT_EN)
    assert main(signed.args("threat", "add", "3", f"{lat}", f"{lon}", "60000")) == 1      # beyond max_radius_m
    assert "REJECTED: radius out of range: 60000 m; the bridge takes > 0 up to threats.max_radius_m = 50000 m " \
           "(RADIUS)" in capsys.readouterr().out
    assert main(signed.args("threat", "move", "9", f"{lat}", f"{lon}")) == 1
    assert "REJECTED: unknown threat id" in capsys.readouterr().out
    csv = tmp_path / "threats.csv"
    far = geo(5_000.0, -25_000.0)
    csv.write_text(f"id,lat,lon,radius_m,ttl_s\n4,{lat},{lon},1500,\n5,{far[0]},{far[1]},500,1\n")
    assert main(signed.args("threat", "load", str(csv))) == 0
    out = capsys.readouterr().out
    assert "threat lav:255:4 added" in out and "threat lav:255:5 added" in out
    assert out.count("the vehicle ACCEPTED the new plan") == 1           # one cycle carried both
    # the ttl of 5 runs out: the bridge drops it by itself
    assert wait_until(lambda: signed.bridge.world.threat("lav:255:5") is None, 5.0)
    new = geo(20_000.0, 8_000.0)
    assert main(signed.args("target", f"{new[0]}", f"{new[1]}", "--alt", "150")) == 0
    assert "target set" in capsys.readouterr().out
    good = signed.bridge.last_good
    assert good is not None and good.mission is not None
    assert good.mission.items[-1].lat_deg == pytest.approx(new[0], abs=1e-6)
    # a bad file is refused before anything is sent: one line, exit 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[[threats]]\nid = 1\nlat = 95\nlon = 8\nradius_m = 100\n")
    assert main(signed.args("threat", "load", str(bad))) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "threats[0].lat" in err[0]


def test_status_json_has_the_documented_fields_and_watch_refreshes(signed: Signed,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(signed.args("status", "--json")) == 0
    j = json.loads(capsys.readouterr().out)
    assert set(j) == {"bridge", "links", "vehicle", "target", "plan", "counts", "threats", "recent_cycles", "counters",
                      "vehicles"}
    assert [v["system"] for v in j["vehicles"]] == [1]          # a single-vehicle bridge: its one vehicle
    assert j["bridge"]["state"] == "active" and j["links"]["listen_signed"] is True
    assert j["vehicle"]["autopilot"] == "ArduPilot" and j["vehicle"]["lat_deg"] == pytest.approx(HOME[0], abs=0.1)
    assert j["plan"]["items"] >= 2 and j["counts"]["uploads_accepted"] >= 1
    assert j["recent_cycles"][0]["kind"] == "cycle" and "(initial)" in j["recent_cycles"][0]["text"]
    assert "listen good" in j["counters"]["signing"]
    assert main(signed.args("status", "--watch", "--count", "2", "--interval", "0.1")) == 0
    out = capsys.readouterr().out
    assert out.count("lavlink status (every 0.1 s") == 2 and "plan      cycle" in out


def test_the_local_unsigned_link_answers_unsigned_tools_and_must_stay_on_loopback(
        signed: Signed, capsys: pytest.CaptureFixture[str]) -> None:
    local = signed.bridge.desk.local_link
    assert local is not None
    host, port = local.local_address
    lat, lon = geo(*THREAT_EN)
    assert main(["threat", "add", "6", f"{lat}", f"{lon}", "1000", "--unsigned", "--connect",
                 f"udpout:{host}:{port}", "--timeout", "15"]) == 0
    assert "the vehicle ACCEPTED the new plan" in capsys.readouterr().out
    assert signed.bridge.world.threat("lav:255:6") is not None
    # the signed link does not take unsigned frames
    assert main(["threat", "remove", "6", "--unsigned", "--connect", signed.connect, "--timeout", "1.5"]) == 1
    assert signed.bridge.world.threat("lav:255:6") is not None
    for url in ("udpin:0.0.0.0:14561", "udpout:127.0.0.1:14561", "udpin:192.168.1.5:14561", "tcpin:127.0.0.1:1"):
        with pytest.raises(ConfigError, match="security.local_listen"):
            local_listen_url(url)
    assert local_listen_url("udpin://127.0.0.1:14561") == "udpin:127.0.0.1:14561"


def test_bad_arguments_are_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["threat", "add", "1", "47", "8"], ["threat", "add", "1", "47", "8", "-5", "--unsigned"],
                 ["threat", "add", "x", "47", "8", "5"], ["target", "47", "200", "--unsigned"],
                 ["threat", "add", "1", "47", "8", "100"], ["status", "--key", "/nonexistent/key"],
                 ["threat", "add", "1", "47", "8", "100", "--vel", "1", "--unsigned"]):
        with pytest.raises(SystemExit) as exc:
            raise SystemExit(main(argv))
        assert exc.value.code == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "error" in err[0], (argv, err)


def test_direct_layout_a_gcs_in_gcs_addresses_gets_the_bridges_reports(tmp_path: Path) -> None:
    """A GCS without the key (QGroundControl listening on its UDP port, 14550 by default) named in
    ``security.gcs_addresses``: the bridge sends it its heartbeat, STATUSTEXT and LAV_PLAN_STATUS from
    the start (signed frames parse without the key); the GCS's own unsigned frames are refused."""
    from lavlink.mavlink.link import MavLink

    key = tmp_path / "bridge.key"
    generate_key(key)
    with MavLink("udpin:127.0.0.1:0", source_system=255, source_component=190, name="qgc") as gcs, \
            SitlVehicle(VehicleOptions(listen="udpin:127.0.0.1:0", home=HOME, speed_mps=30.0, speedup=5.0)) as vehicle:
        gcs_host, gcs_port = gcs.local_address
        config = signed_config(key, gcs_addresses=(f"{gcs_host}:{gcs_port}",))
        reports = gcs.subscribe()
        with Bridge(config, vehicle.url, "udpin:127.0.0.1:0", target=TargetConfig(*geo(*TARGET_EN), 120.0, 300.0)) as bridge:
            host, port = bridge.listen_link.local_address
            assert gcs.wait_heartbeat(5.0, system=1, autopilot=False) is not None     # the bridge's, as 1/195
            lat, lon = geo(*THREAT_EN)
            assert main(["threat", "add", "8", f"{lat}", f"{lon}", "1500", "--connect", f"udpout:{host}:{port}",
                         "--key", str(key), "--timeout", "15"]) == 0

            def replan(m: object) -> bool:
                return getattr(m, "get_type", lambda: "")() == "STATUSTEXT" and b"replan" in bytes(
                    m.text.encode() if isinstance(m.text, str) else m.text)  # type: ignore[attr-defined]

            got = reports.wait(replan, 10.0)
            assert got is not None and (got.get_srcSystem(), got.get_srcComponent()) == (1, 195)
            # the GCS's heartbeats reach the bridge (it answers them) and are refused: unsigned
            assert wait_until(lambda: bridge.snapshot().signing["listen"].unsigned_rejected >= 1, 5.0)
