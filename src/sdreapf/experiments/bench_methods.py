r"""Methods part of ``sdreapf bench``: the cost per agent-step of every avoidance method on the same team.

``random-encounters`` with ``agents`` hexarotors (16 by default; seed 0, the ideal profile, so
that the methods' own work is compared and not the actuators') flown by each method of
:data:`METHODS`: the SDRE with its APF weight, LQR, APF-force, CBF-QP decentralized and
centralized (``controller.cbf.mode = centralized``: one team QP per sample), ORCA. The cost of a
run per agent-step is :math:`w / (N_s N)` (wall seconds over recorded samples and robots, in us).
Every round runs every method once, in turn (interleaved: each round sees the same stretch of a
shared machine for all of them), after one untimed short run of each (imports, compilation,
caches); the **best** of the rounds counts (background load only ever adds time), the median is
reported beside it, and ``x_vs_sdre`` is a method's best over the SDRE's best.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

from ..config.scenario import build, load_scenario

METHODS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("sdre", ("controller.kind=sdre",)),
    ("lqr", ("controller.kind=lqr",)),
    ("apf-force", ("controller.kind=apf-force",)),
    ("cbf-qp", ("controller.kind=cbf-qp",)),
    ("cbf-qp centralized", ("controller.kind=cbf-qp", "controller.cbf.mode=centralized")),
    ("orca", ("controller.kind=orca",)),
)
"""The compared methods: (row name, ``--set`` overrides choosing it); the first is the reference of ``x_vs_sdre``."""


def method_overrides(method: Sequence[str], agents: int, t_final_s: float, seed: int = 0) -> list[str]:
    """``--set`` overrides of ``random-encounters`` for one method's run: team size, length, seed, the ideal profile."""
    return [f"generator.agents={agents}", f"generator.seed={seed}", f"simulation.t_final_s={t_final_s}", "realism.profile=ideal", *method]


def _run(method: Sequence[str], agents: int, t_final_s: float) -> tuple[float, str]:
    built = build(load_scenario("random-encounters", method_overrides(method, agents, t_final_s)))
    result = built.simulate()
    return result.wall_time_s / result.n_samples / agents * 1e6, result.status.value


def methods_cost(agents: int = 16, t_final_s: float = 0.2, rounds: int = 3, methods: Sequence[tuple[str, tuple[str, ...]]] = METHODS) -> list[dict[str, Any]]:
    """Per agent-step cost of each method on ``random-encounters`` (``agents`` robots, ``t_final_s`` s), best of interleaved rounds.

    Returns one row per method: ``method``, ``agents``, ``us_per_agent_step`` (best of the
    rounds), ``us_per_agent_step_median``, ``us_per_agent_step_runs`` (in round order),
    ``x_vs_sdre`` (best over the first method's best), ``status`` of the last round's run,
    ``simulated_s``, ``rounds``.
    """
    if rounds < 1:
        raise ValueError(f"rounds = {rounds}: must be >= 1")
    for _, overrides in methods:  # untimed: imports, compilation, the caches of the first run
        _run(overrides, agents, min(t_final_s, 0.005))
    runs: dict[str, list[float]] = {name: [] for name, _ in methods}
    status: dict[str, str] = {}
    for _ in range(rounds):
        for name, overrides in methods:
            us, status[name] = _run(overrides, agents, t_final_s)
            runs[name].append(us)
    reference = min(runs[methods[0][0]])
    return [
        {
            "method": name,
            "agents": agents,
            "simulated_s": t_final_s,
            "rounds": rounds,
            "status": status[name],
            "us_per_agent_step": min(runs[name]),
            "us_per_agent_step_median": float(statistics.median(runs[name])),
            "us_per_agent_step_runs": runs[name],
            "x_vs_sdre": float(min(runs[name]) / reference),
            "x_vs_sdre_median": float(statistics.median(runs[name]) / statistics.median(runs[methods[0][0]])),
        }
        for name, _ in methods
    ]


def methods_table(rows: list[dict[str, Any]]) -> list[str]:
    """The markdown table of :func:`methods_cost` (one row per method), and a blank line."""
    lines = [
        "| method | agents | simulated s | status | us/agent-step (best of rounds) | x vs sdre | us/agent-step (median) | x vs sdre (medians) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['agents']} | {r['simulated_s']:g} | {r['status']} | {r['us_per_agent_step']:.1f} | {r['x_vs_sdre']:.2f} "
            f"| {r['us_per_agent_step_median']:.1f} | {r['x_vs_sdre_median']:.2f} |"
        )
    lines.append("")
    return lines
