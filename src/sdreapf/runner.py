"""Run a scenario end to end: build, simulate, write the results folder."""

from __future__ import annotations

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


def run_scenario(scenario: Scenario, out_dir: Path, *, progress: ProgressCallback | None = None) -> RunOutcome:
    """Build and simulate ``scenario``, write ``out_dir``; results are written whatever the status."""
    built = build(scenario)
    result = simulate(built.agents, built.config, progress=progress)
    summary = write_results(out_dir, result, scenario.model_dump(mode="json", exclude_none=True), scenario.name)
    return RunOutcome(result, summary, out_dir)
