"""``lavlink mission upload|download|clear`` against the SITL vehicle, and the WPL files it reads."""

from __future__ import annotations

from pathlib import Path

import pytest

from lavlink.cli import main
from lavlink.mavlink.items import MissionItem, MissionType, WplError, format_wpl, parse_wpl, read_wpl, same_mission, write_wpl
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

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


@pytest.mark.sitl(speedup=1.0, autopilot="ardupilot")
def test_download_then_upload_of_the_same_file_on_ardupilot(sitl_vehicle: SitlVehicle, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """ArduPilot reports frames 3 and 0 inside MISSION_ITEM_INT; the file holds degrees for every
    global frame, and uploading it back gives the same mission (at real-time pacing)."""
    path, items = waypoints(tmp_path)
    url = sitl_vehicle.url
    assert main(["mission", "upload", str(path), "--connect", url]) == 0
    down = tmp_path / "down.waypoints"
    assert main(["mission", "download", "--connect", url, "-o", str(down)]) == 0
    rows = [line.split("\t") for line in down.read_text().splitlines()[1:]]
    assert [r[2] for r in rows] == ["0"] + ["3"] * (len(items) - 1)           # ArduPilot's frame codes
    assert all(-90 <= float(r[8]) <= 90 and -180 <= float(r[9]) <= 180 for r in rows)   # degrees, not degE7
    before = sitl_vehicle.mission()
    assert main(["mission", "upload", str(down), "--connect", url]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == "ACCEPTED"
    assert same_mission(sitl_vehicle.mission(), before)


@pytest.mark.parametrize("row,problem", [
    ("1\t0\t3\t16\t0\t0\t0\t0\tnan\t8.5\t100\t1", "line 3"),
    ("1\t0\t3\t16\t0\t0\t0\t0\t47.4\t8.5\tinf\t1", "line 3"),
    ("1\t0\t0\t16\t0\t0\t0\t0\t474343790\t85455940\t100\t1", "not a latitude"),       # degE7 in degree columns
    ("1\t0\t3\t16\t0\t0\t0\t0\t47.4\t188.5\t100\t1", "not a latitude"),
    ("1\t0\t3\t16\t0\t0\t0\t0\t47.4\t8.5\t90000\t1", "altitude"),
    ("5\t0\t3\t16\t0\t0\t0\t0\t47.4\t8.5\t100\t1", "expected 1"),
])
def test_a_bad_row_is_exit_2_naming_it_and_nothing_is_sent(tmp_path: Path, row: str, problem: str,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    path = tmp_path / "bad.waypoints"
    path.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.4\t8.5\t488\t1\n" + row + "\n")
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.setblocking(False)
    try:
        port = vehicle.getsockname()[1]
        assert main(["mission", "upload", str(path), "--connect", f"udpout:127.0.0.1:{port}"]) == 2
        err = capsys.readouterr().err
        assert str(path) in err and problem in err and len(err.strip().splitlines()) == 1
        with pytest.raises(BlockingIOError):
            vehicle.recv(1024)                 # not a byte went out
    finally:
        vehicle.close()


def test_negative_latitudes_as_their_own_word() -> None:
    from lavlink.cli import build_parser
    from lavlink.foundations.argv import join_option_values

    args = build_parser().parse_args(join_option_values(
        ["bridge", "--vehicle", "udpout:127.0.0.1:5760", "--listen", "udpin:127.0.0.1:0", "--target", "-35.3,149.2"]))
    assert args.target == (-35.3, 149.2)
    args = build_parser().parse_args(join_option_values(["replay", "x.tlog", "--target", "-35.36,-149.16"]))
    assert args.target == (-35.36, -149.16)
    from lavlink_sim.vehicle import _home

    assert _home("-35.363261,149.165230,584") == (-35.363261, 149.16523, 584.0)
