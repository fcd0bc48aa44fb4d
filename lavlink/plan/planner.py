"""The planning facade: ``plan(scenario, …)`` runs one method end to end and returns a PlanResult.

Every result carries its certificate (the visibility-graph lower bound, SPEC §2.1). For efwa-pk
this module also chooses the search space (:func:`efwa_pk_space`: bands round the shortest
threat-free paths, checked by the certificate, the paper's spaces as the fallback) and holds the
settings behind it (:data:`PATH_EFWA`, :data:`PRIOR`, :data:`WARM_REPLAN`), each measured by
``lavlink bench tune`` (docs/planner-decisions.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lavlink.plan.dp import DPOptions, band_seed, dp
from lavlink.plan.efwa import EFWAOptions, efwa
from lavlink.plan.facpso import FACPSOOptions, facpso
from lavlink.plan.geometry import Array, LineFrame
from lavlink.plan.methods import METHODS
from lavlink.plan.objective import PathObjective
from lavlink.plan.optimize import SearchResult, StopReason, better
from lavlink.plan.prior import SearchSpace, ThreatInFrame, free_path_space, prior_space
from lavlink.plan.traffic import Deconfliction, Traffic, encounters
from lavlink.plan.traffic_space import widen_for_traffic
from lavlink.plan.visibility import FreePath, shortest_free_paths
from lavlink.plan.scenario import Scenario, Threat
from lavlink.plan.zone_graph import ZONE_GROWTH_STEPS, shortest_free_path_zones
from lavlink.plan.zone_prior import zone_space
from lavlink.plan.zones import Zone, ZoneTable, circle_threats

GROWN_FIRST_BOUND = 1.015


#: Evaluation budget when neither the caller nor the scenario names one (see the README's bench table).
DEFAULT_EVALUATIONS: dict[str, int] = {"efwa-pk": 10_000, "efwa": 10_000, "facpso": 10_000, "dp": 0}

#: EFWA as the planner runs it: SPEC §3's defaults (5 fireworks, A_init 2 %). The first planner
#: ran 3 fireworks and A_init 15 % to make up for the paper's bands, which missed the optimum; in the free-path band
#: with its in-band seed the SPEC's values are better on every tuning figure (median, p95 and
#: worst gap, paper-table1 and random n = 20, 30; docs/planner-decisions.md D3, ``bench tune``).
PATH_EFWA = EFWAOptions()

#: The bridge's warm replans: stop after 10 generations that improve the best cost by less than
#: 1e-5 of it (a warm start is already near the optimum); ``bench dynamic``'s bridge part
#: measures it against cold replans on the same worlds.
WARM_REPLAN = replace(PATH_EFWA, stall_generations=10, stall_rel_tol=1e-5)

#: efwa-pk's spaces: the band round the shortest threat-free path, or the paper's candidates.
BANDS: tuple[str, ...] = ("free-path", "paper")


@dataclass(frozen=True)
class PriorOptions:
    """How efwa-pk builds its space (docs/planner-decisions.md, D2 and D3; ``lavlink bench tune``).

    ``band``: "free-path" (the band round the shortest threat-free path, ``band_steps`` ΔL either
    side) or "paper" (SPEC §4's candidate spaces with ``rule``'s rows, cheapest mid-seed).
    ``seed_grid``: points of the coarse in-band grid whose best feasible path is one more firework
    (0: none); its work counts against the evaluation budget.
    """

    band: str = "free-path"
    band_steps: float = 1.0
    seed_grid: int = 15
    grow: bool = True          # first try the free path round circles grown by one step's sagitta
    #: when the chosen band's grid optimum lies this far (%) above the certificate's bound, try
    #: more spaces (less-grown circles, then the paper's); None: never
    suspect_gap_pct: float | None = 1.0
    rule: str = "chord"


PRIOR = PriorOptions()


@dataclass(frozen=True, eq=False)
class Certificate:
    """What is known about the optimum without optimising (SPEC §2.1): the threat-free bound.

    ``free_path_length`` is the exact shortest threat-free length (visibility graph over the
    circles; inf when none exists); ``lower_bound = (1 - k) × free_path_length`` bounds the cost of
    every feasible path from below (NaN when no threat-free path exists).
    """

    free_path_length: float
    lower_bound: float
    path: FreePath | None = None

    @property
    def free_path_exists(self) -> bool:
        return math.isfinite(self.free_path_length)


def certificate(scenario: Scenario, k: float, path: FreePath | None = None,
                zones: ZoneTable | None = None) -> Certificate:
    """The certificate of a scenario: one visibility-graph shortest path (about 1 ms without zones),
    or ``path`` when the caller has it already."""
    path = free_path(scenario, zones=zones) if path is None else path
    bound = (1 - k) * path.length if path.exists else math.nan
    return Certificate(free_path_length=path.length, lower_bound=bound, path=path)


def free_path(scenario: Scenario, n: int | None = None, grow: float = 1.0,
              zones: ZoneTable | None = None) -> FreePath:
    """The shortest threat-free path (round the zones too); with ``n``, round circles grown by the
    sagitta of one coded step and zones grown by :data:`ZONE_GROWTH_STEPS` of it.

    A coded path's segments are chords at least ΔL long: to pass a circle of radius R without
    cutting it, its waypoints must stay about ``ΔL² / (8 R)`` outside it, so a gap narrower than
    that is open to the exact free path but closed to every coded path. The grown path avoids such
    gaps (it is prior knowledge for the band; the certificate uses the exact path). ``grow``
    scales the sagitta (a segment tangent to a circle between two waypoints needs no margin there).
    """
    return free_paths(scenario, n, (None if n is None else grow,), zones)[0]


def free_paths(scenario: Scenario, n: int | None, growths: tuple[float | None, ...],
               zones: ZoneTable | None = None, first_bound: float | None = None) -> list[FreePath]:
    """:func:`free_path` for several growths (``None``: the exact circles and zones) in one graph
    pass (without zones; with zones, one search each, the later ones in the ellipse the first
    one's length says). ``zones``: the scenario's zone table, if the caller has it;
    ``first_bound``: the first search's ellipse (a multiple of the straight distance), if known."""
    scenario = zones_as_planned(scenario)
    centres = np.array([t.position for t in scenario.threats], dtype=float).reshape(-1, 2)
    radii = np.array([t.radius for t in scenario.threats], dtype=float)
    delta = scenario.length / ((n or 1) + 1)
    sets = np.array([radii if g is None else radii + g * delta**2 / (8 * radii) for g in growths]
                    ).reshape(len(growths), -1)
    table = zones if zones is not None else ZoneTable.of(scenario.zones)
    if not table.count:
        return shortest_free_paths(scenario.start, scenario.target, centres, sets)
    out: list[FreePath] = []
    for g, radii_g in zip(growths, sets):
        grown = table if g is None else table.grown(g * ZONE_GROWTH_STEPS * delta)
        # a grown path is rarely more than 1.5 % longer than the exact one (tuning worlds: median
        # 0.4 %, 90th percentile 1.35 % with 200 zones): the search starts in that ellipse
        known = [p.length for p in out if p.exists]
        first = max(known) / scenario.length * GROWN_FIRST_BOUND if known else first_bound
        out.append(shortest_free_path_zones(scenario.start, scenario.target, centres, radii_g, grown,
                                            **({} if first is None else {"first_bound": first})))
    return out


def zones_as_planned(scenario: Scenario) -> Scenario:
    """The scenario with its exclusion circles as threats (degree 1: entering one is infeasible, and
    the radar term grades how far), and only polygons and the operating area left as zones."""
    circles = [z for z in scenario.zones if z.is_circle and not z.inclusion]
    if not circles:
        return scenario
    first = max((t.id for t in scenario.threats), default=0) + 1
    extra = tuple(Threat(tid, centre, radius) for tid, centre, radius in circle_threats(circles, first))
    return replace(scenario, threats=scenario.threats + extra,
                   zones=tuple(z for z in scenario.zones if not (z.is_circle and not z.inclusion)))


def waypoints_to_ordinates(waypoints: ArrayLike, start: ArrayLike, target: ArrayLike, n: int) -> Array:
    """A polyline (map units) as ``n`` ordinates of the line start→target: the part of it ahead of
    ``start`` interpolated at the coded abscissae (a previous plan re-expressed for a warm start)."""
    frame = LineFrame.between(start, target)
    along, cross = frame.to_frame(np.asarray(waypoints, dtype=float))
    ahead = along > 1e-9 * frame.length
    along = np.concatenate([[0.0], along[ahead]])
    cross = np.concatenate([[0.0], cross[ahead]])
    order = np.maximum.accumulate(along)       # np.interp needs increasing abscissae
    return np.interp(frame.abscissae(n), order, cross)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned path and how it was found. Waypoints are in map units, start and target included.

    The certificate: ``lower_bound`` = (1 - k) × the shortest threat-free length, a lower bound on
    the cost of every feasible path (NaN when no threat-free path exists); ``gap_to_bound_pct`` =
    how far above it this plan's cost lies (NaN without a bound; for a feasible plan it bounds the
    plan's gap to the true optimum); ``free_path_exists`` = a threat-free path from start to target
    exists at all. ``infeasible_but_free_path_exists`` flags the plan the bridge must not fly
    although a threat-free path exists (the planner failed, not the world).
    """

    method: str
    n: int
    seed: int
    k: float
    waypoints: Array
    ordinates: Array
    cost: float
    threat_cost: float
    fuel_cost: float
    feasible: bool
    bounds: Array
    nfev: int
    nit: int
    seconds: float
    history: Array
    history_nfev: Array
    history_seconds: Array
    reason: StopReason
    space: SearchSpace | None = None
    lower_bound: float = math.nan
    gap_to_bound_pct: float = math.nan
    free_path_exists: bool = False
    free_path_length: float = math.inf
    history_feasible: NDArray[np.bool_] | None = None   # was each history entry feasible?
    zone_cost: float = 0.0      # J_z: what entering zones added (0 for a feasible plan)

    @property
    def infeasible_but_free_path_exists(self) -> bool:
        return self.free_path_exists and not self.feasible


def threats_in_frame(objective: PathObjective) -> list[ThreatInFrame]:
    """The scenario's threats as seen from the line the objective is coded on."""
    return [ThreatInFrame(float(x), float(d), float(r), float(t)) for x, d, r, t in
            zip(objective.centres_along, objective.centres_cross, objective.radii, objective.degrees)]


def naive_bounds(length: float, n: int) -> Array:
    """The ablation's box ``[-L/2, L/2]^n``: what the search looks like without prior knowledge."""
    return np.tile([-length / 2, length / 2], (n, 1))


def _result(method: str, seed: int, objective: PathObjective, opt: SearchResult, bounds: Array,
            started: float, opt_started: float, space: SearchSpace | None, cert: Certificate,
            extra_nfev: int = 0) -> PlanResult:
    parts = objective.parts(opt.x[None, :])
    cost = float(parts.cost[0])
    gap = 100.0 * (cost / cert.lower_bound - 1.0) if cert.free_path_exists and cert.lower_bound > 0 \
        else math.nan
    return PlanResult(
        method=method, n=objective.n, seed=seed, k=objective.k,
        waypoints=objective.frame.decode(opt.x), ordinates=opt.x.copy(),
        cost=float(parts.cost[0]), threat_cost=float(parts.threat_cost[0]),
        fuel_cost=float(parts.fuel_cost[0]), feasible=bool(parts.feasible[0]),
        bounds=bounds, nfev=opt.nfev + extra_nfev, nit=opt.nit, seconds=time.perf_counter() - started,
        history=opt.history, history_nfev=opt.history_nfev + extra_nfev,
        history_seconds=opt.history_seconds + (opt_started - started), reason=opt.reason, space=space,
        lower_bound=cert.lower_bound, gap_to_bound_pct=gap, free_path_exists=cert.free_path_exists,
        free_path_length=cert.free_path_length, history_feasible=opt.history_feasible,
        zone_cost=float(parts.zone_cost[0]) if parts.zone_cost is not None else 0.0)


def efwa_pk_space(scenario: Scenario, objective: PathObjective, cert: Certificate, pk: PriorOptions,
                  budget: int | None = None, grown: FreePath | None = None, zones: ZoneTable | None = None
                  ) -> tuple[SearchSpace, Array, int]:
    """efwa-pk's space, its seed fireworks and the work spent choosing them (in evaluations).

    In a world with zones: :func:`lavlink.plan.zone_prior.zone_space`. Otherwise:

    Free-path bands (docs/planner-decisions.md, D2): round the free path of grown circles and round
    the exact one, ranked by their coarse in-band optimum (feasibility first); the winner's grid
    optimum is a firework. When that optimum lies more than ``suspect_gap_pct`` above the
    certificate's lower bound, bands round circles grown by a half and a quarter sagitta are
    ranked too. When no band holds a
    feasible grid path, or the best one is still that far above the bound, the paper's candidate
    spaces are ranked the same way, cheapest mid-seed first, while the work stays within half of
    ``budget``; the rest by mid-seed. A budget too small for any grid keeps the first free-path
    band with its mid-seed. Without a threat-free path, with ``band="paper"`` or with no seed grid: the
    paper's candidates, cheapest mid-seed (SPEC §4.5).
    """
    n, length = objective.n, objective.frame.length
    threats = threats_in_frame(objective)
    if objective.zones is not None and pk.band == "free-path" and pk.seed_grid:
        def grown_path() -> FreePath | None:
            if not pk.grow:
                return None
            if grown is not None:
                return grown
            exact = cert.free_path_length / scenario.length if cert.free_path_exists else None
            return free_path(scenario, n, zones=zones) if exact is None else \
                free_paths(scenario, n, (1.0,), zones, first_bound=exact * GROWN_FIRST_BOUND)[0]

        chosen = zone_space(objective, cert.path, grown_path, cert.lower_bound, pk.band_steps, pk.seed_grid, budget,
                            threats)
        if chosen is not None:
            return chosen
    bands: list[SearchSpace] = []
    if pk.band == "free-path":
        if pk.grow and grown is None:
            grown = free_path(scenario, n, zones=zones)
        paths = [grown if pk.grow else None, cert.path]
        for path in paths:
            if path is not None and path.exists:
                along, cross = objective.frame.to_frame(path.points)
                space = free_path_space(along, cross, length, n, pk.band_steps, threats)
                if space is not None and not any(np.array_equal(space.lo, b.lo) for b in bands):
                    bands.append(space)
    if not bands or not pk.seed_grid:
        if bands:
            return bands[0], bands[0].mid_seed[None, :], 0
        chosen, candidates, _ = prior_space(threats, length, n, objective, rule=pk.rule)
        return chosen, chosen.mid_seed[None, :], len(candidates)
    work = 0
    best: tuple[SearchSpace, Array, bool, float] | None = None
    allowance = math.inf if budget is None else budget / 2

    gridded = 0

    def consider(space: SearchSpace) -> None:
        nonlocal best, work, gridded
        # an infeasible band loses to any feasible one whatever its cost: no second grid pass
        seeded = band_seed(objective, space.bounds, pk.seed_grid, allowance - work, fallback=False)
        if seeded is None:       # out of allowance: judge the space by its mid-seed
            y = space.mid_seed
            cost_a, bad = objective.evaluate(y[None, :])
            work += 1
            cost, feasible = float(cost_a[0]), not bool(bad[0])
        else:
            y, feasible, spent = seeded
            gridded += 1
            work += spent + 1
            cost = float(objective(y[None, :])[0])
        if best is None or better(cost, not feasible, best[3], not best[2]):
            best = (space, y, feasible, cost)

    for space in bands:
        consider(space)
    if not gridded:
        # no band could afford its grid: the free-path bands still beat the paper's guesses
        assert best is not None
        return best[0], np.vstack([best[1], *(b.mid_seed for b in bands if b is not best[0])]), work
    if pk.suspect_gap_pct is not None and best is not None and best[2] and cert.free_path_exists and \
            best[3] > cert.lower_bound * (1 + pk.suspect_gap_pct / 100):
        # The certificate says the band's best lies unusually far above the bound: the growth may
        # have closed a gap that coded paths can use. Try less growth, then the paper's spaces.
        for path in free_paths(scenario, n, (0.25, 0.5), zones):
            space = free_path_space(*objective.frame.to_frame(path.points), length, n, pk.band_steps,
                                    threats) if path.exists else None
            if space is not None:
                consider(space)
        suspect = best[3] > cert.lower_bound * (1 + pk.suspect_gap_pct / 100)
    else:
        suspect = False
    # the paper's spaces know nothing of zones: among zones they are tried only where no band's
    # grid holds a feasible path
    if best is None or not best[2] or (suspect and objective.zones is None):
        _, candidates, mids = prior_space(threats, length, n, objective, rule=pk.rule)
        work += len(candidates)
        for i in np.argsort(mids, kind="stable"):
            consider(candidates[i])
    assert best is not None
    space, y, _, _ = best
    # most promising first: EFWA keeps only as many seeds as it has fireworks
    return space, np.vstack([y, space.mid_seed]), work


def plan(scenario: Scenario, n: int | None = None, method: str | None = None,
         evaluations: int | None = None, seed: int | None = None, k: float | None = None,
         options: EFWAOptions | None = None, x0: ArrayLike | None = None,
         prior_rule: str | None = None, dp_options: DPOptions | None = None,
         warm_start: ArrayLike | None = None, prior: PriorOptions | None = None) -> PlanResult:
    """Plan a path from ``scenario.start`` to ``scenario.target`` around its threats and zones.

    Unset arguments come from the scenario's ``[planner]`` table. ``method`` is one of
    :data:`METHODS`: ``"efwa-pk"`` searches the prior-knowledge space (SPEC §4) seeded with its
    mid-seed; ``"efwa"`` and ``"facpso"`` (the SPEC §5 reconstruction) search the naive box;
    ``"dp"`` is the exact grid solver over the naive box (deterministic; it ignores ``seed`` and
    ``evaluations``).

    efwa-pk's space (``prior``, :class:`PriorOptions`): by default the band round the shortest
    threat-free path (:func:`lavlink.plan.prior.free_path_space`) plus a coarse in-band grid
    optimum as a firework, falling back to the paper's candidate spaces where no threat-free path
    exists or it turns back; ``band="paper"`` is always the paper's candidate spaces (SPEC §4 with
    lavlink's chord rows, or ``prior_rule="spec"`` for the printed rows), cheapest mid-seed winning.

    Warm start: ``warm_start`` is the previous plan's waypoints in map units (start and target
    included, as :attr:`PlanResult.waypoints`); the part of it ahead of the new start is
    re-expressed on the new line and becomes one firework. ``x0`` adds fireworks or particles as
    ordinates of this line directly.
    """
    settings = scenario.planner
    n = settings.n if n is None else n
    method = settings.method if method is None else method
    seed = settings.seed if seed is None else seed
    k = settings.k if k is None else k
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    budget = evaluations or settings.evaluations or DEFAULT_EVALUATIONS[method]
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    scenario = zones_as_planned(scenario)
    zones = ZoneTable.of(scenario.zones) if scenario.zones else None
    objective = PathObjective.build(scenario.start, scenario.target, scenario.threats, n, k,
                                    deconfliction=scenario.deconfliction, zones=zones or ())
    grown: FreePath | None = None
    if method == "efwa-pk" and (prior or PRIOR).grow and zones is None:
        # the certificate's exact free path and the band's grown one in one graph pass (among
        # zones the grown one is a search of its own, made only when needed: zone_space)
        exact, grown = free_paths(scenario, n, (None, 1.0), zones)
        cert = certificate(scenario, k, exact)
    else:
        cert = certificate(scenario, k, zones=zones)
    warm: Array | None = None if x0 is None else np.atleast_2d(np.asarray(x0, dtype=float))
    if warm_start is not None:
        previous = waypoints_to_ordinates(warm_start, scenario.start, scenario.target, n)[None, :]
        warm = previous if warm is None else np.vstack([warm, previous])
    pk = prior or PRIOR
    if prior_rule is not None:
        pk = replace(pk, rule=prior_rule)
    if pk.band not in BANDS:
        raise ValueError(f"unknown band {pk.band!r}; expected one of {', '.join(BANDS)}")

    space = None
    extra = 0
    seeds: Array | None
    if method == "efwa-pk":
        space, seeds, extra = efwa_pk_space(scenario, objective, cert, pk, budget, grown, zones)
        if warm is not None:
            seeds = np.vstack([warm, seeds])
        if objective.traffic is not None:
            space, seeds, more = widen_for_traffic(objective, space, seeds)
            extra += more
            objective = objective.narrowed(space.bounds)
        bounds = space.bounds
    else:
        bounds = naive_bounds(objective.frame.length, n)
        seeds = warm
    opt_started = time.perf_counter()
    if method == "dp":
        opt = dp(objective, bounds, dp_options)
    elif method == "facpso":
        opt = facpso(objective, bounds, FACPSOOptions(max_evaluations=budget), rng, x0=seeds)
    else:
        # Choosing the space (mid-seeds, in-band grids) counts against the budget: ``evaluations``
        # is the total.
        opts = replace(options or PATH_EFWA, max_evaluations=max(1, budget - extra))
        opt = efwa(objective, bounds, opts, rng, x0=seeds)
    return _result(method, seed, objective, opt, bounds, started, opt_started, space, cert, extra)


def warm_up() -> float:
    """Load (or, on a clean checkout, compile) every compiled kernel with one tiny plan of each
    kind; returns the seconds it took. A long-running process (the bridge) calls it at start so
    that its first real replan pays no loading (about 0.2 s with numba's cache on disk, several
    seconds without)."""
    started = time.perf_counter()
    scenario = Scenario(name="warm-up", start=(0.0, 0.0), target=(40.0, 0.0),
                        threats=(Threat(1, (20.0, 1.0), 5.0),))
    plan(scenario, n=4, method="efwa-pk", evaluations=200, seed=0)
    crossing = Traffic("warm-up", (0.0, 2.0), ((20.0, -20.0), (20.0, 20.0)))
    plan(replace(scenario, deconfliction=Deconfliction((crossing,), speed=20.0, separation=2.0)), n=4,
         method="efwa-pk", evaluations=200, seed=0)
    encounters(np.array([[0.0, 0.0], [40.0, 0.0]]), Deconfliction((crossing,), speed=20.0, separation=2.0))
    plan(scenario, n=4, method="dp", dp_options=DPOptions(grid=11, refine_grid=7, max_passes=2))
    # the zones' kernels: a no-fly polygon inside an operating area
    zoned = replace(scenario, zones=(Zone(1, ((25.0, -4.0), (30.0, -4.0), (30.0, 4.0), (25.0, 4.0)), margin=0.5),
                                     Zone(2, ((-5.0, -20.0), (45.0, -20.0), (45.0, 20.0), (-5.0, 20.0)),
                                          inclusion=True, margin=0.5)))
    plan(zoned, n=4, method="efwa-pk", evaluations=200, seed=0)
    plan(zoned, n=4, method="dp", dp_options=DPOptions(grid=11, refine_grid=7, max_passes=2))
    return time.perf_counter() - started
