"""lavlink.foundations.parallel: sequential without Dask, an embedded LocalCluster with it, one-line errors."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import pytest

from lavlink.cli import main
from lavlink.foundations.parallel import (INSTALL_HINT, ClusterUnreachable, EngineMissing, ParallelError, dask_client,
                              map_on_client, map_tasks)

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

DATA = Path(__file__).resolve().parent / "data"


def _late_square(task: tuple[float, int]) -> int:
    """``value**2`` after ``delay`` seconds: a task that finishes after the ones behind it."""
    delay, value = task
    time.sleep(delay)
    return value * value


def _fails_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("task three fails")
    return x * x


@pytest.fixture
def no_dask(monkeypatch: pytest.MonkeyPatch) -> None:
    """Dask hidden, as on an install without the fleet extra (None in sys.modules fails the import)."""
    for name in [m for m in sys.modules if m == "dask" or m.startswith(("dask.", "distributed"))]:
        monkeypatch.delitem(sys.modules, name)
    for name in ("dask", "dask.distributed", "distributed"):
        monkeypatch.setitem(sys.modules, name, None)


def test_sequential_map_keeps_order_and_counts_progress() -> None:
    steps: list[int] = []
    assert map_tasks(math.factorial, [5, 0, 3], progress=lambda: steps.append(1)) == [120, 1, 6]
    assert map_tasks(math.factorial, [4], workers=0) == [24]      # 0 workers: in this process
    assert len(steps) == 3
    with pytest.raises(ValueError, match="task three fails"):
        map_tasks(_fails_on_three, [2, 3])
    assert map_tasks(_fails_on_three, [2, 3], on_error=lambda t, e: -t) == [4, -3]


def test_bad_workers_and_scheduler_are_one_line_errors() -> None:
    with pytest.raises(ParallelError, match="--workers: expected a count >= 0, got -2"):
        map_tasks(abs, [1], workers=-2)
    with pytest.raises(ParallelError, match="--scheduler: expected a Dask scheduler address"):
        map_tasks(abs, [1], scheduler="http://example")


def test_without_dask_the_sequential_path_works_and_workers_say_what_to_install(no_dask: None) -> None:
    assert map_tasks(abs, [-1, -2]) == [1, 2]
    with pytest.raises(EngineMissing) as err:
        map_tasks(abs, [-1], workers=2)
    assert INSTALL_HINT in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(EngineMissing):
        map_tasks(abs, [-1], scheduler="tcp://127.0.0.1:8786")


def test_cli_without_dask_names_the_extra_in_one_line(no_dask: None, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["bench", "static", "--seeds", "1", "--evals", "300", "--workers", "2",
                 "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"lavlink: error: --workers/--scheduler run on Dask, which is not installed " \
                      f"(import of dask.distributed halted; None in sys.modules): {INSTALL_HINT}"
    assert not any("Traceback" in line for line in err)
    assert main(["replay", str(DATA), "--workers", "2", "--out", str(tmp_path / "r")]) == 2
    assert INSTALL_HINT in capsys.readouterr().err
    # a folder without --workers replays in this process, as it did before there was a fleet engine
    assert main(["replay", str(DATA), "--target", "47.8,9.0", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "1 log, 1 replayed" in out and "sequential, in this process" in out


@pytest.mark.cluster
def test_local_cluster_keeps_task_order_counts_progress_and_raises_a_task_error() -> None:
    steps: list[int] = []
    with dask_client(workers=2) as client:
        # the first task finishes last, yet the results come back in task order
        assert map_on_client(client, _late_square, [(0.4, 1), (0.0, 2), (0.0, 3), (0.0, 4), (0.0, 5)],
                             progress=lambda: steps.append(1)) == [1, 4, 9, 16, 25]
        with pytest.raises(ValueError, match="task three fails"):
            map_on_client(client, _fails_on_three, [1, 2, 3, 4])
        assert map_on_client(client, _fails_on_three, [2, 3, 4], on_error=lambda t, e: -t) == [4, -3, 16]
    assert len(steps) == 5


def test_unreachable_scheduler_is_a_one_line_error_within_its_bound() -> None:
    with pytest.raises(ClusterUnreachable, match=r"--scheduler tcp://127.0.0.1:9: no Dask scheduler answered"):
        with dask_client(scheduler="tcp://127.0.0.1:9", timeout_s=1.0):
            pass
