"""Study part of ``sdreapf bench``: runs per minute of a small study at 1 and 2 processes, and against the SciPy loop.

``random-encounters`` (8 robots, ``t_final_s`` each, seeds 0..runs-1, the ideal profile; run k
flown by the method ``STUDY_METHODS[k % len(STUDY_METHODS)]``: the SDRE, CBF-QP and ORCA in
turn, as a study comparing methods mixes them) through a
:class:`~concurrent.futures.ProcessPoolExecutor` of 1 and 2 workers (warmed up before the clock
starts; the two alternate in chunks of the seeds): runs per minute, and the 2-process speed-up;
the SciPy loop's cost per SDRE run is estimated from a ``scipy_slice_s`` slice of seed 0 (scaled
to the run length), the study's throughput compared with it (a study whose every run cost what a
SciPy-loop SDRE run costs).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from ..config.scenario import build, load_scenario
from ..riccati.core import ScipyCareSolver
from ..sim.simulate import simulate
from .bench_agents import with_solvers
from .runner import warm_up_kernels

STUDY_METHODS = ("sdre", "cbf-qp", "orca")
"""The methods of the study's runs, in turn (``controller.kind``)."""


def _study_run(seed: int, t_final_s: float, method: str = "sdre") -> float:
    overrides = [f"generator.seed={seed}", f"simulation.t_final_s={t_final_s}", "realism.profile=ideal", f"controller.kind={method}"]
    built = build(load_scenario("random-encounters", overrides))
    return simulate(built.agents, built.config, world=built.world).wall_time_s


def _warm(_: int, methods: Sequence[str] = STUDY_METHODS) -> float:
    for method in methods:  # imports and compilation of every method's first run: before the clock starts
        _study_run(0, 0.002, method)
    return warm_up_kernels(load_scenario("paper-uav")) or 0.0


def study_throughput(
    runs: int = 8,
    t_final_s: float = 4.0,
    workers: Sequence[int] = (1, 2),
    scipy_slice_s: float = 0.1,
    rounds: int = 2,
    methods: Sequence[str] = STUDY_METHODS,
) -> dict[str, Any]:
    """Runs per minute of a small random-encounters study of mixed methods at 1 and 2 processes, and the SciPy loop per SDRE run.

    Every process count runs seeds 0..runs-1 (seed k with ``methods[k % len(methods)]``), in
    ``rounds`` chunks that alternate between the process counts (their pools stay open), so that
    each sees the same stretches of a shared machine. ``mean_run_wall_s_by_method`` (of the
    1-process runs) says what each method's runs cost.
    """
    chosen = [methods[seed % len(methods)] for seed in range(runs)]
    out: dict[str, Any] = {"runs": runs, "simulated_s": t_final_s, "agents": 8, "rounds": rounds, "methods": chosen}
    pools = {w: ProcessPoolExecutor(max_workers=w) for w in workers}
    elapsed = dict.fromkeys(workers, 0.0)
    walls: dict[int, list[float]] = {w: [] for w in workers}
    try:
        for w, pool in pools.items():
            list(pool.map(_warm, range(w), [tuple(dict.fromkeys(chosen))] * w))  # every worker loads the kernels before the clock starts
        for chunk in np.array_split(np.arange(runs), max(1, min(rounds, runs))):
            seeds = [int(seed) for seed in chunk]
            for w, pool in pools.items():
                started = time.perf_counter()
                walls[w] += pool.map(_study_run, seeds, [t_final_s] * len(seeds), [chosen[seed] for seed in seeds])
                elapsed[w] += time.perf_counter() - started
    finally:
        for pool in pools.values():
            pool.shutdown()
    for w in workers:
        out[f"processes_{w}"] = {"wall_s": elapsed[w], "runs_per_minute": 60.0 * runs / elapsed[w], "mean_run_wall_s": float(np.mean(walls[w]))}
    out["mean_run_wall_s_by_method"] = {
        method: float(np.mean([wall for wall, m in zip(walls[workers[0]], chosen, strict=True) if m == method])) for method in dict.fromkeys(chosen)
    }
    first, last = out[f"processes_{workers[0]}"], out[f"processes_{workers[-1]}"]
    out["x_most_vs_1_process"] = last["runs_per_minute"] / first["runs_per_minute"]
    # the SciPy loop on a slice of seed 0 (the whole study on it would take an hour), scaled to a run
    overrides = ["generator.seed=0", f"simulation.t_final_s={scipy_slice_s}", "realism.profile=ideal"]
    built = build(load_scenario("random-encounters", overrides))
    scipy_wall = simulate(with_solvers(built, lambda design, checks: ScipyCareSolver(checks), compiled=False), built.config, world=built.world).wall_time_s
    built = build(load_scenario("random-encounters", overrides))
    fast_wall = simulate(built.agents, built.config, world=built.world).wall_time_s
    scipy_run_s = scipy_wall * t_final_s / scipy_slice_s
    out.update(
        {
            "scipy_slice_s": scipy_slice_s,
            "scipy_slice_wall_s": scipy_wall,
            "fast_slice_wall_s": fast_wall,
            "scipy_loop_run_s_estimate": scipy_run_s,
            "x_fast_vs_scipy_per_run_on_slice": scipy_wall / fast_wall,
            "x_throughput_vs_scipy_loop": last["runs_per_minute"] / (60.0 / scipy_run_s),
        }
    )
    return out


def study_table(r: dict[str, Any]) -> list[str]:
    """The markdown table of :func:`study_throughput` (one row per process count), its SciPy line, and blank lines."""
    mix = ", ".join(f"{m} x {r['methods'].count(m)}" for m in dict.fromkeys(r["methods"]))
    lines = [f"| processes | runs ({mix}) | wall s | runs per minute | x vs 1 process |", "|---|---|---|---|---|"]
    one = next(v for k, v in r.items() if k.startswith("processes_"))
    for key, v in r.items():
        if key.startswith("processes_"):
            ratio = v["runs_per_minute"] / one["runs_per_minute"]
            lines.append(f"| {key.split('_')[1]} | {r['runs']} | {v['wall_s']:.1f} | {v['runs_per_minute']:.1f} | {ratio:.2f} |")
    return [
        *lines,
        "",
        "mean run wall s, 1 process: " + ", ".join(f"{m} {v:.2f}" for m, v in r["mean_run_wall_s_by_method"].items()),
        f"SciPy loop per SDRE run (estimated from a {r['scipy_slice_s']:g} s slice): {r['scipy_loop_run_s_estimate']:.1f} s; "
        f"fast vs SciPy on the slice {r['x_fast_vs_scipy_per_run_on_slice']:.1f}x; "
        f"study throughput vs the SciPy loop {r['x_throughput_vs_scipy_loop']:.1f}x",
        "",
    ]
