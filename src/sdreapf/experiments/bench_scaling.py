"""Team-size parts of ``sdreapf bench``: cost per agent-step from 2 to 1,089 robots, and 100 robots against ``paper-uav``.

Every figure is a ratio against a baseline measured in the same run (absolute times on a shared
machine are noisy and reported for information):

* **scaling** (:func:`scaling`): ``circle-swap`` teams of 2 to 128 hexarotors (farther-yields,
  range 1.5 m), the whole loop per agent-step with culling (``cull=True``, per-robot nearest
  record) and without (``cull=False``, every pair measured and recorded, the 0.2.0 loop), every
  repeat sweeping all sizes, best of ``repeats``; plus the scene measurement alone per agent-step
  (:meth:`~sdreapf.sim.simulate.TeamLoop.measure` on the starting positions: distances, the
  responsibility rule, the nearest robots), the part culling changes. One row per size and mode
  (``culled`` says which), ratios against the 8-robot row of the same mode. A culled row of the
  1,089-robot ``formation-grid`` (a 33 x 33 grid changing formation; :func:`swarm_row`, a short
  simulated time) follows when that scenario is installed. Beside the table, the bench runs the
  host-state control (:mod:`.bench_copies`: independent copies of ``paper-uav``, the physics held
  fixed) at the same team sizes.
* **team** (:func:`team_vs_paper`): the 100-hexarotor ``circle-swap`` (``team_t_final_s``
  simulated; the scenario's 10 s at full length) against ``paper-uav`` per agent-step, both in
  this process: against the mean of ``paper-uav`` runs made after each tenth of it (the team run
  paused in its progress callback, the pause left out of its wall time), so that both see the same
  moments of a shared machine; two runs before and two after, and the best of all, are reported too.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config.scenario import build, builtin_scenarios, load_scenario
from ..sim.simulate import TeamLoop, simulate
from ..sim.trajectory import PAIR_SERIES_MAX_AGENTS, Recording
from .interleave import Interleaved

SCALING_COUNTS = (2, 4, 8, 16, 32, 64, 128)
"""Team sizes of the scaling table (robots)."""


def _circle(n: int, t_final_s: float) -> list[str]:
    # the ideal profile: these parts measure the loop's scaling, comparable with paper-uav and across releases
    return [f"generator.agents={n}", f"simulation.t_final_s={t_final_s}", "realism.profile=ideal"]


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


def scene_us_per_agent(n: int, *, cull: bool, repeats: int = 200, scenario: str = "circle-swap") -> float:
    """Microseconds per agent of one scene measurement (distances, rule, nearest) of an n-robot ``scenario`` (``generator.agents = n``), best of 3 rounds."""
    built = build(load_scenario(scenario, _circle(n, 0.01)))
    loop = TeamLoop(built.agents, built.config, built.world, Recording(pairs=not cull), cull)
    loop.measure(0, 0.0)  # the loop never advances: every measurement is of the starting positions
    best = np.inf
    for _ in range(3):
        started = time.perf_counter()
        for k in range(1, repeats + 1):
            loop.measure(k, k * 1e-3)
        best = min(best, (time.perf_counter() - started) / repeats)
    return float(best / n * 1e6)


SWARM_SCENARIO = "formation-grid"
"""The scenario of the scaling part's swarm row (its generator option ``agents`` sets the team size)."""

SWARM_AGENTS = 1089
"""Robots of the swarm row: the 33 x 33 grid of ``formation-grid``."""


def swarm_available(scenario: str = SWARM_SCENARIO) -> bool:
    """Whether ``scenario`` is a built-in scenario (the swarm row needs it)."""
    return scenario in builtin_scenarios()


def _sweep_run(scenario: str, overrides: list[str], cull: bool) -> tuple[float, str, int]:
    built = build(load_scenario(scenario, overrides))
    result = simulate(built.agents, built.config, world=built.world, cull=cull, recording=Recording(pairs=not cull), realism=built.realism)
    return result.wall_time_s / result.n_samples / len(built.agents) * 1e6, result.status.value, len(built.agents)


def swarm_row(agents: int = SWARM_AGENTS, t_final_s: float = 0.1, repeats: int = 3, scenario: str = SWARM_SCENARIO) -> dict[str, Any]:
    """Culled cost per agent-step of ``scenario`` with ``generator.agents = agents`` (``t_final_s`` simulated, ideal profile), best of ``repeats``.

    One untimed short run first (allocation, caches). The row has the keys of a culled
    :func:`scaling` row; the every-pair figures are None (every pair of a thousand robots is a
    million pairs per sample, and their record does not fit in memory).
    """
    _sweep_run(scenario, _circle(agents, 0.003), True)
    best, status, n = np.inf, "", agents
    scene = scene_us_per_agent(agents, cull=True, scenario=scenario)
    for _ in range(repeats):
        us, status, n = _sweep_run(scenario, _circle(agents, t_final_s), True)
        best = min(best, us)
    return {
        "agents": n,
        "scenario": scenario,
        "culled": True,
        "status": status,
        "default": "culled",
        "simulated_s": t_final_s,
        "us_per_agent_step": best,
        "us_per_agent_step_culled": best,
        "us_per_agent_step_full": None,
        "scene_us_per_agent": scene,
        "scene_us_per_agent_culled": scene,
        "scene_us_per_agent_full": None,
    }


def scaling(
    counts: Sequence[int] = SCALING_COUNTS,
    t_final_s: float = 0.2,
    repeats: int = 3,
    *,
    swarm_agents: int | None = SWARM_AGENTS,
    swarm_t_final_s: float = 0.1,
    swarm_scenario: str = SWARM_SCENARIO,
) -> list[dict[str, Any]]:
    """Loop cost per agent-step, culled and every pair, and the scene's share, for circle-swap teams; and the swarm row.

    Two rows per size of ``counts``: ``culled`` True (neighbour culling, per-robot nearest record)
    and False (every pair measured and recorded, for information); ``us_per_agent_step`` and
    ``scene_us_per_agent`` are of the row's mode, ``x_vs_8`` against the 8-robot row of the same
    mode (the smallest size when 8 is not swept). The keys of both modes (``us_per_agent_step_culled``,
    ``us_per_agent_step_full``, ``culled_x_vs_8``, ``culling_gain``, ``scene_us_per_agent_culled``,
    ``scene_us_per_agent_full``, ``default``: the mode a run of that size takes by default) are in
    both rows of a size. Every repeat sweeps all sizes (and both modes), and the best of the
    repeats counts per size: the sizes are compared at moments spread over the same stretch of a
    shared machine, not one size in a fast minute and another in a slow one.

    Then, when ``swarm_agents`` is not None and ``swarm_scenario`` is a built-in scenario, one
    culled row of it (:func:`swarm_row`, ``swarm_t_final_s`` simulated), ratios against the same
    8-robot culled row.
    """
    for n in counts:  # one untimed short run per size and mode first: allocation, imports, caches
        for cull in (True, False):
            _sweep_run("circle-swap", _circle(n, 0.005), cull)
    best = {(n, cull): np.inf for n in counts for cull in (True, False)}
    status: dict[tuple[int, bool], str] = {}
    for _ in range(repeats):
        for n in counts:
            for cull in (True, False):
                us, status[n, cull], _ = _sweep_run("circle-swap", _circle(n, t_final_s), cull)
                best[n, cull] = min(best[n, cull], us)
    rows: list[dict[str, Any]] = []
    for n in counts:
        default = "culled" if n > PAIR_SERIES_MAX_AGENTS else "full"
        scene = {cull: scene_us_per_agent(n, cull=cull) for cull in (True, False)}
        for cull in (True, False):
            rows.append(
                {
                    "agents": n,
                    "scenario": "circle-swap",
                    "culled": cull,
                    "status": status[n, cull],
                    "default": default,
                    "simulated_s": t_final_s,
                    "us_per_agent_step": best[n, cull],
                    "us_per_agent_step_culled": best[n, True],
                    "us_per_agent_step_full": best[n, False],
                    "scene_us_per_agent": scene[cull],
                    "scene_us_per_agent_culled": scene[True],
                    "scene_us_per_agent_full": scene[False],
                }
            )
    if swarm_agents is not None and swarm_available(swarm_scenario):
        rows.append(swarm_row(swarm_agents, swarm_t_final_s, repeats, swarm_scenario))
    reference = 8 if 8 in counts else min(counts)
    at_8 = {r["culled"]: r for r in rows if r["agents"] == reference and r["scenario"] == "circle-swap"}
    for r in rows:
        r["x_vs_8"] = float(r["us_per_agent_step"]) / float(at_8[r["culled"]]["us_per_agent_step"])
        r["culled_x_vs_8"] = float(r["us_per_agent_step_culled"]) / float(at_8[True]["us_per_agent_step_culled"])
        full = r["us_per_agent_step_full"]
        r["culling_gain"] = None if full is None else float(full) / float(r["us_per_agent_step_culled"])
    return rows


def control_robots(counts: Sequence[int]) -> list[int]:
    """Team sizes of the host-state control beside a sweep of ``counts``: 8 (the reference) when swept, else the smallest even size; the largest even size."""
    even = sorted(n for n in set(counts) if n >= 2 and n % 2 == 0)
    if not even:
        return []
    return sorted({8 if 8 in even else even[0], even[-1]})


def swarm_note(scenario: str = SWARM_SCENARIO, agents: int = SWARM_AGENTS) -> str | None:
    """The line the scaling table prints when its swarm row could not be made (None when it can)."""
    if swarm_available(scenario):
        return None
    return f"no {agents}-robot row: the scenario {scenario!r} is not installed (the row runs it with generator.agents={agents}, culled)"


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


def _number(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def scaling_table(rows: list[dict[str, Any]]) -> list[str]:
    """The markdown table of :func:`scaling` (one line per scenario and size, both modes), and a blank line."""
    lines = [
        "| agents | scenario | default | culled us/agent-step | culled x vs 8 | every pair us/agent-step | every pair x vs 8 | culling gain "
        "| scene us/agent culled | scene us/agent every pair |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    full_x = {(r["scenario"], r["agents"]): r["x_vs_8"] for r in rows if not r["culled"]}
    for r in rows:
        if not r["culled"]:
            continue  # its size's culled row prints both modes
        lines.append(
            f"| {r['agents']} | {r['scenario']} | {r['default']} | {r['us_per_agent_step_culled']:.1f} | {r['culled_x_vs_8']:.2f} "
            f"| {_number(r['us_per_agent_step_full'], 1)} | {_number(full_x.get((r['scenario'], r['agents'])), 2)} | {_number(r['culling_gain'], 2)} "
            f"| {r['scene_us_per_agent_culled']:.2f} | {_number(r['scene_us_per_agent_full'], 2)} |"
        )
    lines.append("")
    return lines


def team_table(r: dict[str, Any]) -> list[str]:
    """The one-row markdown table of :func:`team_vs_paper`, and a blank line."""
    return [
        "| team | simulated s | wall s | wall s at 10 s (scaled) | us/agent-step "
        "| paper-uav us/agent-step (mean of the runs during; all runs: before, during, after) | x vs paper-uav | x vs the best paper-uav run |",
        "|---|---|---|---|---|---|---|---|",
        f"| circle-swap, {r['agents']} hexarotors ({'culled' if r['culled'] else 'every pair'}) | {r['simulated_s']:g} | {r['wall_s']:.1f} "
        f"| {r['wall_s_at_10_s']:.0f} | {r['us_per_agent_step']:.1f} | {r['paper_uav_us_per_agent_step']:.1f} "
        f"({', '.join(f'{v:.1f}' for v in r['paper_uav_us_per_agent_step_runs'])}) | {r['x_vs_paper_uav']:.2f} | {r['x_vs_best_paper_uav']:.2f} |",
        "",
    ]
