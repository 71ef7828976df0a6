r"""Team-scale parts of ``sdreapf bench``: scaling, a 100-robot run, studies, compile, waiting, memory.

Cost per agent-step to 128 robots, a 100-robot run against ``paper-uav``, study throughput, the
first run's compile cost, what a user waits for, and the memory of a large run.

Every figure is a ratio against a baseline measured in the same run (absolute times on a shared
machine are noisy and reported for information):

* **scaling**: ``circle-swap`` teams of 2 to 128 hexarotors (farther-yields, range 1.5 m), the whole
  loop per agent-step with culling (``cull=True``, per-robot nearest record) and without
  (``cull=False``, every pair measured and recorded, the 0.2.0 loop), every repeat sweeping
  all sizes, best of ``repeats``; plus the scene measurement alone per agent-step
  (:meth:`SceneBuilder.measure` on the starting positions), the part culling changes. Ratios
  against the 8-robot cost (each size in its default mode, and culled against culled).
* **team**: the 100-hexarotor ``circle-swap`` (``team_t_final_s`` simulated; the scenario's
  10 s at full length) against ``paper-uav`` per agent-step, both in this process: against the
  mean of ``paper-uav`` runs made after each tenth of it (the team run paused in its progress
  callback, the pause left out of its wall time), so that both see the same moments of a shared
  machine; two runs before and two after, and the best of all, are reported too.
* **study**: ``random-encounters`` (8 robots, ``study_t_final_s`` each, seeds 0..runs-1) through a
  :class:`~concurrent.futures.ProcessPoolExecutor` of 1 and 2 workers (warmed up before the clock
  starts; the two alternate in two chunks of the seeds): runs per minute, and the 2-process
  speed-up; the SciPy loop's cost per run is estimated from a ``scipy_slice_s`` slice of seed 0
  (scaled to the run length).
* **compile**: ``sdreapf run paper-uav --no-plot`` in a fresh process with an empty
  ``NUMBA_CACHE_DIR`` and again with the cache filled: the first-run extra wall time, in
  paper-uav loop times.
* **user**: wall time of whole processes (best of ``repeats``): ``sdreapf run paper-uav`` with and
  without figures against the loop time it reports (``wall_time_s`` of its summary),
  ``sdreapf list`` and ``sdreapf --help`` against importing the library (``import sdreapf`` and
  touching ``build``, ``simulate``, ``SDREController``: what ``run`` needs).
* **memory**: peak resident set (``ru_maxrss``) of a fresh process that runs the 100-robot
  ``circle-swap`` of 10 s, stopped after 2 % of it (the recorder has allocated and touched the
  whole record before the first sample), with the recorder's estimate and the size every pair's
  series would take.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from ..config.scenario import build, load_scenario
from ..sim.simulate import simulate
from ..sim.trajectory import PAIR_SERIES_MAX_AGENTS, Recording, record_bytes
from .interleave import Interleaved

SCALING_COUNTS = (2, 4, 8, 16, 32, 64, 128)


def _circle(n: int, t_final_s: float) -> list[str]:
    return [f"generator.agents={n}", f"simulation.t_final_s={t_final_s}"]


def scene_us_per_agent(n: int, *, cull: bool, repeats: int = 200) -> float:
    """Microseconds per agent of one scene measurement (distances, rule, nearest) of an n-robot circle."""
    built = build(load_scenario("circle-swap", _circle(n, 0.01)))
    from ..sim.simulate import _Loop

    loop = _Loop(built.agents, built.config, built.world, Recording(pairs=not cull), cull)
    builder, states = loop.builder, loop.states
    builder.measure(0, 0.0, states)
    best = np.inf
    for _ in range(3):
        started = time.perf_counter()
        for k in range(1, repeats + 1):
            builder.measure(k, k * 1e-3, states)
        best = min(best, (time.perf_counter() - started) / repeats)
    return float(best / n * 1e6)


def scaling(counts: Sequence[int] = SCALING_COUNTS, t_final_s: float = 0.2, repeats: int = 3) -> list[dict[str, Any]]:
    """Loop cost per agent-step, culled and not, and the scene's share, for circle-swap teams.

    Every repeat sweeps all sizes (and both modes), and the best of the repeats counts per size:
    the sizes are compared at moments spread over the same stretch of a shared machine, not one
    size in a fast minute and another in a slow one.
    """
    for n in counts:  # one untimed short run per size and mode first: allocation, imports, caches
        for cull in (True, False):
            built = build(load_scenario("circle-swap", _circle(n, 0.005)))
            simulate(built.agents, built.config, world=built.world, cull=cull, recording=Recording(pairs=not cull))
    best = {(n, cull): np.inf for n in counts for cull in (True, False)}
    status: dict[tuple[int, bool], str] = {}
    for _ in range(repeats):
        for n in counts:
            for cull in (True, False):
                built = build(load_scenario("circle-swap", _circle(n, t_final_s)))
                result = simulate(built.agents, built.config, world=built.world, cull=cull, recording=Recording(pairs=not cull))
                best[n, cull] = min(best[n, cull], result.wall_time_s / result.n_samples / n * 1e6)
                status[n, cull] = result.status.value
    rows: list[dict[str, Any]] = []
    for n in counts:
        default = "culled" if n > PAIR_SERIES_MAX_AGENTS else "full"
        rows.append(
            {
                "agents": n,
                "status": status[n, True],
                "default": default,
                "us_per_agent_step": best[n, default == "culled"],
                "us_per_agent_step_culled": best[n, True],
                "us_per_agent_step_full": best[n, False],
                "scene_us_per_agent_culled": scene_us_per_agent(n, cull=True),
                "scene_us_per_agent_full": scene_us_per_agent(n, cull=False),
            }
        )
    at_8 = next((r for r in rows if r["agents"] == 8), rows[0])
    for r in rows:
        r["x_vs_8"] = float(r["us_per_agent_step"]) / float(at_8["us_per_agent_step"])
        r["culled_x_vs_8"] = float(r["us_per_agent_step_culled"]) / float(at_8["us_per_agent_step_culled"])
        r["culling_gain"] = float(r["us_per_agent_step_full"]) / float(r["us_per_agent_step_culled"])
    return rows


def team_vs_paper(
    team_t_final_s: float = 1.0, agents: int = 100, paper_t_final_s: float | None = None, paper_runs: int = 2, interleaved: int = 10
) -> dict[str, Any]:
    """Per agent-step cost of the n-hexarotor circle swap against paper-uav, in this process.

    The reference is the mean of ``paper-uav`` runs made one after each ``1/interleaved`` of the
    team run, inside its progress callback (:class:`~.interleave.Interleaved`; the time spent
    there is taken out of the team's wall time). The team's wall time is a time average of the
    machine's drifting speed, and so is the mean of short runs spread evenly over it (a median
    would leave out the slow stretches the team run pays for). ``paper_runs`` runs just before
    and just after are reported with the best of all.
    """
    paper = build(load_scenario("paper-uav", [] if paper_t_final_s is None else [f"simulation.t_final_s={paper_t_final_s}"]))

    def paper_us() -> float:
        r = paper.simulate()
        return r.wall_time_s / r.n_samples / len(paper.agents) * 1e6

    before = [paper_us() for _ in range(paper_runs)]
    during = Interleaved(paper_us, interleaved)
    team = build(load_scenario("circle-swap", _circle(agents, team_t_final_s)))
    result = team.simulate(progress=during)
    after = [paper_us() for _ in range(paper_runs)]
    around = before + during.results + after
    reference = float(np.mean(during.results)) if during.results else float(np.median(around))
    team_wall = result.wall_time_s - during.paused_s
    team_us = team_wall / result.n_samples / agents * 1e6
    return {
        "agents": agents,
        "simulated_s": team_t_final_s,
        "status": result.status.value,
        "wall_s": team_wall,
        "wall_s_at_10_s": team_wall * 10.0 / team_t_final_s,
        "paused_s": during.paused_s,
        "us_per_agent_step": team_us,
        "paper_uav_us_per_agent_step": reference,
        "paper_uav_us_per_agent_step_runs": around,
        "paper_uav_runs_before_during_after": [len(before), len(during.results), len(after)],
        "x_vs_paper_uav": team_us / reference,
        "x_vs_best_paper_uav": team_us / min(around),
        "culled": bool(np.isfinite(result.cull_range_m)),
        "pair_series": result.pair_series,
    }


def _study_run(seed: int, t_final_s: float) -> float:
    built = build(load_scenario("random-encounters", [f"generator.seed={seed}", f"simulation.t_final_s={t_final_s}"]))
    return simulate(built.agents, built.config, world=built.world).wall_time_s


def _warm(_: int) -> float:
    from .runner import warm_up_kernels

    return warm_up_kernels(load_scenario("paper-uav")) or 0.0


def study_throughput(runs: int = 8, t_final_s: float = 4.0, workers: Sequence[int] = (1, 2), scipy_slice_s: float = 0.1, rounds: int = 2) -> dict[str, Any]:
    """Runs per minute of a small random-encounters study at 1 and 2 processes, and the SciPy loop per run.

    Every process count runs seeds 0..runs-1, in ``rounds`` chunks that alternate between the
    process counts (their pools stay open), so that each sees the same stretches of a shared machine.
    """
    out: dict[str, Any] = {"runs": runs, "simulated_s": t_final_s, "agents": 8, "rounds": rounds}
    pools = {w: ProcessPoolExecutor(max_workers=w) for w in workers}
    elapsed = dict.fromkeys(workers, 0.0)
    walls: dict[int, list[float]] = {w: [] for w in workers}
    try:
        for w, pool in pools.items():
            list(pool.map(_warm, range(w)))  # every worker loads the kernels before the clock starts
        for chunk in np.array_split(np.arange(runs), max(1, min(rounds, runs))):
            seeds = [int(seed) for seed in chunk]
            for w, pool in pools.items():
                started = time.perf_counter()
                walls[w] += pool.map(_study_run, seeds, [t_final_s] * len(seeds))
                elapsed[w] += time.perf_counter() - started
    finally:
        for pool in pools.values():
            pool.shutdown()
    for w in workers:
        out[f"processes_{w}"] = {"wall_s": elapsed[w], "runs_per_minute": 60.0 * runs / elapsed[w], "mean_run_wall_s": float(np.mean(walls[w]))}
    first, last = out[f"processes_{workers[0]}"], out[f"processes_{workers[-1]}"]
    out["x_most_vs_1_process"] = last["runs_per_minute"] / first["runs_per_minute"]
    # the SciPy loop on a slice of seed 0 (the whole study on it would take an hour), scaled to a run
    from ..riccati.core import ScipyCareSolver
    from .bench import _with_solvers

    overrides = ["generator.seed=0", f"simulation.t_final_s={scipy_slice_s}"]
    built = build(load_scenario("random-encounters", overrides))
    scipy_wall = simulate(_with_solvers(built, lambda c: ScipyCareSolver(c.solver.checks), compiled=False), built.config, world=built.world).wall_time_s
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


def _cli(args: Sequence[str], env: dict[str, str] | None = None) -> tuple[float, subprocess.CompletedProcess[str]]:
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "sdreapf", *args], capture_output=True, text=True, env=env, timeout=3600, check=False)
    return time.perf_counter() - started, done


def _python(code: str) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], capture_output=True, check=True, timeout=600)
    return time.perf_counter() - started


def _loop_wall(folder: Path) -> float:
    return float(json.loads((folder / "summary.json").read_text(encoding="utf-8"))["wall_time_s"])


def _first_and_cached(tmp: Path, label: str, extra_env: dict[str, str]) -> dict[str, Any]:
    env = {**os.environ, **extra_env, "NUMBA_CACHE_DIR": str(tmp / f"cache-{label}")}
    first, done = _cli(["run", "paper-uav", "--no-plot", "--no-view", "--no-progress", "--out", str(tmp / f"{label}-a")], env)
    if done.returncode != 0:
        return {"error": done.stderr.strip()[-300:]}
    warm, _ = _cli(["run", "paper-uav", "--no-plot", "--no-view", "--no-progress", "--out", str(tmp / f"{label}-b")], env)
    loop = _loop_wall(tmp / f"{label}-b")
    summary = json.loads((tmp / f"{label}-a" / "summary.json").read_text(encoding="utf-8"))
    return {
        "first_process_s": first,
        "cached_process_s": warm,
        "first_run_extra_s": first - warm,
        "paper_uav_loop_s": loop,
        "extra_in_paper_uav_runs": (first - warm) / loop,
        "kernel_warm_up_s": summary.get("kernel_warm_up_s"),
        "progress_notice_shown": "compiling kernels" in done.stderr,
    }


def compile_cost() -> dict[str, Any]:
    """First ``run paper-uav`` with an empty numba cache against the same run with it filled (fresh processes).

    ``ahead_of_time``: as installed (the extension of :mod:`sdreapf.aot_build` when it is built);
    ``just_in_time``: ``SDREAPF_AOT=0``, numba compiles on first use. ``aot_build_s``: building
    the extension (in a temporary folder), the part of ``pip install`` that replaces the compile.
    """
    from .. import accel

    out: dict[str, Any] = {"aot_installed": accel.aot_module() is not None}
    with tempfile.TemporaryDirectory() as tmp:
        for label, extra in (("ahead_of_time", {}), ("just_in_time", {"SDREAPF_AOT": "0"})):
            out[label] = _first_and_cached(Path(tmp), label, extra)
        build = f"from sdreapf import aot_build; cc = aot_build.compiler(); cc.output_dir = {str(tmp)!r}; cc.compile()"
        out["aot_build_s"] = _python(build) if accel.AVAILABLE else None
    return out


def user_wait(repeats: int = 3) -> dict[str, Any]:
    """What a user waits for: whole processes against the loop time, light commands against the library import."""
    best: dict[str, float] = {}
    loops: dict[str, float] = {}
    heavy = "import sdreapf; sdreapf.build; sdreapf.simulate; sdreapf.SDREController"
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for label, args in (
                ("run paper-uav", ["run", "paper-uav", "--no-progress"]),
                ("run paper-uav --no-plot", ["run", "paper-uav", "--no-plot", "--no-progress"]),
            ):
                folder = Path(tmp) / label.replace(" ", "_")
                wall, done = _cli([*args, "--out", str(folder), "--overwrite"])
                if done.returncode == 0:
                    best[label] = min(best.get(label, np.inf), wall)
                    loops[label] = min(loops.get(label, np.inf), _loop_wall(folder))
            for label, args in (("sdreapf list", ["list"]), ("sdreapf --help", ["--help"])):
                wall, _ = _cli(args)
                best[label] = min(best.get(label, np.inf), wall)
            best["library import"] = min(best.get("library import", np.inf), _python(heavy))
            best["python -c pass"] = min(best.get("python -c pass", np.inf), _python("pass"))
    out: dict[str, Any] = {"process_s": best, "loop_s": loops}
    for label, loop in loops.items():
        out[f"{label}: x loop"] = best[label] / loop
    for label in ("sdreapf list", "sdreapf --help"):
        out[f"{label}: x library import"] = best[label] / best["library import"]
    return out


_MEMORY_PROBE = """
import json, resource
from sdreapf.config.scenario import build, load_scenario
from sdreapf.experiments.runner import warm_up_kernels
from sdreapf.sim.trajectory import Recording
warm_up_kernels(load_scenario("paper-uav"))  # compiling (LLVM) must not count as the run's memory
built = build(load_scenario("circle-swap", ["generator.agents={agents}", "simulation.t_final_s={t}"]))
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
calls = []
def stop(fraction):
    calls.append(fraction)
    if len(calls) > {reports}:
        raise KeyboardInterrupt
result = built.simulate(progress=stop, recording=Recording(pairs={pairs}))
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({{"peak_before_kb": before, "peak_kb": after, "status": result.status.value, "samples": result.n_samples}}))
"""


def memory(t_final_s: float = 10.0, agents: int = 100, reports: int = 2) -> dict[str, Any]:
    """Peak RSS of a fresh process running the ``agents``-robot circle swap of ``t_final_s``, stopped early.

    The recorder preallocates (and fills with NaN, i.e. touches) every row of the whole run before
    the first sample, so a run stopped after ``reports`` progress reports (1 % of the run each)
    already holds the whole record: its peak is the whole run's, plus the loop's working set,
    which does not grow with the samples.
    """
    probes = {}
    for pairs in (None, True):  # the default record, and every pair's series (what 0.2.0 recorded)
        code = _MEMORY_PROBE.format(agents=agents, t=t_final_s, reports=reports, pairs=pairs)
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=3600, check=True)
        probes[pairs] = json.loads(done.stdout.strip().splitlines()[-1])
    probe = probes[None]
    built = build(load_scenario("circle-swap", _circle(agents, t_final_s)))
    counts = [len(a.controller.channel_names) for a in built.agents]
    samples = built.config.n_steps + 1
    return {
        "agents": agents,
        "simulated_s": t_final_s,
        "samples_run": probe["samples"],
        "status": probe["status"],
        "peak_rss_bytes": probe["peak_kb"] * 1024,  # Linux reports kB
        "peak_rss_before_run_bytes": probe["peak_before_kb"] * 1024,
        "peak_rss_every_pair_bytes": probes[True]["peak_kb"] * 1024,
        "record_bytes_estimate": record_bytes(built.agents, counts, samples, 3, 0, pairs=False),
        "record_bytes_every_pair": record_bytes(built.agents, counts, samples, 3, 0, pairs=True),
    }


def _mb(value: float) -> str:
    return f"{value / 1e6:.0f}"


def format_team_tables(report: dict[str, Any]) -> list[str]:
    """Markdown tables of the team-scale parts present in ``report``."""
    lines: list[str] = []
    if "scaling" in report:
        lines += [
            "| agents | default | us/agent-step (default) | x vs 8 | culled | culled x vs 8 | every pair | culling gain "
            "| scene us/agent culled | scene us/agent every pair |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in report["scaling"]:
            lines.append(
                f"| {r['agents']} | {r['default']} | {r['us_per_agent_step']:.1f} | {r['x_vs_8']:.2f} | {r['us_per_agent_step_culled']:.1f} "
                f"| {r['culled_x_vs_8']:.2f} | {r['us_per_agent_step_full']:.1f} | {r['culling_gain']:.2f} "
                f"| {r['scene_us_per_agent_culled']:.2f} | {r['scene_us_per_agent_full']:.2f} |"
            )
        lines.append("")
    if "team" in report:
        r = report["team"]
        lines += [
            "| team | simulated s | wall s | wall s at 10 s (scaled) | us/agent-step "
            "| paper-uav us/agent-step (mean of the runs during; all runs: before, during, after) | x vs paper-uav | x vs the best paper-uav run |",
            "|---|---|---|---|---|---|---|---|",
            f"| circle-swap, {r['agents']} hexarotors ({'culled' if r['culled'] else 'every pair'}) | {r['simulated_s']:g} | {r['wall_s']:.1f} "
            f"| {r['wall_s_at_10_s']:.0f} | {r['us_per_agent_step']:.1f} | {r['paper_uav_us_per_agent_step']:.1f} "
            f"({', '.join(f'{v:.1f}' for v in r['paper_uav_us_per_agent_step_runs'])}) | {r['x_vs_paper_uav']:.2f} | {r['x_vs_best_paper_uav']:.2f} |",
            "",
        ]
    if "study" in report:
        r = report["study"]
        lines += ["| processes | runs | wall s | runs per minute | x vs 1 process |", "|---|---|---|---|---|"]
        one = next(v for k, v in r.items() if k.startswith("processes_"))
        for key, v in r.items():
            if key.startswith("processes_"):
                ratio = v["runs_per_minute"] / one["runs_per_minute"]
                lines.append(f"| {key.split('_')[1]} | {r['runs']} | {v['wall_s']:.1f} | {v['runs_per_minute']:.1f} | {ratio:.2f} |")
        lines += [
            "",
            f"SciPy loop per run (estimated from a {r['scipy_slice_s']:g} s slice): {r['scipy_loop_run_s_estimate']:.1f} s; "
            f"fast vs SciPy on the slice {r['x_fast_vs_scipy_per_run_on_slice']:.1f}x; "
            f"study throughput vs the SciPy loop {r['x_throughput_vs_scipy_loop']:.1f}x",
            "",
        ]
    if "compile" in report:
        r = report["compile"]
        lines += [
            "| kernels | first run, empty numba cache s | same run, cache filled s | first-run extra s | in paper-uav loop times | progress line shown |",
            "|---|---|---|---|---|---|",
        ]
        for label, name in (("ahead_of_time", "ahead of time" + ("" if r.get("aot_installed") else " (not built)")), ("just_in_time", "just in time")):
            v = r.get(label, {})
            if "error" in v:
                lines.append(f"| {name} | failed: {v['error']} | | | | |")
            elif v:
                lines.append(
                    f"| {name} | {v['first_process_s']:.1f} | {v['cached_process_s']:.1f} | {v['first_run_extra_s']:.1f} "
                    f"| {v['extra_in_paper_uav_runs']:.1f} | {'yes' if v['progress_notice_shown'] else 'no'} |"
                )
        if r.get("aot_build_s") is not None:
            lines.append(f"\nbuilding the ahead-of-time extension (part of pip install): {r['aot_build_s']:.1f} s")
        lines.append("")
    if "user" in report:
        r = report["user"]
        lines += ["| process | wall s | against | x |", "|---|---|---|---|"]
        for label, wall in r["process_s"].items():
            if label in r["loop_s"]:
                lines.append(f"| {label} | {wall:.2f} | its loop {r['loop_s'][label]:.2f} s | {wall / r['loop_s'][label]:.1f} |")
            elif label in ("sdreapf list", "sdreapf --help"):
                lines.append(f"| {label} | {wall:.2f} | library import {r['process_s']['library import']:.2f} s | {r[f'{label}: x library import']:.2f} |")
            else:
                lines.append(f"| {label} | {wall:.2f} | | |")
        lines.append("")
    if "memory" in report:
        r = report["memory"]
        lines += [
            "| agents | simulated s (record allocated) | samples run | peak RSS MB before the run | peak RSS MB | record MB (estimate) "
            "| every pair: record MB (estimate) | every pair: peak RSS MB |",
            "|---|---|---|---|---|---|---|---|",
            f"| {r['agents']} | {r['simulated_s']:g} | {r['samples_run']} | {_mb(r['peak_rss_before_run_bytes'])} | {_mb(r['peak_rss_bytes'])} "
            f"| {_mb(r['record_bytes_estimate'])} | {_mb(r['record_bytes_every_pair'])} | {_mb(r['peak_rss_every_pair_bytes'])} |",
            "",
        ]
    return lines
