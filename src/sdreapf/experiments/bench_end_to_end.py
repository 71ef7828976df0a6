r"""End-to-end part of ``sdreapf bench``: a scenario on the fast path against the plain SciPy loop and the checked one.

Three ways to run the same scenario (the same team, weights, world and rule, built again):

* the **plain SciPy loop**, the reference of ``speedup``: the loop a user would write, one
  ``scipy.linalg.solve_continuous_are`` per robot and control step, the gain
  :math:`G_K = R^{-1} B^\top K` by ``numpy.linalg.solve`` and :math:`u = u_{ff} - G_K e`, on the
  numpy model code, without any acceptance check (:class:`PlainScipyCareSolver`);
* the **checked SciPy loop**: the same solve followed by the project's acceptance checks at every
  step (:class:`~sdreapf.riccati.core.ScipyCareSolver`: forward-error estimate and Newton
  correction, residual, PSD, closed loop), on the numpy model code, reported beside it;
* the **fast path** (``solver.method = auto``, compiled model kernels when available), and its
  residual-only variant, whose wall time gives the share of the fast run that the forward-error
  check costs.

The fast runs are made before the two SciPy loops and inside each of them, after each tenth
(:mod:`.interleave`): a loop's ratio is against the mean of the fast runs made during that loop.
The largest state differences of the fast run against both loops are reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..config.scenario import BuiltScenario, build, load_scenario
from ..models.base import Array, SDCModel, sdc_blocks_of
from ..riccati.core import CareSolver, RiccatiChecks, RiccatiResult, ScipyCareSolver
from ..riccati.fast import FastCareSolver
from ..sim.simulate import simulate
from ..sim.trajectory import SimulationResult
from .bench_agents import with_solvers
from .interleave import Interleaved


class PlainScipyCareSolver(CareSolver):
    r"""``scipy.linalg.solve_continuous_are`` and the gain :math:`G_K = R^{-1} B^\top K`, nothing else: the plain loop's solver.

    No cast or shape check before the solve and no acceptance check after it (no forward-error
    estimate, residual, PSD or closed-loop test), as in the loop a user writes around SciPy. The
    result's ``residual`` and ``spectral_abscissa`` are NaN: not computed. A benchmark reference
    only; a controller for real use takes :class:`~sdreapf.riccati.core.ScipyCareSolver`.
    """

    name = "scipy-plain"

    def solve(self, A: Array, B: Array, Q: Array, R: Array) -> RiccatiResult:
        r""":math:`K` from SciPy's generalized-Schur method and :math:`G_K = R^{-1} B^\top K`, unchecked."""
        K = sla.solve_continuous_are(A, B, Q, R)
        return RiccatiResult(K=K, gain=np.linalg.solve(R, B.T @ K), residual=np.nan, spectral_abscissa=np.nan, method=self.name)


def _plain(design: SDCModel, checks: RiccatiChecks) -> CareSolver:
    return PlainScipyCareSolver(checks)


def _checked(design: SDCModel, checks: RiccatiChecks) -> CareSolver:
    return ScipyCareSolver(checks)


def _fast_solver(design: SDCModel, checks: RiccatiChecks, **options: Any) -> CareSolver:
    return FastCareSolver(checks, blocks=sdc_blocks_of(design), **options)


def _residual_only(design: SDCModel, checks: RiccatiChecks) -> CareSolver:
    return _fast_solver(design, checks, accuracy_check=False, tol=1e-12)


def _loop(built: BuiltScenario, solver: Any, during: Interleaved[Any]) -> tuple[SimulationResult, float]:
    """A SciPy loop of ``built`` on the numpy model code with ``during`` as its progress; (result, wall s without the pauses)."""
    result = simulate(with_solvers(built, solver, compiled=False), built.config, world=built.world, progress=during)
    return result, result.wall_time_s - during.paused_s


def end_to_end(scenario: str, overrides: Sequence[str] = (), repeats: int = 3, interleaved: int = 10) -> dict[str, Any]:
    """Fast path vs the plain SciPy loop (``speedup``) and vs the checked SciPy loop, the fast runs made inside each loop.

    The fast path and its residual-only variant run once each after every ``1/interleaved`` of
    each SciPy loop, inside its progress callback (:class:`~.interleave.Interleaved`; the pauses
    are taken out of the loop's wall time), and ``repeats`` times each before the loops (reported,
    and the reference if a loop reports no progress). A loop's ratio is against the mean of the
    fast runs made during it: the loop's wall time is a time average of the machine's drifting
    speed, and so is the mean of short runs spread evenly over it. ``fast_wall_s`` is the mean
    of the runs made during both loops; the best fast run is reported too.
    """
    document = load_scenario(scenario, list(overrides))
    built = build(document)
    # the fast runs get their own weights, world and rule: they run while a SciPy loop is paused mid-run
    built_fast = build(document)

    def fast_pair() -> tuple[SimulationResult, SimulationResult]:
        config, world = built_fast.config, built_fast.world
        checked = simulate(with_solvers(built_fast, _fast_solver), config, world=world)
        unchecked = simulate(with_solvers(built_fast, _residual_only), config, world=world)
        return checked, unchecked

    pairs = [fast_pair() for _ in range(repeats)]
    during_plain = Interleaved(fast_pair, interleaved)
    plain, plain_wall = _loop(built, _plain, during_plain)
    during_checked = Interleaved(fast_pair, interleaved)
    base, base_wall = _loop(built, _checked, during_checked)

    def mean_wall(runs: list[tuple[SimulationResult, SimulationResult]], which: int = 0) -> float:
        return float(np.mean([pair[which].wall_time_s for pair in (runs or pairs)]))

    during = during_plain.results + during_checked.results
    fast_walls = [checked.wall_time_s for checked, _ in pairs + during]
    fast_wall, unchecked_wall = mean_wall(during), mean_wall(during, 1)
    fast_during_plain, fast_during_checked = mean_wall(during_plain.results), mean_wall(during_checked.results)
    fast = pairs[0][0]
    t_sim = built.config.n_steps * built.config.dt_s

    def difference(reference: SimulationResult) -> float:
        return max(float(np.abs(a.states - b.states).max()) for a, b in zip(reference.agents, fast.agents, strict=True))

    return {
        "scenario": scenario,
        "agents": len(built.agents),
        "simulated_s": t_sim,
        "status": [base.status.value, fast.status.value],
        "plain_loop_status": plain.status.value,
        "plain_loop_wall_s": plain_wall,
        "scipy_loop_wall_s": base_wall,
        "fast_wall_s": fast_wall,
        "fast_wall_s_runs": fast_walls,
        "fast_runs_before_during": [repeats, len(during)],
        "fast_runs_during_plain_checked": [len(during_plain.results), len(during_checked.results)],
        "fast_wall_s_during_plain_loop": fast_during_plain,
        "fast_wall_s_during_checked_loop": fast_during_checked,
        "fast_residual_only_wall_s": unchecked_wall,
        "accuracy_check_share": 1.0 - unchecked_wall / fast_wall,
        "speedup": plain_wall / fast_during_plain,
        "speedup_vs_best_fast_run": plain_wall / min(fast_walls),
        "speedup_vs_checked_loop": base_wall / fast_during_checked,
        "checked_vs_plain_loop": base_wall / plain_wall,
        "real_time_factor_plain_loop": t_sim / plain_wall,
        "real_time_factor_scipy_loop": t_sim / base_wall,
        "real_time_factor_fast": t_sim / fast_wall,
        "max_state_difference": difference(base),
        "max_state_difference_plain_loop": difference(plain),
        "fast_methods": fast.riccati.methods,
        "fast_max_residual": fast.riccati.max_residual,
    }


def end_to_end_table(rows: list[dict[str, Any]]) -> list[str]:
    """The markdown table of :func:`end_to_end` reports (one row each), and a blank line."""
    lines = [
        "| scenario | agents | simulated s | plain scipy loop wall s | checked scipy loop wall s (x plain) | fast wall s (mean of the runs during the loops) "
        "| fast runs (before + during) | x vs plain loop | x vs plain loop, best fast run | x vs checked loop | RTF plain | RTF fast "
        "| max state diff (vs checked; vs plain) | fast, residual only wall s | accuracy check share of the fast wall |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        before, during = r["fast_runs_before_during"]
        lines.append(
            f"| {r['scenario']} | {r['agents']} | {r['simulated_s']:g} | {r['plain_loop_wall_s']:.2f} "
            f"| {r['scipy_loop_wall_s']:.2f} ({r['checked_vs_plain_loop']:.2f}) | {r['fast_wall_s']:.2f} | {before} + {during} "
            f"| {r['speedup']:.1f} | {r['speedup_vs_best_fast_run']:.1f} | {r['speedup_vs_checked_loop']:.1f} "
            f"| {r['real_time_factor_plain_loop']:.2f} | {r['real_time_factor_fast']:.2f} "
            f"| {r['max_state_difference']:.1e}; {r['max_state_difference_plain_loop']:.1e} "
            f"| {r['fast_residual_only_wall_s']:.2f} | {100 * r['accuracy_check_share']:.0f} % |"
        )
    lines.append("")
    return lines
