r"""Per-solve part of ``sdreapf bench``: the CARE problems of real trajectories, every method against SciPy.

The problems an agent really meets along a trajectory (``n = 4``: the responsible arm of
``paper-arms-2``; ``n = 12``: the responsible hexarotor of ``paper-uav``; ``n = 24``: both
hexarotors as one problem), solved in trajectory order by each method of :data:`SOLVE_METHODS`,
against ``scipy.linalg.solve_continuous_are`` with BLAS limited to one thread. The ``dense``
variants apply a fixed random orthogonal change of state coordinates, :math:`A' = P A P^\top`,
:math:`B' = P B`, :math:`Q' = P Q P^\top` (so :math:`K' = P K P^\top`), which removes the block
structure and leaves the difficulty unchanged. Every result's normalized residual is recomputed
here with :func:`sdreapf.riccati.normalized_residual`, and its K compared with SciPy's.
``auto (warm), residual only`` is the loop's solver with the acceptance it had before the
forward-error check (``FastCareSolver(accuracy_check=False, tol=1e-12)``: a warm start whose
residual is below 1e-12 is returned after zero iterations); its ratio to ``auto (warm)`` is the
cost of the check.

Timing: the methods are interleaved, each pass over the sequence is timed, and the best pass
counts (background load only ever adds time).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..config.scenario import build, load_scenario
from ..models.base import SDCModel
from ..riccati.core import Array, CareSolver, RiccatiChecks, RiccatiResult, ScipyCareSolver, normalized_residual
from ..riccati.fast import FastCareSolver
from ..sim.simulate import simulate
from .bench_agents import with_solvers

Problem = tuple[Array, Array, Array, Array]
"""One CARE problem (A, B, Q, R): (n, n), (n, m), (n, n), (m, m)."""


class _Recorder(CareSolver):
    """Solves with SciPy and keeps a copy of every problem it was given."""

    name = "scipy"

    def __init__(self, inner: CareSolver) -> None:
        super().__init__(inner.checks)
        self.inner = inner
        self.problems: list[Problem] = []

    def solve(self, A: Array, B: Array, Q: Array, R: Array) -> RiccatiResult:
        """Keep a copy of the problem, then solve it with the inner solver."""
        self.problems.append((A.copy(), B.copy(), Q.copy(), np.array(R, dtype=float)))
        return self.inner.solve(A, B, Q, R)


def trajectory_problems(scenario: str, agent: str, steps: int, overrides: Sequence[str] = ()) -> list[Problem]:
    """The CARE problems ``agent`` meets in the first ``steps`` control steps of ``scenario`` (dt = 1 ms)."""
    built = build(load_scenario(scenario, [f"simulation.t_final_s={steps}e-3", "simulation.dt_s=1e-3", *overrides]))
    recorders: list[_Recorder] = []  # one per agent, in the team's order

    def recorder(design: SDCModel, checks: RiccatiChecks) -> CareSolver:
        recorders.append(_Recorder(ScipyCareSolver(checks)))
        return recorders[-1]

    agents = with_solvers(built, recorder)
    simulate(agents, built.config, world=built.world)
    for a, recorded in zip(agents, recorders, strict=True):
        if a.name == agent:
            return recorded.problems[:steps]
    raise KeyError(agent)


def stacked(first: list[Problem], second: list[Problem]) -> list[Problem]:
    """Two agents' problems as one block-diagonal problem per step."""
    out = []
    for (A1, B1, Q1, R1), (A2, B2, Q2, R2) in zip(first, second, strict=False):
        out.append((sla.block_diag(A1, A2), sla.block_diag(B1, B2), sla.block_diag(Q1, Q2), sla.block_diag(R1, R2)))
    return out


def densified(problems: list[Problem], seed: int = 7) -> list[Problem]:
    """Apply one fixed random orthogonal change of state coordinates P to every problem."""
    n = problems[0][0].shape[0]
    P, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(n, n)))
    return [(P @ A @ P.T, P @ B, P @ Q @ P.T, R) for A, B, Q, R in problems]


def _scipy_raw(problems: list[Problem]) -> list[Array]:
    return [sla.solve_continuous_are(A, B, Q, R) for A, B, Q, R in problems]


def _solver_pass(factory: Callable[[], CareSolver]) -> Callable[[list[Problem]], list[Array]]:
    def run(problems: list[Problem]) -> list[Array]:
        solver = factory()
        return [solver.solve(A, B, Q, R).K for A, B, Q, R in problems]

    return run


SOLVE_METHODS: dict[str, Callable[[list[Problem]], list[Array]]] = {
    "scipy": _scipy_raw,
    "scipy+checks": _solver_pass(ScipyCareSolver),
    "schur (cold)": _solver_pass(lambda: FastCareSolver(warm=False, use_blocks=False, compiled=False)),
    "auto (cold)": _solver_pass(lambda: FastCareSolver(warm=False)),
    "nk warm, numpy": _solver_pass(lambda: FastCareSolver(use_blocks=False, compiled=False)),
    "nk warm, compiled": _solver_pass(lambda: FastCareSolver(use_blocks=False)),
    "auto (warm)": _solver_pass(FastCareSolver),
    "auto (warm), residual only": _solver_pass(lambda: FastCareSolver(accuracy_check=False, tol=1e-12)),
}
"""Methods of the per-solve table. 'cold' solvers forget everything between calls."""


def time_solves(problems: list[Problem], repeats: int) -> dict[str, dict[str, float]]:
    """Best per-solve time (us), max normalized residual and max relative K error vs SciPy, per method."""
    best = dict.fromkeys(SOLVE_METHODS, np.inf)
    results: dict[str, list[Array]] = {}
    for method, run in SOLVE_METHODS.items():  # one untimed pass: compile, warm caches, keep results
        results[method] = run(problems)
    for _ in range(repeats):
        for method, run in SOLVE_METHODS.items():
            started = time.perf_counter()
            run(problems)
            best[method] = min(best[method], (time.perf_counter() - started) / len(problems))
    reference = results["scipy"]
    out = {}
    for method in SOLVE_METHODS:
        residual = max(normalized_residual(A, B, Q, R, 0.5 * (K + K.T)) for (A, B, Q, R), K in zip(problems, results[method], strict=True))
        error = max(float(np.abs(K - K0).max() / np.abs(K0).max()) for K, K0 in zip(results[method], reference, strict=True))
        out[method] = {"us_per_solve": best[method] * 1e6, "speedup_vs_scipy": best["scipy"] / best[method], "max_residual": residual, "max_rel_K_error": error}
    return out


def per_solve(steps: int, repeats: int) -> dict[str, dict[str, dict[str, float]]]:
    """:func:`time_solves` of the four problem sets (``steps`` trajectory steps each), by label."""
    uav = {name: trajectory_problems("paper-uav", name, steps) for name in ("uav1", "uav2")}
    sets = {"n=4 (paper-arms-2 right arm)": trajectory_problems("paper-arms-2", "right", steps)}
    sets["n=12 (paper-uav uav2)"] = uav["uav2"]
    sets["n=12 dense"] = densified(uav["uav2"])
    sets["n=24 dense (both UAVs)"] = densified(stacked(uav["uav1"], uav["uav2"]))
    return {label: time_solves(problems, repeats) for label, problems in sets.items()}


def per_solve_table(per_solve: dict[str, Any]) -> list[str]:
    """The markdown table of :func:`per_solve`'s report, and a blank line."""
    lines = ["| problem | method | us/solve | x vs scipy | max residual | max rel. K error |", "|---|---|---|---|---|---|"]
    for label, methods in per_solve.items():
        for method, r in methods.items():
            lines.append(
                f"| {label} | {method} | {r['us_per_solve']:.1f} | {r['speedup_vs_scipy']:.1f} | {r['max_residual']:.1e} | {r['max_rel_K_error']:.1e} |"
            )
    lines.append("")
    return lines
