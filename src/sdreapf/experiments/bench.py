r"""Benchmark of the Riccati-every-step loop: ratios against single-thread SciPy, all in one process.

Three parts, each measured within the same run (absolute times on a shared machine are noisy;
the ratios are the result):

1. **Per solve**: the CARE problems an agent really meets along a trajectory (``n = 4``: the
   responsible arm of ``paper-arms-2``; ``n = 12``: the responsible hexarotor of ``paper-uav``;
   ``n = 24``: both hexarotors as one problem), solved in trajectory order by each method, against
   ``scipy.linalg.solve_continuous_are`` with BLAS limited to one thread. The ``dense`` variants
   apply a fixed random orthogonal change of state coordinates, :math:`A' = P A P^\top`,
   :math:`B' = P B`, :math:`Q' = P Q P^\top` (so :math:`K' = P K P^\top`), which removes the block
   structure and leaves the difficulty unchanged. Every result's normalized residual is recomputed
   here with :func:`sdreapf.riccati.normalized_residual`, and its K compared with SciPy's.
   ``auto (warm), residual only`` is the loop's solver with the acceptance it had before the
   forward-error check (``FastCareSolver(accuracy_check=False, tol=1e-12)``: a warm start whose
   residual is below 1e-12 is returned after zero iterations); its ratio to ``auto (warm)`` is
   the cost of the check.
   Timing: the methods are interleaved, each pass over the sequence is timed, and the best pass
   counts (background load only ever adds time).
2. **End to end**: a scenario with the fast path (``solver.method = auto``, compiled model kernels
   when available) against the straightforward loop (SciPy solver and accept checks at every step,
   numpy model code), with the largest state difference between the two runs, and the share of
   the fast run's wall time that the forward-error check costs (against the same fast run with
   the residual-only acceptance). The fast runs are made before the SciPy loop and inside it,
   after each tenth (:mod:`.interleave`); the mean of those made during the loop counts.
3. **Team scale** (:mod:`.bench_team`): cost per agent-step of ``circle-swap`` teams of 2 to 128
   hexarotors with and without neighbour culling, the 100-robot ``circle-swap`` against
   ``paper-uav``, study throughput at 1 and 2 processes, the first run's compile cost, what a
   user waits for (whole ``sdreapf run`` processes, ``list``, ``--help``), and the peak memory
   of a 100-robot run.

The report starts with the machine (CPU model from ``lscpu``, cores, load average, library
versions); ``parts`` chooses what runs.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import subprocess
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy
import scipy.linalg as sla

from .. import accel
from ..config.scenario import BuiltScenario, build, load_scenario
from ..control.sdre import SDREController
from ..riccati.core import Array, CareSolver, RiccatiResult, ScipyCareSolver, normalized_residual, single_blas_thread
from ..riccati.fast import FastCareSolver
from ..sim.simulate import Agent, SimulationResult, simulate
from . import bench_team
from .interleave import Interleaved
from .runner import warm_up_kernels

Problem = tuple[Array, Array, Array, Array]


class _Recorder(CareSolver):
    """Solves with SciPy and keeps a copy of every problem it was given."""

    name = "scipy"

    def __init__(self, inner: CareSolver) -> None:
        super().__init__(inner.checks)
        self.inner = inner
        self.problems: list[Problem] = []

    def solve(self, A: Array, B: Array, Q: Array, R: Array) -> RiccatiResult:
        self.problems.append((A.copy(), B.copy(), Q.copy(), np.array(R, dtype=float)))
        return self.inner.solve(A, B, Q, R)


def _with_solvers(built: BuiltScenario, make: Callable[[SDREController], CareSolver], *, compiled: bool | None = None) -> list[Agent]:
    """Rebuild the agents with new solvers (and, if asked, models with ``compiled`` set)."""
    agents = []
    for a in built.agents:
        c = a.controller
        if not isinstance(c, SDREController):
            raise TypeError(f"{a.name}: the benchmark compares Riccati solvers of SDRE controllers, not {type(c).__name__}")
        plant, design = a.plant, c.model
        if compiled is not None:
            plant = dataclasses.replace(plant, compiled=compiled) if hasattr(plant, "compiled") else plant  # type: ignore[type-var]
            design = dataclasses.replace(design, compiled=compiled) if hasattr(design, "compiled") else design  # type: ignore[type-var]
        controller = SDREController(design, c.goal, c.weight, c.R, solver=make(c), failure_policy=c.failure_policy, dt_s=c.dt_s)
        agents.append(dataclasses.replace(a, plant=plant, controller=controller))
    return agents


def trajectory_problems(scenario: str, agent: str, steps: int, overrides: Sequence[str] = ()) -> list[Problem]:
    """The CARE problems ``agent`` meets in the first ``steps`` control steps of ``scenario``."""
    built = build(load_scenario(scenario, [f"simulation.t_final_s={steps}e-3", "simulation.dt_s=1e-3", *overrides]))
    agents = _with_solvers(built, lambda c: _Recorder(ScipyCareSolver(c.solver.checks)))
    simulate(agents, built.config, world=built.world)
    for a in agents:
        if a.name == agent:
            return a.controller.solver.problems[:steps]  # type: ignore[attr-defined]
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

    def fast_solver(c: SDREController, **options: Any) -> CareSolver:
        return FastCareSolver(c.solver.checks, blocks=getattr(c.model, "sdc_blocks", None), **options)

    def fast_pair() -> tuple[SimulationResult, SimulationResult]:
        config, world = built_fast.config, built_fast.world
        checked = simulate(_with_solvers(built_fast, fast_solver), config, world=world)
        unchecked = simulate(_with_solvers(built_fast, lambda c: fast_solver(c, accuracy_check=False, tol=1e-12)), config, world=world)
        return checked, unchecked

    pairs = [fast_pair() for _ in range(repeats)]
    during = Interleaved(fast_pair, interleaved)
    base = simulate(_with_solvers(built, lambda c: ScipyCareSolver(c.solver.checks), compiled=False), built.config, world=built.world, progress=during)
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


def circle_team(n_agents: int, t_final_s: float) -> list[str]:
    """``--set`` overrides turning ``paper-uav`` into n hexarotors swapping antipodal points on a circle."""
    radius = max(2.0, n_agents * 1.2 / (2 * np.pi))
    agents = []
    for i in range(n_agents):
        a = 2 * np.pi * i / n_agents
        start = [radius * np.cos(a), radius * np.sin(a), 0.0]
        goal = [-start[0], -start[1], 1.0]
        agents.append(
            "{"
            + f'name = "uav{i + 1}", model = "hexarotor", plant = "hover", '
            + f"initial_state = [{start[0]}, {start[1]}, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], "
            + f"goal = [{goal[0]}, {goal[1]}, {goal[2]}, 0, 0, 0, 0, 0, 0, 0, 0, 0], "
            + "q = [0, 0, 0, 0, 0, 0, 0.5, 0.5, 0.5, 0, 0, 0], avoidance_entries = [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0], "
            + "r = [0.01, 0.01, 0.01, 1, 1, 1]}"
        )
    responsible = ", ".join(f'"uav{i + 1}"' for i in range(n_agents))
    return [f"simulation.t_final_s={t_final_s}", "solver.method=auto", f"agents=[{', '.join(agents)}]", f"avoidance.responsible=[{responsible}]"]


def _lscpu() -> dict[str, str]:
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    return {k.strip(): v.strip() for k, _, v in (line.partition(":") for line in text.splitlines()) if v}


def machine() -> dict[str, Any]:
    """What the numbers were measured on."""
    from threadpoolctl import threadpool_info

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            cpu = next((line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")), cpu)
    except OSError:
        pass
    lscpu = _lscpu()
    cpu = lscpu.get("Model name", cpu)
    blas = [f"{i.get('internal_api')} {i.get('version')} ({i.get('num_threads')} threads)" for i in threadpool_info() if i.get("user_api") == "blas"]
    try:
        import numba

        numba_version: str | None = numba.__version__
    except ImportError:
        numba_version = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "threads_per_core": lscpu.get("Thread(s) per core"),
        "hypervisor": lscpu.get("Hypervisor vendor"),
        "load_average": os.getloadavg(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba_version,
        "compiled_kernels": accel.AVAILABLE,
        "blas": blas,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
    }


PARTS = ("solve", "end-to-end", "scaling", "team", "study", "compile", "user", "memory")
"""What ``run_benchmark`` can measure (``parts``); all by default."""


def run_benchmark(
    *,
    steps: int = 400,
    repeats: int = 5,
    t_final_s: float | None = None,
    team_counts: Sequence[int] = bench_team.SCALING_COUNTS,
    team_t_final_s: float = 0.2,
    parts: Sequence[str] = PARTS,
    big_team_t_final_s: float = 1.0,
    study_runs: int = 8,
    study_t_final_s: float = 4.0,
    memory_t_final_s: float = 10.0,
    big_team: int = 100,
) -> dict[str, Any]:
    """Run the chosen parts; ``t_final_s`` shortens the end-to-end runs (None: the scenarios' own)."""
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise ValueError(f"unknown benchmark parts {unknown}; known: {', '.join(PARTS)}")
    started = time.perf_counter()
    report: dict[str, Any] = {"machine": machine(), "parts": list(parts)}
    with single_blas_thread():
        report["warm_up_s"] = warm_up_kernels(load_scenario("paper-uav"))
        if "solve" in parts:
            uav = {name: trajectory_problems("paper-uav", name, steps) for name in ("uav1", "uav2")}
            sets = {"n=4 (paper-arms-2 right arm)": trajectory_problems("paper-arms-2", "right", steps)}
            sets["n=12 (paper-uav uav2)"] = uav["uav2"]
            sets["n=12 dense"] = densified(uav["uav2"])
            sets["n=24 dense (both UAVs)"] = densified(stacked(uav["uav1"], uav["uav2"]))
            report["per_solve"] = {label: time_solves(problems, repeats) for label, problems in sets.items()}
        if "end-to-end" in parts:
            shorten = [] if t_final_s is None else [f"simulation.t_final_s={t_final_s}"]
            report["end_to_end"] = [end_to_end(name, shorten, repeats=3 if t_final_s is None else 1) for name in ("paper-uav", "paper-arms-2")]
        if "scaling" in parts:
            report["scaling"] = bench_team.scaling(team_counts, team_t_final_s, repeats=min(repeats, 3))
        if "team" in parts:
            report["team"] = bench_team.team_vs_paper(big_team_t_final_s, big_team)
        if "study" in parts:
            report["study"] = bench_team.study_throughput(study_runs, study_t_final_s)
    # the parts below time whole processes: outside this process's BLAS limit
    if "compile" in parts:
        report["compile"] = bench_team.compile_cost()
    if "user" in parts:
        report["user"] = bench_team.user_wait(repeats=min(repeats, 3))
    if "memory" in parts:
        report["memory"] = bench_team.memory(memory_t_final_s, big_team)
    report["bench_wall_s"] = time.perf_counter() - started
    return report


def _machine_line(m: dict[str, Any]) -> str:
    load = ", ".join(f"{v:.2f}" for v in m.get("load_average", ()))
    return f"machine: {m['cpu']}, {m['cores']} cores ({m.get('hypervisor') or 'no hypervisor reported'}), load average {load} at the start"


def format_tables(report: dict[str, Any]) -> list[str]:
    """Markdown tables of a report (what ``sdreapf bench`` prints and docs/performance.md shows)."""
    lines = [_machine_line(report["machine"]), ""]
    if "per_solve" in report:
        lines += ["| problem | method | us/solve | x vs scipy | max residual | max rel. K error |", "|---|---|---|---|---|---|"]
        for label, methods in report["per_solve"].items():
            for method, r in methods.items():
                lines.append(
                    f"| {label} | {method} | {r['us_per_solve']:.1f} | {r['speedup_vs_scipy']:.1f} | {r['max_residual']:.1e} | {r['max_rel_K_error']:.1e} |"
                )
        lines.append("")
    if "end_to_end" in report:
        lines += [
            "| scenario | agents | simulated s | scipy loop wall s | fast wall s (mean of the runs during the loop) | fast runs (before + during) | x "
            "| x vs the best fast run | RTF scipy | RTF fast | max state diff | fast, residual only wall s | accuracy check share of the fast wall |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in report["end_to_end"]:
            before, during = r["fast_runs_before_during"]
            lines.append(
                f"| {r['scenario']} | {r['agents']} | {r['simulated_s']:g} | {r['scipy_loop_wall_s']:.2f} | {r['fast_wall_s']:.2f} | {before} + {during} "
                f"| {r['speedup']:.1f} | {r['speedup_vs_best_fast_run']:.1f} | {r['real_time_factor_scipy_loop']:.2f} | {r['real_time_factor_fast']:.2f} "
                f"| {r['max_state_difference']:.1e} | {r['fast_residual_only_wall_s']:.2f} | {100 * r['accuracy_check_share']:.0f} % |"
            )
        lines.append("")
    lines += bench_team.format_team_tables(report)
    return lines
