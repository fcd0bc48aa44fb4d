"""Path planning: pure computation (numpy, scipy, numba kernels) — no MAVLink, sockets or threads."""

from lavlink.plan.planner import METHODS, PlanResult, PriorOptions, plan, warm_up

__all__ = ["METHODS", "PlanResult", "PriorOptions", "plan", "warm_up"]
