"""End-to-end part of ``sdreapf bench``: a scenario on the fast path against the straightforward loop.

The fast path (``solver.method = auto``, compiled model kernels when available) against the
SciPy solver with its accept checks at every step on the numpy model code, with the largest state
difference between the two runs, and the share of the fast run's wall time that the forward-error
check costs (against the same fast run with the residual-only acceptance). The fast runs are made
before the SciPy loop and inside it, after each tenth (:mod:`.interleave`); the mean of those made
during the loop counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config.scenario import build, load_scenario
from ..models.base import SDCModel, sdc_blocks_of
from ..riccati.core import CareSolver, RiccatiChecks, ScipyCareSolver
from ..riccati.fast import FastCareSolver
from ..sim.simulate import simulate
from ..sim.trajectory import SimulationResult
from .bench_agents import with_solvers
from .interleave import Interleaved


def end_to_end(scenario: str, overrides: Sequence[str] = (), repeats: int = 3, interleaved: int = 10) -> dict[str, Any]:
    """Fast path vs the SciPy-per-step loop (one run), the fast runs made inside the loop.

    The fast path and its residual-only variant run once each after every ``1/interleaved`` of
    the SciPy loop, inside its progress callback (:class:`~.interleave.Interleaved`; the pauses
    are taken out of the loop's wall time), and ``repeats`` times each before it (reported, and
    the reference if the loop reports no progress). The fast walls are the means of the runs made
    during the loop: the loop's wall time is a time average of the machine's drifting speed, and
    so is the mean of short runs spread evenly over it. The best fast run is reported too.
    """
    document = load_scenario(scenario, list(overrides))
    built = build(document)
    # the fast runs get their own weights, world and rule: they run while the SciPy loop is paused mid-run
    built_fast = build(document)

    def fast_solver(design: SDCModel, checks: RiccatiChecks, **options: Any) -> CareSolver:
        return FastCareSolver(checks, blocks=sdc_blocks_of(design), **options)

    def fast_pair() -> tuple[SimulationResult, SimulationResult]:
        config, world = built_fast.config, built_fast.world
        checked = simulate(with_solvers(built_fast, fast_solver), config, world=world)
        unchecked = simulate(with_solvers(built_fast, lambda design, checks: fast_solver(design, checks, accuracy_check=False, tol=1e-12)), config, world=world)
        return checked, unchecked

    pairs = [fast_pair() for _ in range(repeats)]
    during = Interleaved(fast_pair, interleaved)
    base = simulate(with_solvers(built, lambda design, checks: ScipyCareSolver(checks), compiled=False), built.config, world=built.world, progress=during)
    base_wall = base.wall_time_s - during.paused_s
    fast_walls = [checked.wall_time_s for checked, _ in pairs + during.results]
    counted = during.results or pairs
    fast_wall = float(np.mean([checked.wall_time_s for checked, _ in counted]))
    unchecked_wall = float(np.mean([unchecked.wall_time_s for _, unchecked in counted]))
    fast = pairs[0][0]
    t_sim = built.config.n_steps * built.config.dt_s
    diff = max(float(np.abs(a.states - b.states).max()) for a, b in zip(base.agents, fast.agents, strict=True))
    return {
        "scenario": scenario,
        "agents": len(built.agents),
        "simulated_s": t_sim,
        "status": [base.status.value, fast.status.value],
        "scipy_loop_wall_s": base_wall,
        "fast_wall_s": fast_wall,
        "fast_wall_s_runs": fast_walls,
        "fast_runs_before_during": [repeats, len(during.results)],
        "fast_residual_only_wall_s": unchecked_wall,
        "accuracy_check_share": 1.0 - unchecked_wall / fast_wall,
        "speedup": base_wall / fast_wall,
        "speedup_vs_best_fast_run": base_wall / min(fast_walls),
        "real_time_factor_scipy_loop": t_sim / base_wall,
        "real_time_factor_fast": t_sim / fast_wall,
        "max_state_difference": diff,
        "fast_methods": fast.riccati.methods,
        "fast_max_residual": fast.riccati.max_residual,
    }


def end_to_end_table(rows: list[dict[str, Any]]) -> list[str]:
    """The markdown table of :func:`end_to_end` reports (one row each), and a blank line."""
    lines = [
        "| scenario | agents | simulated s | scipy loop wall s | fast wall s (mean of the runs during the loop) | fast runs (before + during) | x "
        "| x vs the best fast run | RTF scipy | RTF fast | max state diff | fast, residual only wall s | accuracy check share of the fast wall |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        before, during = r["fast_runs_before_during"]
        lines.append(
            f"| {r['scenario']} | {r['agents']} | {r['simulated_s']:g} | {r['scipy_loop_wall_s']:.2f} | {r['fast_wall_s']:.2f} | {before} + {during} "
            f"| {r['speedup']:.1f} | {r['speedup_vs_best_fast_run']:.1f} | {r['real_time_factor_scipy_loop']:.2f} | {r['real_time_factor_fast']:.2f} "
            f"| {r['max_state_difference']:.1e} | {r['fast_residual_only_wall_s']:.2f} | {100 * r['accuracy_check_share']:.0f} % |"
        )
    lines.append("")
    return lines
