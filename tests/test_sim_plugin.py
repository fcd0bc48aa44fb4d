"""The pytest plugin, as somebody else's test suite would use it (the README example)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]
pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

README_EXAMPLE = '''
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink

def test_upload(sitl_vehicle):
    with MavLink(sitl_vehicle.url) as link:
        items = [MissionItem.waypoint(i, 47.40 + 0.001 * i, 8.55, 100.0) for i in range(5)]
        assert MissionLink(link).upload(items).result.name == "ACCEPTED"
    assert len(sitl_vehicle.mission()) == 5
'''


def test_plugin_fixture_from_an_outside_test_file(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_outside=README_EXAMPLE)
    result = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", timeout=120)
    result.assert_outcomes(passed=1)


def test_plugin_marker_options_reach_the_vehicle(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(
        test_marker='''
import pytest

@pytest.mark.sitl(autopilot="px4", sysid=9, speedup=3.0)
def test_options(sitl_vehicle):
    assert sitl_vehicle.options.sysid == 9 and sitl_vehicle.options.autopilot == "px4"
    assert sitl_vehicle.running and sitl_vehicle.url.startswith("udpout:127.0.0.1:")
'''
    )
    result = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", timeout=120)
    result.assert_outcomes(passed=1)


def test_plugin_import_is_cheap() -> None:
    code = "import sys, lavlink.testing.plugin; print(any(m.startswith(('pymavlink', 'sim', 'numpy', 'mavsdk')) for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "False"


def test_sitl_tlog_reads_with_pymavlink_mavlogdump(tmp_path: Path) -> None:
    """An independent reader of the vehicle's tlog: pymavlink's mavlogdump tool."""
    from lavlink.mavlink.items import MissionItem
    from lavlink.mavlink.link import MavLink
    from lavlink.mavlink.operations import MissionLink
    from lavlink.replay.tlog_reader import TlogReader
    from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

    log = tmp_path / "sitl.tlog"
    with SitlVehicle(VehicleOptions(speedup=10.0, log=log)) as vehicle, MavLink(vehicle.url) as link:
        assert link.wait_heartbeat(5.0) is not None
        assert MissionLink(link).upload([MissionItem.waypoint(i, 47.4, 8.5 + 0.001 * i, 90.0) for i in range(3)]).result.name == "ACCEPTED"
    ours = list(TlogReader(log).messages())
    tool = Path(sys.executable).with_name("mavlogdump.py")
    out = subprocess.run(
        [sys.executable, str(tool), "--types", "MISSION_COUNT,MISSION_ITEM_INT,MISSION_ACK", str(log)],
        capture_output=True, text=True, timeout=60, check=True, env=dict(os.environ, MAVLINK20="1"),
    )
    lines = [ln for ln in out.stdout.splitlines() if "MISSION_" in ln]
    expected = [m for m in ours if m.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK")]
    assert len(lines) == len(expected) == 5 and "MISSION_COUNT" in lines[0] and "MISSION_ACK" in lines[-1]
