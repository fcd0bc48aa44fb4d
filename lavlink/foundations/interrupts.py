"""Recognising the operator's Ctrl-C when it arrives as another error.

Python raises KeyboardInterrupt wherever the main thread happens to be. When that is inside a lock's
wait (``queue.Queue.get``, ``threading.Event.wait``), the interrupt can land while the condition
re-acquires its lock; the ``with`` block's exit then releases a lock it does not hold and raises
``RuntimeError: release unlocked lock`` with the KeyboardInterrupt as its context (CPython's
``threading.Condition``; python/cpython#118433 shows the same traceback). The lock is left unlocked,
so nothing is broken: it is still the operator's Ctrl-C, and is answered as one.
"""

from __future__ import annotations

_CHAIN_LIMIT = 32               # a context chain is a handful long; the bound only guards a cycle


def interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is a KeyboardInterrupt, or was raised while one was being handled."""
    seen: BaseException | None = exc
    for _ in range(_CHAIN_LIMIT):
        if seen is None:
            return False
        if isinstance(seen, KeyboardInterrupt):
            return True
        seen = seen.__context__
    return False
