r"""Tables and figures of docs/teams.md from the teams studies (``studies/teams-*.toml``).

The grid of docs/teams.md is five study files that the package's study engine runs
(:mod:`sdreapf.experiments.study`), each with ``--keep-runs``; six plain runs draw the obstacle and
arm showcases; this script then reads the folders::

    for s in three-close circle-swap dt-check random-encounters random-encounters-extra; do
        sdreapf study studies/teams-$s.toml --out results/teams/$s --keep-runs --jobs 2
    done
    python scripts/teams_report.py results/teams --showcase results/teams/showcase

A FOLDER argument is a study folder (it holds ``study.json``) or a folder of study folders. Each
study is recognised by its name (:data:`STUDIES`); the tables go into the ``<!-- teams:NAME -->``
blocks of ``--doc`` (default docs/teams.md) and the figures into ``--figures`` (default
docs/figures/teams, ``study-*.png``).

What a row of a run holds (:mod:`sdreapf.experiments.study_metrics`) is read from the row:
collision, contacts, the smallest surface distance, the arrived fraction, success, deadlock. What
it does not hold comes from the run's kept results folder ``kept/<run id>/`` (:func:`diagnostics`):

* from ``summary.json``: the closest pair and when, the mean and last arrival time, the worst
  final position error, the peak speed of any collision point
  :math:`\max_k \|p_{k+1} - p_k\| / (t_{k+1} - t_k)` (m/s), the largest APF scalar ``max_q``, the
  sampling ratio :math:`\max \|G_K B\| \, dt` and the undersampled samples;
* from ``timeseries.csv`` (10 significant digits): the peak closing speed
  :math:`\max -\Delta d_{ij} / \Delta t` of a pair closer than :data:`NEAR_M` (m/s), and
  *sideways*, the largest distance (m) of a collision point from the straight line through its
  start and goal point. These two are cached in ``<study>/teams-diagnostics.json`` (by run id).

A rate over runs is ``k/n [lo, hi]`` with the Wilson 95 % interval of
:func:`sdreapf.experiments.study_report.wilson`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

from sdreapf.experiments.study import STUDY_RECORD, read_tables  # noqa: E402
from sdreapf.experiments.study_report import wilson  # noqa: E402
from sdreapf.results.files import atomic_write_text, load_results  # noqa: E402
from sdreapf.results.summary import RunSummary  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures" / "teams"
DOC = ROOT / "docs" / "teams.md"

THREE_CLOSE = "teams-three-close"
CIRCLE_SWAP = "teams-circle-swap"
DT_CHECK = "teams-dt-check"
RANDOM = "teams-random-encounters"
RANDOM_EXTRA = "teams-random-encounters-extra"
STUDIES = (THREE_CLOSE, CIRCLE_SWAP, DT_CHECK, RANDOM, RANDOM_EXTRA)
"""The study names this report knows (``name`` of studies/teams-*.toml)."""

NEAR_M = 1.5
"""Closing speeds count while a pair's surface distance is below this (m): the rules' range."""

DIAGNOSTICS_FILE = "teams-diagnostics.json"
DIAGNOSTICS_VERSION = 1
"""Bumped when :func:`series_diagnostics` changes (cached entries of another version are recomputed)."""

PAPER = "static-one"
"""The paper's set-up: one responsible robot (uav1), positions and attitudes, switched law."""

NONE = "none"

RULE_COLORS = {"none": "tab:gray", "static-all": "tab:red", "static-one": "tab:orange", "priority": "tab:blue", "farther-yields": "tab:green"}

THREE_CLOSE_SHOWN = (NONE, "static-all", "static-one", "priority", "farther-yields", "farther-yields+vel")
"""The three-close runs drawn in study-three-close-rules.png."""

PAIR_COLORS = ("tab:purple", "tab:brown", "tab:olive")

SHOWCASES = (
    ("obstacle-field", "obstacle-field", ()),
    ("obstacle-field", "obstacle-field-no-avoidance", ("avoidance.gain=0",)),
    ("paper-arms-links", "paper-arms-links", ()),
    ("paper-arms-links", "paper-arms-links-no-avoidance", ("avoidance.gain=0", "agents.right.q=[1, 1, 1, 1]")),
    ("paper-arms-links", "paper-arms-links-frozen-q", ("avoidance.gain=0", "agents.right.q=[81.86, 81.86, 1, 1]")),  # q(0) = 1/d(0)^5
    ("paper-arms-links", "paper-arms-links-paper-weights", ("agents.right.q=[0, 0, 0, 0]", "agents.right.avoidance_entries=[1, 1, 1, 1]")),
)
"""(scenario, folder under ``--showcase``, ``--set`` overrides) of the runs drawn with the library's own figures."""

SHOWCASE_FIGURES = {
    "obstacle-field": (("fig_paths.png", "study-obstacle-field_paths.png"), ("fig_obstacles.png", "study-obstacle-field_obstacles.png")),
    "obstacle-field-no-avoidance": (("fig_paths.png", "study-obstacle-field-no-avoidance_paths.png"),),
    "paper-arms-links": (("fig_distance.png", "study-paper-arms-links_distance.png"),),
    "paper-arms-links-no-avoidance": (("fig_workspace.png", "study-paper-arms-links-no-avoidance_workspace.png"),),
}
"""Showcase figures copied into the figures folder (name in the results folder, name there)."""


# --- reading the studies ----------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One run of a teams study: its row, and what its kept results folder adds (empty without one)."""

    study: str
    row: Mapping[str, Any]
    diag: Mapping[str, Any]
    kept: Path | None

    @property
    def method(self) -> str:
        """The study's method name (the variant)."""
        return str(self.row["method"])

    @property
    def n(self) -> int:
        """Team size."""
        return int(self.row["N"])

    @property
    def generator(self) -> str:
        """The scenario label (``three-close``, ``circle-swap``, ``random-encounters``)."""
        return str(self.row["generator"])

    @property
    def free(self) -> bool:
        """Collision-free: the run completed and nothing ever came below the safety margin."""
        return self.row.get("status") == "completed" and self.row.get("collision") is False

    @property
    def arrived(self) -> int:
        """Robots that arrived (``finish_rate`` times N)."""
        rate = self.row.get("finish_rate")
        return 0 if rate is None else round(float(rate) * self.n)

    def get(self, key: str) -> Any:
        """A diagnostic of the kept folder, or None."""
        return self.diag.get(key)


@dataclass(frozen=True)
class Study:
    """A study folder: its name, the study record's dt values and its runs (plan order)."""

    name: str
    folder: Path
    dt_s: tuple[float, ...]
    runs: tuple[Run, ...]


def _finite(x: Any) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def summary_diagnostics(summary: RunSummary) -> dict[str, Any]:
    """What ``summary.json`` adds to a row: closest pair and time, arrival times, errors, peak speed, q, sampling."""
    agents = list(summary.agents.values())
    times = [a.arrival_time_s for a in agents if a.arrived and a.arrival_time_s is not None]
    errors = [a.final_position_error_m for a in agents if a.final_position_error_m is not None]
    speeds = [a.peak_speed_m_s for a in agents if a.peak_speed_m_s is not None]
    qs = [a.max_q for a in agents if a.max_q is not None]
    return {
        "min_pair": "-".join(summary.min_distance_pair) if summary.min_distance_pair else "",
        "t_min_s": summary.t_min_distance_s,
        "mean_arrival_s": float(np.mean(times)) if times else None,
        "last_arrival_s": float(np.max(times)) if times else None,
        "max_final_error_m": max(errors, default=None),
        "peak_speed_m_s": max(speeds, default=None),
        "max_q": max(qs, default=None),
        "sampling_ratio": _finite(summary.sampling.get("max_ratio")),
        "undersampled": int(summary.sampling.get("undersampled_samples", 0) or 0),
        "dt_s": summary.dt_s,
    }


def closing_speed(distances: np.ndarray, t: np.ndarray, near_m: float = NEAR_M) -> float:
    r"""Largest closing speed :math:`-\Delta d / \Delta t` (m/s) of any pair while its distance is below ``near_m``.

    ``distances`` is (K, P) surface distances (m) at the K sample times ``t`` (s); 0 without pairs.
    """
    if distances.shape[0] < 2 or distances.shape[1] == 0:
        return 0.0
    closing = -np.diff(distances, axis=0) / np.diff(t)[:, None]
    near = distances[1:] < near_m
    return float(np.max(closing[near])) if near.any() else 0.0


def sideways(points: np.ndarray, goal: np.ndarray) -> float:
    """Largest distance (m) of the (K, 3) collision points from the straight line through ``points[0]`` and ``goal``."""
    u = np.asarray(goal, dtype=float) - points[0]
    norm = float(np.linalg.norm(u))
    if points.shape[0] < 2 or norm == 0.0:
        return 0.0
    r = points - points[0]
    along = r @ (u / norm)
    return float(np.max(np.linalg.norm(r - np.outer(along, u / norm), axis=1)))


def series_diagnostics(kept: Path) -> dict[str, Any]:
    """What ``timeseries.csv`` adds: peak closing speed of a near pair (m/s) and the largest sideways deviation (m)."""
    run = load_results(kept)
    pairs = run.pair_distances()
    d = np.column_stack(list(pairs.values())) if pairs else np.zeros((run.t.size, 0))
    goals = {name: np.asarray(a["goal_point"], dtype=float) for name, a in run.summary["agents"].items()}
    return {
        "closing_m_s": closing_speed(d, run.t),
        "sideways_m": max((sideways(run.points(name), goals[name]) for name in run.agent_names()), default=0.0),
    }


def diagnostics(kept: Path, cache: dict[str, Any]) -> dict[str, Any]:
    """Diagnostics of one kept results folder (:func:`summary_diagnostics` and :func:`series_diagnostics`, the latter cached)."""
    out = summary_diagnostics(RunSummary.from_json((kept / "summary.json").read_text(encoding="utf-8")))
    entry = cache.get(kept.name)
    if not isinstance(entry, dict) or entry.get("version") != DIAGNOSTICS_VERSION:
        entry = {"version": DIAGNOSTICS_VERSION, **series_diagnostics(kept)}
        cache[kept.name] = entry
    return out | {k: v for k, v in entry.items() if k != "version"}


def _record_dt(record: Mapping[str, Any]) -> tuple[float, ...]:
    """The control periods a study record sets (scenario overrides over study overrides); empty: the bases' own."""
    study = record.get("study", {})
    common = study.get("overrides", {}).get("simulation.dt_s")
    values = {entry.get("overrides", {}).get("simulation.dt_s", common) for entry in study.get("scenarios", [])}
    return tuple(sorted(float(v) for v in values if v is not None))


def read_study(folder: Path, *, with_diagnostics: bool = True) -> Study:
    """The rows of a study folder, each with the diagnostics of its kept results folder (when there is one)."""
    record = json.loads((folder / STUDY_RECORD).read_text(encoding="utf-8"))
    name = str(record["study"]["name"])
    cache_path = folder / DIAGNOSTICS_FILE
    cache: dict[str, Any] = {}
    if cache_path.is_file():
        try:
            cache = dict(json.loads(cache_path.read_text(encoding="utf-8")))
        except (OSError, ValueError):
            cache = {}
    before = json.dumps(cache, sort_keys=True)
    runs = []
    for row in read_tables(folder):
        kept = folder / "kept" / str(row["run_id"])
        has = with_diagnostics and (kept / "summary.json").is_file()
        runs.append(Run(name, row, diagnostics(kept, cache) if has else {}, kept if has else None))
    if json.dumps(cache, sort_keys=True) != before:
        atomic_write_text(cache_path, json.dumps(cache, indent=1, sort_keys=True) + "\n")
    return Study(name, folder, _record_dt(record), tuple(runs))


def find_studies(paths: Iterable[Path]) -> dict[str, Study]:
    """The teams studies under ``paths`` (study folders or folders of them), by name; other studies are ignored."""
    folders: list[Path] = []
    for p in paths:
        if (p / STUDY_RECORD).is_file():
            folders.append(p)
        elif p.is_dir():
            folders += sorted(c for c in p.iterdir() if (c / STUDY_RECORD).is_file())
    found: dict[str, Study] = {}
    for folder in folders:
        name = str(json.loads((folder / STUDY_RECORD).read_text(encoding="utf-8"))["study"]["name"])
        if name in STUDIES:
            if name in found:
                raise SystemExit(f"two folders hold the study {name}: {found[name].folder} and {folder}")
            found[name] = read_study(folder)
    return found


# --- tables ------------------------------------------------------------------------------------


def _m(x: Any, fmt: str = ".3f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} [{lo:.2f}, {hi:.2f}]" if n else "n/a"


def methods_of(runs: Sequence[Run]) -> list[str]:
    """Method names in the order of the runs (the study files' order)."""
    return list(dict.fromkeys(r.method for r in runs))


def _one(runs: Sequence[Run], method: str, n: int | None = None) -> Run | None:
    return next((r for r in runs if r.method == method and (n is None or r.n == n)), None)


def table_three_close(runs: Sequence[Run]) -> str:
    """Markdown: one line per method of three-close."""
    lines = [
        "| method | collision-free | contacts | min surface sep. (m), pair, t (s) | arrived | mean / last arrival (s) | worst final error (m) "
        "| peak speed (m/s) | peak closing speed (m/s) | max q | sampling ratio | sideways (m) | deadlock |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method in methods_of(runs):
        r = _one(runs, method)
        if r is None:  # every listed method has a run
            continue
        lines.append(
            f"| {method} | {'yes' if r.free else 'no'} | {r.row['contacts']} "
            f"| {_m(r.row['min_separation_m'])}, {r.get('min_pair') or 'n/a'}, {_m(r.get('t_min_s'), '.2f')} "
            f"| {r.arrived}/{r.n} | {_m(r.get('mean_arrival_s'), '.2f')} / {_m(r.get('last_arrival_s'), '.2f')} | {_m(r.get('max_final_error_m'), '.2f')} "
            f"| {_m(r.get('peak_speed_m_s'), '.1f')} | {_m(r.get('closing_m_s'), '.1f')} | {_m(r.get('max_q'), '.2g')} | {_m(r.get('sampling_ratio'), '.2f')} "
            f"| {_m(r.get('sideways_m'), '.0e')} | {'yes' if r.row.get('deadlock') else 'no'} |"
        )
    return "\n".join(lines)


def table_circle(runs: Sequence[Run]) -> str:
    """Markdown: per method, per N: collision-free, min separation, arrivals, mean arrival, peak speed."""
    ns = sorted({r.n for r in runs})
    head = "| method | " + " | ".join(f"N = {n}: free, min sep. (m), arrived, mean arr. (s), peak speed (m/s)" for n in ns) + " |"
    lines = [head, "|---|" + "---|" * len(ns)]
    for method in methods_of(runs):
        cells = []
        for n in ns:
            r = _one(runs, method, n)
            cells.append(
                ""
                if r is None
                else f"{'yes' if r.free else 'NO'}, {_m(r.row['min_separation_m'])}, {r.arrived}/{n}, {_m(r.get('mean_arrival_s'), '.2f')}, "
                f"{_m(r.get('peak_speed_m_s'), '.0f')}"
            )
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _median(values: Iterable[Any]) -> float | None:
    a = np.array([float(v) for v in values if v is not None], dtype=float)
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else None


def _max(values: Iterable[Any]) -> float | None:
    a = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return max(a) if a else None


def random_stats(runs: Sequence[Run], method: str) -> dict[str, Any]:
    """Counts and distributions of one method over the random-encounters seeds."""
    rs = [r for r in runs if r.method == method]
    seps = np.array([np.nan if r.row["min_separation_m"] is None else float(r.row["min_separation_m"]) for r in rs], dtype=float)
    times = [r.get("mean_arrival_s") for r in rs]
    return {
        "n": len(rs),
        "free": sum(r.free for r in rs),
        "all_arrived": sum(r.arrived == r.n for r in rs),
        "success": sum(r.row.get("success") is True for r in rs),
        "robots": sum(r.n for r in rs),
        "arrived": sum(r.arrived for r in rs),
        "deadlock": sum(r.row.get("deadlock") is True for r in rs),
        "seps": seps,
        "mean_arrival_s": float(np.mean([t for t in times if t is not None])) if any(t is not None for t in times) else None,
        "speed": _median(r.get("peak_speed_m_s") for r in rs),
        "undersampled": sum(int(r.get("undersampled") or 0) > 0 for r in rs),
        "kept": sum(r.kept is not None for r in rs),
        "sideways": _max(r.get("sideways_m") for r in rs),
        "seeds": sorted({int(r.row["seed"]) for r in rs}),
    }


def _seed_range(seeds: Sequence[int]) -> str:
    return "n/a" if not seeds else f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else ", ".join(map(str, seeds))


def table_random(runs: Sequence[Run]) -> str:
    """Markdown: per method, rates over the seeds with Wilson intervals, and the distributions."""
    lines = [
        "| method | seeds | collision-free runs | all arrived | success (free and all arrived) | robots arrived | min sep. (m): median (min .. max) "
        "| mean arrival (s) | peak speed (m/s), median | runs undersampled | sideways (m), max | deadlock runs |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method in methods_of(runs):
        st = random_stats(runs, method)
        seps = st["seps"][np.isfinite(st["seps"])]
        sep = f"{np.median(seps):.3f} ({np.min(seps):.3f} .. {np.max(seps):.3f})" if seps.size else "n/a"
        undersampled = f"{st['undersampled']}" if st["kept"] == st["n"] else f"{st['undersampled']} of {st['kept']} kept"
        lines.append(
            f"| {method} | {_seed_range(st['seeds'])} | {_rate(st['free'], st['n'])} | {_rate(st['all_arrived'], st['n'])} | {_rate(st['success'], st['n'])} "
            f"| {st['arrived']}/{st['robots']} ({st['arrived'] / st['robots']:.2f}) | {sep} | {_m(st['mean_arrival_s'], '.2f')} "
            f"| {_m(st['speed'], '.0f')} | {undersampled} | {_m(st['sideways'], '.0e')} | {st['deadlock']}/{st['n']} |"
        )
    return "\n".join(lines)


def _ms(dt: float) -> str:
    return f"{dt * 1e3:g} ms"


def table_dt(fine: Study, coarse: Mapping[str, Sequence[Run]]) -> str:
    """Markdown: the dt-check runs beside their twins at 1 ms (same scenario, N and method) from ``coarse`` (by generator)."""
    dt_fine = _ms(fine.dt_s[0]) if len(fine.dt_s) == 1 else "the dt check"
    lines = [
        f"| case | method | dt = 1 ms: free, min sep. (m), arrived, sampling ratio | dt = {dt_fine}: free, min sep. (m), arrived, sampling ratio |",
        "|---|---|---|---|",
    ]

    def cell(r: Run | None) -> str:
        return "" if r is None else f"{'yes' if r.free else 'no'}, {_m(r.row['min_separation_m'])}, {r.arrived}/{r.n}, {_m(r.get('sampling_ratio'), '.2f')}"

    for generator in dict.fromkeys(r.generator for r in fine.runs):
        here = [r for r in fine.runs if r.generator == generator]
        for r in here:
            twin = _one([x for x in coarse.get(generator, ()) if x.n == r.n], r.method)
            lines.append(f"| {generator} N = {r.n} | {r.method} | {cell(twin)} | {cell(r)} |")
    return "\n".join(lines)


def best_method(runs: Sequence[Run]) -> str | None:
    """The method with the highest success rate on random-encounters (ties: collision-free rate, then median min separation)."""
    scored = []
    for method in methods_of(runs):
        if method == NONE:
            continue
        st = random_stats(runs, method)
        seps = st["seps"][np.isfinite(st["seps"])]
        scored.append((st["success"] / st["n"], st["free"] / st["n"], float(np.median(seps)) if seps.size else -math.inf, method))
    return max(scored)[3] if scored else None


def runs_block(studies: Mapping[str, Study]) -> str:
    """Markdown: which studies the tables come from, their run counts, kept folders and wall times (from the rows)."""
    lines = ["| study | runs | with a kept results folder | sum of run wall times (s) | median run (s) | sdreapf |", "|---|---|---|---|---|---|"]
    total = 0.0
    for name in STUDIES:
        study = studies.get(name)
        if study is None:
            continue
        walls = [float(r.row["run_wall_s"]) for r in study.runs if r.row.get("run_wall_s") is not None]
        versions = ", ".join(sorted({str(r.row.get("sdreapf_version")) for r in study.runs}))
        total += sum(walls)
        lines.append(
            f"| {name} | {len(study.runs)} | {sum(r.kept is not None for r in study.runs)} | {sum(walls):.0f} | {_m(_median(walls), '.1f')} | {versions} |"
        )
    lines.append(f"\nSum of every run's wall time: {total / 60:.1f} min (CPU-bound runs; two workers take about half of it).")
    return "\n".join(lines)


def showcase_block(showcase: Path) -> str:
    """Markdown table of the showcase runs (their summary.json)."""
    lines = [
        "| run | overrides | status | contacts (robot pairs / obstacles) | min pair surface (m) | min obstacle surface (m) | arrived (0.05 m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, tag, overrides in SHOWCASES:
        p = showcase / tag / "summary.json"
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


def random_runs(studies: Mapping[str, Study]) -> list[Run]:
    """The random-encounters runs of both random studies (the main study's methods first)."""
    return [r for name in (RANDOM, RANDOM_EXTRA) if name in studies for r in studies[name].runs]


def tables(studies: Mapping[str, Study]) -> dict[str, str]:
    """Every marked block of the doc that the studies give, by name."""
    blocks: dict[str, str] = {"runs": runs_block(studies)}
    if THREE_CLOSE in studies:
        blocks["three-close"] = table_three_close(studies[THREE_CLOSE].runs)
    if CIRCLE_SWAP in studies:
        blocks["circle-swap"] = table_circle(studies[CIRCLE_SWAP].runs)
    randoms = random_runs(studies)
    if randoms:
        blocks["random-encounters"] = table_random(randoms)
        best = best_method(randoms)
        if best is not None:
            blocks["best"] = f"Best method on random-encounters (highest success rate, then collision-free rate, then median separation): **{best}**."
    if DT_CHECK in studies:
        coarse: dict[str, list[Run]] = {}
        for name in (THREE_CLOSE, CIRCLE_SWAP):
            for r in studies[name].runs if name in studies else ():
                coarse.setdefault(r.generator, []).append(r)
        blocks["dt-check"] = table_dt(studies[DT_CHECK], coarse)
    return blocks


def update_doc(doc: Path, blocks: Mapping[str, str]) -> bool:
    """Replace the ``<!-- teams:NAME -->`` ... ``<!-- /teams:NAME -->`` blocks of the doc; return whether it changed."""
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


# --- traces of kept runs --------------------------------------------------------------------------


@dataclass(frozen=True)
class Trace:
    """The series a figure draws of one kept run, thinned every ``every`` samples; the closest approach at full rate."""

    names: list[str]
    t: np.ndarray
    """(K,) s."""
    points: np.ndarray
    """(A, K, 3) collision points (m)."""
    goals: np.ndarray
    """(A, 3) goal points (m)."""
    pairs: list[tuple[int, int]]
    surface: np.ndarray
    """(K, P) surface distances (m)."""
    q: np.ndarray
    """(A, K) APF scalar ``apf.q``."""
    radius: np.ndarray
    """(A,) protective sphere radius (m)."""
    min_t: float
    min_d: float
    min_pair: tuple[int, int]
    min_points: np.ndarray
    """(A, 3) collision points at the closest approach."""


def load_trace(kept: Path, every: int = 5) -> Trace:
    """The :class:`Trace` of a kept results folder."""
    run = load_results(kept)
    names = run.agent_names()
    index = {n: i for i, n in enumerate(names)}
    distances = run.pair_distances()
    pairs = [tuple(index[x] for x in p["pair"]) for p in run.summary["pairs"]]
    d = np.column_stack([distances["-".join(p["pair"])] for p in run.summary["pairs"]]) if pairs else np.zeros((run.t.size, 0))
    k_min, p_min = np.unravel_index(int(np.nanargmin(d)), d.shape) if d.size else (0, 0)
    points = np.stack([run.points(n) for n in names])
    radius = [max((float(s.get("radius_m", 0.0)) for s in run.geometry.get("agents", {}).get(n, {}).get("shapes", [])), default=0.325) for n in names]
    sl = slice(None, None, every)
    return Trace(
        names=names,
        t=run.t[sl],
        points=points[:, sl],
        goals=np.array([run.summary["agents"][n]["goal_point"] for n in names], dtype=float),
        pairs=[(int(i), int(j)) for i, j in pairs],
        surface=d[sl],
        q=np.stack([run.channels(n).get("apf.q", np.ones(run.t.size))[sl] for n in names]),
        radius=np.array(radius),
        min_t=float(run.t[k_min]),
        min_d=float(d[k_min, p_min]) if d.size else math.nan,
        min_pair=(int(pairs[p_min][0]), int(pairs[p_min][1])) if pairs else (0, 0),
        min_points=points[:, k_min],
    )


# --- figures ------------------------------------------------------------------------------------


def _style() -> Any:
    """The library's figure style (matplotlib rc parameters)."""
    from sdreapf.viz.style import STYLE

    return dict(STYLE)


def _color(method: str) -> str:
    return RULE_COLORS.get(method.split("+")[0], "tab:gray")


def figure_random_rates(runs: Sequence[Run], path: Path) -> None:
    """Collision-free and success fractions per method over the random seeds, Wilson 95 % bars."""
    import matplotlib.pyplot as plt

    methods = methods_of(runs)
    if not methods:
        return
    stats = {m: random_stats(runs, m) for m in methods}
    with plt.rc_context(_style()):
        fig, ax = plt.subplots(figsize=(7.6, 4.0))
        x = np.arange(len(methods))
        for offset, key, name, marker in ((-0.15, "free", "collision-free", "o"), (0.15, "success", "collision-free and all arrived", "s")):
            vals, lo, hi = [], [], []
            for m in methods:
                st = stats[m]
                p = st[key] / st["n"]
                a, b = wilson(st[key], st["n"])
                vals.append(p)
                lo.append(p - a)
                hi.append(b - p)
            ax.errorbar(x + offset, vals, yerr=[lo, hi], fmt="none", ecolor="gray", capsize=3, lw=1)
            ax.scatter(x + offset, vals, c=[_color(m) for m in methods], marker=marker, s=40, zorder=3, label=name, edgecolors="k", linewidths=0.6)
        ax.set_xticks(x, [f"{m} ({stats[m]['n']})" for m in methods], rotation=30, ha="right")
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("fraction of runs (seeds in brackets)")
        ax.set_title(f"random-encounters, N = {runs[0].n}: rates with Wilson 95 % intervals")
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)


def figure_random_separation(runs: Sequence[Run], path: Path) -> None:
    """Distribution of the per-run minimum surface separation per method (random seeds)."""
    import matplotlib.pyplot as plt

    methods = methods_of(runs)
    if not methods:
        return
    with plt.rc_context(_style()):
        fig, ax = plt.subplots(figsize=(7.6, 4.0))
        rng = np.random.default_rng(0)  # horizontal jitter of the dots only
        for k, m in enumerate(methods):
            seps = random_stats(runs, m)["seps"]
            ax.boxplot([seps[np.isfinite(seps)]], positions=[k], widths=0.5, showfliers=False)
            ax.scatter(k + rng.uniform(-0.15, 0.15, seps.size), seps, s=12, color=_color(m), alpha=0.8, zorder=3)
        ax.axhline(0.0, color="tab:red", ls="--", lw=1)
        ax.set_xticks(range(len(methods)), [f"{m} ({random_stats(runs, m)['n']})" for m in methods], rotation=30, ha="right")
        ax.set_ylabel("minimum surface distance of the run [m]")
        ax.set_title(f"random-encounters, N = {runs[0].n}: closest approach per run (seeds in brackets; below the dashed line: contact)", fontsize=9)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)


def figure_circle(runs: Sequence[Run], path: Path) -> None:
    """Circle swap: a grid method x N, colour = minimum surface separation, text = separation, verdict and arrivals."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    methods = methods_of(runs)
    if not methods:
        return
    ns = sorted({r.n for r in runs})
    sep = np.full((len(methods), len(ns)), np.nan)
    text = [["" for _ in ns] for _ in methods]
    for a, m in enumerate(methods):
        for b, n in enumerate(ns):
            r = _one(runs, m, n)
            if r is None or r.row["min_separation_m"] is None:
                continue
            sep[a, b] = float(r.row["min_separation_m"])
            text[a][b] = f"{sep[a, b]:+.3f} m {'free' if r.free else 'COLLIDES'}\narrived {r.arrived}/{n}"
    t_final = _max(r.row.get("t_end_s") for r in runs)
    with plt.rc_context(_style()):
        fig, ax = plt.subplots(figsize=(8.2, 0.36 * len(methods) + 1.6))
        image = ax.imshow(sep, cmap="RdBu", norm=TwoSlopeNorm(vmin=-0.65, vcenter=0.0, vmax=0.65), aspect="auto")
        for a in range(len(methods)):
            for b in range(len(ns)):
                dark = bool(np.isfinite(sep[a, b]) and abs(sep[a, b]) > 0.35)
                ax.text(b, a, text[a][b], ha="center", va="center", fontsize=6.5, color="white" if dark else "black")
        ax.set_xticks(range(len(ns)), [f"N = {n}" for n in ns])
        ax.set_yticks(range(len(methods)), methods, fontsize=8)
        ax.xaxis.set_ticks_position("top")
        ax.grid(False)
        fig.colorbar(image, ax=ax, label="minimum surface distance [m] (< 0: contact)", shrink=0.8)
        ax.set_title(f"circle-swap (exact symmetry), one run per cell, t_final {_m(t_final, 'g')} s", fontsize=10, pad=22)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)


def _top_view(ax: Any, tr: Trace, title: str) -> None:
    """Paths in the x-y plane, framed on the start/goal ring; dashed spheres at the (full-rate) closest approach."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    pts = tr.points
    cmap = plt.get_cmap("tab10" if len(tr.names) <= 10 else "tab20")
    ends = np.concatenate([pts[:, 0, :2], tr.goals[:, :2]])
    half = 1.4 * float(np.max(np.abs(ends))) + 0.5
    excursion = float(np.max(np.abs(pts[:, :, :2])))
    for a, name in enumerate(tr.names):
        c = cmap(a % cmap.N)
        ax.plot(pts[a, :, 0], pts[a, :, 1], color=c, lw=1.2, label=name)
        ax.plot(*pts[a, 0, :2], "o", color=c, ms=5)
        ax.plot(*tr.goals[a, :2], "x", color=c, ms=7, mew=2)
        ax.add_patch(Circle((float(tr.min_points[a, 0]), float(tr.min_points[a, 1])), float(tr.radius[a]), fill=False, color=c, lw=1, ls="--"))
    i, j = tr.min_pair
    note = f"\npaths reach |x|, |y| = {excursion:.0f} m (off the frame)" if excursion > half else ""
    ax.set_title(f"{title}\nclosest: {tr.names[i]}-{tr.names[j]} {tr.min_d:.3f} m at t = {tr.min_t:.3f} s{note}", fontsize=8.5)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def figure_circle_paths(runs: Sequence[Run], best: str | None, path: Path) -> bool:
    """Top view of circle-swap N = 8 for the paper's set-up and ``best``; False when a kept run is missing."""
    import matplotlib.pyplot as plt

    if best is None:
        return False
    shown = [(_one(runs, m, 8), title) for m, title in ((PAPER, f"paper set-up: {PAPER}"), (best, f"best on random-encounters: {best}"))]
    if any(r is None or r.kept is None for r, _ in shown):
        return False
    traces = [(load_trace(r.kept), title) for r, title in shown if r is not None and r.kept is not None]
    with plt.rc_context(_style()):
        fig, axes = plt.subplots(1, 2, figsize=(10, 5.8))
        for ax, (tr, title) in zip(axes, traces, strict=True):
            _top_view(ax, tr, title)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncols=8, fontsize=8, frameon=False)
        fig.suptitle("circle-swap N = 8, top view (o start, x goal; dashed: protective spheres at the closest approach)", fontsize=10)
        fig.tight_layout(rect=(0, 0.06, 1, 0.97))
        fig.savefig(path)
        plt.close(fig)
    return True


def figure_three_close(runs: Sequence[Run], path: Path) -> bool:
    """three-close, per method of :data:`THREE_CLOSE_SHOWN` (kept runs): pair surface distances and apf.q per robot."""
    import matplotlib.pyplot as plt

    shown = [(m, load_trace(r.kept)) for m in THREE_CLOSE_SHOWN if (r := _one(runs, m)) is not None and r.kept is not None]
    if not shown:
        return False
    with plt.rc_context(_style()):
        fig, axes = plt.subplots(2, len(shown), figsize=(2.4 * len(shown) + 1, 5.6), sharex=True, squeeze=False)
        for col, (method, tr) in enumerate(shown):
            for p, (i, j) in enumerate(tr.pairs):
                axes[0, col].plot(
                    tr.t,
                    tr.surface[:, p],
                    lw=1.2,
                    color=PAIR_COLORS[p % len(PAIR_COLORS)],
                    ls=("-", "--", ":")[p % 3],
                    label=f"pair {tr.names[i]}-{tr.names[j]}",
                )
            axes[0, col].axhline(0, color="tab:red", ls="--", lw=1)
            if np.max(np.ptp(tr.surface, axis=1)) < 1e-6:
                axes[0, col].text(0.97, 0.95, "the 3 pairs coincide", transform=axes[0, col].transAxes, ha="right", va="top", fontsize=8)
            if np.max(np.ptp(tr.q, axis=0)) <= 1e-9 * max(1.0, float(np.max(tr.q))):
                axes[1, col].text(0.97, 0.95, "the 3 robots coincide", transform=axes[1, col].transAxes, ha="right", va="top", fontsize=8)
            axes[0, col].set_title(method, fontsize=9)
            axes[0, col].set_ylim(-0.7, 3.5)  # after a collision the sprinting robots leave the scale
            for a, name in enumerate(tr.names):
                axes[1, col].semilogy(tr.t, np.maximum(tr.q[a], 1e-3), lw=1.2, label=name)
            axes[1, col].set_ylim(0.5, 3e8)
            axes[1, col].set_xlabel("t [s]")
            axes[0, col].set_xlim(0, min(3.0, float(tr.t[-1])))
        axes[0, 0].set_ylabel("surface distance [m]")
        axes[1, 0].set_ylabel("apf.q (1: yields to nobody)")
        h0, l0 = axes[0, 0].get_legend_handles_labels()
        h1, l1 = axes[1, 0].get_legend_handles_labels()
        fig.legend(h0 + h1, l0 + l1, loc="lower center", ncols=6, fontsize=8, frameon=False)
        shown_s = min(3.0, max(float(tr.t[-1]) for _, tr in shown))
        fig.suptitle(f"three-close (exact symmetry): pair distances (top) and each robot's APF scalar (bottom), first {shown_s:g} s")
        fig.tight_layout(rect=(0, 0.05, 1, 1))
        fig.savefig(path)
        plt.close(fig)
    return True


def figures(studies: Mapping[str, Study], folder: Path, showcase: Path | None) -> list[Path]:
    """Draw every figure the studies give into ``folder`` (and copy the showcase figures); return the paths written."""
    folder.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    randoms = random_runs(studies)
    if randoms:
        figure_random_rates(randoms, folder / "study-random-rates.png")
        figure_random_separation(randoms, folder / "study-random-separation.png")
        written += [folder / "study-random-rates.png", folder / "study-random-separation.png"]
    if CIRCLE_SWAP in studies:
        cs = studies[CIRCLE_SWAP].runs
        figure_circle(cs, folder / "study-circle-swap-vs-n.png")
        written.append(folder / "study-circle-swap-vs-n.png")
        if figure_circle_paths(cs, best_method(randoms) if randoms else None, folder / "study-circle-swap-8-paths.png"):
            written.append(folder / "study-circle-swap-8-paths.png")
    if THREE_CLOSE in studies and figure_three_close(studies[THREE_CLOSE].runs, folder / "study-three-close-rules.png"):
        written.append(folder / "study-three-close-rules.png")
    if showcase is not None:
        for tag, files in SHOWCASE_FIGURES.items():
            for src, dst in files:
                if (showcase / tag / src).is_file():
                    shutil.copyfile(showcase / tag / src, folder / dst)
                    written.append(folder / dst)
    return written


# --- command line -------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Read the studies, print the tables, update the doc's blocks and draw the figures."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="study folders (with study.json) or folders of study folders")
    ap.add_argument("--showcase", type=Path, help="folder of the showcase runs (obstacle-field, paper-arms-links ...)")
    ap.add_argument("--figures", type=Path, default=FIGURES, help="where the study-*.png go (default docs/figures/teams)")
    ap.add_argument("--doc", type=Path, default=DOC, help="markdown whose <!-- teams:NAME --> blocks get the tables (default docs/teams.md)")
    ap.add_argument("--no-doc", action="store_true", help="print the tables only")
    args = ap.parse_args(argv)
    studies = find_studies(args.folders)
    if not studies:
        print(f"no teams study ({', '.join(STUDIES)}) under {', '.join(map(str, args.folders))}", file=sys.stderr)
        return 2
    for name, study in studies.items():
        print(f"{name}: {len(study.runs)} runs from {study.folder} ({sum(r.kept is not None for r in study.runs)} with a kept results folder)")
    blocks = tables(studies)
    if args.showcase is not None:
        blocks["showcase"] = showcase_block(args.showcase)
    print("\n\n".join(f"## {k}\n\n{v}" for k, v in blocks.items()))
    for path in figures(studies, args.figures, args.showcase):
        print(f"figure: {path}")
    if not args.no_doc and update_doc(args.doc, blocks):
        print(f"updated the tables of {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
