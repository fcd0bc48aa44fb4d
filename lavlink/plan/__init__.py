"""Path planning: pure computation (numpy/scipy only) — no MAVLink, sockets or threads."""

from lavlink.plan.planner import METHODS, PlanResult, plan

__all__ = ["METHODS", "PlanResult", "plan"]
