"""Teams of N robots: responsibility rules, the velocity term, the penalised states and the law.

Runs the grid of docs/teams.md, writes one CSV row per run, and regenerates the tables (markdown)
and the figures (docs/figures/teams/study-*.png)::

    MPLBACKEND=Agg python scripts/teams_study.py --out /tmp/teams-study

``--report-only`` redraws tables and figures from an existing ``runs.csv``; ``--resume`` skips
the runs already in it; ``--studies`` restricts the grid (e.g. ``--studies three-close``);
``--time-one`` only times one circle-swap N = 16 run (the budget check of docs/teams.md).

Every run is a shipped scenario (``src/sdreapf/scenarios``) with ``--set``-style overrides
(:func:`sdreapf.config.scenario.load_scenario`); the metrics come from
:func:`sdreapf.results.summary.summarize` (see :func:`row_from_result`).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import shutil
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures" / "teams"
DOC = ROOT / "docs" / "teams.md"

T_FINAL_S = 6.0
"""Simulated time of every three-close, circle-swap and random-encounters run (s; shipped: 6, 8, 8)."""

ARRIVAL_TOLERANCE_M = 0.05
"""A robot arrived when its collision point stays within this of its goal point until the end (m)."""

K_V = 1.0
"""The velocity gain of the ``+v`` variants (s/m): q doubles at a closing speed of 1 m/s."""

POSITIONS = [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
"""APF entries on positions and attitudes: the paper's UAV case (and the shipped templates)."""

VELOCITIES = [0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0, 0]
"""APF entries on the body velocities u, v, w: a robot that carries the term brakes."""

SHIPPED_Q_MAX = 1e8
"""avoidance.q_max of the shipped team scenarios."""

VELOCITY_Q_MAX = 1e3
"""q cap with the penalty on the velocities: the braking pole ~ sqrt(q / r) / m = 8.3 sqrt(q) 1/s stays
below 1 / dt (the library's sampling ratio ||G_K B|| dt is 0.46 at 1e3, 1.4 at 1e4, 21 at 1e8)."""

STUDIES = ("circle-swap", "random-encounters", "three-close", "dt-check")
RULES = ("static-all", "static-one", "priority", "farther-yields")
CIRCLE_N = (4, 8, 16)
RANDOM_SEEDS = tuple(range(20))
EXTRA_SEEDS = tuple(range(10))
"""Seeds of the random-encounters runs of :data:`EXTRA_RANDOM` (the budget of docs/teams.md)."""
DT_CHECK_S = 2.5e-4
"""Control period of the dt check (s): the MAIN variants on three-close and circle-swap N = 8 again."""
RANDOM_N = 8
THRESHOLD_M = 0.0


# --- the grid ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Variant:
    """One setting of the avoidance: rule, velocity gain, penalised states, law."""

    rule: str
    k_v: float = 0.0
    entries: str = "positions"  # "positions" | "velocities"
    law: str = "switched"  # "switched" (d^p / 1/d^p, the paper's UAV law) | "inverse" (1/d^p only)
    q_max: float | None = None  # None: VELOCITY_Q_MAX for the velocity entries, the shipped 1e8 otherwise

    @property
    def cap(self) -> float:
        """The q cap of the run."""
        if self.q_max is not None:
            return self.q_max
        return VELOCITY_Q_MAX if self.entries == "velocities" else SHIPPED_Q_MAX

    @property
    def label(self) -> str:
        """Short name: rule, then ``+v`` (velocity term), ``vel`` (velocity entries), ``1/d^p``."""
        parts = [self.rule]
        if self.k_v:
            parts.append(f"kv={self.k_v:g}")
        if self.entries != "positions":
            parts.append("vel-entries")
        if self.law != "switched":
            parts.append("1/d^p")
        if self.q_max is not None:
            parts.append(f"qmax={self.q_max:.0e}".replace("e+0", "e"))
        return " ".join(parts)

    @property
    def family(self) -> str:
        """The variant without its rule (for grouping in tables and figures)."""
        if self.rule == "none":
            return "no avoidance"
        return self.label[len(self.rule) :].strip() or "paper law"

    def overrides(self, names: Sequence[str]) -> list[str]:
        """``--set`` assignments for a team whose robots are ``names``."""
        out = [
            f"avoidance.velocity_gain_s_per_m={self.k_v!r}",
            f"avoidance.switched={'true' if self.law == 'switched' else 'false'}",
            f"avoidance.q_max={self.cap!r}",
        ]
        entries = POSITIONS if self.entries == "positions" else VELOCITIES
        out.append(f"agent_template.avoidance_entries={entries}")
        if self.rule == "none":
            return out + ["responsibility.rule=static", "avoidance.responsible=[]"]
        if self.rule in ("static-all", "static-one"):
            who = list(names) if self.rule == "static-all" else [names[0]]
            out += ["responsibility.rule=static", "avoidance.responsible=[" + ", ".join(f'"{n}"' for n in who) + "]"]
        else:
            out.append(f"responsibility.rule={self.rule}")  # range_m = 1.5 m and hysteresis 0.05 m as shipped
        return out


MAIN = tuple(Variant(rule, k_v) for rule in RULES for k_v in (0.0, K_V))
"""Every rule with and without the velocity term (positions carry the penalty, switched law)."""

EXTRA = tuple(Variant(rule, k_v, "velocities") for rule in RULES for k_v in (0.0, K_V)) + tuple(Variant(rule, 0.0, law="inverse") for rule in RULES)
"""The penalty on the velocity states (braking), with and without the velocity term; the 1/d^p law."""

EXTRA_RANDOM = tuple(Variant(rule, 0.0, "velocities") for rule in RULES) + tuple(Variant(rule, 0.0, law="inverse") for rule in RULES)
"""The extra variants run on random-encounters (on :data:`EXTRA_SEEDS`)."""

K_V_STRONG = 10.0
"""A ten times stronger velocity gain (s/m), on circle-swap and three-close only."""

STRONG = tuple(Variant(rule, K_V_STRONG) for rule in RULES)
"""Every rule with the strong velocity term (positions, switched law)."""

NONE = Variant("none")
"""No avoidance at all (nobody carries the term): the baseline every rule is compared with."""

UNDERSAMPLED = Variant("priority", 0.0, "velocities", q_max=SHIPPED_Q_MAX)
"""The braking variant with the shipped cap: undersampled at dt = 1 ms (three-close only, to show it)."""

PAPER = Variant("static-one")

ALL = (NONE, *MAIN, *STRONG, *EXTRA, UNDERSAMPLED)
"""Every variant, in table order."""
"""The paper's set-up: one responsible robot, positions and attitudes, switched law, no velocity term."""


@dataclass(frozen=True)
class Case:
    """One scenario instance: shipped name, team size, seed, control period."""

    study: str  # "three-close" | "circle-swap" | "random-encounters"
    n_agents: int
    seed: int = 0
    dt_s: float = 1e-3

    def overrides(self) -> list[str]:
        """``--set`` assignments of the instance (team, seed, simulated time, control period)."""
        out = [f"simulation.t_final_s={T_FINAL_S!r}", f"simulation.dt_s={self.dt_s!r}"]
        if self.study == "circle-swap":
            out.append(f"generator.agents={self.n_agents}")
        elif self.study == "random-encounters":
            out += [f"generator.agents={self.n_agents}", f"generator.seed={self.seed}"]
        return out


@dataclass(frozen=True)
class Job:
    """A case under a variant; ``trace`` keeps a thinned copy of the series for the figures."""

    case: Case
    variant: Variant
    trace: bool = False

    @property
    def key(self) -> str:
        """Unique id of the run in ``runs.csv``."""
        c, v = self.case, self.variant
        return f"{c.study}|N={c.n_agents}|seed={c.seed}|dt={c.dt_s:g}|{v.rule}|kv={v.k_v:g}|{v.entries}|{v.law}|qmax={v.cap:g}"

    def overrides(self) -> list[str]:
        """Every ``--set`` assignment of the run."""
        names = [f"uav{k + 1}" for k in range(self.case.n_agents)]
        return self.case.overrides() + self.variant.overrides(names)


def cost(job: Job) -> float:
    """Rough relative cost of a run: samples times (a fixed part + a part per robot)."""
    return (T_FINAL_S / job.case.dt_s) * (3.0 + job.case.n_agents)


def grid(studies: Iterable[str]) -> list[Job]:
    """The runs of the study, longest first (for the two workers' balance)."""
    chosen = set(studies)
    jobs: list[Job] = []
    if "circle-swap" in chosen:
        jobs += [Job(Case("circle-swap", n), v, trace=(n == 8)) for n in sorted(CIRCLE_N, reverse=True) for v in (NONE, *MAIN, *STRONG, *EXTRA)]
    if "random-encounters" in chosen:
        jobs += [Job(Case("random-encounters", RANDOM_N, s), v) for s in RANDOM_SEEDS for v in (NONE, *MAIN)]
        jobs += [Job(Case("random-encounters", RANDOM_N, s), v) for s in EXTRA_SEEDS for v in EXTRA_RANDOM]
    if "dt-check" in chosen:
        jobs += [Job(Case("circle-swap", 8, dt_s=DT_CHECK_S), v) for v in MAIN] + [Job(Case("three-close", 3, dt_s=DT_CHECK_S), v) for v in MAIN]
    if "three-close" in chosen:
        jobs += [Job(Case("three-close", 3), v, trace=True) for v in (NONE, *MAIN, *STRONG, *EXTRA, UNDERSAMPLED)]
    return sorted(jobs, key=cost, reverse=True)


# --- one run -----------------------------------------------------------------------------------

FIELDS = (
    "key", "study", "n_agents", "seed", "dt_s", "variant", "family", "rule", "k_v_s_per_m", "entries", "law",
    "status", "collision_free", "contacts", "pair_contacts", "obstacle_contacts", "min_sep_m", "min_sep_pair", "t_min_sep_s",
    "min_obstacle_m", "min_centre_m", "arrived", "arrival_fraction", "mean_arrival_s", "last_arrival_s",
    "max_final_error_m", "max_closing_m_s", "max_speed_m_s", "max_lateral_m", "max_force_N", "max_q", "q_max_hits", "max_sampling_ratio", "undersampled",
    "t_final_s", "wall_s",
)  # fmt: skip


def _closing_speed(distances: np.ndarray, dt: float, near_m: float = 1.5) -> float:
    """Largest closing speed -dd/dt (m/s) of any pair while its surface distance is below ``near_m``."""
    if distances.shape[0] < 2 or distances.shape[1] == 0:
        return 0.0
    closing = -np.diff(distances, axis=0) / dt
    near = distances[1:] < near_m
    return float(np.max(closing[near])) if near.any() else 0.0


def _peak_speed(points: np.ndarray, dt: float) -> float:
    """Largest speed of a collision point (m/s), backward differences."""
    return float(np.max(np.linalg.norm(np.diff(points, axis=0), axis=1)) / dt) if points.shape[0] > 1 else 0.0


def _lateral(points: np.ndarray, goal: np.ndarray) -> float:
    """Largest distance (m) of a collision point from the straight line through its start and goal point."""
    u = np.asarray(goal, dtype=float) - points[0]
    norm = float(np.linalg.norm(u))
    if points.shape[0] < 2 or norm == 0.0:
        return 0.0
    r = points - points[0]
    along = r @ (u / norm)
    return float(np.max(np.linalg.norm(r - np.outer(along, u / norm), axis=1)))


def _peak_force(trace: Any) -> float:
    """Largest norm of the applied force (N): inputs Fx, Fy, Fz of a hexarotor, nan for other models."""
    idx = [trace.input_names.index(n) for n in ("Fx", "Fy", "Fz") if n in trace.input_names]
    return float(np.max(np.linalg.norm(trace.inputs[:, idx], axis=1))) if len(idx) == 3 and trace.inputs.shape[0] else math.nan


def row_from_result(result: Any, meta: Mapping[str, Any] | None = None, *, scenario_name: str = "run") -> dict[str, Any]:
    """One CSV row from a :class:`~sdreapf.sim.simulate.SimulationResult` (metrics of docs/teams.md).

    * ``collision_free``: no pair and no robot-obstacle surface distance below the safety margin (0)
      in any recorded sample (``RunSummary.collision``), and the run completed;
    * ``min_sep_m``, ``min_sep_pair``, ``t_min_sep_s``: smallest pair surface distance (m), which pair, when;
    * ``max_lateral_m``: largest distance of any robot's collision point from the straight line through
      its start and goal (m): how far the avoidance steered it aside;
    * ``arrived`` / ``arrival_fraction``: robots whose collision point stays within
      :data:`ARRIVAL_TOLERANCE_M` of its goal point until the end (``AgentResult.arrived``);
      ``mean_arrival_s`` / ``last_arrival_s`` over the arrived robots (nan when none).
    """
    from sdreapf.results.summary import summarize

    s = summarize(result, scenario_name, arrival_tolerance_m=ARRIVAL_TOLERANCE_M)
    times = [a.arrival_time_s for a in s.agents.values() if a.arrived and a.arrival_time_s is not None]
    n = s.n_agents
    q_max = [a.max_q for a in s.agents.values() if a.max_q is not None]
    row = dict(meta or {})
    row.update(
        status=s.status,
        collision_free=bool(s.complete and not s.collision),
        contacts=s.contacts,
        pair_contacts=sum(p.contacts for p in s.pairs),
        obstacle_contacts=sum(o.contacts for o in s.obstacles),
        min_sep_m=s.min_distance_m if s.min_distance_m is not None else math.nan,
        min_sep_pair="-".join(s.min_distance_pair) if s.min_distance_pair else "",
        t_min_sep_s=s.t_min_distance_s if s.t_min_distance_s is not None else math.nan,
        min_obstacle_m=min((o.min_distance_m for o in s.obstacles if o.min_distance_m is not None), default=math.nan),
        min_centre_m=s.min_centre_distance_m if s.min_centre_distance_m is not None else math.nan,
        arrived=len(times),
        arrival_fraction=len(times) / n if n else math.nan,
        mean_arrival_s=float(np.mean(times)) if times else math.nan,
        last_arrival_s=float(np.max(times)) if times else math.nan,
        max_final_error_m=max((a.final_position_error_m for a in s.agents.values() if a.final_position_error_m is not None), default=math.nan),
        max_closing_m_s=_closing_speed(result.distances, result.config.dt_s),
        max_speed_m_s=max(_peak_speed(a.points, result.config.dt_s) for a in result.agents),
        max_lateral_m=max(_lateral(a.points, a.goal_point) for a in result.agents),
        max_force_N=max(_peak_force(a) for a in result.agents),
        max_q=max(q_max) if q_max else math.nan,
        q_max_hits=s.avoidance_guards.get("q_max_activations", 0),
        max_sampling_ratio=s.sampling.get("max_ratio") if s.sampling.get("max_ratio") is not None else math.nan,
        undersampled=s.sampling.get("undersampled_samples", 0),
        t_final_s=s.t_final_s,
        dt_s=s.dt_s,
        wall_s=round(s.wall_time_s, 2),
    )
    return row


def _meta(job: Job) -> dict[str, Any]:
    c, v = job.case, job.variant
    return {
        "key": job.key, "study": c.study, "n_agents": c.n_agents, "seed": c.seed, "dt_s": c.dt_s, "variant": v.label, "family": v.family,
        "rule": v.rule, "k_v_s_per_m": v.k_v, "entries": v.entries, "law": v.law,
    }  # fmt: skip


def _save_trace(result: Any, path: Path, every: int = 5) -> None:
    """Thinned series for the figures: t, points, surface distances, yields codes, apf.q per robot."""
    sl = slice(None, None, every)
    names = [a.name for a in result.agents]
    pairs = np.array(result.pairs, dtype=int).reshape(-1, 2)
    d = result.distances
    k_min, p_min = np.unravel_index(int(np.nanargmin(d)), d.shape) if d.size else (0, 0)
    np.savez_compressed(
        path,
        min_k=np.array([k_min, p_min]),
        min_t=np.array(result.t[k_min]),
        min_d=np.array(d[k_min, p_min] if d.size else np.nan),
        min_points=np.stack([a.points[k_min] for a in result.agents]),
        t=result.t[sl],
        names=np.array(names),
        pairs=pairs,
        points=np.stack([a.points[sl] for a in result.agents]),
        goals=np.stack([a.goal_point for a in result.agents]),
        surface=result.distances[sl],
        yields=result.yields[sl],
        q=np.stack([a.channel("apf.q")[sl] for a in result.agents]),
        radius=np.array([float(a.shapes[0].get("radius_m", 0.325)) if a.shapes else 0.325 for a in result.agents]),
    )


def run_job(job: Job, trace_dir: str | None = None) -> dict[str, Any]:
    """Build and simulate one run; return its CSV row (and save its trace when asked)."""
    from sdreapf.config.scenario import build, load_scenario

    scenario = load_scenario(job.case.study, job.overrides())
    result = build(scenario).simulate()
    row = row_from_result(result, _meta(job), scenario_name=scenario.name)
    if job.trace and trace_dir is not None:
        _save_trace(result, Path(trace_dir) / f"{trace_name(job)}.npz")
    return row


def trace_name(job: Job) -> str:
    """File stem of a job's trace."""
    return job.key.replace("|", "_").replace("=", "").replace("/", "")


# --- running the grid ---------------------------------------------------------------------------


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows of ``runs.csv`` with numbers and booleans parsed."""
    if not path.is_file():
        return []
    out = []
    with path.open(newline="", encoding="utf-8") as fh:
        for raw in csv.DictReader(fh):
            row: dict[str, Any] = dict(raw)
            for k, v in raw.items():
                if v in ("True", "False"):
                    row[k] = v == "True"
                else:
                    try:
                        ints = ("n_agents", "seed", "contacts", "pair_contacts", "obstacle_contacts", "arrived", "q_max_hits", "undersampled")
                        row[k] = int(v) if k in ints else float(v)
                    except (TypeError, ValueError):
                        row[k] = v
            out.append(row)
    return out


def run_grid(jobs: Sequence[Job], out: Path, workers: int, resume: bool, showcases: bool = True) -> float:
    """Run the jobs on ``workers`` processes, appending rows to ``out/runs.csv``; return the wall time (s)."""
    csv_path = out / "runs.csv"
    trace_dir = out / "traces"
    trace_dir.mkdir(parents=True, exist_ok=True)
    done = {r["key"] for r in read_rows(csv_path) if r.get("status") != "interrupted"} if resume else set()
    if not resume or not csv_path.is_file():
        with csv_path.open("w", newline="", encoding="utf-8") as fh:
            csv.DictWriter(fh, FIELDS).writeheader()
    todo = [j for j in jobs if j.key not in done]
    print(f"{len(todo)} runs to do ({len(jobs) - len(todo)} already in {csv_path}), {workers} workers", flush=True)
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool, csv_path.open("a", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, FIELDS)
        shows = [pool.submit(run_showcase, name, tag, overrides, str(out)) for name, tag, overrides in SHOWCASES] if showcases else []
        pending = {pool.submit(run_job, j, str(trace_dir)): j for j in todo}
        finished = 0
        while pending:
            complete, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in complete:
                job = pending.pop(fut)
                finished += 1
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - a broken run is reported, the grid goes on
                    print(f"  FAILED {job.key}: {type(exc).__name__}: {exc}", flush=True)
                    continue
                writer.writerow({k: row.get(k, "") for k in FIELDS})
                fh.flush()
                elapsed = time.perf_counter() - started
                eta = elapsed / finished * (len(todo) - finished)
                verdict = "ok" if row["collision_free"] else f"{row['contacts']} contact(s)"
                print(
                    f"[{finished:3d}/{len(todo)}] {elapsed:6.0f} s (eta {eta:4.0f} s) {job.key}: {row['status']}, {verdict}, "
                    f"min {row['min_sep_m']:.3f} m, arrived {row['arrived']}/{row['n_agents']}, {row['wall_s']:.1f} s",
                    flush=True,
                )
        lines = []
        for fut in shows:
            try:
                lines.append(fut.result())
            except Exception as exc:  # noqa: BLE001 - reported, the tables still get written
                lines.append(f"showcase FAILED: {type(exc).__name__}: {exc}")
        if lines:
            (out / "showcase.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
            print("\n".join(lines), flush=True)
    return time.perf_counter() - started


def run_showcase(name: str, tag: str, overrides: Sequence[str], out: str) -> str:
    """One scenario through the runner (a results folder with the library's figures); return a one-line summary."""
    from sdreapf.config.scenario import load_scenario
    from sdreapf.experiments.runner import run_scenario
    from sdreapf.results.files import load_results
    from sdreapf.viz.figures import save_figures

    folder = Path(out) / "showcase" / tag
    s = run_scenario(load_scenario(name, list(overrides)), folder, overwrite=True, arrival_tolerance_m=ARRIVAL_TOLERANCE_M).summary
    save_figures(load_results(folder), folder, formats=("png",))
    closest = min((o.min_distance_m for o in s.obstacles if o.min_distance_m is not None), default=None)
    obstacle_hits = sum(o.contacts for o in s.obstacles)
    return (
        f"{tag}: {s.status}, collision {s.collision} ({s.contacts} contact episode(s), {obstacle_hits} with obstacles), "
        f"min pair surface {s.min_distance_m}, min obstacle surface {closest}, "
        f"arrived {sum(a.arrived for a in s.agents.values())}/{s.n_agents}, wall {s.wall_time_s:.1f} s"
    )


SHOWCASES = (
    ("obstacle-field", "obstacle-field", []),
    ("obstacle-field", "obstacle-field-no-avoidance", ["avoidance.gain=0"]),
    ("paper-arms-links", "paper-arms-links", []),
    ("paper-arms-links", "paper-arms-links-no-avoidance", ["avoidance.gain=0", "agents.right.q=[1, 1, 1, 1]"]),
    ("paper-arms-links", "paper-arms-links-frozen-q", ["avoidance.gain=0", "agents.right.q=[81.86, 81.86, 1, 1]"]),  # q(0) = 1/d(0)^5
    ("paper-arms-links", "paper-arms-links-paper-weights", ["agents.right.q=[0, 0, 0, 0]", "agents.right.avoidance_entries=[1, 1, 1, 1]"]),
)
"""(scenario, folder, overrides) of the runs drawn with the library's own figures."""


# --- statistics and tables ----------------------------------------------------------------------


def wilson(k: int, n: int) -> tuple[float, float]:
    """Wilson 95 % interval of a rate k / n (scipy.stats.binomtest)."""
    from scipy.stats import binomtest

    if n == 0:
        return (math.nan, math.nan)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(ci.low), float(ci.high))


def _rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]"


def _is(row: Mapping[str, Any], study: str, dt_s: float = 1e-3) -> bool:
    """The row belongs to ``study`` at control period ``dt_s`` (the main grid: 1 ms)."""
    return row["study"] == study and math.isclose(float(row["dt_s"]), dt_s)


def _m(x: float, fmt: str = ".3f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _variants_in(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    order = [v.label for v in ALL]
    present = {r["variant"] for r in rows}
    return [v for v in order if v in present]


def table_three_close(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: one line per variant of three-close."""
    rows = [r for r in rows if _is(r, "three-close")]
    lines = [
        "| variant | collision-free | contacts | min surface sep. (m), pair, t (s) | arrived | mean / last arrival (s) | worst final error (m) "
        "| peak speed (m/s) | peak closing speed (m/s) | max q | sampling ratio | sideways (m) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label in _variants_in(rows):
        r = next(x for x in rows if x["variant"] == label)
        lines.append(
            f"| {label} | {'yes' if r['collision_free'] else 'no'} | {r['contacts']} "
            f"| {_m(r['min_sep_m'])}, {r['min_sep_pair']}, {_m(r['t_min_sep_s'], '.2f')} "
            f"| {r['arrived']}/3 | {_m(r['mean_arrival_s'], '.2f')} / {_m(r['last_arrival_s'], '.2f')} | {_m(r['max_final_error_m'], '.2f')} "
            f"| {_m(r['max_speed_m_s'], '.1f')} | {_m(r['max_closing_m_s'], '.1f')} | {_m(r['max_q'], '.2g')} | {_m(r['max_sampling_ratio'], '.2f')} "
            f"| {_m(r['max_lateral_m'], '.0e')} |"
        )
    return "\n".join(lines)


def table_circle(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: per variant, per N: collision-free, min separation, arrivals."""
    rows = [r for r in rows if _is(r, "circle-swap")]
    ns = sorted({r["n_agents"] for r in rows})
    head = "| variant | " + " | ".join(f"N = {n}: free, min sep. (m), arrived, mean arr. (s), peak speed (m/s)" for n in ns) + " |"
    lines = [head, "|---|" + "---|" * len(ns)]
    for label in _variants_in(rows):
        cells = []
        for n in ns:
            r = next((x for x in rows if x["variant"] == label and x["n_agents"] == n), None)
            if r is None:
                cells.append("")
                continue
            cells.append(
                f"{'yes' if r['collision_free'] else 'NO'}, {_m(r['min_sep_m'])}, {r['arrived']}/{n}, "
                f"{_m(r['mean_arrival_s'], '.2f')}, {_m(r['max_speed_m_s'], '.0f')}"
            )
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def random_stats(rows: Sequence[Mapping[str, Any]], label: str) -> dict[str, Any]:
    """Rates and distributions of one variant over the random-encounters seeds."""
    rs = [r for r in rows if _is(r, "random-encounters") and r["variant"] == label]
    n = len(rs)
    free = sum(bool(r["collision_free"]) for r in rs)
    all_arrived = sum(r["arrived"] == r["n_agents"] for r in rs)
    success = sum(bool(r["collision_free"]) and r["arrived"] == r["n_agents"] for r in rs)
    robots = sum(r["n_agents"] for r in rs)
    arrived = sum(r["arrived"] for r in rs)
    seps = np.array([r["min_sep_m"] for r in rs], dtype=float)
    times = np.array([r["mean_arrival_s"] for r in rs], dtype=float)
    speeds = np.array([r["max_speed_m_s"] for r in rs], dtype=float)
    lateral = np.array([r["max_lateral_m"] for r in rs], dtype=float)
    return {
        "speed": float(np.nanmedian(speeds)) if speeds.size else math.nan,
        "lateral": float(np.nanmax(lateral)) if lateral.size else math.nan, "undersampled": sum(int(r["undersampled"]) > 0 for r in rs),
        "n": n, "free": free, "all_arrived": all_arrived, "success": success, "robots": robots, "arrived": arrived,
        "seps": seps, "mean_arrival_s": float(np.nanmean(times)) if np.isfinite(times).any() else math.nan,
    }  # fmt: skip


def table_random(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: per variant, rates over the seeds with Wilson intervals and the min separation."""
    rs = [r for r in rows if _is(r, "random-encounters")]
    lines = [
        "| variant | collision-free runs | all arrived | success (free and all arrived) | robots arrived | min sep. (m): median (min .. max) "
        "| mean arrival (s) | peak speed (m/s), median | runs undersampled | sideways (m), max |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label in _variants_in(rs):
        st = random_stats(rs, label)
        seps = st["seps"]
        lines.append(
            f"| {label} | {_rate(st['free'], st['n'])} | {_rate(st['all_arrived'], st['n'])} | {_rate(st['success'], st['n'])} | "
            f"{st['arrived']}/{st['robots']} ({st['arrived'] / st['robots']:.2f}) | "
            f"{np.nanmedian(seps):.3f} ({np.nanmin(seps):.3f} .. {np.nanmax(seps):.3f}) | {_m(st['mean_arrival_s'], '.2f')} "
            f"| {_m(st['speed'], '.0f')} | {st['undersampled']} | {_m(st['lateral'], '.0e')} |"
        )
    return "\n".join(lines)


def table_dt(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: the MAIN variants at dt = 1 ms and at :data:`DT_CHECK_S`, side by side."""
    lines = [
        "| case | variant | dt = 1 ms: free, min sep. (m), arrived, sampling ratio "
        f"| dt = {DT_CHECK_S * 1e3:g} ms: free, min sep. (m), arrived, sampling ratio |",
        "|---|---|---|---|",
    ]
    for study, n in (("three-close", 3), ("circle-swap", 8)):
        for v in MAIN:
            cells = []
            for dt in (1e-3, DT_CHECK_S):
                r = next((x for x in rows if _is(x, study, dt) and x["n_agents"] == n and x["variant"] == v.label), None)
                cells.append(
                    ""
                    if r is None
                    else f"{'yes' if r['collision_free'] else 'no'}, {_m(r['min_sep_m'])}, {r['arrived']}/{n}, {_m(r['max_sampling_ratio'], '.2f')}"
                )
            if any(cells):
                lines.append(f"| {study} N = {n} | {v.label} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def tables(rows: Sequence[Mapping[str, Any]]) -> dict[str, str]:
    """Every table of the doc, by name."""
    return {
        "three-close": table_three_close(rows),
        "circle-swap": table_circle(rows),
        "random-encounters": table_random(rows),
        "dt-check": table_dt(rows),
    }


def machine_info() -> dict[str, Any]:
    """CPU model (lscpu), logical CPUs (nproc), load average, and which sdreapf the runs imported."""
    import platform
    import subprocess

    import sdreapf

    model = platform.processor() or "unknown"
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True, check=False, timeout=10).stdout.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    src = Path(sdreapf.__file__).resolve().parent
    commit = os.environ.get("TEAMS_LIBRARY_COMMIT", "")
    if not commit:
        try:
            out = subprocess.run(["git", "-C", str(src), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False, timeout=10)
            dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain", "--", "."], capture_output=True, text=True, check=False, timeout=10)
            commit = out.stdout.strip() + (" with uncommitted changes" if dirty.stdout.strip() else "") if out.returncode == 0 else ""
        except OSError:
            commit = ""
    return {
        "cpu": model, "nproc": os.cpu_count(), "load_average": [round(x, 2) for x in os.getloadavg()], "sdreapf": sdreapf.__version__,
        "library": str(src), "commit": commit or "unknown", "python": platform.python_version(),
    }  # fmt: skip


def machine_block(out: Path) -> str:
    """Markdown lines: the machine and wall time of the study (``out/run_info.json``)."""
    import json

    p = out / "run_info.json"
    if not p.is_file():
        return ""
    info = json.loads(p.read_text(encoding="utf-8"))
    load = ", ".join(f"{x:g}" for x in info.get("load_average_start", [])) or "n/a"
    load_end = ", ".join(f"{x:g}" for x in info.get("load_average_end", [])) or "n/a"
    return (
        f"Machine: {info['cpu']} (`lscpu | grep 'Model name'`), `nproc` = {info['nproc']}, Python {info['python']}, "
        f"shared with other work (load average {load} at the start, {load_end} at the end). "
        f"Wall time of the whole study ({info['runs']} runs, {info['workers']} worker processes): "
        f"**{info['wall_s'] / 60:.1f} min** ({info['wall_s']:.0f} s). Library: sdreapf {info['sdreapf']} at commit {info['commit']}."
    )


def update_doc(doc: Path, blocks: Mapping[str, str]) -> bool:
    """Replace ``<!-- teams:NAME -->`` ... ``<!-- /teams:NAME -->`` blocks of the doc; return whether it changed."""
    if not doc.is_file():
        return False
    text = doc.read_text(encoding="utf-8")
    new = text
    for name, body in blocks.items():
        start, end = f"<!-- teams:{name} -->", f"<!-- /teams:{name} -->"
        i, j = new.find(start), new.find(end)
        if i < 0 or j < i:
            continue
        new = new[: i + len(start)] + "\n" + body.strip() + "\n" + new[j:]
    if new != text:
        doc.write_text(new, encoding="utf-8")
    return new != text


# --- figures ------------------------------------------------------------------------------------

RULE_COLORS = {"none": "tab:gray", "static-all": "tab:red", "static-one": "tab:orange", "priority": "tab:blue", "farther-yields": "tab:green"}
FAMILY_STYLE = {
    "no avoidance": ("*", "-"),
    "paper law": ("o", "-"),
    "kv=1": ("s", "--"),
    "kv=10": ("P", "--"),
    "vel-entries": ("^", "-."),
    "kv=1 vel-entries": ("v", ":"),
    "1/d^p": ("D", (0, (1, 3))),
}


def _style() -> dict[str, Any]:
    from sdreapf.viz.style import STYLE

    return dict(STYLE)


def figure_random_rates(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Collision-free and success fractions per variant over the random seeds, Wilson 95 % bars."""
    import matplotlib.pyplot as plt

    rs = [r for r in rows if _is(r, "random-encounters")]
    labels = _variants_in(rs)
    if not labels:
        return
    with plt.rc_context(_style()):
        fig, ax = plt.subplots(figsize=(7.2, 3.8))
        x = np.arange(len(labels))
        for offset, key, name, marker in ((-0.15, "free", "collision-free", "o"), (0.15, "success", "collision-free and all arrived", "s")):
            vals, lo, hi = [], [], []
            for label in labels:
                st = random_stats(rs, label)
                p = st[key] / st["n"]
                a, b = wilson(st[key], st["n"])
                vals.append(p)
                lo.append(p - a)
                hi.append(b - p)
            colors = [RULE_COLORS[lbl.split()[0]] for lbl in labels]
            ax.errorbar(x + offset, vals, yerr=[lo, hi], fmt="none", ecolor="gray", capsize=3, lw=1)
            ax.scatter(x + offset, vals, c=colors, marker=marker, s=40, zorder=3, label=name, edgecolors="k", linewidths=0.6)
        ax.set_xticks(x, [f"{label} ({random_stats(rs, label)['n']})" for label in labels], rotation=30, ha="right")
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("fraction of runs (seeds in brackets)")
        ax.set_title(f"random-encounters, N = {RANDOM_N}: rates with Wilson 95 % intervals")
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)


def figure_random_separation(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Distribution of the per-run minimum surface separation per variant (random seeds)."""
    import matplotlib.pyplot as plt

    rs = [r for r in rows if _is(r, "random-encounters")]
    labels = _variants_in(rs)
    if not labels:
        return
    with plt.rc_context(_style()):
        fig, ax = plt.subplots(figsize=(7.2, 3.8))
        rng = np.random.default_rng(0)
        for k, label in enumerate(labels):
            seps = random_stats(rs, label)["seps"]
            ax.boxplot([seps[np.isfinite(seps)]], positions=[k], widths=0.5, showfliers=False)
            ax.scatter(k + rng.uniform(-0.15, 0.15, seps.size), seps, s=12, color=RULE_COLORS[label.split()[0]], alpha=0.8, zorder=3)
        ax.axhline(0.0, color="tab:red", ls="--", lw=1)
        ax.set_xticks(range(len(labels)), [f"{label} ({random_stats(rs, label)['n']})" for label in labels], rotation=30, ha="right")
        ax.set_ylabel("minimum surface distance of the run [m]")
        ax.set_title(f"random-encounters, N = {RANDOM_N}: closest approach per run (seeds in brackets; below the dashed line: contact)", fontsize=9)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)


def figure_circle(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Circle swap: a grid variant x N, colour = minimum surface separation, text = separation and arrivals."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    rs = [r for r in rows if _is(r, "circle-swap")]
    labels = _variants_in(rs)
    if not labels:
        return
    ns = sorted({r["n_agents"] for r in rs})
    sep = np.full((len(labels), len(ns)), np.nan)
    text = [["" for _ in ns] for _ in labels]
    for a, label in enumerate(labels):
        for b, n in enumerate(ns):
            r = next((x for x in rs if x["variant"] == label and x["n_agents"] == n), None)
            if r is None:
                continue
            sep[a, b] = r["min_sep_m"]
            verdict = "free" if r["collision_free"] else "COLLIDES"
            text[a][b] = f"{r['min_sep_m']:+.3f} m {verdict}\narrived {r['arrived']}/{n}"
    with plt.rc_context(_style()):
        fig, ax = plt.subplots(figsize=(8.2, 0.36 * len(labels) + 1.6))
        image = ax.imshow(sep, cmap="RdBu", norm=TwoSlopeNorm(vmin=-0.65, vcenter=0.0, vmax=0.65), aspect="auto")
        for a in range(len(labels)):
            for b in range(len(ns)):
                dark = np.isfinite(sep[a, b]) and abs(sep[a, b]) > 0.35
                ax.text(b, a, text[a][b], ha="center", va="center", fontsize=6.5, color="white" if dark else "black")
        ax.set_xticks(range(len(ns)), [f"N = {n}" for n in ns])
        ax.set_yticks(range(len(labels)), labels, fontsize=8)
        ax.xaxis.set_ticks_position("top")
        ax.grid(False)
        fig.colorbar(image, ax=ax, label="minimum surface distance [m] (< 0: contact)", shrink=0.8)
        ax.set_title("circle-swap (exact symmetry), one run per cell, t_final 6 s", fontsize=10, pad=22)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)


def _load_trace(trace_dir: Path, job: Job) -> dict[str, np.ndarray] | None:
    p = trace_dir / f"{trace_name(job)}.npz"
    if not p.is_file():
        return None
    with np.load(p) as z:
        return {k: z[k] for k in z.files}


def _top_view(ax: Any, tr: Mapping[str, np.ndarray], title: str) -> None:
    """Paths in the x-y plane, framed on the start/goal ring; dashed spheres at the (full-rate) closest approach."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    pts, names = tr["points"], [str(n) for n in tr["names"]]
    cmap = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    ends = np.concatenate([pts[:, 0, :2], tr["goals"][:, :2]])
    half = 1.4 * float(np.max(np.abs(ends))) + 0.5
    excursion = float(np.max(np.abs(pts[:, :, :2])))
    for a, name in enumerate(names):
        c = cmap(a % cmap.N)
        ax.plot(pts[a, :, 0], pts[a, :, 1], color=c, lw=1.2, label=name)
        ax.plot(*pts[a, 0, :2], "o", color=c, ms=5)
        ax.plot(*tr["goals"][a, :2], "x", color=c, ms=7, mew=2)
        ax.add_patch(Circle(tuple(tr["min_points"][a, :2]), tr["radius"][a], fill=False, color=c, lw=1, ls="--"))
    i, j = tr["pairs"][int(tr["min_k"][1])]
    note = f"\npaths reach |x|, |y| = {excursion:.0f} m (off the frame)" if excursion > half else ""
    ax.set_title(f"{title}\nclosest: {names[i]}-{names[j]} {float(tr['min_d']):.3f} m at t = {float(tr['min_t']):.3f} s{note}", fontsize=8.5)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def figure_circle_paths(rows: Sequence[Mapping[str, Any]], trace_dir: Path, path: Path) -> str | None:
    """Top view of circle-swap N = 8 for the best variant (on the random seeds) and the paper's; return the best label."""
    import matplotlib.pyplot as plt

    best = best_variant(rows)
    if best is None:
        return None
    shown = [(PAPER, "paper set-up: " + PAPER.label), (best, "best on random-encounters: " + best.label)]  # titles: see _top_view
    traces = [(_load_trace(trace_dir, Job(Case("circle-swap", 8), v)), t) for v, t in shown]
    if any(tr is None for tr, _ in traces):
        return best.label
    with plt.rc_context(_style()):
        fig, axes = plt.subplots(1, 2, figsize=(10, 5.8))
        for ax, (tr, title) in zip(axes, traces, strict=True):
            _top_view(ax, tr, title)  # type: ignore[arg-type]
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncols=8, fontsize=8, frameon=False)
        fig.suptitle("circle-swap N = 8, top view (o start, x goal; dashed: protective spheres at the closest approach)", fontsize=10)
        fig.tight_layout(rect=(0, 0.06, 1, 0.97))
        fig.savefig(path)
        plt.close(fig)
    return best.label


PAIR_COLORS = ("tab:purple", "tab:brown", "tab:olive")

THREE_CLOSE_SHOWN = (NONE, *(Variant(rule) for rule in RULES), Variant("farther-yields", 0.0, "velocities"))
"""The three-close runs drawn in three-close-rules.png."""


def figure_three_close(trace_dir: Path, path: Path) -> None:
    """three-close, per variant of :data:`THREE_CLOSE_SHOWN`: pair surface distances and apf.q per robot."""
    import matplotlib.pyplot as plt

    shown = [(v, _load_trace(trace_dir, Job(Case("three-close", 3), v))) for v in THREE_CLOSE_SHOWN]
    shown = [(v, tr) for v, tr in shown if tr is not None]
    if not shown:
        return
    with plt.rc_context(_style()):
        fig, axes = plt.subplots(2, len(shown), figsize=(2.4 * len(shown) + 1, 5.6), sharex=True, squeeze=False)
        for col, (v, tr) in enumerate(shown):
            names = [str(n) for n in tr["names"]]
            t = tr["t"]
            for p, (i, j) in enumerate(tr["pairs"]):
                axes[0, col].plot(
                    t, tr["surface"][:, p], lw=1.2, color=PAIR_COLORS[p % len(PAIR_COLORS)], ls=("-", "--", ":")[p % 3], label=f"pair {names[i]}-{names[j]}"
                )
            axes[0, col].axhline(0, color="tab:red", ls="--", lw=1)
            if np.max(np.ptp(tr["surface"], axis=1)) < 1e-6:
                axes[0, col].text(0.97, 0.95, "the 3 pairs coincide", transform=axes[0, col].transAxes, ha="right", va="top", fontsize=8)
            if np.max(np.ptp(tr["q"], axis=0)) <= 1e-9 * max(1.0, float(np.max(tr["q"]))):
                axes[1, col].text(0.97, 0.95, "the 3 robots coincide", transform=axes[1, col].transAxes, ha="right", va="top", fontsize=8)
            axes[0, col].set_title(v.label.replace(" vel-entries", "\nvel-entries"), fontsize=9)
            axes[0, col].set_ylim(-0.7, 3.5)  # after a collision the sprinting robots leave the scale
            for a, name in enumerate(names):
                axes[1, col].semilogy(t, np.maximum(tr["q"][a], 1e-3), lw=1.2, label=name)
            axes[1, col].set_ylim(0.5, 3e8)
            axes[1, col].set_xlabel("t [s]")
            axes[0, col].set_xlim(0, 3)
        axes[0, 0].set_ylabel("surface distance [m]")
        axes[1, 0].set_ylabel("apf.q (1: yields to nobody)")
        h0, l0 = axes[0, 0].get_legend_handles_labels()
        h1, l1 = axes[1, 0].get_legend_handles_labels()
        fig.legend(h0 + h1, l0 + l1, loc="lower center", ncols=6, fontsize=8, frameon=False)
        fig.suptitle("three-close (exact symmetry): pair distances (top) and each robot's APF scalar (bottom), first 3 s")
        fig.tight_layout(rect=(0, 0.05, 1, 1))
        fig.savefig(path)
        plt.close(fig)


def best_variant(rows: Sequence[Mapping[str, Any]]) -> Variant | None:
    """The variant with the highest success rate on random-encounters (ties: collision-free rate, then median min separation)."""
    rs = [r for r in rows if _is(r, "random-encounters")]
    by_label = {v.label: v for v in ALL}
    scored = []
    for label in _variants_in(rs):
        if label == NONE.label:
            continue
        st = random_stats(rs, label)
        scored.append((st["success"] / st["n"], st["free"] / st["n"], float(np.nanmedian(st["seps"])), label))
    return by_label[max(scored)[3]] if scored else None


def report(out: Path, figures: Path, doc: Path | None) -> None:
    """Tables (``out/tables.md`` and the doc's marked blocks) and every figure."""
    rows = read_rows(out / "runs.csv")
    figures.mkdir(parents=True, exist_ok=True)
    blocks = tables(rows)
    blocks["machine"] = machine_block(out)
    blocks["showcase"] = showcase_block(out)
    best = best_variant(rows)
    blocks["best"] = (
        f"Best variant on random-encounters (highest success rate, then collision-free rate, then median separation): **{best.label}**." if best else ""
    )
    text = "\n\n".join(f"## {k}\n\n{v}" for k, v in blocks.items())
    (out / "tables.md").write_text(text + "\n", encoding="utf-8")
    print(text)
    trace_dir = out / "traces"
    figure_random_rates(rows, figures / "study-random-rates.png")
    figure_random_separation(rows, figures / "study-random-separation.png")
    figure_circle(rows, figures / "study-circle-swap-vs-n.png")
    figure_circle_paths(rows, trace_dir, figures / "study-circle-swap-8-paths.png")
    figure_three_close(trace_dir, figures / "study-three-close-rules.png")
    for tag, files in SHOWCASE_FIGURES.items():
        for src, dst in files:
            p = out / "showcase" / tag / src
            if p.is_file():
                shutil.copyfile(p, figures / dst)
    if doc is not None and update_doc(doc, blocks):
        print(f"updated the tables of {doc}")


def showcase_block(out: Path) -> str:
    """Markdown table of the showcase runs (from their summary.json)."""
    from sdreapf.results.summary import RunSummary

    lines = [
        "| run | overrides | status | contacts (robot pairs / obstacles) | min pair surface (m) | min obstacle surface (m) | arrived (0.05 m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, tag, overrides in SHOWCASES:
        p = out / "showcase" / tag / "summary.json"
        if not p.is_file():
            continue
        s = RunSummary.from_json(p.read_text(encoding="utf-8"))
        pairs = sum(x.contacts for x in s.pairs)
        obstacles = sum(x.contacts for x in s.obstacles)
        closest = min((o.min_distance_m for o in s.obstacles if o.min_distance_m is not None), default=None)
        arrived = ", ".join(f"{n} {a.arrival_time_s:.2f} s" if a.arrived and a.arrival_time_s is not None else f"{n} no" for n, a in s.agents.items())
        status = s.status if s.complete else f"{s.status} at t = {s.t_end_s:.3f} s"
        lines.append(
            f"| {name} | {' '.join(f'`--set {o}`' for o in overrides) or 'as shipped'} | {status} | {pairs} / {obstacles} "
            f"| {_m(s.min_distance_m)} | {_m(closest)} | {arrived} |"
        )
    return "\n".join(lines)


SHOWCASE_FIGURES = {
    "obstacle-field": (("fig_paths.png", "study-obstacle-field_paths.png"), ("fig_obstacles.png", "study-obstacle-field_obstacles.png")),
    "obstacle-field-no-avoidance": (("fig_paths.png", "study-obstacle-field-no-avoidance_paths.png"),),
    "paper-arms-links": (("fig_distance.png", "study-paper-arms-links_distance.png"),),
    "paper-arms-links-no-avoidance": (("fig_workspace.png", "study-paper-arms-links-no-avoidance_workspace.png"),),
}
"""Showcase figures copied into docs/figures/teams (source name in the results folder, name there)."""


# --- command line -------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Run the study (or a part of it) and regenerate the tables and figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/teams-study"), help="results folder (runs.csv, traces/, showcase/)")
    ap.add_argument("--workers", type=int, default=2, help="processes (at most 2)")
    ap.add_argument("--studies", nargs="+", default=list(STUDIES), choices=STUDIES)
    ap.add_argument("--no-showcase", action="store_true", help="skip obstacle-field and paper-arms-links")
    ap.add_argument("--resume", action="store_true", help="keep the rows already in runs.csv and run only the others")
    ap.add_argument("--report-only", action="store_true", help="only redraw tables and figures from runs.csv")
    ap.add_argument("--time-one", action="store_true", help="only time one circle-swap N = 16 run (farther-yields)")
    ap.add_argument("--figures", type=Path, default=FIGURES)
    ap.add_argument("--doc", type=Path, default=DOC, help="markdown whose <!-- teams:NAME --> blocks get the tables")
    args = ap.parse_args(argv)
    workers = max(1, min(2, args.workers))
    args.out.mkdir(parents=True, exist_ok=True)
    if args.time_one:
        t0 = time.perf_counter()
        row = run_job(Job(Case("circle-swap", 16), Variant("farther-yields")))
        print(f"circle-swap N = 16, t_final {T_FINAL_S} s: simulate {row['wall_s']} s, total {time.perf_counter() - t0:.1f} s; {row['status']}")
        return 0
    if not args.report_only:
        import json

        info = machine_info()
        jobs = grid(args.studies)
        wall = run_grid(jobs, args.out, workers, args.resume, showcases=not args.no_showcase)
        info.update(load_average_start=info.pop("load_average"), load_average_end=[round(x, 2) for x in os.getloadavg()])
        info.update(wall_s=round(wall, 1), workers=workers, runs=len(jobs) + (0 if args.no_showcase else len(SHOWCASES)), resumed=args.resume)
        (args.out / "run_info.json").write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
        print(f"study: {wall:.0f} s wall with {workers} workers")
    report(args.out, args.figures, args.doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
