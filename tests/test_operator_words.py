"""What lavlink says, without sockets: rejection details, why a cycle found no path, report lines
that fit their message, the shutdown summary, the restart's target precedence, new ids for threats
a file gives none, where state files go, the command line's help and version, the keygen argument
order of the quick start, the stale mark of ``status --watch`` and the figures' legends."""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from lavlink.bridge.bridge import BridgeStats
from lavlink.bridge.config import BridgeConfig, default_state_dir, load_bridge_config
from lavlink.bridge.core import CycleOutcome, Job, PlanState
from lavlink.bridge.desk import cycle_text
from lavlink.bridge.ingest import Ingestor, Rejected
from lavlink.bridge.persist import choose_target
from lavlink.bridge.problem import build_problem
from lavlink.bridge.texts import infeasible_reason, ms_text, restart_lines, shutdown_summary
from lavlink.bridge.world import Target, ThreatTrack, VehicleState, World
from lavlink.cli import main
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink import lav_codes as codes
from lavlink.mavlink.signing import SigningStats, load_key
from lavlink.operator.files import NEW_ID, load_threats, number_threats
from lavlink.operator.keys import passphrase_key
from lavlink.operator.protocol import ThreatInfo
from lavlink.operator.view import stale_text
from tests.bridge_helpers import HOME, geo, home_position, target, threat

# --- 9. rejections say the value and the limit -----------------------------------------------------

def ingest(*msgs: Any) -> tuple[Ingestor, World, Any]:
    config = BridgeConfig()
    ing, world, out = Ingestor(config), World(), None
    for msg in msgs:
        out = ing.ingest(msg, world, 0.0)
        if out is not None and not isinstance(out, Rejected):
            from lavlink.bridge.world import apply

            world = apply(world, out)
    return ing, world, out


def test_a_position_beyond_the_planning_area_gives_the_distance_the_limit_and_the_swap_hint() -> None:
    lat, lon = geo(5_000.0, 5_000.0)
    _, _, out = ingest(home_position(), threat(1, lon, lat, 1000.0))        # latitude and longitude swapped
    assert isinstance(out, Rejected) and out.reason == "beyond the planning area"
    assert out.detail.endswith("km from home, beyond limits.area_km = 500 km; latitude and longitude swapped?")
    assert codes.REASON_CODES[out.reason] == codes.LAV_REASON_AREA
    _, _, far = ingest(home_position(), target(-30.0, 150.0))              # just far: no swap hint
    assert isinstance(far, Rejected) and "swapped" not in far.detail and "km from home" in far.detail
    assert len(out.detail) <= 100                                            # LAV_ACK.detail


def test_a_radius_out_of_range_gives_the_limit() -> None:
    _, _, out = ingest(threat(1, 47.4, 8.6, 60_000.0))
    assert isinstance(out, Rejected) and out.reason == "radius out of range"
    assert out.detail == "60000 m; the bridge takes > 0 up to threats.max_radius_m = 50000 m"


def _infeasible_world(inside_m: float) -> tuple[World, BridgeConfig]:
    home = LocalFrame(*HOME)
    t_lat, t_lon = geo(20_000.0, 0.0)
    c_lat, c_lon = geo(20_000.0 + inside_m, 0.0)
    world = World(home=home, vehicle=VehicleState(HOME[0], HOME[1], 120.0, 0.0, 0.0, 0.0),
                  target=Target(t_lat, t_lon, 120.0, 300.0),
                  threats=(ThreatTrack("lav:255:3", "lav", c_lat, c_lon, 2000.0),))
    return world, BridgeConfig()


def test_an_infeasible_cycle_names_the_threat_the_target_lies_in() -> None:
    world, config = _infeasible_world(500.0)
    problem = build_problem(world, config, 0.0)
    assert not isinstance(problem, str)
    assert infeasible_reason(problem, config.planner.margin_m) == "the target lies inside lav:255:3"
    world, config = _infeasible_world(2100.0)       # outside the radius, inside the planner's margin
    problem = build_problem(world, config, 0.0)
    assert not isinstance(problem, str)
    assert infeasible_reason(problem, config.planner.margin_m) == \
        "the target lies within planner.margin_m = 250 m of lav:255:3"


def test_a_cycle_line_fits_lav_cycle_and_keeps_what_the_vehicle_keeps() -> None:
    world = World(threats=tuple(ThreatTrack(f"lav:255:{i}", "lav", 47.0, 8.0, 100.0) for i in range(3)))
    outcome = CycleOutcome(job=Job(7, world, ("threat added", "target moved", "vehicle off its route"), 0.0),
                           state=PlanState.INFEASIBLE, planning_ms=12.0,
                           note="the target lies inside lav:255:3; last plan kept")
    text = cycle_text(outcome)
    assert len(text) <= 80 and text.endswith("the target lies inside lav:255:3; last plan kept")
    assert text.startswith("replan 7: infeasible")          # the figures give way to the reason
    short = cycle_text(replace(outcome, job=Job(7, world, ("threat added",), 0.0), note="no feasible path; last plan kept"))
    assert short == "replan 7: infeasible, 3 threats, 12 ms; no feasible path; last plan kept"


def test_timings_that_did_not_happen_are_left_out_and_the_shutdown_summary_is_words() -> None:
    assert ms_text(14.2) == "14 ms, " and ms_text(math.nan) == ""
    stats = BridgeStats(cycles=3, uploads_accepted=2, rejected={"radius out of range": 2, "beyond the planning area": 1},
                        signing={"listen": SigningStats(good=10, wrong_key=3)})
    line = shutdown_summary(stats)
    assert "rejected: radius out of range 2, beyond the planning area 1; dropped: none" in line
    assert "signing: listen link good 10, unsigned 0, wrong key 3" in line
    assert "{" not in line and "'" not in line


# --- 1. the target after a restart -----------------------------------------------------------------

def test_the_explicit_target_wins_then_the_saved_one_then_the_configs() -> None:
    typed, saved, configured = Target(47.4, 8.94, 120, 300), Target(47.4, 10.5, 120, 300), Target(1, 2, 120, 300)
    first = choose_target(typed, configured, saved)
    assert (first.target, first.origin, first.saved_unused) == (typed, codes.ORIGIN_COMMAND_LINE, saved)
    assert choose_target(typed, None, typed).saved_unused is None           # the same target: nothing set aside
    assert choose_target(None, configured, saved).target == saved
    assert choose_target(None, configured, None).origin == codes.ORIGIN_CONFIG
    assert choose_target(None, None, None).target is None
    lines = restart_lines("/state", Path("/state/world.json"), None, first)
    assert (logging.WARNING, "target 47.400000,8.940000 from --target; the last run's target 47.400000,10.500000 "
            "(saved in /state/world.json) is NOT restored: --target wins") in lines
    assert (logging.INFO, "state files (signing timestamps, the threat picture) in /state") in lines


# --- 7. threat files without ids -------------------------------------------------------------------

def test_features_without_ids_get_ids_this_sender_does_not_use(tmp_path: Path) -> None:
    path = tmp_path / "t.geojson"
    path.write_text('{"type": "FeatureCollection", "features": ['
                    '{"type": "Feature", "geometry": {"type": "Point", "coordinates": [8.6, 47.4]}, "properties": {"radius": 500}},'
                    '{"type": "Feature", "geometry": {"type": "Point", "coordinates": [8.7, 47.5]}, "properties": {"id": 4, "radius": 500}},'
                    '{"type": "Feature", "geometry": {"type": "Point", "coordinates": [8.8, 47.6]}, "properties": {"radius": 500}}]}')
    threats = load_threats(path)
    assert [t.threat_id for t in threats] == [NEW_ID, 4, NEW_ID]
    mine = ThreatInfo(1, "lav", 255, 47.0, 8.0, 100.0, 1.0, 0.0, 0.0, 1.0, math.nan)
    theirs = ThreatInfo(9, "lav", 250, 47.0, 8.0, 100.0, 1.0, 0.0, 0.0, 1.0, math.nan)
    numbered, given = number_threats(threats, [mine, theirs], 255)
    assert [t.threat_id for t in numbered] == [5, 4, 6] and given == [5, 6]      # after 1 and 4; 9 is another's


# --- 10. conventions: version, help, state files ---------------------------------------------------

def test_version_and_help_say_what_lavlink_is_and_what_each_argument_means(capsys: pytest.CaptureFixture[str]) -> None:
    from lavlink import __version__

    assert main(["--version"]) == 0 and capsys.readouterr().out.strip() == f"lavlink {__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "plans threat-avoiding paths for loitering air vehicles" in out and "examples:" in out
    with pytest.raises(SystemExit):
        main(["threat", "add", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for words in ("ID LAT LON RADIUS_M", "latitude of its centre, degrees", "its radius, metres",
                  "(the paper's threat degree, > 0; default 1)", "m/s north and east (default 0,0: still)"):
        assert words in out, words
    with pytest.raises(SystemExit):
        main(["status", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "seconds between refreshes (default 1)" in out and "stop after N refreshes (default: until Ctrl-C)" in out


def test_state_files_go_to_the_users_state_folder_unless_the_config_names_one(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "xdg"))
    config = tmp_path / "bridge.toml"
    config.write_text('[security]\nkey_file = "bridge.key"\n')
    state = Path(load_bridge_config(config).security.state_dir)
    assert state == default_state_dir(str(tmp_path / "bridge.key")) and state.parent == tmp_path / "xdg" / "lavlink"
    assert state.name.startswith("bridge-")
    config.write_text('[security]\nkey_file = "bridge.key"\nstate_dir = "here"\n')
    assert load_bridge_config(config).security.state_dir == str(tmp_path / "here")
    monkeypatch.setenv("STATE_DIRECTORY", "/var/lib/lavlink")               # systemd's StateDirectory=
    assert default_state_dir("/etc/lavlink/bridge.key").parent == Path("/var/lib/lavlink")
    # state the earlier default left beside the key is named at start, not silently left behind
    from types import SimpleNamespace

    from lavlink.bridge.persist import legacy_state

    (tmp_path / "world.json").write_text("{}")
    sec = SimpleNamespace(key_file=str(tmp_path / "bridge.key"))
    assert legacy_state(sec, str(state)) == tmp_path and legacy_state(sec, str(tmp_path)) is None
    lines = restart_lines(str(state), state / "world.json", None, choose_target(None, None, None), tmp_path)
    assert any(level == logging.WARNING and f'set security.state_dir = "{tmp_path}"' in text for level, text in lines)


# --- 3. the quick start's keygen -------------------------------------------------------------------

def test_keygen_passphrase_file_reads_the_word_and_writes_that_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    import io

    word = "correct-horse-battery-staple-lavlink"
    monkeypatch.setattr("sys.stdin", io.StringIO(word + "\n"))
    assert main(["keygen", "--passphrase", str(tmp_path / "bridge.key")]) == 0
    assert load_key(tmp_path / "bridge.key") == passphrase_key(word)
    assert main(["keygen", "--passphrase", word, str(tmp_path / "b2.key")]) == 0      # the word on the line
    assert load_key(tmp_path / "b2.key") == passphrase_key(word)
    assert main(["keygen"]) == 2 and "required: FILE" in capsys.readouterr().err


# --- 2. stale figures ------------------------------------------------------------------------------

def test_stale_figures_are_marked_on_every_line() -> None:
    text = stale_text("bridge    x: up 3 s, active\nvehicle   link signed; heartbeat 0.1 s ago", 4.2, 0.0)
    first, *rest = text.splitlines()
    assert first.startswith("STALE: the bridge has been silent for 4 s") and "NOT current" in first
    assert rest == ["stale | bridge    x: up 3 s, active", "stale | vehicle   link signed; heartbeat 0.1 s ago"]


# --- 11. figures -----------------------------------------------------------------------------------

def test_the_plan_figure_says_km_and_labels_every_mark(paper: Any) -> None:
    import matplotlib.pyplot as plt

    from lavlink.plan import plan
    from lavlink.plan.figures import plan_figure

    fig = plan_figure(paper, plan(paper, n=10, evaluations=500, seed=1))
    try:
        ax = fig.axes[0]
        assert ax.get_xlabel() == "x (km)" and ax.get_ylabel() == "y (km)"
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        for want in ("start", "target", "straight line, start to target", "threat (detection radius)", "search space"):
            assert want in labels, labels
        assert len(labels) == len(set(labels))
    finally:
        plt.close(fig)


def test_the_demo_track_labels_missions_moved_threats_and_events() -> None:
    import matplotlib.pyplot as plt
    import numpy as np

    from lavlink.demo.single import _Timeline, track_figure

    timeline = _Timeline()
    timeline.threats = {1: [(0.0, 5000.0, 0.0, 1000.0), (10.0, 5000.0, 2000.0, 1000.0)], 2: [(0.0, 9000.0, 0.0, 800.0)]}
    timeline.track = [(0.0, 0.0, 0.0), (5.0, 2000.0, 100.0), (10.0, 4000.0, 0.0)]
    timeline.events = [(5.0, "threat moved")]
    fig = track_figure(timeline, [np.array([[0.0, 0.0], [10_000.0, 0.0]]), np.array([[0.0, 0.0], [10_000.0, 500.0]])],
                       (10.0, 0.0), 1000.0)
    try:
        ax = fig.axes[0]
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert labels.count("uploaded mission (one per replan)") == 1 and "threat before it moved (dashed)" in labels
        assert {"flown track", "home", "target", "threat", "event (threat added, moved, ...)"} <= set(labels)
        missions = [ln for ln in ax.get_lines() if ln.get_color() == "tab:blue"]
        assert len(missions) == 2 and all(ln.get_alpha() >= 0.7 for ln in missions)      # not faint
    finally:
        plt.close(fig)


def test_building_the_command_line_imports_no_mavlink_code() -> None:
    """``lavlink --help`` and ``lavlink threat --help`` must start at once: the parser (every
    subcommand, zones included) is built without the 1.8 MB generated dialect or pymavlink."""
    import subprocess
    import sys

    code = ("import sys; from lavlink.cli import build_parser; build_parser(); "
            "print(sorted(m for m in sys.modules if 'dialects' in m or m.startswith('pymavlink')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.slow          # a whole replay: seconds
def test_the_replay_figure_does_not_give_its_cost_in_km(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """replay.png's cost axis is the planner's objective, which is not a length."""
    import matplotlib.figure

    labels: list[str] = []
    save = matplotlib.figure.Figure.savefig

    def spy(fig: Any, *args: Any, **kwargs: Any) -> None:
        labels.extend(ax.get_ylabel() for ax in fig.axes)
        save(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    log = Path(__file__).parent / "data" / "mavproxy-sitl.tlog"
    assert main(["replay", str(log), "--target", "47.8,9.0", "--out", str(tmp_path / "out")]) == 0
    cost = [label for label in labels if "cost" in label]
    assert cost and all("km" not in label and "objective" in label for label in cost), labels
