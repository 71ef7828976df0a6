r"""Benchmark of the Riccati-every-step loop (``sdreapf bench``): ratios against baselines, all in one run.

Absolute times on a shared machine are noisy; every part measures its baseline within the same
run, and the ratios are the result. ``parts`` (:data:`PARTS`) chooses what runs, each from the
module that measures it and prints its table:

* ``solve`` (:mod:`.bench_solve`): the CARE problems an agent really meets along a trajectory
  (``n = 4``, ``12``, ``24``, block structured and dense), every method against
  ``scipy.linalg.solve_continuous_are`` with BLAS limited to one thread, with residuals and the
  error of K;
* ``end-to-end`` (:mod:`.bench_end_to_end`): ``paper-uav`` and ``paper-arms-2`` on the fast path
  (``solver.method = auto``, compiled model kernels when available) against the plain SciPy loop
  (``solve_continuous_are``, the feedback, numpy model code, no checks: ``speedup``) and beside it
  the checked one (the project's accept checks at every step), with the largest state
  difference and the share of the fast wall time that the forward-error check costs;
* ``scaling`` and ``team`` (:mod:`.bench_scaling`): cost per agent-step of ``circle-swap`` teams
  of 2 to 128 hexarotors with and without neighbour culling, a culled 1,089-robot
  ``formation-grid`` row (when installed), the host-state control beside them
  (:mod:`.bench_copies`: copies of ``paper-uav``), and the 100-robot ``circle-swap`` against
  ``paper-uav``;
* ``methods`` (:mod:`.bench_methods`): ``random-encounters`` with 16 robots flown by each method
  (sdre, lqr, apf-force, cbf-qp decentralized and centralized, orca), per agent-step against the SDRE;
* ``realism`` (:mod:`.bench_realism`): ``paper-uav-realistic`` (actuators, wind, noise, delay)
  against ``paper-uav`` per agent-step;
* ``multibody`` (:mod:`.bench_multibody`): robots from URDF (Pinocchio) against the built-in arm
  and hexarotor per agent-step (needs the ``multibody`` extra);
* ``study`` (:mod:`.bench_study`): throughput of a study mixing methods at 1 and 2 processes, and against the SciPy loop;
* ``compile`` and ``user`` (:mod:`.bench_processes`): the first run's compile cost, and what a
  user waits for (whole ``sdreapf run`` processes, ``list``, ``--help``);
* ``memory`` (:mod:`.bench_memory`): the peak memory of a 100-robot run, and of a 1,089-robot 10 s run
  recording every k-th sample.

The report starts with the machine (CPU model from ``lscpu``, cores, load average, library
versions).
"""

from __future__ import annotations

import os
import platform
import subprocess
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy

from .. import accel
from ..blas import single_blas_thread
from ..config.scenario import load_scenario
from .bench_copies import host_control, host_control_table
from .bench_end_to_end import end_to_end, end_to_end_table
from .bench_memory import memory, memory_table, swarm_memory
from .bench_methods import methods_cost, methods_table
from .bench_multibody import multibody_cost, multibody_table
from .bench_processes import compile_cost, compile_table, user_table, user_wait
from .bench_realism import realism_cost, realism_table
from .bench_scaling import SCALING_COUNTS, SWARM_AGENTS, control_robots, scaling, scaling_table, swarm_note, team_table, team_vs_paper
from .bench_solve import per_solve, per_solve_table
from .bench_study import study_table, study_throughput
from .runner import warm_up_kernels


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


PARTS = ("solve", "end-to-end", "scaling", "team", "methods", "realism", "multibody", "study", "compile", "user", "memory")
"""What ``run_benchmark`` can measure (``parts``); all by default."""


def run_benchmark(
    *,
    steps: int = 400,
    repeats: int = 5,
    t_final_s: float | None = None,
    team_counts: Sequence[int] = SCALING_COUNTS,
    team_t_final_s: float = 0.2,
    parts: Sequence[str] = PARTS,
    big_team_t_final_s: float = 1.0,
    study_runs: int = 8,
    study_t_final_s: float = 4.0,
    memory_t_final_s: float = 10.0,
    big_team: int = 100,
    swarm_agents: int | None = None,
    swarm_t_final_s: float | None = None,
    methods_agents: int = 16,
    methods_t_final_s: float | None = None,
    swarm_memory_whole: bool = False,
) -> dict[str, Any]:
    """Run the chosen parts; ``t_final_s`` shortens the end-to-end runs (None: the scenarios' own).

    ``swarm_agents`` robots make the scaling part's swarm row (``swarm_t_final_s`` simulated;
    None: ``min(team_t_final_s, 0.1)``) and the memory part's swarm run (``memory_t_final_s``);
    None: 1,089 (:data:`~.bench_scaling.SWARM_AGENTS`) when the sweep reaches 128 robots, else
    the sweep's largest size (a short sweep, as ``--quick`` makes, gets a swarm row of its scale).
    The methods part flies ``methods_agents`` robots for ``methods_t_final_s`` (None:
    ``team_t_final_s``), ``min(repeats, 3)`` rounds. ``swarm_memory_whole`` runs the memory
    part's swarm to its end (minutes: the contact log grows with the contacts) instead of stopping
    it once its record is allocated.
    """
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise ValueError(f"unknown benchmark parts {unknown}; known: {', '.join(PARTS)}")
    started = time.perf_counter()
    swarm = swarm_agents if swarm_agents is not None else (SWARM_AGENTS if max(team_counts) >= 128 else max(team_counts))
    swarm_t = swarm_t_final_s if swarm_t_final_s is not None else min(team_t_final_s, 0.1)
    report: dict[str, Any] = {"machine": machine(), "parts": list(parts)}
    with single_blas_thread():
        report["warm_up_s"] = warm_up_kernels(load_scenario("paper-uav"))
        if "solve" in parts:
            report["per_solve"] = per_solve(steps, repeats)
        if "end-to-end" in parts:
            shorten = [] if t_final_s is None else [f"simulation.t_final_s={t_final_s}"]
            report["end_to_end"] = [end_to_end(name, shorten, repeats=3 if t_final_s is None else 1) for name in ("paper-uav", "paper-arms-2")]
        if "scaling" in parts:
            report["scaling"] = scaling(team_counts, team_t_final_s, repeats=min(repeats, 3), swarm_agents=swarm, swarm_t_final_s=swarm_t)
            note = swarm_note(agents=swarm)
            if note is not None:
                report["scaling_note"] = note
            report["scaling_control"] = host_control(control_robots(team_counts), team_t_final_s)
        if "team" in parts:
            report["team"] = team_vs_paper(big_team_t_final_s, big_team)
        if "methods" in parts:
            methods_t = methods_t_final_s if methods_t_final_s is not None else team_t_final_s
            report["methods"] = methods_cost(methods_agents, methods_t, rounds=min(repeats, 3))
        if "realism" in parts:
            report["realism"] = realism_cost(t_final_s, repeats=repeats)
        if "multibody" in parts:
            report["multibody"] = multibody_cost(t_final_s if t_final_s is not None else 1.0, repeats=min(repeats, 3))
        if "study" in parts:
            report["study"] = study_throughput(study_runs, study_t_final_s)
    # the parts below time whole processes: outside this process's BLAS limit
    if "compile" in parts:
        report["compile"] = compile_cost()
    if "user" in parts:
        report["user"] = user_wait(repeats=min(repeats, 3))
    if "memory" in parts:
        report["memory"] = memory(memory_t_final_s, big_team)
        report["memory"]["swarm"] = swarm_memory(memory_t_final_s, swarm, reports=None if swarm_memory_whole else 2)
    report["bench_wall_s"] = time.perf_counter() - started
    return report


def _machine_line(m: dict[str, Any]) -> str:
    load = ", ".join(f"{v:.2f}" for v in m.get("load_average", ()))
    return f"machine: {m['cpu']}, {m['cores']} cores ({m.get('hypervisor') or 'no hypervisor reported'}), load average {load} at the start"


_TABLES: tuple[tuple[str, Callable[[Any], list[str]]], ...] = (
    ("per_solve", per_solve_table),
    ("end_to_end", end_to_end_table),
    ("scaling", scaling_table),
    ("scaling_note", lambda note: [note, ""]),
    ("scaling_control", host_control_table),
    ("team", team_table),
    ("methods", methods_table),
    ("realism", realism_table),
    ("multibody", multibody_table),
    ("study", study_table),
    ("compile", compile_table),
    ("user", user_table),
    ("memory", memory_table),
)
"""The report's parts in the order their tables are printed, each with its table's formatter."""


def format_tables(report: dict[str, Any]) -> list[str]:
    """Markdown tables of a report (what ``sdreapf bench`` prints and docs/performance.md shows)."""
    lines = [_machine_line(report["machine"]), ""]
    for key, table in _TABLES:
        if key in report:
            lines += table(report[key])
    return lines
