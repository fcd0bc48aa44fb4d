"""Independent tasks mapped over one process or a Dask cluster: the one place benches and fleet replays fan out.

``map_tasks(fn, tasks)`` returns ``[fn(t) for t in tasks]`` in task order. ``fn`` must be a
module-level function and each task a picklable value, so that the same call can run on other
processes; every task carries its own seed, so the results do not depend on where it ran.
``progress`` is called once per finished task, in the order they finish.

Where the tasks run:

- neither ``workers`` nor ``scheduler`` (or ``workers=0``): one after another in this process;
- ``workers=N``: an embedded ``dask.distributed.LocalCluster`` of N worker processes (one thread
  each, since the planner is CPU-bound Python and numpy), on 127.0.0.1, without a dashboard, started
  for this call and stopped after it;
- ``scheduler="tcp://HOST:8786"``: an existing Dask cluster (``dask scheduler`` and ``dask worker``
  processes with lavlink installed in the same version); ``workers`` is then ignored.

Dask is the optional extra ``lavlink[fleet]``: without it the sequential path works and asking for
workers or a scheduler raises :class:`EngineMissing`, whose message says what to install.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

INSTALL_HINT = "pip install 'lavlink[fleet]'"
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss)://)?(?:\[[0-9a-fA-F:]+\]|[^\s/:\[\]]+):\d{1,5}$")
#: how long to wait for an existing scheduler to answer, and for an embedded cluster to start
CONNECT_TIMEOUT_S = 30.0


class ParallelError(RuntimeError):
    """The tasks cannot be run where they were asked to run (a one-line, user-facing message)."""


class EngineMissing(ParallelError):
    """``workers``/``scheduler`` asked for, but Dask (``lavlink[fleet]``) is not installed."""


class ClusterUnreachable(ParallelError):
    """The scheduler given by address did not answer."""


def _distributed() -> Any:
    """``dask.distributed``, or :class:`EngineMissing` naming the extra to install."""
    try:
        import dask.distributed as dd
    except ImportError as exc:
        raise EngineMissing(f"--workers/--scheduler run on Dask, which is not installed ({exc.msg}): "
                            f"{INSTALL_HINT}") from None
    return dd


def is_sequential(workers: int | None, scheduler: str | None) -> bool:
    """True when the call runs in this process (no scheduler, no or zero workers)."""
    return scheduler is None and not workers


def check_engine(workers: int | None = None, scheduler: str | None = None) -> None:
    """Raise the :class:`ParallelError` that ``map_tasks`` would, before any work is done."""
    if workers is not None and workers < 0:
        raise ParallelError(f"--workers: expected a count >= 0, got {workers}")
    if scheduler is not None and not _ADDRESS.match(scheduler):
        raise ParallelError(f"--scheduler: expected a Dask scheduler address such as tcp://HOST:8786, "
                            f"got {scheduler!r}")
    if not is_sequential(workers, scheduler):
        _distributed()


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, *,
                timeout_s: float = CONNECT_TIMEOUT_S) -> Iterator[Any]:
    """A ``dask.distributed.Client`` on the cluster at ``scheduler``, or on an embedded LocalCluster
    of ``workers`` processes; closed (and the embedded cluster stopped) on exit. ``timeout_s``
    bounds the wait for the scheduler to answer."""
    check_engine(workers, scheduler)
    dd = _distributed()
    if scheduler is not None:
        try:
            client = dd.Client(scheduler, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterUnreachable(f"--scheduler {scheduler}: no Dask scheduler answered "
                                     f"({type(exc).__name__}: {exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    if not workers:
        raise ParallelError("an embedded cluster needs --workers >= 1")
    # processes, one thread each: the planner holds the GIL; 127.0.0.1 and no dashboard, so the
    # embedded cluster opens nothing to the network and needs no free fixed port
    cluster = dd.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                              dashboard_address=None, silence_logs=logging.WARNING)
    try:
        client = dd.Client(cluster, set_as_default=False, timeout=timeout_s)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def map_on_client(client: Any, fn: Callable[[T], R], tasks: Sequence[T],
                  progress: Callable[[], Any] | None = None) -> list[R]:
    """``[fn(t) for t in tasks]`` on a connected Dask client, in task order.

    A task that raises re-raises here (the remaining ones are cancelled).
    """
    dd = _distributed()
    # pure=False: two equal tasks are still two runs (and two progress steps), never merged
    futures = client.map(fn, list(tasks), pure=False)
    try:
        for future in dd.as_completed(futures, loop=client.loop):
            if future.status == "error":
                future.result()             # raises the task's own exception
            if progress is not None:
                progress()
        return list(client.gather(futures))
    finally:
        client.cancel(futures)


def map_tasks(fn: Callable[[T], R], tasks: Sequence[T], *, workers: int | None = None,
              scheduler: str | None = None, progress: Callable[[], Any] | None = None) -> list[R]:
    """``[fn(t) for t in tasks]``: in this process, on an embedded cluster of ``workers`` processes,
    or on the cluster at ``scheduler`` (see the module docstring)."""
    check_engine(workers, scheduler)
    if is_sequential(workers, scheduler):
        out: list[R] = []
        for task in tasks:
            out.append(fn(task))
            if progress is not None:
                progress()
        return out
    if not tasks:
        return []
    with dask_client(workers, scheduler) as client:
        log.debug("running %d tasks on %s", len(tasks), client)
        return map_on_client(client, fn, tasks, progress)
