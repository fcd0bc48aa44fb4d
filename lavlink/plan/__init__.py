"""Path planning: pure computation (numpy, scipy, numba kernels) — no MAVLink, sockets or threads.

The planner's names load on first use: reading a scenario or a setting (``lavlink.plan.scenario``,
:data:`METHODS`) must not pay for the optimisers and their compiled kernels."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from lavlink.plan.methods import METHODS

if TYPE_CHECKING:
    from lavlink.plan.planner import PlanResult, PriorOptions, plan, warm_up

__all__ = ["METHODS", "PlanResult", "PriorOptions", "plan", "warm_up"]
_LAZY = ("PlanResult", "PriorOptions", "plan", "warm_up")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from lavlink.plan import planner

        return getattr(planner, name)
    raise AttributeError(f"module 'lavlink.plan' has no attribute {name!r}")
