"""Shared fixtures for lavlink's tests."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from lavlink.plan.scenario import Scenario, load_scenario

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

#: SPEC §6 reference optimum of paper-table1 (exact DP over an ordinate grid, polished).
J_STAR = {10: 73.610, 15: 73.544, 20: 73.540, 30: 73.484}


def pytest_configure(config: pytest.Config) -> None:
    """Tests press Ctrl-C on child processes as an operator's terminal does. A shell starts a
    background job (`make test &`, a script run with `&`) with SIGINT ignored, and a child inherits
    an ignored signal through exec: every such child would then shrug Ctrl-C off. A handler of our
    own is reset to the default by exec, so the children get the terminal's behaviour."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def paper() -> Scenario:
    return load_scenario(CONFIGS / "paper-table1.toml")


@pytest.fixture(autouse=True)
def _state_dir_of_the_test(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """A bridge whose settings name no state_dir keeps its state in the user's state folder: in a
    test that is a folder of the test's own (child processes inherit it), never the user's."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path_factory.mktemp("xdg-state")))
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)
