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
from lavlink.scenario import load_scenario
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
