"""Fleet replay and bench sweeps on Dask: the embedded LocalCluster, a real ``dask scheduler`` and
``dask worker`` on 127.0.0.1, and both compared with the sequential run.

The fleet is made in the test session: two flights recorded by the bridge (SITL vehicle, bridge,
signed threat feed: :func:`lavlink.replay.record.record_one`), a damaged copy of one, a copy as a
GCS would have logged it (no bridge messages, MAVProxy's link number in the timestamps), the real
MAVProxy tlog of tests/data, an empty file and a text file.
"""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from lavlink.bridge.config import BridgeConfig, TargetConfig
from lavlink.cli import main
from lavlink.replay.fleet import FleetReplay, find_logs, fleet_tasks, replay_fleet, without_timing
from lavlink.replay.fleet_report import write_fleet_report
from lavlink.replay.record import RecordOptions, record_one
from lavlink.replay.tlog_reader import TlogReader

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

DATA = Path(__file__).resolve().parent / "data"
MAVPROXY_TARGET = (47.8, 9.0)        # the target of tests/data/mavproxy-sitl.tlog (it holds none)
_STAMP = struct.Struct(">Q")
READY_S = 30.0                       # bound on every wait for a Dask process to be ready


def _gcs_copy(src: Path, dst: Path) -> None:
    """``src`` as a GCS would have logged it: no bridge messages, link number 1 in the low bits."""
    reader = TlogReader(src)
    out = bytearray()
    for frame in reader.frames():
        if frame.source == (1, 195):
            continue
        out += _STAMP.pack((int(round(frame.timestamp_s * 1e6)) & ~3) | 1) + frame.data
    dst.write_bytes(bytes(out))


def _damaged_copy(src: Path, dst: Path) -> None:
    data = bytearray(src.read_bytes())
    rng = np.random.default_rng(3)
    for at in rng.integers(2000, len(data) - 2000, size=25):
        data[at] ^= 0xFF
    data[3000:3000] = b"\x00junk\xfd\xfe" * 10
    dst.write_bytes(bytes(data[:-23]))


@pytest.fixture(scope="module")
def fleet_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("fleet")
    logs = root / "logs"
    recorded = logs / "bridge" / "flight-3.tlog"
    options = RecordOptions(speedup=60.0, fly_s=10.0, quiet_s=0.5, wait_s=10.0)
    for seed in (3, 4):
        # the replay is compared with a live flight the bridge flew undisturbed: one where a starved
        # machine delayed the vehicle's heartbeats past the link timeout is flown again (bounded)
        for _ in range(3):
            rec = record_one(logs / "bridge" / f"flight-{seed}.tlog", seed, options, root)
            if rec.link_losses == 0:
                break
        assert rec.complete and rec.cycles >= 4 and rec.link_losses == 0, rec
    _damaged_copy(recorded, logs / "bridge" / "flight-3-damaged.tlog")
    (logs / "gcs").mkdir()
    _gcs_copy(recorded, logs / "gcs" / "flight-3-gcs.tlog")
    (logs / "gcs" / "mavproxy-sitl.tlog").write_bytes((DATA / "mavproxy-sitl.tlog").read_bytes())
    (logs / "empty.tlog").write_bytes(b"")
    (logs / "notes.tlog").write_text("flight notes: nothing recorded here\n" * 40)
    return logs


@pytest.fixture(scope="module")
def config() -> BridgeConfig:
    return BridgeConfig()      # the recorder flies the default planner settings


@pytest.fixture(scope="module")
def target(config: BridgeConfig) -> TargetConfig:
    return TargetConfig(*MAVPROXY_TARGET, config.mission.altitude_m, config.mission.loiter_radius_m)


@pytest.fixture(scope="module")
def sequential(fleet_dir: Path, config: BridgeConfig, target: TargetConfig) -> FleetReplay:
    return replay_fleet(fleet_tasks(find_logs([fleet_dir]), config, ["efwa-pk"], target=target), workers=0)


def test_fleet_report_merges_every_log_and_reports_the_unreadable(sequential: FleetReplay, tmp_path: Path) -> None:
    by_name = {lr.name: lr for lr in sequential.logs}
    assert sorted(by_name) == ["bridge/flight-3-damaged.tlog", "bridge/flight-3.tlog", "bridge/flight-4.tlog",
                               "empty.tlog", "gcs/flight-3-gcs.tlog", "gcs/mavproxy-sitl.tlog", "notes.tlog"]
    assert by_name["empty.tlog"].error == by_name["notes.tlog"].error == "no MAVLink frames found"
    clean = by_name["bridge/flight-3.tlog"]
    rows = clean.methods[0].replans
    assert clean.aligned and len(rows) >= 4
    # same seed, same plans. A moving threat is predicted to the moment its cycle began, which the
    # replay takes from the log's job mark and the live bridge from its clock: on a quiet machine a
    # millisecond apart (coordinates 1e-7 deg apart: "nearly identical"), on a starved one enough to
    # send the search elsewhere, to a plan of the same cost. The first, before any threat, is exact
    assert rows[0]["trigger"] == ["initial"] and rows[0]["live_match"] == "identical"
    for r in rows:
        assert r["live_match"] in ("identical", "nearly identical") or (
            r["live_match"] == "different" and r["cost_diff"] is not None
            and abs(r["cost_diff"]) <= 0.01 * abs(r["cost"])), r
    damaged = by_name["bridge/flight-3-damaged.tlog"]
    assert damaged.ok and damaged.damage["corrupt_frames"] + damaged.damage["garbage_bytes"] > 0
    assert damaged.damage["truncated_bytes"] > 0
    assert not by_name["gcs/flight-3-gcs.tlog"].aligned and by_name["gcs/flight-3-gcs.tlog"].methods[0].replans
    assert by_name["gcs/mavproxy-sitl.tlog"].frames == 693

    paths = write_fleet_report(tmp_path, sequential)
    report = paths["report"].read_text()
    assert "7 logs, 5 replayed, 2 unreadable" in report
    assert "| empty.tlog | 0 | no MAVLink frames found |" in report
    summary = json.loads(paths["json"].read_text())
    method = summary["methods"][0]
    assert method["method"] == "efwa-pk" and method["logs"] == 5
    assert method["replans"] == sum(len(lr.methods[0].replans) for lr in sequential.logs if lr.ok)
    assert method["identical_to_live"] + method["nearly_identical"] >= len(rows)
    assert summary["overall"]["damaged_logs"] >= 1 and summary["overall"]["unreadable"] == 2
    lines = paths["replans"].read_text().splitlines()
    assert len(lines) == method["replans"] and json.loads(lines[0])["log"] == "bridge/flight-3-damaged.tlog"
    assert paths["figure"].read_bytes()[:4] == b"\x89PNG"


@pytest.mark.cluster
def test_fleet_on_an_embedded_local_cluster_equals_the_sequential_replay(
        fleet_dir: Path, config: BridgeConfig, target: TargetConfig, sequential: FleetReplay) -> None:
    steps: list[int] = []
    tasks = fleet_tasks(find_logs([fleet_dir]), config, ["efwa-pk"], target=target)
    on_cluster = replay_fleet(tasks, workers=2, progress=lambda: steps.append(1))
    assert without_timing(on_cluster) == without_timing(sequential)
    assert len(steps) == len(tasks)
    # replayed by the cluster's worker processes, not by this one
    assert all(not lr.ran_on.endswith(f":{os.getpid()}") for lr in on_cluster.logs)
    assert "LocalCluster, 2 worker processes" in on_cluster.engine


class DaskProcesses:
    """``dask scheduler`` and ``dask worker`` as separate processes on 127.0.0.1 (ephemeral ports),
    ready when the worker has registered; both process groups ended on exit."""

    def __init__(self, folder: Path, workers: int = 1) -> None:
        self.folder, self.workers = folder, workers
        self.procs: list[subprocess.Popen[bytes]] = []
        self.address = ""

    def listening(self) -> set[str]:
        """The addresses the scheduler, the worker and their children listen on."""
        import psutil

        out = set()
        for proc in self.procs:
            parent = psutil.Process(proc.pid)
            for p in [parent, *parent.children(recursive=True)]:
                out |= {c.laddr.ip for c in p.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN}
        return out

    def _start(self, name: str, *args: str) -> None:
        out = (self.folder / f"{name}.log").open("wb")
        # their own sessions: the whole group (the worker's nanny and its child) is ended together;
        # idle/death timeouts end them even if this test process were killed
        self.procs.append(subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=out,
                                           stderr=subprocess.STDOUT, start_new_session=True, cwd=self.folder))

    def __enter__(self) -> DaskProcesses:
        from distributed import Client

        info = self.folder / "scheduler.json"
        try:
            # their HTTP endpoints too on 127.0.0.1 (by default they listen on every interface)
            self._start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                        "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(info),
                        "--idle-timeout", "300s")
            deadline = time.monotonic() + READY_S
            while not (info.exists() and info.stat().st_size > 0):
                assert time.monotonic() < deadline, "the dask scheduler wrote no address"
                assert self.procs[0].poll() is None, (self.folder / "scheduler.log").read_text()
                time.sleep(0.05)
            address = json.loads(info.read_text())["address"]
            self._start("worker", "worker", "--scheduler-file", str(info), "--nworkers", str(self.workers),
                        "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard", "--dashboard-address",
                        "127.0.0.1:0", "--death-timeout", "60s")
            with Client(address, timeout=READY_S, set_as_default=False) as client:
                client.wait_for_workers(self.workers, timeout=READY_S)
            self.address = str(address)
            return self
        except BaseException:
            self.__exit__()
            raise

    def __exit__(self, *exc: object) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10.0)


@pytest.fixture(scope="module")
def dask_processes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DaskProcesses]:
    with DaskProcesses(tmp_path_factory.mktemp("dask")) as procs:
        yield procs


@pytest.fixture(scope="module")
def dask_cluster(dask_processes: DaskProcesses) -> str:
    return dask_processes.address


def _jsonl_without_timing(path: Path) -> list[dict[str, object]]:
    return [{k: v for k, v in json.loads(line).items() if k != "planning_ms"}
            for line in path.read_text().splitlines()]


@pytest.mark.cluster
def test_fleet_replay_through_a_dask_scheduler_and_worker_processes(
        fleet_dir: Path, dask_processes: DaskProcesses, sequential: FleetReplay, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    dask_cluster = dask_processes.address
    assert dask_cluster.startswith("tcp://127.0.0.1:")
    assert dask_processes.listening() == {"127.0.0.1"}        # nothing open to the network
    out = tmp_path / "fleet"
    assert main(["replay", str(fleet_dir), "--scheduler", dask_cluster, "--target", "%f,%f" % MAVPROXY_TARGET,
                 "--out", str(out)]) == 0
    assert f"Dask cluster at {dask_cluster}" in capsys.readouterr().out
    expected = tmp_path / "sequential"
    write_fleet_report(expected, sequential)
    assert _jsonl_without_timing(out / "replans.jsonl") == _jsonl_without_timing(expected / "replans.jsonl")
    report = json.loads((out / "fleet.json").read_text())
    assert report["overall"]["replayed"] == 5 and report["overall"]["unreadable"] == 2
    assert all(not row["ran_on"].endswith(f":{os.getpid()}") for row in report["logs"])


TIMING_KEYS = ("seconds", "_ms", "_s_", "reach_ratio", "faster")   # measured times, and what is derived from them


def _rows_without_timing(path: Path) -> list[dict[str, object]]:
    return [{k: v for k, v in row.items() if not any(t in k for t in TIMING_KEYS)}
            for row in json.loads(path.read_text())]


@pytest.mark.cluster
@pytest.mark.parametrize(("experiment", "engine"), [("table2", "--workers"), ("static", "--scheduler"),
                                                    ("dynamic", "--scheduler")])
def test_bench_on_the_cluster_equals_the_sequential_run(experiment: str, engine: str, dask_cluster: str,
                                                       tmp_path: Path) -> None:
    args = ["bench", experiment, "--quick", "--seeds", "1", "--evals", "300", "--steps", "2"]
    assert main([*args, "--out", str(tmp_path / "seq")]) == 0
    where = ["--workers", "2"] if engine == "--workers" else ["--scheduler", dask_cluster]
    assert main([*args, "--out", str(tmp_path / "dask"), *where]) == 0
    seq, on_cluster = _rows_without_timing(tmp_path / "seq" / "results.json"), \
        _rows_without_timing(tmp_path / "dask" / "results.json")
    assert seq and {"cost_median", "gap_median_pct", "feasible_rate", "nfev_median"} <= set(seq[0])
    assert on_cluster == seq


def test_a_log_of_two_bridge_sessions_replays_both(fleet_dir: Path, config: BridgeConfig, tmp_path: Path) -> None:
    """A bridge restarted within one log counts its cycles from 1 again: the second session's job
    marks are replayed and compared with that session's cycles, not taken for repeats of the first's."""
    from lavlink.replay.bench import long_log
    from lavlink.replay.replay import replay_log

    first, second = fleet_dir / "bridge" / "flight-3.tlog", fleet_dir / "bridge" / "flight-4.tlog"
    alone = replay_log(first, config)
    both = tmp_path / "two-sessions.tlog"
    info = long_log(both, [first, second], first.stat().st_size + second.stat().st_size)
    assert info["copies"] == 2
    run = replay_log(both, config)
    n = len(alone.replans)
    assert [rp.live_match for rp in run.replans[:n]] == [rp.live_match for rp in alone.replans]
    later = run.replans[n:]
    assert len(later) >= 3            # the carried-over world holds the first flight's threats: most marks replan
    restart = later[0].live.marked_s  # type: ignore[union-attr]
    assert later[0].live.cycle <= 2 and restart > alone.log_span_s  # type: ignore[union-attr]
    assert all(rp.live is not None and rp.live.marked_s >= restart for rp in later)
    assert [rp.live.cycle for rp in later] == sorted({rp.live.cycle for rp in later})  # type: ignore[union-attr]
    # settled replans keep their comparison and results, not the problems and missions behind them
    assert all(rp.problem is None and rp.mission is None and rp.result is not None for rp in run.replans)


def test_the_recorder_scripts_and_damage_are_seeded(tmp_path: Path) -> None:
    from lavlink.replay.record import damaged_copy, flight_script

    assert flight_script(7) == flight_script(7) and flight_script(7) != flight_script(8)
    script = flight_script(7)
    assert 25_000 <= float(np.hypot(*script.target_en)) <= 40_000 and 2 <= len(script.threats) <= 4
    src = DATA / "mavproxy-sitl.tlog"
    a, b = tmp_path / "a.tlog", tmp_path / "b.tlog"
    done = damaged_copy(src, a, seed=5)
    damaged_copy(src, b, seed=5)
    assert a.read_bytes() == b.read_bytes() != src.read_bytes()
    reader = TlogReader(a)
    sum(1 for _ in reader.frames())
    assert reader.stats.truncated_bytes > 0 and reader.stats.garbage_bytes > 0 and done["cut_bytes"] > 0


def test_the_scaling_prediction_takes_its_three_bounds() -> None:
    from lavlink.replay.bench import predict

    # compute-bound: 100 tasks of 1 s on 10 workers, after 2 s of start-up
    assert predict(100, 1.0, 10, 2.0, 0.001)["wall_s"] == pytest.approx(12.0)
    # the longest task bounds a small fleet on many workers
    assert predict(10, 1.0, 64, 0.0, 0.001, longest_s=3.0)["wall_s"] == pytest.approx(3.0)
    # the scheduler bounds a huge fleet of tiny tasks
    assert predict(100_000, 0.001, 1000, 0.0, 0.002)["wall_s"] == pytest.approx(200.0)


def test_a_fleet_of_unreadable_logs_is_reported_and_exits_2(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "empty.tlog").write_bytes(b"")
    (logs / "notes.tlog").write_text("no telemetry\n" * 50)
    out = tmp_path / "out"
    assert main(["replay", str(logs), "--workers", "0", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err.strip().splitlines()[-1] == "lavlink: error: no log could be replayed"
    assert "Traceback" not in captured.err
    assert "2 logs, 0 replayed, 2 unreadable" in (out / "fleet.md").read_text()
    assert (out / "fleet.png").read_bytes()[:4] == b"\x89PNG"


def _records(path: Path) -> list[tuple[int, bytes, str, tuple[int, ...]]]:
    """(µs, frame, type, key) of every frame: key = (replan_count, state) of a LAV_PLAN_STATUS, and
    (system, component, mission_type) of the sender of a MISSION_COUNT."""
    reader = TlogReader(path)
    out = []
    for f in reader.frames():
        msg = reader.decode(f)
        kind = msg.get_type() if msg is not None else ""
        key: tuple[int, ...] = ()
        if kind == "LAV_PLAN_STATUS":
            key = (msg.replan_count, msg.state)
        elif kind == "MISSION_COUNT":
            key = (msg.get_srcSystem(), msg.get_srcComponent(), msg.mission_type)
        out.append((int(round(f.timestamp_s * 1e6)), f.data, kind, key))
    return out


def _overlap(recs: list[tuple[int, bytes, str, tuple[int, ...]]], replayed: dict[int, object],
             bridge: tuple[int, int]) -> tuple[int, int, int, list[int]]:
    """A cycle n of a recorded flight whose upload began after its job mark, followed by a
    LAV_THREAT and then cycle n+1's job mark, both cycles replayed identical to live: (n, the
    upload's MISSION_COUNT, that LAV_THREAT, n+1's marks). The recorded flight's cycles depend on
    the machine's load (when each change reached the bridge), so the pair is found, not assumed."""
    upload = (*bridge, 0)                                    # MAV_MISSION_TYPE_MISSION, sent by the bridge
    for n in sorted(replayed):
        if n + 1 not in replayed:
            continue
        marks = [i for i, r in enumerate(recs) if r[3] == (n, 1)]
        marks_next = [i for i, r in enumerate(recs) if r[3] == (n + 1, 1)]
        if not marks or not marks_next:
            continue
        counts = [i for i in range(marks[-1], marks_next[0]) if recs[i][2] == "MISSION_COUNT" and recs[i][3] == upload]
        threats = [i for i in range(counts[0], marks_next[0]) if recs[i][2] == "LAV_THREAT"] if counts else []
        if threats:
            return n, counts[0], threats[-1], marks_next
    raise AssertionError(f"no cycle of the recorded flight overlaps the next job's mark: replayed cycles {sorted(replayed)}")


def test_an_upload_after_the_next_jobs_mark_belongs_to_its_own_cycle(fleet_dir: Path, config: BridgeConfig,
                                                                    tmp_path: Path) -> None:
    """The bridge's world thread marks a new job while the mission thread may still be uploading
    the last one: that upload, and its outcome, belong to the cycle being uploaded."""
    from lavlink.replay.replay import replay_log

    src = fleet_dir / "bridge" / "flight-4.tlog"
    recs = _records(src)
    before = replay_log(src, config)
    good = ("identical", "nearly identical")
    replayed = {r.live.cycle: r for r in before.replans if r.live is not None and r.live_match in good}
    n, count_at, trigger, mark_next = _overlap(recs, replayed, (config.ids.system, config.ids.component))
    # cycle n+1's trigger and job marks, moved to just before cycle n's upload begins
    moved = [recs[i] for i in (trigger, *mark_next)]
    rest = [r for i, r in enumerate(recs) if i not in (trigger, *mark_next)]
    at = rest.index(recs[count_at])
    reordered = rest[:at] + moved + rest[at:]
    out = tmp_path / "overlapping.tlog"
    out.write_bytes(b"".join(_STAMP.pack(us) + data for us, data, _, _ in reordered))

    after = replay_log(out, config)
    assert len(after.replans) == len(before.replans)
    by_cycle = {r.live.cycle: r for r in after.replans if r.live is not None}
    assert by_cycle[n].live_match == replayed[n].live_match                 # n's upload is still n's
    assert by_cycle[n + 1].live_match in (*good, "different")               # compared, not lost
