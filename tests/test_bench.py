"""A smoke run of the planning benchmarks: files written and well formed."""

from __future__ import annotations

import json
from pathlib import Path

from lavlink.cli import main

REQUIRED = {"experiment", "method", "n", "seeds", "cost_median", "gap_median_pct", "feasible_rate",
            "seconds_median", "nfev_median"}


def test_bench_all_writes_results_and_figures(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "bench"
    assert main(["bench", "all", "--quick", "--seeds", "1", "--evals", "300", "--steps", "2",
                 "--out", str(out)]) == 0
    rows = json.loads((out / "results.json").read_text())
    assert {r["experiment"] for r in rows} == {"table2", "static", "dynamic"}
    for row in rows:
        assert REQUIRED <= set(row), row
        assert 0.0 <= row["feasible_rate"] <= 1.0
    table2 = [r for r in rows if r["experiment"] == "table2"]
    assert {(r["method"], r["n"]) for r in table2} == {(m, n) for m in ("efwa-pk", "efwa", "facpso", "dp")
                                                      for n in (10, 15, 20)}
    assert all(r["gap_median_pct"] == 0 for r in table2 if r["method"] == "dp")
    md = (out / "results.md").read_text()
    assert "## table2" in md and "## static" in md and "## dynamic" in md
    for fig in ("table2-convergence.png", "static-scenarios.png", "dynamic-steps.png"):
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"
    assert "table2" in capsys.readouterr().out
