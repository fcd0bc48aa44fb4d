"""Figures of plans: threat circles, zones, the straight line, the prior-knowledge band and the path.

What the paper's Figs. 4, 8 and 10 show, in the scenario's units (km when a map unit is 1000 m).
Every mark has its legend entry: start, target, the straight line between them, the threats, the
search space and each path. matplotlib runs headless (Agg).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from lavlink.plan import PlanResult  # noqa: E402
from lavlink.plan.geometry import LineFrame  # noqa: E402
from lavlink.plan.scenario import Scenario, Threat  # noqa: E402
from lavlink.plan.zones import Zone  # noqa: E402


def draw_threats(ax: Axes, threats: Sequence[Threat], *, alpha: float = 0.25, label: bool = True) -> None:
    for i, t in enumerate(threats):
        ax.add_patch(Circle(t.position, t.radius, facecolor="tab:red", edgecolor="darkred",
                            alpha=alpha, lw=1, label="threat (detection radius)" if i == 0 else None))
        if label:
            ax.annotate(str(t.id), t.position, ha="center", va="center", fontsize=8, color="darkred")


def draw_zones(ax: Axes, zones: Sequence[Zone], *, label: bool = True) -> None:
    """No-fly zones filled (their margin as a dashed outline round them would clutter: the planner
    keeps it), the operating area as a thick outline."""
    for z in zones:
        if z.is_circle:
            assert z.centre is not None
            patch = Circle(z.centre, z.radius)
        else:
            patch = Polygon(np.asarray(z.vertices), closed=True)
        if z.inclusion:
            patch.set(fill=False, edgecolor="tab:green", lw=2.0, ls="-")
        else:
            patch.set(facecolor="tab:gray", edgecolor="black", alpha=0.45, lw=0.8)
        ax.add_patch(patch)
        if label and not z.inclusion and not z.is_circle and len(zones) <= 60:
            cx, cy = np.mean(np.asarray(z.vertices), axis=0)
            ax.annotate(str(z.name or z.id), (cx, cy), ha="center", va="center", fontsize=7, color="black")
    if any(z.inclusion for z in zones):
        ax.plot([], [], color="tab:green", lw=2.0, label="operating area")
    if any(not z.inclusion for z in zones):
        ax.add_patch(Polygon(np.zeros((3, 2)), closed=True, facecolor="tab:gray", alpha=0.45, label="no-fly zone"))


def draw_plan(ax: Axes, scenario: Scenario, result: PlanResult, *, band: bool = True,
              color: str = "tab:blue", label: str | None = None) -> None:
    """The straight line, the search band (when the result has bounds) and the path."""
    frame = LineFrame.between(scenario.start, scenario.target)
    ps, pf = np.array(scenario.start), np.array(scenario.target)
    ax.plot(*np.c_[ps, pf], ls="--", color="grey", lw=1, label="straight line, start to target")
    if band:
        lo = frame.decode(result.bounds[:, 0])
        hi = frame.decode(result.bounds[:, 1])
        ax.add_patch(Polygon(np.vstack([lo, hi[::-1]]), closed=True, facecolor="tab:green", alpha=0.18,
                             edgecolor="tab:green", lw=0.8, label="search space"))
    wp = result.waypoints
    ax.plot(wp[:, 0], wp[:, 1], "-o", color=color, ms=3, lw=1.6,
            label=label or f"{result.method} n={result.n}: J={result.cost:.3f}"
                           f"{'' if result.feasible else ' (infeasible)'}")


def unit_name(units_m: float) -> str:
    """What one map unit is, for an axis label."""
    if units_m == 1000.0:
        return "km"
    if units_m == 1.0:
        return "m"
    return f"map units of {units_m:g} m"


def finish_axes(ax: Axes, scenario: Scenario, title: str) -> None:
    ax.plot(*scenario.start, "k^", ms=8, ls="none", label="start")
    ax.plot(*scenario.target, "k*", ms=11, ls="none", label="target")
    ax.set_aspect("equal")
    unit = unit_name(scenario.units_m)
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    once = dict(zip(labels, handles))          # several plans on one axes share the line and the marks
    ax.legend(once.values(), once.keys(), loc="upper left", fontsize=8)


def plan_figure(scenario: Scenario, result: PlanResult | Sequence[PlanResult]) -> plt.Figure:
    """One or several plans on the scenario (the caller closes the figure)."""
    results = [result] if isinstance(result, PlanResult) else list(result)
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_zones(ax, scenario.zones)
    draw_threats(ax, scenario.threats)
    colors = ["tab:blue", "tab:orange", "tab:purple", "tab:brown"]
    for i, r in enumerate(results):
        draw_plan(ax, scenario, r, band=(i == 0), color=colors[i % len(colors)])
    finish_axes(ax, scenario, f"{scenario.name}: planned path{'s' if len(results) > 1 else ''}")
    return fig


def plot_plan(scenario: Scenario, result: PlanResult | Sequence[PlanResult], out: str | Path) -> Path:
    """Write a PNG of one or several plans on the scenario; returns the path."""
    fig = plan_figure(scenario, result)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
