"""Path planning: pure computation (numpy, scipy, numba kernels) — no MAVLink, sockets or threads."""

from lavlink.plan.planner import METHODS, PlanResult, PriorOptions, plan

__all__ = ["METHODS", "PlanResult", "PriorOptions", "plan"]
