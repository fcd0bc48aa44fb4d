"""Independent tasks mapped over one process or a Dask cluster: the one place benches and fleet replays fan out.

``map_tasks(fn, tasks)`` returns ``[fn(t) for t in tasks]`` in task order. ``fn`` must be a
module-level function and each task a picklable value, so that the same call can run on other
processes; every task carries its own seed, so the results do not depend on where it ran.
``progress`` is called once per finished task, in the order they finish.

Where the tasks run:

- neither ``workers`` nor ``scheduler`` (or ``workers=0``): one after another in this process;
- ``workers=N``: an embedded ``dask.distributed.LocalCluster`` of N worker processes (one thread
  each, since the planner is CPU-bound Python and numpy), on 127.0.0.1 and ephemeral ports, started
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
            with _quiet_teardown():
                client.close()
        return
    if not workers:
        raise ParallelError("an embedded cluster needs --workers >= 1")
    # processes, one thread each: the planner holds the GIL. Everything on 127.0.0.1 and ephemeral
    # ports, the scheduler's HTTP endpoint too (Dask starts it even without a dashboard, by default
    # on 8787): the embedded cluster opens nothing to the network and needs no free fixed port
    cluster = dd.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                              dashboard_address="127.0.0.1:0", silence_logs=logging.WARNING)
    try:
        client = dd.Client(cluster, set_as_default=False, timeout=timeout_s)
        try:
            yield client
        finally:
            with _quiet_teardown():
                client.close()
    finally:
        with _quiet_teardown():
            cluster.close()


@contextmanager
def _quiet_teardown() -> Iterator[None]:
    """Dask's own loggers silenced while a client or cluster closes: under load a worker's last
    heartbeat can race the shutdown and log a CommClosedError traceback, after every result is in."""
    names = ["distributed", "tornado"] + [n for n in logging.root.manager.loggerDict
                                          if n.startswith(("distributed.", "tornado."))]
    loggers = [logging.getLogger(name) for name in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def map_on_client(client: Any, fn: Callable[[T], R], tasks: Sequence[T],
                  progress: Callable[[], Any] | None = None,
                  on_error: Callable[[T, BaseException], R] | None = None) -> list[R]:
    """``[fn(t) for t in tasks]`` on a connected Dask client, in task order.

    A task that raises (or whose worker died, ``KilledWorker``) re-raises here and the remaining
    ones are cancelled; with ``on_error``, its result is ``on_error(task, exception)`` instead.
    """
    dd = _distributed()
    tasks = list(tasks)
    # pure=False: two equal tasks are still two runs (and two progress steps), never merged
    futures = client.map(fn, tasks, pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    out: list[Any] = [None] * len(tasks)
    try:
        for future in dd.as_completed(futures, loop=client.loop):
            i = index[future.key]
            if future.status == "error":
                if on_error is None:
                    raise future.exception()    # the task's own exception
                out[i] = on_error(tasks[i], future.exception())
            else:
                out[i] = future.result()
            if progress is not None:
                progress()
        return out
    finally:
        client.cancel(futures)


def map_tasks(fn: Callable[[T], R], tasks: Sequence[T], *, workers: int | None = None,
              scheduler: str | None = None, progress: Callable[[], Any] | None = None,
              on_error: Callable[[T, BaseException], R] | None = None) -> list[R]:
    """``[fn(t) for t in tasks]``: in this process, on an embedded cluster of ``workers`` processes,
    or on the cluster at ``scheduler`` (see the module docstring). A task that raises re-raises
    here, unless ``on_error(task, exception)`` gives its result."""
    check_engine(workers, scheduler)
    if is_sequential(workers, scheduler):
        out: list[R] = []
        for task in tasks:
            if on_error is None:
                out.append(fn(task))
            else:
                try:
                    out.append(fn(task))
                except Exception as exc:  # noqa: BLE001 - the caller asked to turn failures into results
                    out.append(on_error(task, exc))
            if progress is not None:
                progress()
        return out
    if not tasks:
        return []
    with dask_client(workers, scheduler) as client:
        log.debug("running %d tasks on %s", len(tasks), client)
        return map_on_client(client, fn, tasks, progress, on_error)
