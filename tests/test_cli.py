"""``lavlink plan`` as a user runs it: JSON, plot, mission file, and errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from pymavlink import mavwp

from lavlink.cli import main
from lavlink.plan.objective import PathObjective
from lavlink.plan.scenario import load_scenario
from tests.conftest import CONFIGS

PAPER = CONFIGS / "paper-table1.toml"


def test_plan_json_acceptance(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", str(PAPER), "--n", "20", "--seed", "1", "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out)                          # exactly one JSON object
    for key in ("method", "n", "seed", "cost", "threat_cost", "fuel_cost", "feasible", "nfev", "nit",
                "seconds", "waypoints", "bounds"):
        assert key in data
    assert data["feasible"] is True and data["cost"] <= 73.62
    assert len(data["waypoints"]) == 22 and len(data["bounds"]) == 20
    # the cost recomputed from the printed waypoints agrees with the printed one
    sc = load_scenario(PAPER)
    obj = PathObjective.build(sc.start, sc.target, sc.threats, 20)
    wp = np.array(data["waypoints"])
    assert obj(obj.frame.encode(wp)[None, :])[0] == pytest.approx(data["cost"], rel=1e-12)
    assert 0.5 * np.linalg.norm(np.diff(wp, axis=0), axis=1).sum() == pytest.approx(data["cost"])


def test_plot_and_mission_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png, wpl = tmp_path / "p.png", tmp_path / "p.waypoints"
    assert main(["plan", str(PAPER), "--n", "10", "--evals", "2000", "--plot", str(png), "--wpl", str(wpl)]) == 0
    table = capsys.readouterr().out
    assert "paper-table1" in table and "efwa-pk" in table
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(wpl)) == 12              # home, 10 waypoints, the loiter
    items = [loader.wp(i) for i in range(loader.count())]
    assert [it.command for it in items[1:]] == [16] * 10 + [17]
    assert all(it.frame == 3 and it.z == 120.0 for it in items[1:])
    sc = load_scenario(PAPER)
    assert sc.origin is not None
    # the target lies 100 km east and 100 km north of the origin, as pymap3d measures it
    e, n, _ = pymap3d.geodetic2enu(items[-1].x, items[-1].y, sc.origin.alt_m, sc.origin.lat_deg,
                                   sc.origin.lon_deg, sc.origin.alt_m)
    assert e == pytest.approx(100_000, abs=0.05) and n == pytest.approx(100_000, abs=0.05)
    assert items[0].x == sc.origin.lat_deg and items[0].y == sc.origin.lon_deg   # home = origin
    assert items[-1].param3 > 0                     # loiter radius


def test_broken_scenario_exits_2_naming_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text(PAPER.read_text().replace("radius = 14", "radius = -14", 1))
    proc = subprocess.run([sys.executable, "-m", "lavlink.cli", "plan", str(bad)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert "threats[0].radius" in proc.stderr and str(bad) in proc.stderr
    assert proc.stdout == ""


def test_mission_export_needs_an_origin(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "no-origin.toml"
    f.write_text('[scenario]\nname = "x"\nstart = [0, 0]\ntarget = [10, 0]\n')
    assert main(["plan", str(f), "--n", "3", "--evals", "100", "--wpl", str(tmp_path / "x.wp")]) == 2
    assert "scenario.origin" in capsys.readouterr().err


SMALL = '[scenario]\nname = "s"\nstart = [0, 0]\ntarget = [100, 0]\nunits_m = 1000\n' \
        'origin = { lat = 47.4, lon = 8.5, alt = 400 }\n[planner]\nn = 6\nevaluations = 300\n' \
        '[[threats]]\nposition = [50, 0]\nradius = 10\n'


@pytest.mark.parametrize("extra, edit, words", [
    (["--n", "0"], None, "--n: expected an integer 1..1000, got 0"),
    (["--wpl", "/"], None, "/: <output>: expected a file that can be written, got 'Is a directory'"),
    (["--n", "-5"], None, "--n: expected an integer 1..1000, got -5"),
    (["--n", "1000000"], None, "--n: expected an integer 1..1000, got 1000000"),
    (["--seed", "-1"], None, "--seed: expected an integer 0..18446744073709551615, got -1"),
    (["--evals", "0"], None, "--evals: expected an integer 1..10000000, got 0"),
    ([], ("target = [100, 0]", "target = [1e300, 1e300]"), "scenario.target: expected magnitudes of at most"),
    ([], ("radius = 10", "radius = 1e20"), "threats[0].radius: expected magnitudes"),
    ([], ("radius = 10", "radius = 10\nvelocty = [1, 0]"), "threats[0].velocty: expected one of the keys id, "
                                                           "position, radius, degree, velocity (did you mean 'velocity'?)"),
    ([], ("[planner]", "[plannr]"), "plannr: expected one of the tables scenario, planner, threats, zones (did you mean 'planner'?)"),
    ([], ("n = 6", "n = 6\nevals = 5"), "planner.evals: expected one of the keys"),
    ([], ("evaluations = 300", "evaluations = 0"), "planner.evaluations: expected an integer >= 1, got 0"),
    ([], ("n = 6", "n = 100000"), "planner.n: expected an integer 1..1000"),
    ([], ("units_m = 1000", "units_m = 1000\naltitude = 120"), "scenario.altitude: expected one of the keys"),
    ([], ("target = [100, 0]\nunits_m = 1000", "target = [1e300, 0]\nunits_m = 1e-300"),
     "scenario.target: expected magnitudes of at most 1e+07 map units"),
])
def test_bad_plan_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                              extra: list[str], edit: tuple[str, str] | None, words: str) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SMALL.replace(*edit, 1) if edit else SMALL)
    assert main(["plan", str(f), *extra]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("lavlink: error: ") and words in lines[0], lines
    if edit:
        assert str(f) in lines[0]


def test_plan_wpl_refuses_an_infeasible_mission_unless_allowed(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    f, wpl = tmp_path / "s.toml", tmp_path / "m.waypoints"
    f.write_text(SMALL.replace("position = [50, 0]", "position = [100, 0]", 1))    # the target inside it
    assert main(["plan", str(f), "--wpl", str(wpl)]) == 2
    out, err = capsys.readouterr()
    assert "False" in out                              # the plan is shown, as infeasible...
    assert not wpl.exists()                            # ...but not written as a mission
    assert len(err.strip().splitlines()) == 1 and "--allow-infeasible" in err and str(wpl) in err
    assert main(["plan", str(f), "--wpl", str(wpl), "--allow-infeasible"]) == 0
    assert wpl.read_text().startswith("QGC WPL 110")
    f.write_text(SMALL)                                 # feasible: written without the flag
    assert main(["plan", str(f), "--wpl", str(tmp_path / "ok.waypoints")]) == 0
    assert (tmp_path / "ok.waypoints").exists()
