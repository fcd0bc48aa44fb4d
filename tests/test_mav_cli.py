"""``lavlink mission upload|download|clear`` against the SITL vehicle, and the WPL files it reads."""

from __future__ import annotations

from pathlib import Path

import pytest

from lavlink.cli import main
from lavlink.mavlink.items import MissionItem, MissionType, WplError, format_wpl, parse_wpl, read_wpl, same_mission, write_wpl
from sim.vehicle import SitlVehicle, VehicleOptions

HOME = VehicleOptions().home


def waypoints(tmp_path: Path, n: int = 4) -> tuple[Path, list[MissionItem]]:
    lat, lon, _ = HOME
    items = [MissionItem.waypoint(0, lat, lon, 0.0)] + [MissionItem.waypoint(i, lat + 0.001 * i, lon - 0.001 * i, 80.0 + i) for i in range(1, n)]
    items.append(MissionItem.loiter(n, lat + 0.005, lon, 90.0, 150.0))
    path = tmp_path / "plan.waypoints"
    write_wpl(path, items)
    return path, items


def test_wpl_round_trip_and_mavwp_reads_it(tmp_path: Path) -> None:
    path, items = waypoints(tmp_path)
    assert read_wpl(path) == tuple(items)
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(items)
    wp = loader.wp(1)
    assert (wp.frame, wp.command) == (3, 16) and wp.x == pytest.approx(items[1].lat_deg, abs=1e-7)
    # and what mavwp writes, we read
    loader.save(str(tmp_path / "mavwp.waypoints"))
    assert same_mission(read_wpl(tmp_path / "mavwp.waypoints"), items)
    assert parse_wpl(format_wpl(items), MissionType.FENCE)[0].mission_type is MissionType.FENCE
    with pytest.raises(WplError):
        parse_wpl("not a waypoint file\n")
    with pytest.raises(WplError):
        parse_wpl("QGC WPL 110\n0\t1\t2\n")


def test_mission_cli_upload_download_clear(sitl_vehicle: SitlVehicle, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, items = waypoints(tmp_path)
    url = sitl_vehicle.url
    assert main(["mission", "upload", str(path), "--connect", url, "--set-current", "2"]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == "ACCEPTED"
    assert same_mission(sitl_vehicle.mission()[1:], items[1:]) and sitl_vehicle.current_seq() == 2
    out = tmp_path / "down.waypoints"
    assert main(["mission", "download", "--connect", url, "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == "ACCEPTED"
    assert same_mission(read_wpl(out), sitl_vehicle.mission())
    assert main(["mission", "download", "--connect", url]) == 0
    captured = capsys.readouterr()
    assert same_mission(parse_wpl(captured.out), sitl_vehicle.mission()) and captured.err.strip().endswith("ACCEPTED")
    assert main(["mission", "clear", "--connect", url]) == 0
    assert capsys.readouterr().out.strip() == "ACCEPTED" and sitl_vehicle.mission() == ()


@pytest.mark.sitl(speedup=10.0, capacity=3)
def test_mission_cli_reports_failures(sitl_vehicle: SitlVehicle, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, _ = waypoints(tmp_path)
    assert main(["mission", "upload", str(path), "--connect", sitl_vehicle.url]) == 1
    assert capsys.readouterr().out.strip() == "NO_SPACE"
    # nobody at the far end: a clear TIMEOUT, quickly with short timeouts
    assert main(["mission", "clear", "--connect", "udpout:127.0.0.1:9", "--timeout", "0.05", "--retries", "1", "--target-system", "3"]) == 1
    assert capsys.readouterr().out.strip() == "TIMEOUT"
    assert main(["mission", "upload", str(tmp_path / "missing.waypoints"), "--connect", sitl_vehicle.url]) == 2
