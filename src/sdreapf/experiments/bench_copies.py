"""The host-state control of the scaling part: independent copies of ``paper-uav``, the physics held fixed.

A team of K independent copies of ``paper-uav`` (its settings and its two robots, pair k shifted
20 m along y from pair k-1, each ``uav2_k`` yielding as ``uav2`` in the paper; 20 m is far beyond
any APF term's reach, so every pair flies exactly the paper's trajectory) against ``paper-uav``
itself, whose runs are made inside the team run, one after each tenth of it
(:class:`~.interleave.Interleaved`, the pauses left out of the team's wall time). The per-robot
work is the same, so the ratio :math:`c_K / c_1` of the costs per agent-step is what the team's
size costs by itself (caches, the per-step loops over robots), apart from what a scenario's
physics costs (``circle-swap``: robots in contact, the APF weight changing at every step). Used
by the bench's scaling part and by ``scripts/team_size_effect.py``.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config.loading import apply_overrides, read_document, validate_document
from ..config.scenario import build, load_scenario
from ..config.schema import Scenario
from .interleave import Interleaved

COPY_SPACING_M = 20.0
"""Distance (m) along y between consecutive copies of the paper's pair."""


def paper_uav_copies(copies: int, overrides: Sequence[str] = ()) -> Scenario:
    """``paper-uav`` with its two robots repeated ``copies`` times, :data:`COPY_SPACING_M` apart along y (``overrides`` applied to the base first).

    Robot ``uav1_k`` / ``uav2_k`` is the paper's ``uav1`` / ``uav2`` with start and goal moved by
    ``k * COPY_SPACING_M`` along y; every ``uav2_k`` is responsible, as ``uav2`` is.
    """
    if copies < 1:
        raise ValueError(f"copies = {copies}: must be >= 1")
    document = apply_overrides(read_document("paper-uav")[0], list(overrides))
    agents = []
    for k in range(copies):
        for robot in document["agents"]:
            moved = copy.deepcopy(robot)
            moved["name"] = f"{robot['name']}_{k}"
            moved["initial_state"][1] += COPY_SPACING_M * k
            moved["goal"][1] += COPY_SPACING_M * k
            agents.append(moved)
    responsible = document["avoidance"]["responsible"]
    document["avoidance"] = document["avoidance"] | {"responsible": [f"{name}_{k}" for k in range(copies) for name in responsible]}
    document["name"] = f"paper-uav-x{copies}"
    return validate_document(document | {"agents": agents}, f"paper-uav x {copies}")


def copies_cost(copies: int, t_final_s: float | None = None, interleaved: int = 10) -> dict[str, Any]:
    """Per agent-step cost of ``copies`` copies of ``paper-uav`` against ``paper-uav`` runs made during it (both ``t_final_s`` long; None: 4 s).

    Returns ``robots``, ``copies``, ``simulated_s``, ``status``, ``us_per_agent_step`` (the team's,
    pauses left out), ``paper_uav_us_per_agent_step`` (mean of the runs during it),
    ``paper_uav_us_per_agent_step_runs``, ``x_vs_paper_uav`` and ``culled`` (whether the team
    run measured the near pairs only).
    """
    shorten = [] if t_final_s is None else [f"simulation.t_final_s={t_final_s}"]
    paper = build(load_scenario("paper-uav", shorten))

    def paper_us() -> float:
        r = paper.simulate()
        return r.wall_time_s / r.n_samples / len(paper.agents) * 1e6

    paper_us()  # untimed: the first run of a built team allocates what the others reuse
    team = build(paper_uav_copies(copies, shorten))
    during = Interleaved(paper_us, interleaved)
    result = team.simulate(progress=during)
    runs = during.results or [paper_us()]
    team_us = (result.wall_time_s - during.paused_s) / result.n_samples / len(team.agents) * 1e6
    reference = float(np.mean(runs))
    return {
        "robots": len(team.agents),
        "copies": copies,
        "simulated_s": team.config.n_steps * team.config.dt_s,
        "status": result.status.value,
        "us_per_agent_step": team_us,
        "paper_uav_us_per_agent_step": reference,
        "paper_uav_us_per_agent_step_runs": runs,
        "x_vs_paper_uav": team_us / reference,
        "culled": bool(np.isfinite(result.cull_range_m)),
    }


def host_control(robots: Sequence[int], t_final_s: float | None = None, interleaved: int = 10) -> list[dict[str, Any]]:
    """:func:`copies_cost` for teams of ``robots`` (each even; ``robots / 2`` copies), in the given order."""
    odd = [n for n in robots if n < 2 or n % 2]
    if odd:
        raise ValueError(f"robots {odd}: copies of a pair need an even count >= 2")
    return [copies_cost(n // 2, t_final_s, interleaved) for n in robots]


def host_control_table(rows: list[dict[str, Any]]) -> list[str]:
    """The markdown table of :func:`host_control` (one row per team), and a blank line."""
    lines = [
        "| host-state control: copies of paper-uav | robots | simulated s | us/agent-step | paper-uav us/agent-step (mean of the runs during) "
        "| x vs paper-uav | culled |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['copies']} | {r['robots']} | {r['simulated_s']:g} | {r['us_per_agent_step']:.1f} | {r['paper_uav_us_per_agent_step']:.1f} "
            f"| {r['x_vs_paper_uav']:.2f} | {'yes' if r['culled'] else 'no'} |"
        )
    lines.append("")
    return lines
