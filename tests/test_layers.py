"""The house reads from the top: no import circles, every import runs down the layers
(``tools/import_graph.py`` draws the graph), no loose modules, no file over 600 lines."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent
MAX_LINES = 600
GENERATED = {ROOT / "lavlink/mavlink/dialects/lavlink_v20.py"}


@pytest.fixture(scope="module")
def import_graph() -> ModuleType:
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools" / "import_graph.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_import_graph_has_no_circles(import_graph: ModuleType) -> None:
    assert import_graph.circles(import_graph.graph()) == []


def test_every_import_runs_down_the_layers(import_graph: ModuleType) -> None:
    assert import_graph.upward(import_graph.graph()) == []


def test_the_checker_sees_a_circle_and_an_upward_import(import_graph: ModuleType) -> None:
    edges = {"lavlink.plan.a": {"lavlink.bridge.b"}, "lavlink.bridge.b": {"lavlink.plan.a"},
             "lavlink_sim.vehicle": {"lavlink.bridge.bridge"}}
    assert import_graph.circles(edges) == [["lavlink.bridge.b", "lavlink.plan.a"]]
    wrong = import_graph.upward(edges)
    assert any("lavlink.plan.a (planning) imports lavlink.bridge.b (bridge)" in w for w in wrong)
    assert any(w.startswith("lavlink_sim.vehicle (sim)") for w in wrong)


def test_every_module_lives_in_the_package_of_its_layer(import_graph: ModuleType) -> None:
    loose = sorted(p.name for p in (ROOT / "lavlink").glob("*.py"))
    assert loose == ["__init__.py", "__main__.py", "cli.py"] or loose == ["__init__.py", "cli.py"]
    unplaced = [m for m in import_graph.modules() if m.startswith("lavlink.") and import_graph.layer_of(m) is None]
    assert unplaced == []


def test_no_file_of_lavlink_or_sim_exceeds_600_lines() -> None:
    long = {str(p.relative_to(ROOT)): n for top in ("lavlink", "sim") for p in sorted((ROOT / top).rglob("*.py"))
            if p not in GENERATED and (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert long == {}
