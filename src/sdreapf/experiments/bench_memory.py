"""Memory part of ``sdreapf bench``: the peak resident set of a fresh process running a 100-robot team, and a 1,089-robot one.

Peak resident set (``ru_maxrss``) of a fresh process that runs the 100-robot ``circle-swap`` of
10 s, stopped after 2 % of it (the recorder has allocated and touched the whole record before the
first sample), with the default record and with every pair's series (what 0.2.0 recorded), beside
the recorder's estimate of both (:func:`~sdreapf.sim.trajectory.record_bytes`).

The swarm (:func:`swarm_memory`): the same measurement of the 1,089-robot ``formation-grid`` of
10 s (culled), recording every ``record_every``-th sample and every contact
(``Recording(every=k, contacts=True)``). Until that
scenario is installed, the 1,089-robot ``circle-swap`` stands in (the record's size depends on
the robots and samples, not on where they fly; ``scenario`` says which ran). The recorder's
contact log (every contact at full rate) grows with the contacts met, which a run stopped after
2 % has not met: the figure is the record and the loop's working set.
"""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

from ..config.scenario import build, load_scenario
from ..sim.trajectory import Recording, record_bytes
from .bench_scaling import SWARM_AGENTS, SWARM_SCENARIO, swarm_available

_MEMORY_PROBE = """
import json, resource
from sdreapf.config.scenario import build, load_scenario
from sdreapf.experiments.runner import warm_up_kernels
from sdreapf.sim.trajectory import Recording
warm_up_kernels(load_scenario("paper-uav"))  # compiling (LLVM) must not count as the run's memory
built = build(load_scenario("{scenario}", ["generator.agents={agents}", "simulation.t_final_s={t}", "realism.profile=ideal"]))
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
calls = []
def stop(fraction):
    calls.append(fraction)
    if {reports} is not None and len(calls) > {reports}:
        raise KeyboardInterrupt
result = built.simulate(progress=stop, recording=Recording(pairs={pairs}, every={every}, contacts={contacts}))
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
contacts = result.contacts.n_rows if result.contacts is not None else 0
print(json.dumps({{"peak_before_kb": before, "peak_kb": after, "status": result.status.value, "samples": result.n_samples, "contact_rows": contacts,
                  "loop_wall_s": result.wall_time_s}}))
"""


def memory(t_final_s: float = 10.0, agents: int = 100, reports: int = 2) -> dict[str, Any]:
    """Peak RSS of a fresh process running the ``agents``-robot circle swap of ``t_final_s``, stopped early.

    The recorder preallocates (and fills with NaN, i.e. touches) every row of the whole run before
    the first sample, so a run stopped after ``reports`` progress reports (1 % of the run each)
    already holds the whole record: its peak is the whole run's, plus the loop's working set,
    which does not grow with the samples.
    """
    probes = {pairs: _probe("circle-swap", agents, t_final_s, reports, pairs, None) for pairs in (None, True)}  # every pair: what 0.2.0 recorded
    probe = probes[None]
    built = build(load_scenario("circle-swap", [f"generator.agents={agents}", f"simulation.t_final_s={t_final_s}", "realism.profile=ideal"]))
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


def _probe(scenario: str, agents: int, t_final_s: float, reports: int | None, pairs: bool | None, every: int | None, contacts: bool = False) -> dict[str, Any]:
    """What the probe process reports: its peak RSS (kB) before and after the run, the status and the samples run."""
    code = _MEMORY_PROBE.format(scenario=scenario, agents=agents, t=t_final_s, reports=reports, pairs=pairs, every=every, contacts=contacts)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=3600, check=True)
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def swarm_memory(
    t_final_s: float = 10.0, agents: int = SWARM_AGENTS, record_every: int = 10, reports: int | None = 2, scenario: str = SWARM_SCENARIO
) -> dict[str, Any]:
    """Peak RSS of a fresh process running ``agents`` robots of ``scenario`` for ``t_final_s`` (culled; every ``record_every``-th sample, every contact).

    ``scenario`` falls back to ``circle-swap`` (same robots and record, ``note`` says so) while
    it is not installed. Stopped after ``reports`` progress reports as :func:`memory` is (None:
    the whole run, its contact log included; ``contact_rows`` says how many it logged); the
    recorder's estimate of the thinned record and of the full-rate one are beside it.
    """
    ran = scenario if swarm_available(scenario) else "circle-swap"
    probe = _probe(ran, agents, t_final_s, reports, False, record_every, contacts=True)
    built = build(load_scenario(ran, [f"generator.agents={agents}", f"simulation.t_final_s={t_final_s}", "realism.profile=ideal"]))
    counts = [len(a.controller.channel_names) for a in built.agents]
    samples = built.config.n_steps + 1
    every, _, thinned, full = Recording(every=record_every, pairs=False).resolve(built.agents, counts, samples, 3, 0)  # 3-D points, no obstacles
    out: dict[str, Any] = {
        "scenario": ran,
        "agents": len(built.agents),
        "simulated_s": t_final_s,
        "record_every": every,
        "contacts_logged": True,
        "samples_run": probe["samples"],
        "whole_run": reports is None,
        "status": probe["status"],
        "contact_rows": probe["contact_rows"],
        "loop_wall_s": probe["loop_wall_s"],
        "peak_rss_bytes": probe["peak_kb"] * 1024,  # Linux reports kB
        "peak_rss_before_run_bytes": probe["peak_before_kb"] * 1024,
        "record_bytes_estimate": thinned,
        "record_bytes_full_rate": full,
    }
    if ran != scenario:
        out["note"] = f"{scenario!r} is not installed: the {agents}-robot circle-swap stands in (same robots and record)"
    return out


def _mb(value: float) -> str:
    return f"{value / 1e6:.0f}"


def memory_table(r: dict[str, Any]) -> list[str]:
    """The one-row markdown table of :func:`memory` (MB = 1e6 bytes), and a blank line."""
    return [
        "| agents | simulated s (record allocated) | samples run | peak RSS MB before the run | peak RSS MB | record MB (estimate) "
        "| every pair: record MB (estimate) | every pair: peak RSS MB |",
        "|---|---|---|---|---|---|---|---|",
        f"| {r['agents']} | {r['simulated_s']:g} | {r['samples_run']} | {_mb(r['peak_rss_before_run_bytes'])} | {_mb(r['peak_rss_bytes'])} "
        f"| {_mb(r['record_bytes_estimate'])} | {_mb(r['record_bytes_every_pair'])} | {_mb(r['peak_rss_every_pair_bytes'])} |",
        "",
        *(swarm_memory_table(r["swarm"]) if "swarm" in r else []),
    ]


def _run_kind(r: dict[str, Any]) -> str:
    """Whether the swarm ran to its end or was stopped once its record was allocated (older reports: stopped)."""
    if r.get("whole_run"):
        return f"whole ({r['status']}, loop {r['loop_wall_s']:.0f} s)"
    return "stopped early (record allocated)"


def swarm_memory_table(r: dict[str, Any]) -> list[str]:
    """The one-row markdown table of :func:`swarm_memory` (MB = 1e6 bytes), its note if any, and a blank line."""
    return [
        "| swarm | agents | simulated s | run | every k-th sample | samples run | contact rows | peak RSS MB before the run | peak RSS MB "
        "| record MB (estimate) | full-rate record MB (estimate) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        f"| {r['scenario']} | {r['agents']} | {r['simulated_s']:g} | {_run_kind(r)} | {r['record_every']} | {r['samples_run']} "
        f"| {r.get('contact_rows', '-')} | {_mb(r['peak_rss_before_run_bytes'])} "
        f"| {_mb(r['peak_rss_bytes'])} | {_mb(r['record_bytes_estimate'])} | {_mb(r['record_bytes_full_rate'])} |",
        "",
        *([r["note"], ""] if "note" in r else []),
    ]
