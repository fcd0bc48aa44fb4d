"""Independent tasks mapped over one process or a cluster: the one place benches and fleet replays fan out.

``map_tasks(fn, tasks)`` returns ``[fn(t) for t in tasks]`` in task order. ``fn`` must be a
module-level function and each task a picklable value, so that the same call can run on other
processes; every task carries its own seed, so the results do not depend on where it ran.
``progress`` is called once per finished task.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")


def map_tasks(fn: Callable[[T], R], tasks: Sequence[T], *, workers: int | None = None,
              scheduler: str | None = None, progress: Callable[[], Any] | None = None) -> list[R]:
    """``[fn(t) for t in tasks]``, sequentially in this process when neither ``workers`` nor
    ``scheduler`` is given."""
    if workers is not None or scheduler is not None:
        raise RuntimeError("parallel execution needs the fleet extra: pip install 'lavlink[fleet]'")
    out: list[R] = []
    for task in tasks:
        out.append(fn(task))
        if progress is not None:
            progress()
    return out
