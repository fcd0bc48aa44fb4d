"""A smoke run of the planning benchmarks: files written and well formed."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from lavlink.cli import main

REQUIRED = {"experiment", "method", "n", "seeds", "cost_median", "gap_median_pct", "feasible_rate",
            "seconds_median", "nfev_median"}


@pytest.mark.slow      # seconds: the whole bench / a long log (make test, not make test-fast)
def test_bench_all_writes_results_and_figures(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "bench"
    assert main(["bench", "all", "--quick", "--seeds", "1", "--evals", "300", "--steps", "2",
                 "--out", str(out)]) == 0
    rows = json.loads((out / "results.json").read_text())
    assert {r["experiment"] for r in rows} == {"table2", "static", "dynamic"}
    results = [r for r in rows if ("feasible_rate" in r or r["experiment"] != "dynamic")
               and r.get("part") != "variants"]
    for row in results:
        assert REQUIRED <= set(row), row
        assert 0.0 <= row["feasible_rate"] <= 1.0
    # dynamic: the paired comparison and the cold start have rows of their own
    paired = [r for r in rows if str(r.get("variant", "")).endswith(" - cold")]
    assert {r["part"] for r in paired} == {"paper §4.3", "bridge"}
    assert all(0.0 <= r["warm_faster_rate"] <= 1.0 for r in paired)
    cold = [r for r in rows if r.get("part") == "cold start"]
    assert cold and all(r["first_plan_s_median"] > 0 for r in cold)
    # static: both sizes, and the certificate columns
    variants = [r for r in rows if r.get("part") == "variants"]
    assert {r["world"] for r in variants} >= {"paper-table1", "paper-table1-mirrored", "paper-table1-reversed"}
    static = [r for r in rows if r["experiment"] == "static" and r.get("part") != "variants"]
    assert {r["n"] for r in static} == {20, 30}
    assert all("infeasible_but_free" in r and "bound_gap_median_pct" in r for r in static)
    table2 = [r for r in rows if r["experiment"] == "table2"]
    assert {(r["method"], r["n"]) for r in table2} == {(m, n) for m in ("efwa-pk", "efwa", "facpso", "dp")
                                                      for n in (10, 15, 20)}
    assert all(r["gap_median_pct"] == 0 for r in table2 if r["method"] == "dp")
    md = (out / "results.md").read_text()
    assert "## table2" in md and "## static" in md and "## dynamic" in md
    for fig in ("table2-convergence.png", "static-scenarios.png", "dynamic-steps.png"):
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"
    assert "table2" in capsys.readouterr().out


@pytest.mark.slow      # seconds: the whole bench / a long log (make test, not make test-fast)
def test_bench_tune_reproduces_its_tables_on_tuning_seeds(tmp_path: Path) -> None:
    out = tmp_path / "tune"
    assert main(["bench", "tune", "--quick", "--seeds", "1", "--evals", "300", "--out", str(out)]) == 0
    rows = json.loads((out / "results.json").read_text())
    bands = [r for r in rows if r["part"] == "bands"]
    assert {r["n"] for r in bands} == {20, 30} and all(r["worlds"] == 1 for r in bands)
    settings = [r for r in rows if r["part"] == "settings"]
    assert {r["group"] for r in settings} == {"paper-table1 n=20", "random n=20", "random n=30"}
    assert any(r["setting"] == "default" for r in settings)
    assert "## tune" in (out / "results.md").read_text()


@pytest.mark.e2e
def test_bench_mission_measures_an_external_vehicle_and_checks_each_upload_by_download(tmp_path: Path) -> None:
    """``--vehicle URL``: the way lavlink's figures are put beside a real autopilot's (here the SITL
    vehicle stands in for it, as a separate peer reached only over UDP)."""
    from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

    with SitlVehicle(VehicleOptions(listen="udpin:127.0.0.1:0", speedup=5.0)) as vehicle:
        url = vehicle.url
        assert main(["bench", "mission", "--vehicle", url, "--seeds", "2", "--out", str(tmp_path)]) == 0
        held = vehicle.mission()
    rows = json.loads((tmp_path / "results.json").read_text())
    rows = rows if isinstance(rows, list) else rows["rows"]
    assert [(r["items"], r["trials"], r["success_rate"]) for r in rows] == [(22, 2, 1.0), (7, 2, 1.0)]
    assert all(r["autopilot"] == f"ardupilot at {url}" for r in rows)
    assert len(held) == 7                     # the last upload is what the vehicle holds


@pytest.mark.e2e
def test_bench_mission_runs_the_loss_rows_against_an_external_vehicle_that_sends_to_a_udp_port(
        tmp_path: Path) -> None:
    """A vehicle that sends to a fixed UDP port (ArduPilot's ``udpclient``; here the SITL vehicle's
    ``udpout``) gets the loss rows too: the lossy proxy takes that port and learns where the vehicle
    sends from, and each upload is still checked by a download through the loss. (One trial at one
    loss level of the CLI's three, to keep the suite's time.)"""
    from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

    from lavlink.bench import BenchOptions
    from lavlink.bench.mission import run_external

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:   # a free port for the vehicle to send to
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    url = f"udpin:127.0.0.1:{port}"
    with SitlVehicle(VehicleOptions(listen=f"udpout:127.0.0.1:{port}", speedup=5.0)) as vehicle:
        rows = run_external(BenchOptions(seeds=1, out=tmp_path, vehicle=url), losses=(0.1,))
        held = vehicle.mission()
    assert [(r["condition"], r["items"], r["trials"]) for r in rows] == [
        ("loopback", 22, 1), ("loopback", 7, 1), ("loss 10% each way", 22, 1), ("loss 10% each way", 7, 1)]
    assert all(r["autopilot"] == f"ardupilot at {url}" for r in rows)
    assert all(r["unverified"] == 0 and r["partial"] == 0 for r in rows)   # every check got through the loss
    assert [r["success_rate"] for r in rows[:2]] == [1.0, 1.0]
    assert rows[2]["success_rate"] + rows[3]["success_rate"] >= 1.0   # through the proxy, both ways
    assert rows[3]["success_rate"] < 1.0 or len(held) == 7   # the last upload, when it took, is in force
    assert "| unverified |" in (tmp_path / "results.md").read_text()
