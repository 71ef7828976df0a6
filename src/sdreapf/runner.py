"""Run a scenario end to end: build, simulate, write the results folder."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .results import write_results
from .scenario import Scenario, build
from .simulation import ProgressCallback, SimulationResult, simulate


@dataclass(frozen=True)
class RunOutcome:
    """A finished (or stopped) run and where its files are."""

    result: SimulationResult
    summary: dict[str, Any]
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


def run_scenario(scenario: Scenario, out_dir: Path, *, progress: ProgressCallback | None = None) -> RunOutcome:
    """Build and simulate ``scenario``, write ``out_dir``; results are written whatever the status."""
    built = build(scenario)
    result = simulate(built.agents, built.config, progress=progress)
    with signals_deferred():
        summary = write_results(out_dir, result, scenario.model_dump(mode="json", exclude_none=True), scenario.name)
    return RunOutcome(result, summary, out_dir)
