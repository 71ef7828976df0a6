"""Run a scenario end to end: build, simulate, write the results folder."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from .. import accel
from ..config.scenario import BuiltScenario, Scenario, build
from ..errors import InputError
from ..results.files import claim_folder, timeseries_columns, write_results
from ..results.summary import RunSummary
from ..sim.config import SimulationConfig
from ..sim.simulate import ProgressCallback, simulate
from ..sim.trajectory import SimulationResult

COMPILE_NOTICE = "compiling kernels (first run on this machine, about 30-90 s)..."
"""Said (through ``on_warm_up``) when the warm-up takes longer than :data:`COMPILE_NOTICE_AFTER_S` and numba is in use."""

WARM_UP_NOTICE = "warming up: 20 control periods of the team (nothing to compile)..."
"""Said instead of :data:`COMPILE_NOTICE` when the warm-up is slow but numba was never imported: every kernel
came from the ahead-of-time extension, so the time is the team's own work (a large team)."""

COMPILE_NOTICE_AFTER_S = 2.0
"""A cache load takes well under this; a longer warm-up is a compile, or a large team."""


def _numba_imported() -> bool:
    return "numba" in sys.modules


def warm_up_notice() -> str:
    """What a slow warm-up is doing: compiling (numba was needed for a just-in-time kernel) or only simulating."""
    return COMPILE_NOTICE if _numba_imported() else WARM_UP_NOTICE


@dataclass(frozen=True)
class RunOutcome:
    """A finished (or stopped) run and where its files are."""

    result: SimulationResult
    summary: RunSummary
    out_dir: Path


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM inside the block; one that arrived is raised again right after it.

    Used while the result files are written, so that a second Ctrl-C cannot cut the run's
    results short. Python-level handlers, not a signal mask: a mask only covers the calling
    thread, and BLAS worker threads would still take the signal. A no-op off the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    previous = {signum: signal.signal(signum, lambda signum, frame: caught.append(signum)) for signum in held}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
        if caught:
            signal.raise_signal(caught[0])


WARM_UP_PERIODS = 20
"""Control periods the warm-up simulates: every warm-start order of the solvers is reached."""


def _short_copy(scenario: Scenario, periods: int) -> Scenario:
    sim = scenario.simulation
    return scenario.model_copy(update={"simulation": sim.model_copy(update={"t_final_s": periods * sim.dt_s, "stop_on_collision": False})})


def _short(config: SimulationConfig, periods: int) -> SimulationConfig:
    """``config`` cut to ``periods`` control periods, not stopping at a collision (what :func:`_short_copy` builds)."""
    return dataclasses.replace(config, t_final_s=periods * config.dt_s, stop_on_collision=False)


def warm_up_kernels(scenario: Scenario, *, on_slow: Callable[[str], None] | None = None, built: BuiltScenario | None = None) -> float | None:
    """Load (or, the first time on a machine, compile) the compiled kernels the scenario uses.

    Simulates :data:`WARM_UP_PERIODS` control periods of the scenario and returns the seconds it
    took, or None without compiled kernels. Keeps a one-time compile out of the run's own wall time
    and real-time factor. ``built`` (the scenario, built) is simulated itself: ``simulate`` resets
    every controller, solver and responsibility rule at its start, so a run of ``built`` after the
    warm-up is the run of a fresh build, bit for bit; without it a copy is built here. ``on_slow``
    is called (from a timer thread) once the warm-up has taken :data:`COMPILE_NOTICE_AFTER_S`, with
    :func:`warm_up_notice`.
    """
    if not accel.AVAILABLE:
        return None
    team = built if built is not None else build(_short_copy(scenario, WARM_UP_PERIODS))
    timer = None
    if on_slow is not None:
        timer = threading.Timer(COMPILE_NOTICE_AFTER_S, lambda: on_slow(warm_up_notice()))
        timer.daemon = True
        timer.start()
    started = time.perf_counter()
    try:
        simulate(team.agents, _short(team.config, WARM_UP_PERIODS), world=team.world, realism=team.realism)
    finally:
        if timer is not None:
            timer.cancel()
    return time.perf_counter() - started


def check_columns(scenario: Scenario, *, built: BuiltScenario | None = None) -> None:
    """Simulate one control period and check its column names (raises :class:`~.results.ColumnClash`).

    A clash of names is then reported before the run, not after it. ``built`` as for
    :func:`warm_up_kernels` (its own robots, or a copy built here).
    """
    team = built if built is not None else build(_short_copy(scenario, 1))
    timeseries_columns(simulate(team.agents, _short(team.config, 1), world=team.world, realism=team.realism))


def run_scenario(
    scenario: Scenario,
    out_dir: Path,
    *,
    progress: ProgressCallback | None = None,
    on_warm_up: Callable[[str], None] | None = None,
    overwrite: bool = False,
    arrival_tolerance_m: float | None = None,
    built: BuiltScenario | None = None,
) -> RunOutcome:
    """Build and simulate ``scenario``, write ``out_dir``; results are written whatever the status.

    The scenario is built once (``built``: already built, e.g. when a plan was validated): the
    warm-up and the one-period column check simulate its own robots before the run, which
    ``simulate`` starts afresh (every controller, solver and rule reset), bit for bit the run of
    a fresh build. Nothing is created before the scenario has been built and its column names
    checked; the folder is then claimed (:func:`~.results.claim_folder`: a folder of an earlier
    run is emptied of its result files, a foreign non-empty folder is refused unless
    ``overwrite``). ``on_warm_up`` is called with a one-line notice when the warm-up is slow (a
    compile, or a large team; a message hook for the CLI); the seconds spent are reported as
    ``kernel_warm_up_s``. ``arrival_tolerance_m`` replaces the models' default arrival tolerances
    in the summary.
    """
    if arrival_tolerance_m is not None and not (math.isfinite(arrival_tolerance_m) and arrival_tolerance_m > 0):
        raise InputError("arrival_tolerance_m", arrival_tolerance_m, "must be a finite number > 0")
    built = built if built is not None else build(scenario)
    warm_up_s = warm_up_kernels(scenario, on_slow=on_warm_up, built=built)  # first: a compile is timed here, not in the check
    check_columns(scenario, built=built)
    claim_folder(out_dir, "run", overwrite=overwrite)
    result = simulate(built.agents, built.config, world=built.world, progress=progress, realism=built.realism, recording=built.recording)
    with signals_deferred():
        document = scenario.model_dump(mode="json", exclude_none=True)
        summary = write_results(out_dir, result, document, scenario.name, kernel_warm_up_s=warm_up_s, arrival_tolerance_m=arrival_tolerance_m)
    return RunOutcome(result, summary, out_dir)
