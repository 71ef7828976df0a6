"""Where the time of one SDRE team step goes, and how close the Riccati solve is to its floor.

Reproduces the two profile tables of docs/performance.md:

    python scripts/profile_step.py                 # both parts (about a minute on a busy 2-core VM)
    python scripts/profile_step.py --repeats 5     # more interleaved repeats (best of them counts)

Part 1 drives each scenario's :class:`~sdreapf.sim.simulate.TeamLoop` through the same steps as
:func:`~sdreapf.sim.simulate.simulate`, each step timed, with timing wrappers around the public
methods of the run's own objects (nothing under src/ is changed, no class is patched): the scene
(neighbour measurement and culling), the responsibility rule, the controller step with its weight
coefficients q(d), the compiled control-step kernel, the Python fallback solves, the RK4 stepper,
recording, closest-approach tracking and the collision check; what is left of the wall time is the
loop's own Python. The compiled step is wrapped where a controller takes it: the public
:func:`sdreapf.control.sdre.compiled_step_of` is replaced while the scenario is built, and only
then. A second, "split" pass replays inside every kernel call the SDC kernel and the warm solve
(``warm_core``) on copies of the warm state, to divide the kernel's time. Plain runs
(:func:`~sdreapf.sim.simulate.simulate`, unwrapped: in fused segments where the team allows it,
:mod:`sdreapf.sim.segment`, and once more sample by sample, ``fused=False``) are interleaved with
the wrapped ones; the wrapped runs are always sample by sample (the steps they time are the
Python steps a fused segment replaces).
Part 2 times the solve's parts in compiled loops and reference matrix products (the solver's
private compiled helpers, which have no public name).
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import platform
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from functools import partial
from typing import Any

import numba
import numpy as np

from sdreapf import accel
from sdreapf.blas import single_blas_thread
from sdreapf.config.loading import load_scenario
from sdreapf.config.scenario import BuiltScenario, build
from sdreapf.control import sdre as sdre_mod
from sdreapf.control.sdre import SDREController
from sdreapf.control.sdre_group import SDREGroup
from sdreapf.experiments.runner import warm_up_kernels
from sdreapf.models import hexarotor_kernels as hk
from sdreapf.riccati import compiled
from sdreapf.riccati.core import Array, RiccatiResult
from sdreapf.riccati.fast import FastCareSolver
from sdreapf.sim.simulate import TeamLoop
from sdreapf.sim.trajectory import RunStatus, SimulationResult

SCENARIOS: dict[str, tuple[str, list[str]]] = {
    "paper-uav": ("paper-uav", []),
    "paper-uav, first 0.3 s": ("paper-uav", ["simulation.t_final_s=0.3"]),
    "circle-swap, 8 agents, 0.3 s": ("circle-swap", ["simulation.t_final_s=0.3"]),
    "circle-swap, 100 agents, 0.3 s": ("circle-swap", ["generator.agents=100", "simulation.t_final_s=0.3"]),
    "formation-grid, 1,089 agents, 0.05 s": ("formation-grid", ["simulation.t_final_s=0.05"]),
}

clock = time.perf_counter

Kernel = Callable[..., int]
"""A compiled control step: ``(x, p, goal, Q0, weights, coefs, dt, <warm state: 9 arrays>, u, u_ff, info) -> code``."""


class Tally:
    """Seconds and calls per phase, plus solve statistics, of one run."""

    def __init__(self) -> None:
        self.s: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.warm_iters: list[int] = []
        self.warm_facts: list[int] = []
        self.kernel_codes: dict[int, int] = defaultdict(int)
        self.fallback_methods: dict[str, int] = defaultdict(int)
        self.fallback_iters: list[int] = []
        self.max_coef = 0.0
        self.closest = math.nan
        self.active_terms = 0
        self.split: dict[str, list[float]] = defaultdict(list)
        self.all_iters: list[tuple[int, int, int]] = []
        self.declines: dict[str, int] = defaultdict(int)
        self.sdc_inputs: list[tuple[Array, Array]] = []

    def add(self, name: str, dt: float) -> None:
        """Count one call of a phase."""
        self.s[name] += dt
        self.calls[name] += 1


def timed(tally: Tally, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """Wrap fn so that its seconds and calls accumulate under name."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            tally.add(name, clock() - t0)

    return wrapper


@contextmanager
def instance_wrapped(obj: object, name: str, wrap: Callable[[Callable[..., Any]], Callable[..., Any]]) -> Iterator[None]:
    """Replace the public method ``name`` of one instance by ``wrap(method)`` for the duration of a with block."""
    setattr(obj, name, wrap(getattr(obj, name)))
    try:
        yield
    finally:
        delattr(obj, name)  # the class's method shows through again


@contextmanager
def compiled_step_wrapped(wrap: Callable[[Kernel, Array], Kernel]) -> Iterator[None]:
    """SDRE controllers constructed inside the block call ``wrap(kernel, params)`` as their compiled control step.

    A controller takes its model's compiled step and parameter vector when it is constructed, from
    :func:`sdreapf.control.sdre.compiled_step_of`; the function is restored on leaving, and the
    controllers keep the wrapper.
    """
    original = sdre_mod.compiled_step_of

    def wrapped_step_of(model: object) -> tuple[Kernel, Array] | None:
        step = original(model)
        return None if step is None else (wrap(*step), step[1])

    sdre_mod.compiled_step_of = wrapped_step_of
    try:
        yield
    finally:
        sdre_mod.compiled_step_of = original


@numba.njit(cache=False)
def _noop19(
    a0: Any,
    a1: Any,
    a2: Any,
    a3: Any,
    a4: Any,
    a5: Any,
    a6: Any,
    a7: Any,
    a8: Any,
    a9: Any,
    a10: Any,
    a11: Any,
    a12: Any,
    a13: Any,
    a14: Any,
    a15: Any,
    a16: Any,
    a17: Any,
    a18: Any,
) -> int:
    return 0


@numba.njit(cache=False)
def _noop12(a0: Any, a1: Any, a2: Any, a3: Any, a4: Any, a5: Any, a6: Any, a7: Any, a8: Any, a9: Any, a10: Any, a11: Any) -> int:
    return 0


@numba.njit(cache=False)
def _loop_sdc(x: Array, p: Array, reps: int) -> float:
    acc = 0.0
    for _ in range(reps):
        A, B = hk.hover_sdc(x, p)
        acc += A[0, 6] + B[6, 0]
        x[0] += 1e-300
    return acc


def sdc_compiled_us(t: Tally) -> float:
    """Median over captured states of hover_sdc's time inside a compiled loop (no dispatch, no boxing)."""
    reps = 20000

    def loop(x: Array, p: Array) -> Callable[[], object]:
        return lambda: _loop_sdc(x.copy(), p, reps)

    times = [best_time(loop(x, p), reps, rounds=3) for x, p in t.sdc_inputs[:10]]
    return 1e6 * float(np.median(times)) if times else math.nan


@numba.njit(cache=False)
def _noop2(a0: Any, a1: Any) -> int:
    return 0


def kernel_wrapper(tally: Tally, kernel: Kernel, split: bool) -> Kernel:
    """Time a controller's compiled step and record its solve statistics (and, with split, its parts)."""

    def wrapper(
        x: Array, p: Array, goal: Array, Q0: Array, weights: Array, coefs: Array, dt: float, ix: np.ndarray, Rinv: Array, Kst: Array, Cst: np.ndarray,
        states: Array, settings: Array, out: Array, K_out: Array, gain_out: Array, u: Array, u_ff: Array, info: Array,
    ) -> int:  # fmt: skip
        args = (x, p, goal, Q0, weights, coefs, dt, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, u, u_ff, info)
        if split:  # the kernel's parts on copies of the warm state (the real call below is unaffected)
            if len(tally.split["sdc"]) % 97 == 0:
                tally.sdc_inputs.append((x.copy(), p))
            copies = [a.copy() for a in (Kst, Cst, states, out, K_out, gain_out)]
            t0 = clock()
            A, B = hk.hover_sdc(x, p)
            t1 = clock()
            Q = Q0 + np.diag(coefs @ weights)
            t2 = clock()
            compiled.warm_core(A, B, Q, ix, Rinv, copies[0], copies[1], copies[2], settings, copies[3], copies[4], copies[5])
            t3 = clock()
            _noop12(A, B, Q, ix, Rinv, copies[0], copies[1], copies[2], settings, copies[3], copies[4], copies[5])
            t4 = clock()
            _noop2(x, p)
            t5 = clock()
            _noop19(*args)
            t6 = clock()
            tally.split["sdc"].append(t1 - t0)
            tally.split["core"].append(t3 - t2)
            tally.split["noop12"].append(t4 - t3)
            tally.split["noop2"].append(t5 - t4)
            tally.split["noop19"].append(t6 - t5)
        t0 = clock()
        code = kernel(*args)
        dt_ = clock() - t0
        tally.add("kernel", dt_)
        tally.kernel_codes[int(code)] += 1
        if split:
            tally.split["kernel"].append(dt_)
        tally.max_coef = max(tally.max_coef, float(np.max(coefs, initial=0.0)))
        tally.all_iters.append((int(code), int(out[:, 1].sum()), int(out[:, 2].sum())))
        if code == 0:
            tally.warm_iters.append(int(out[:, 1].sum()))
            tally.warm_facts.append(int(out[:, 2].sum()))
        else:  # why: the first block that is not OK (status 1 = certificate inconclusive, 2 = failed), its steps
            for b in range(out.shape[0]):
                if out[b, 0] != 0:
                    capped = "at the cap" if out[b, 1] >= settings[1] else f"{int(out[b, 1])} steps"
                    estimate = "estimate inf" if not np.isfinite(out[b, 10]) else ("estimate > tol" if out[b, 10] > settings[5] else "estimate <= tol")
                    tally.declines[f"block {b}, status {int(out[b, 0])}, {capped}, {estimate}"] += 1
                    break
        return code

    return wrapper


def group_kernel_wrapper(tally: Tally, kernel: Callable[..., None]) -> Callable[..., None]:
    """Time an SDRE group's compiled step (one call for its robots) and record each robot's solve statistics (no split pass)."""

    def wrapper(*args: Any) -> None:
        t0 = clock()
        kernel(*args)
        tally.add("kernel", clock() - t0)
        rows, coefs, out, codes = args[0], args[6], args[14], args[-1]
        tally.max_coef = max(tally.max_coef, float(np.max(coefs, initial=0.0)))
        for k in rows.tolist():
            code, o = int(codes[k]), out[k]
            tally.kernel_codes[code] += 1
            tally.all_iters.append((code, int(o[:, 1].sum()), int(o[:, 2].sum())))
            if code == 0:
                tally.warm_iters.append(int(o[:, 1].sum()))
                tally.warm_facts.append(int(o[:, 2].sum()))

    return wrapper


def fallback_wrapper(tally: Tally, name: str) -> Callable[[Callable[..., RiccatiResult]], Callable[..., RiccatiResult]]:
    """Wrap a solver method that runs outside the compiled step: its time, and the result's method and iterations."""

    def wrap(fn: Callable[..., RiccatiResult]) -> Callable[..., RiccatiResult]:
        def wrapper(*args: Any) -> RiccatiResult:
            t0 = clock()
            result = fn(*args)
            tally.add(name, clock() - t0)
            tally.fallback_methods[result.method] += 1
            tally.fallback_iters.append(int(result.iterations))
            return result

        return wrapper

    return wrap


def drive(built: BuiltScenario, tally: Tally) -> SimulationResult:
    """Run the scenario's team loop with every step timed: the steps :func:`~sdreapf.sim.simulate.simulate` takes, in its order.

    As there: BLAS limited to one thread, overflow on the way to a divergence left to the
    predicates, the cyclic garbage collector paused; no progress reports.
    """
    config = built.config
    loop = TeamLoop(built.agents, built.config, built.world, built.recording, None)
    loop.steppers[:] = [timed(tally, "rk4", stepper) for stepper in loop.steppers]
    for team in loop.stepper.teams:  # the robots of a kind advanced by one compiled call
        team.kernel = timed(tally, "rk4", team.kernel)
    measure, control, record = timed(tally, "scene", loop.measure), timed(tally, "control", loop.control), timed(tally, "record", loop.record)
    track, terminate, advance = timed(tally, "track", loop.track), timed(tally, "terminate", loop.terminate), timed(tally, "advance", loop.advance)
    n_steps, dt, every = config.n_steps, config.dt_s, loop.every
    status, message = RunStatus.COMPLETED, f"completed {n_steps} steps"
    collecting = gc.isenabled()
    started = clock()
    with single_blas_thread(), np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        gc.disable()
        try:
            for k in range(n_steps + 1):
                t_k = k * dt
                verdict = measure(k, t_k) or control(t_k)
                if verdict is None:
                    kept = every == 1 or k % every == 0 or k == n_steps
                    if kept:
                        record(t_k, loop.states)
                    before = loop.states if kept else list(loop.states)
                    if loop.track_closest:
                        track(t_k)
                    verdict = terminate(t_k) or (advance(t_k) if k < n_steps else None)
                    if verdict is not None and not kept:
                        record(t_k, before)
                if verdict is not None:
                    status, message = verdict
                    break
        finally:
            if collecting:
                gc.enable()
    return loop.result(status, message, clock() - started, built.world)


def run(
    scenario_name: str, overrides: list[str], *, instrument: bool, split: bool = False, fused: bool = True
) -> tuple[Tally, float, int, int, SimulationResult]:
    """One run of the scenario, plain (:func:`~sdreapf.sim.simulate.simulate`, in fused segments where it can unless not ``fused``) or timed (:func:`drive`).

    Returns (tally, wall s, agents, steps, result).
    """
    scenario = load_scenario(scenario_name, overrides)
    tally = Tally()
    if not instrument:
        built = build(scenario)
        result = built.simulate(fused=fused)
        return tally, result.wall_time_s, len(built.agents), samples_run(result), result
    with compiled_step_wrapped(lambda kernel, _: kernel_wrapper(tally, kernel, split)):
        built = build(scenario)
    with ExitStack() as stack:
        rule = built.world.rule
        if rule is not None:
            for attr in ("assign", "assign_pairs"):
                stack.enter_context(instance_wrapped(rule, attr, lambda fn: timed(tally, "responsibility", fn)))
        policies = {id(a.policy): a.policy for a in built.agents if a.policy is not None}
        for policy in policies.values():
            stack.enter_context(instance_wrapped(policy, "step", lambda fn: timed(tally, "controller.step", fn)))
            if isinstance(policy, SDREGroup):  # the group's one compiled call per sample (a private attribute: this is a profiler)
                policy._step = group_kernel_wrapper(tally, policy._step)  # noqa: SLF001
                # the group's q(d) coefficients of every robot in one call (TeamCoefficients), in place of each weight's own
                stack.enter_context(instance_wrapped(policy._team, "compute", lambda fn: timed(tally, "weights", fn)))  # noqa: SLF001
        for agent in built.agents:
            c = agent.controller
            if agent.policy is None:
                stack.enter_context(instance_wrapped(c, "step", lambda fn: timed(tally, "controller.step", fn)))
            if isinstance(c, SDREController):
                stack.enter_context(instance_wrapped(c.weight, "coefficients", lambda fn: timed(tally, "weights", fn)))
                if isinstance(c.solver, FastCareSolver):
                    stack.enter_context(instance_wrapped(c.solver, "solve", fallback_wrapper(tally, "solve (not compiled-warm)")))
                    stack.enter_context(instance_wrapped(c.solver, "continue_after_compiled_failure", fallback_wrapper(tally, "solve after kernel declined")))
        result = drive(built, tally)
    if accel.AVAILABLE and not tally.calls["kernel"]:
        raise RuntimeError("no controller called the wrapped compiled step (sdreapf.control.sdre.compiled_step_of): the kernel rows would be empty")
    if result.closest is not None:
        tally.closest = result.closest.surface_m
    elif result.distances.size:
        tally.closest = float(np.min(result.distances))
    return tally, result.wall_time_s, len(built.agents), samples_run(result), result


def samples_run(result: SimulationResult) -> int:
    """The samples the loop ran (a thinned record holds fewer rows: formation-grid keeps every 10th)."""
    return int(round(float(result.t[-1]) / result.config.dt_s)) + 1 if result.t.size else 0


def phase_table(t: Tally, wall: float, agent_steps: int) -> list[tuple[str, float]]:
    """Microseconds per agent-step of every phase of one run."""
    s = t.s
    fallback = s["solve (not compiled-warm)"] + s["solve after kernel declined"]
    rows = [
        ("scene: distances, culling (excl. responsibility)", s["scene"] - s["responsibility"]),
        ("responsibility rule", s["responsibility"]),
        ("weights: q(d) coefficients (a group's one call, or each robot's)", s["weights"]),
        ("compiled step kernel (Q(x), SDC, warm solve, feedback)", s["kernel"]),
        ("fallback / cold solves (Python path, incl. its Q, SDC)", fallback),
        ("controller Python around the kernel", s["controller.step"] - s["weights"] - s["kernel"] - fallback),
        ("control(): loop over agents", s["control"] - s["controller.step"]),
        ("integration: compiled RK4 (per-agent call)", s["rk4"]),
        ("advance(): loop, finiteness check", s["advance"] - s["rk4"]),
        ("recording", s["record"]),
        ("closest-approach tracking + collision check", s["track"] + s["terminate"]),
        ("loop's own Python (wall minus the above)", wall - sum(s[k] for k in ("scene", "control", "advance", "record", "track", "terminate"))),
    ]
    return [(name, 1e6 * v / agent_steps) for name, v in rows]


def part1(repeats: int) -> None:
    """Print the profile tables of part 1."""
    print("## Part 1: where a step's time goes\n")
    for name, overrides in SCENARIOS.values():
        warm_up_kernels(load_scenario(name, overrides))
    plain: dict[str, list[float]] = defaultdict(list)
    by_sample: dict[str, list[float]] = defaultdict(list)
    wrapped: dict[str, list[tuple[Tally, float, int]]] = defaultdict(list)
    splits: dict[str, Tally] = {}
    with single_blas_thread():
        for _ in range(repeats):  # interleaved: plain, wrapped for every scenario, then again
            for label, (name, overrides) in SCENARIOS.items():
                _, wall, n, steps, _ = run(name, overrides, instrument=False)
                plain[label].append(1e6 * wall / (n * steps))
                _, wall, n, steps, _ = run(name, overrides, instrument=False, fused=False)
                by_sample[label].append(1e6 * wall / (n * steps))
                tally, wall, n, steps, _ = run(name, overrides, instrument=True)
                wrapped[label].append((tally, wall, n * steps))
        for label, (name, overrides) in SCENARIOS.items():
            splits[label] = run(name, overrides, instrument=True, split=True)[0]
    base = min(plain["paper-uav"])
    print(
        f"| scenario | plain us/agent-step (best of {repeats}; fused segments where the team allows) | ratio to paper-uav "
        "| plain, sample by sample (fused=False) | wrapped us/agent-step (best; sample by sample) |"
    )
    print("|---|---|---|---|---|")
    for label in SCENARIOS:
        best = min(wrapped[label], key=lambda r: r[1])
        every = ", ".join(f"{v:.1f}" for v in plain[label])
        print(
            f"| {label} | {min(plain[label]):.1f} (all: {every}) | {min(plain[label]) / base:.2f} | {min(by_sample[label]):.1f} "
            f"| {1e6 * best[1] / best[2]:.1f} |"
        )
    print()
    tables = {}
    for label in SCENARIOS:
        best = min(wrapped[label], key=lambda r: r[1])
        tables[label] = (phase_table(best[0], best[1], best[2]), best)
    print("| phase (us per agent-step, best wrapped run; share) | " + " | ".join(SCENARIOS) + " |")
    print("|---|" + "---|" * len(SCENARIOS))
    names = [r[0] for r in next(iter(tables.values()))[0]]
    for i, row_name in enumerate(names):
        cells = []
        for label in SCENARIOS:
            rows, (_, wall, agent_steps) = tables[label]
            us = rows[i][1]
            cells.append(f"{us:.2f} ({100 * us / (1e6 * wall / agent_steps):.0f} %)")
        print(f"| {row_name} | " + " | ".join(cells) + " |")
    cells = [f"{1e6 * tables[label][1][1] / tables[label][1][2]:.2f}" for label in SCENARIOS]
    print("| total (wall) | " + " | ".join(cells) + " |")
    print()
    print("Kernel split (split pass: each part timed from Python on copies of the warm state; medians per call, us;")
    print("robots stepped by a group's one compiled call are timed whole, so their columns read nan):\n")
    print("| part | " + " | ".join(SCENARIOS) + " |")
    print("|---|" + "---|" * len(SCENARIOS))

    def med(t: Tally, key: str) -> float:
        return 1e6 * float(np.median(t.split[key])) if t.split[key] else math.nan

    def mean(t: Tally, key: str) -> float:
        return 1e6 * float(np.mean(t.split[key])) if t.split[key] else math.nan

    sdc_us = {id(t): sdc_compiled_us(t) for t in splits.values()}
    parts = [
        ("kernel call (median / mean)", lambda t: f"{med(t, 'kernel'):.2f} / {mean(t, 'kernel'):.2f}"),
        ("  dispatch of a 19-argument jitted call", lambda t: f"{med(t, 'noop19'):.2f}"),
        ("  SDC matrices A(x), B(x) (hover_sdc in a compiled loop)", lambda t: f"{sdc_us[id(t)]:.2f}"),
        ("  (hover_sdc called from Python, minus 2-arg dispatch)", lambda t: f"{med(t, 'sdc') - med(t, 'noop2'):.2f}"),
        (
            "  warm solve warm_core (minus 12-arg dispatch; median / mean)",
            lambda t: f"{med(t, 'core') - med(t, 'noop12'):.2f} / {mean(t, 'core') - mean(t, 'noop12'):.2f}",
        ),
        (
            "  rest: Q(x) assembly, u_ff, feedback, sampling ratio",
            lambda t: f"{med(t, 'kernel') - med(t, 'noop19') - sdc_us[id(t)] - (med(t, 'core') - med(t, 'noop12')):.2f} (remainder)",
        ),
    ]
    for pname, fn in parts:
        print(f"| {pname} | " + " | ".join(fn(splits[label]) for label in SCENARIOS) + " |")
    print()
    print("Solves (all wrapped runs of one repeat; per agent-step):\n")
    print("| | " + " | ".join(SCENARIOS) + " |")
    print("|---|" + "---|" * len(SCENARIOS))
    stats = {label: wrapped[label][0][0] for label in SCENARIOS}
    rows_s: list[tuple[str, Callable[[Tally, int], str]]] = [
        ("agent-steps", lambda t, n: f"{n}"),
        ("compiled warm solves (kernel OK)", lambda t, n: f"{t.kernel_codes.get(0, 0)} ({100 * t.kernel_codes.get(0, 0) / n:.2f} %)"),
        (
            "kernel declined (code != 0)",
            lambda t, n: f"{sum(v for k, v in t.kernel_codes.items() if k)} {dict((k, v) for k, v in t.kernel_codes.items() if k) or ''}",
        ),
        ("solves outside the kernel, by method", lambda t, n: ", ".join(f"{k} {v}" for k, v in sorted(t.fallback_methods.items())) or "0"),
        (
            "us per solve outside the kernel",
            lambda t, n: f"{1e6 * (t.s['solve (not compiled-warm)'] + t.s['solve after kernel declined']) / max(1, len(t.fallback_iters)):.1f}",
        ),
        ("Newton steps per warm solve (both blocks): mean", lambda t, n: f"{np.mean(t.warm_iters):.2f}"),
        ("  distribution 1/2/3/4/5+", lambda t, n: "/".join(f"{np.mean(np.minimum(t.warm_iters, 5) == k) * 100:.1f}%" for k in range(1, 6))),
        ("eigendecompositions (exact steps) per warm solve", lambda t, n: f"{np.mean(t.warm_facts):.3f}"),
        ("chord steps per warm solve", lambda t, n: f"{np.mean(t.warm_iters) - np.mean(t.warm_facts):.2f}"),
        ("why the kernel declined (first block not OK)", lambda t, n: "; ".join(f"{k}: {v}" for k, v in sorted(t.declines.items())) or "-"),
        ("largest APF coefficient L q(d) over the run", lambda t, n: f"{t.max_coef:.3g}"),
        ("closest surface distance over the run (m)", lambda t, n: f"{t.closest:.3g}"),
    ]
    for rname, cell in rows_s:
        print(f"| {rname} | " + " | ".join(cell(stats[label], wrapped[label][0][2]) for label in SCENARIOS) + " |")
    print()
    # cost of a warm solve against its Newton steps and factorizations (split pass, least squares on medians per group)
    print("Warm solve time by (Newton steps, eigendecompositions), split pass, median us (count):\n")
    for label in SCENARIOS:
        t = splits[label]
        core = np.array(t.split["core"]) - np.median(t.split["noop12"])
        groups: dict[tuple[int, int], list[float]] = defaultdict(list)
        if len(core) != len(t.all_iters):  # a group's call has no split pass
            print(f"  {label}: - (stepped by a group's one compiled call)")
            continue
        for c, (code, i, f) in zip(core, t.all_iters, strict=True):
            if code == 0:
                groups[(i, f)].append(c)
        by_steps = ", ".join(f"({i},{f}): {1e6 * np.median(v):.1f} ({len(v)})" for (i, f), v in sorted(groups.items()) if len(v) >= 10)
        print(f"  {label}: {by_steps}")
    print()


# ---- part 2: the floor of a Newton-Kleinman step --------------------------------------------------
# (the solver's compiled helpers timed below are private to sdreapf.riccati.compiled: they have no public name)


@numba.njit(cache=False)
def _loop_lyap(res: Array, V: np.ndarray, Vinv: np.ndarray, D: np.ndarray, delta: Array, reps: int) -> float:
    for _ in range(reps):
        compiled._lyapunov_eigen(res, V, Vinv, D, delta)
    return delta[0, 0]


@numba.njit(cache=False)
def _loop_residual(A: Array, S: Array, Q: Array, X: Array, res: Array, SK: Array, KSK: Array, reps: int) -> float:
    a_ptr, a_row, s_ptr, s_col, support = compiled._pattern(A, S)
    for _ in range(reps):
        compiled._residual_sparse(A, S, Q, X, res, SK, KSK, a_ptr, a_row, s_ptr, s_col, support)
    return res[0, 0]


@numba.njit(cache=False)
def _loop_eig(A: Array, reps: int) -> float:
    acc = 0.0
    for _ in range(reps):
        values, vectors = np.linalg.eig(A.astype(np.complex128))
        inverse = np.linalg.inv(vectors)
        acc += inverse[0, 0].real + values[0].real
    return acc


@numba.njit(cache=False)
def _loop_mm(A: Array, B: Array, C: Array, reps: int) -> float:
    for _ in range(reps):
        compiled._mm(A, B, C)
        A[0, 0] = C[0, 0] * 1e-30 + A[0, 0]  # keep the loop from being hoisted
    return C[0, 0]


def _numpy_products(A: Array, B: Array, reps: int) -> None:
    for _ in range(reps):
        A @ B  # noqa: B018 - the product is what is timed


def best_time(fn: Callable[[], object], reps: int, rounds: int = 7) -> float:
    """Best seconds per repetition over several rounds (a busy machine only ever adds time)."""
    fn()
    best = math.inf
    for _ in range(rounds):
        t0 = clock()
        fn()
        best = min(best, (clock() - t0) / reps)
    return best


def captured_blocks() -> list[tuple[Array, Array, Array, Array]]:
    """(A_b, S_b, Q_b, K_b) of both blocks of the responsible hexarotor of paper-uav after 0.3 s."""
    params: list[Array] = []  # each controller's kernel parameters, in the order the controllers are made

    def capture(kernel: Kernel, p: Array) -> Kernel:
        params.append(p)
        return kernel

    with compiled_step_wrapped(capture):
        built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.3"]))
    built.simulate()
    agent = next(a for a in built.agents if a.name == "uav2")
    ctl = agent.controller
    if not (isinstance(ctl, SDREController) and isinstance(ctl.solver, FastCareSolver)):
        raise TypeError(f"uav2 of paper-uav: an SDRE controller with the fast solver expected, not {type(ctl).__name__}")
    c = ctl.solver.compiled_warm_state()
    if c is None or len(params) != len(built.agents):
        raise RuntimeError("the controllers of paper-uav did not all take a compiled step: no warm state to take the blocks from")
    p = params[built.agents.index(agent)]
    x = agent.x0 * 0.5 + ctl.goal * 0.5  # a state between start and goal
    A, B = hk.hover_sdc(np.ascontiguousarray(x), p)
    Q = ctl.weight.Q0.copy()
    ix = c.ix
    nb = int(ix[0])
    n, m = B.shape
    base = 1 + 2 * n + 2 * m
    blocks = []
    for b in range(nb):
        s0, s1 = int(ix[base + b]), int(ix[base + b + 1])
        u0, u1 = int(ix[base + nb + 1 + b]), int(ix[base + nb + 2 + b])
        k0, k1 = int(ix[base + 2 * nb + 2 + b]), int(ix[base + 2 * nb + 3 + b])
        r0, r1 = int(ix[base + 3 * nb + 3 + b]), int(ix[base + 3 * nb + 4 + b])
        A_b, B_b, Q_b = compiled._gather(A, B, Q, ix, s0, s1, u0, u1)
        Rinv = c.Rinv[r0:r1].reshape((u1 - u0, u1 - u0))
        S_b = B_b @ Rinv @ B_b.T
        K_b = c.Kst[0, k0:k1].reshape((s1 - s0, s1 - s0)).copy()
        blocks.append((A_b, S_b, Q_b, K_b))
    return blocks


def part2() -> None:
    """Print the reference rates and the timed parts of a Newton step."""
    print("## Part 2: the floor of a Newton-Kleinman step\n")
    rng = np.random.default_rng(0)
    with single_blas_thread():
        print("Reference rates (GFLOP/s = 2 n^3 / time per product):\n")
        for n in (6, 12):
            A, B, C = rng.standard_normal((n, n)), rng.standard_normal((n, n)), np.empty((n, n))
            reps = 200000
            t = best_time(partial(_loop_mm, A, B, C, reps), reps)
            print(f"  compiled triple loop (compiled._mm) n={n}: {t * 1e9:.0f} ns, {2 * n**3 / t / 1e9:.2f} GFLOP/s")
            reps_np = 20000

            t = best_time(partial(_numpy_products, A, B, reps_np), reps_np, rounds=5)
            print(f"  numpy A @ B in a Python loop n={n}: {t * 1e9:.0f} ns, {2 * n**3 / t / 1e9:.2f} GFLOP/s")
        n = 1500
        A, B = rng.standard_normal((n, n)), rng.standard_normal((n, n))
        t = best_time(lambda: A @ B, 1, rounds=5)
        print(f"  numpy dgemm n={n}, one BLAS thread: {t * 1e3:.1f} ms, {2 * n**3 / t / 1e9:.1f} GFLOP/s")
        print()
        blocks = captured_blocks()
        print("Parts of a Newton step on the paper-uav blocks (compiled loops, best of 7 rounds):\n")
        for b, (A_b, S_b, Q_b, K_b) in enumerate(blocks):
            n = A_b.shape[0]
            nnzA, nnzS = int(np.count_nonzero(A_b)), int(np.count_nonzero(S_b))
            support = int(np.count_nonzero(np.any(S_b != 0, axis=1)))
            A_cl = A_b - S_b @ K_b
            values, V = np.linalg.eig(A_cl)
            V = V.astype(np.complex128)
            Vinv = np.linalg.inv(V)
            D = -1.0 / (values[:, None] + values[None, :])
            res = rng.standard_normal((n, n)) * 1e-9
            res = res + res.T
            delta = np.empty((n, n))
            reps = 100000
            t_l = best_time(partial(_loop_lyap, res, V, Vinv, D, delta, reps), reps)
            out = [np.empty((n, n)) for _ in range(3)]
            t_r = best_time(partial(_loop_residual, A_b, S_b, Q_b, K_b, out[0], out[1], out[2], reps), reps)
            reps_e = 20000
            t_e = best_time(partial(_loop_eig, A_cl, reps_e), reps_e)
            f_l = 20 * n**3 + 11 * n**2
            f_r = 2 * nnzS * n + support * n * (n + 1) + 2 * n * nnzA + 3 * n * n
            f_e = 100 * n**3 + 8 * n**3
            print(f"  block {b}: n={n}, nnz(A)={nnzA}, nnz(S)={nnzS}, support(S)={support}")
            print(f"    Lyapunov (eigenbasis, 20n^3+11n^2 = {f_l} flops): {t_l * 1e9:.0f} ns, {f_l / t_l / 1e9:.2f} GFLOP/s")
            print(f"    residual (sparse, {f_r} flops): {t_r * 1e9:.0f} ns, {f_r / t_r / 1e9:.2f} GFLOP/s")
            print(f"    complex eig + inv (zgeev + inverse, ~108 n^3 = {f_e} flops): {t_e * 1e9:.0f} ns, {f_e / t_e / 1e9:.2f} GFLOP/s")
        print()


def machine() -> None:
    """Print the CPU and the load."""
    cpu = "?"
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    print(f"Machine: {cpu}, {os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}")
    print(f"Load average at start: {' / '.join(f'{v:.2f}' for v in os.getloadavg())}\n")


def main() -> None:
    """Command line entry."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2, help="interleaved repeats of the plain and wrapped runs (best counts)")
    parser.add_argument("--part", choices=("1", "2", "both"), default="both")
    args = parser.parse_args()
    machine()
    if args.part in ("1", "both"):
        part1(args.repeats)
    if args.part in ("2", "both"):
        part2()
    print(f"Load average at end: {' / '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
