"""Parameter sweeps: the Cartesian product of ``--grid key=[v1, v2, ...]`` over a base scenario.

Each grid point gets its own results folder ``run-<index>`` (a run folder as ``sdreapf run``
writes it) and one row in ``sweep.csv``; ``sweep.json`` records the base, the fixed overrides
and the grid. The sweep folder is owned by its sweep (marker ``.sdreapf-run`` of kind
``sweep``): a sweep of a different grid is refused there (``overwrite`` replaces it).

Resuming: a run whose folder holds a finished ``summary.json`` (any status except
``interrupted``) for the same resolved scenario and arrival tolerance is kept, not run again, so
an interrupted sweep resumes where it stopped. A SIGINT/SIGTERM ends the sweep after the runs in
progress have written their (interrupted) results; the points not reached are ``unfinished``.
Runs go to a process pool when ``jobs > 1`` (the engine of :mod:`.batch`: a pool whose worker
dies is restarted and the point resubmitted; points lost beyond that stay ``unfinished``).

A sweep is a study with one scenario, a grid for its methods and no seeds: its points are loaded
as ``sdreapf run --set`` loads a scenario and built once to validate them, and that build is the
one a point run in the client uses.

Every row of the table has ``status`` (the run's status, or ``unfinished``), ``outcome``
(:attr:`sdreapf.results.summary.RunSummary.outcome`, or ``unfinished``), ``collision``,
``arrived_all`` and the per-agent arrival figures; a failed run is never a plain
"no collision".
"""

from __future__ import annotations

import csv
import functools
import io
import itertools
import json
import math
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from ..config.scenario import BuiltScenario, Scenario, build, load_scenario, parse_override
from ..errors import ConfigError, ConfigIssue, InputError
from ..results.files import FolderInUse, atomic_write_text, check_folder, claim_folder, folder_kind
from ..results.summary import RunSummary
from .batch import Batch, ClientOnly, Engine, Executor, kept_results
from .runner import run_scenario

SWEEP_RECORD = "sweep.json"
UNFINISHED = "unfinished"


@dataclass(frozen=True, slots=True)
class GridAxis:
    """One swept key and its values."""

    key: str
    values: tuple[Any, ...]


def parse_grid(assignment: str) -> GridAxis:
    """Parse ``key=[v1, v2, ...]`` (a TOML array) into a :class:`GridAxis`."""
    key, sep, raw = assignment.partition("=")
    try:
        values = tomllib.loads(f"v = {raw.strip()}")["v"] if sep else None
    except tomllib.TOMLDecodeError:
        values = None
    if not key.strip() or not isinstance(values, list) or not values:
        raise ConfigError([ConfigIssue("--grid", f"expected key=[v1, v2, ...], got {assignment!r}")], "--grid")
    return GridAxis(key.strip(), tuple(values))


def check_axes(axes: Sequence[GridAxis], fixed: Sequence[str] = ()) -> None:
    """Raise :class:`~sdreapf.errors.ConfigError` for a grid that would lose or repeat runs.

    Refused, every case at once: a key swept by two axes (the last would win), a value given twice
    in one axis (the same point would run twice), a swept key that a ``fixed`` override also sets
    (the grid would win).
    """
    issues: list[ConfigIssue] = []
    seen: set[str] = set()
    for axis in axes:
        if axis.key in seen:
            issues.append(ConfigIssue("--grid", f"{axis.key} is swept by two --grid options (the last would win): give all its values in one"))
        seen.add(axis.key)
        texts = [json.dumps(v, sort_keys=True) for v in axis.values]
        repeated = list(dict.fromkeys(t for t in texts if texts.count(t) > 1))
        if repeated:
            issues.append(ConfigIssue("--grid", f"{axis.key}={json.dumps(list(axis.values))} repeats {', '.join(repeated)} (the same run twice)"))
    for assignment in fixed:
        key = ".".join(parse_override(assignment)[0])
        if key in seen:
            issues.append(ConfigIssue("--grid", f"{key} is both swept and set by --set {assignment} (the grid would win): drop one"))
    if issues:
        raise ConfigError(issues, "sweep")


def _same_points(points: Sequence[Sequence[str]], scenarios: Sequence[Scenario], fixed: int) -> None:
    """Raise :class:`~sdreapf.errors.ConfigError` if two grid points resolve to the same scenario (e.g. ``[3, 3.0]``)."""
    first: dict[str, int] = {}
    issues = []
    for i, scenario in enumerate(scenarios):
        key = json.dumps(scenario.model_dump(mode="json", exclude_none=True), sort_keys=True)
        if key in first:
            a, b = (", ".join(points[k][fixed:]) for k in (first[key], i))
            issues.append(ConfigIssue("--grid", f"{a} and {b} give the same scenario (the same run twice)"))
        else:
            first[key] = i
    if issues:
        raise ConfigError(issues, "sweep")


def expand(axes: Sequence[GridAxis]) -> list[list[str]]:
    """Return the override lists of every grid point, last axis varying fastest."""
    combos = itertools.product(*(axis.values for axis in axes))
    return [[f"{axis.key}={json.dumps(value)}" for axis, value in zip(axes, combo, strict=True)] for combo in combos]


def _canonical(document: dict[str, Any]) -> dict[str, Any]:
    """The document as it reads back from scenario.toml (tuples become lists, ...)."""
    return tomllib.loads(tomli_w.dumps(document))


def _kept_summary(folder: Path, scenario: Scenario, arrival_tolerance_m: float | None, *, interrupted: bool = False) -> RunSummary | None:
    """The summary of a finished run of this very scenario in ``folder``, or None (run it again).

    ``interrupted`` accepts an interrupted run as well; a run whose files were not all written is
    run again.
    """
    try:
        if folder_kind(folder) != "run":
            return None
        summary = RunSummary.from_json((folder / "summary.json").read_text(encoding="utf-8"))
        on_disk = tomllib.loads((folder / "scenario.toml").read_text(encoding="utf-8"))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if (summary.interrupted and not interrupted) or summary.arrival_tolerance_m != arrival_tolerance_m or summary.unwritten:
        return None
    return summary if on_disk == _canonical(scenario.model_dump(mode="json", exclude_none=True)) else None


@dataclass(frozen=True)
class _Point:
    """One grid point to run: its scenario, its run folder, and (in the client) the build that validated it."""

    scenario: Scenario
    folder: str
    arrival_tolerance_m: float | None
    built: ClientOnly[BuiltScenario] = field(default_factory=ClientOnly, repr=False, compare=False)


def _run_point(point: _Point, notice: Callable[[str], None] | None = None) -> RunSummary:
    """Run one grid point and return its summary (raises KeyboardInterrupt if an interrupt left no whole run folder).

    ``notice`` receives the warm-up notices (in the client only).
    """
    folder = Path(point.folder)
    try:
        return run_scenario(
            point.scenario, folder, overwrite=True, arrival_tolerance_m=point.arrival_tolerance_m, on_warm_up=notice, built=point.built.take()
        ).summary
    except KeyboardInterrupt:  # after the files were written (a deferred signal) or before the run began
        whole = _kept_summary(folder, point.scenario, point.arrival_tolerance_m, interrupted=True)
        if whole is None:
            raise
        return whole


def _cut_short(summary: RunSummary) -> bool:
    return summary.interrupted


def _value(assignment: str) -> Any:
    return json.loads(assignment.partition("=")[2])


def table_row(run: str, axes: Sequence[GridAxis], overrides: Sequence[str], summary: RunSummary | None) -> dict[str, Any]:
    """One row of ``sweep.csv``: the grid values, status, outcome, contacts, arrival per agent."""
    row: dict[str, Any] = {"run": run}
    for axis, assignment in zip(axes, overrides, strict=True):
        row[axis.key] = _value(assignment)
    if summary is None:
        return row | {"status": UNFINISHED, "outcome": UNFINISHED, "collision": None, "arrived_all": None}
    s = summary
    row |= {"status": s.status, "outcome": s.outcome, "collision": s.collision, "arrived_all": s.arrived_all}
    row |= {"contacts": s.contacts, "max_penetration_m": s.max_penetration_m, "first_collision_s": s.first_collision_s}
    row |= {"min_distance_m": s.min_distance_m, "t_min_distance_s": s.t_min_distance_s, "min_centre_distance_m": s.min_centre_distance_m}
    for name, a in s.agents.items():
        row[f"{name}.arrived"] = a.arrived
        row[f"{name}.arrival_time_s"] = a.arrival_time_s
        row[f"{name}.final_position_error_m"] = a.final_position_error_m
        row[f"{name}.final_attitude_error_rad"] = a.final_attitude_error_rad
        row[f"{name}.control_effort"] = a.control_effort
    row |= {"riccati_failures": s.riccati.failures, "t_end_s": s.t_end_s, "wall_time_s": s.wall_time_s, "message": s.message}
    return row


def _write_table(path: Path, rows: list[dict[str, Any]]) -> None:
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep did: a row per grid point (in grid order) and the counts of the console summary."""

    rows: list[dict[str, Any]]
    kept: int
    """Finished runs of an earlier sweep that were kept (not run again)."""
    interrupted: bool
    """The sweep was stopped by SIGINT/SIGTERM."""
    summaries: list[RunSummary | None] = field(repr=False, default_factory=list)

    def count(self, outcome: str) -> int:
        """Rows with this ``outcome`` (``success``, ``collision``, ``not-arrived``, ``failed``, ``interrupted``, ``unfinished``)."""
        return sum(1 for r in self.rows if r["outcome"] == outcome)

    @property
    def failed(self) -> int:
        """Runs that ended diverged, numerical or Riccati failure."""
        return self.count("failed")

    @property
    def exit_code(self) -> int:
        """130 interrupted, 1 when any run failed or was not run (its worker process kept dying), else 0."""
        if self.interrupted or self.count("interrupted"):
            return 130
        return 1 if self.failed or self.count(UNFINISHED) else 0


def sweep_record(base: str, axes: Sequence[GridAxis], fixed: Sequence[str]) -> dict[str, Any]:
    """The ``sweep.json`` document: what identifies a sweep in its folder."""
    return {"base": base, "fixed": list(fixed), "grid": [{"key": a.key, "values": list(a.values)} for a in axes]}


def _describe(record: dict[str, Any]) -> str:
    grid = " ".join(f"{g['key']}={json.dumps(g['values'])}" for g in record.get("grid", []))
    fixed = " ".join(f"--set {f}" for f in record.get("fixed", []))
    return " ".join(filter(None, [str(record.get("base")), f"--grid {grid}" if grid else "", fixed]))


def check_sweep_folder(out_dir: Path, record: dict[str, Any], *, overwrite: bool = False) -> bool:
    """Raise if ``out_dir`` holds something else than this sweep; return whether it holds this one (a resume)."""
    check_folder(out_dir, "sweep", overwrite=overwrite)
    if overwrite or folder_kind(out_dir) != "sweep":
        return False
    try:
        previous = json.loads((out_dir / SWEEP_RECORD).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if previous != json.loads(json.dumps(record)):
        raise FolderInUse("--out", str(out_dir), f"holds another sweep ({_describe(previous)}); choose another folder or pass --overwrite")
    return True


def run_sweep(
    base: str,
    axes: Sequence[GridAxis],
    out_dir: Path,
    *,
    fixed: Sequence[str] = (),
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
    overwrite: bool = False,
    arrival_tolerance_m: float | None = None,
) -> SweepOutcome:
    """Run every grid point of ``base`` (with ``fixed`` overrides first); write ``sweep.csv``.

    The base and every grid point are validated (and built) before anything is created, so a
    typo fails at once and leaves nothing behind; so is a grid that would lose or repeat runs
    (:func:`check_axes`; two points that resolve to the same scenario). ``log`` receives one-line notices (how many
    finished runs a resumed sweep kept). See the module docstring for resuming and interrupts.
    """
    if arrival_tolerance_m is not None and not (math.isfinite(arrival_tolerance_m) and arrival_tolerance_m > 0):
        raise InputError("--arrival-tolerance", arrival_tolerance_m, "must be a finite number > 0")
    check_axes(axes, fixed)
    points = [list(fixed) + combo for combo in expand(axes)]
    scenarios = [load_scenario(base, overrides) for overrides in points]
    _same_points(points, scenarios, len(fixed))
    builds = [build(scenario) for scenario in scenarios]
    record = sweep_record(base, axes, fixed)
    resuming = check_sweep_folder(out_dir, record, overwrite=overwrite)
    claim_folder(out_dir, "sweep", overwrite=overwrite, clear=not resuming)
    atomic_write_text(out_dir / SWEEP_RECORD, json.dumps(record, indent=2) + "\n")
    names = [f"run-{i:04d}" for i in range(len(points))]
    kept = kept_results(len(points), lambda i: _kept_summary(out_dir / names[i], scenarios[i], arrival_tolerance_m)) if resuming else {}
    summaries: list[RunSummary | None] = [kept.get(i) for i in range(len(points))]
    if resuming and log is not None:
        log(f"resuming the sweep in {out_dir}: kept {len(kept)} finished run(s) of {len(points)}, running {len(points) - len(kept)}")
    todo = [i for i in range(len(points)) if summaries[i] is None]
    table = out_dir / "sweep.csv"

    def rows() -> list[dict[str, Any]]:
        return [table_row(names[i], axes, points[i][len(fixed) :], summaries[i]) for i in range(len(points))]

    def finish(index: int, summary: RunSummary) -> None:
        summaries[index] = summary
        _write_table(table, rows())

    _write_table(table, rows())
    payloads = [_Point(scenarios[i], str(out_dir / names[i]), arrival_tolerance_m, ClientOnly(None if i in kept else builds[i])) for i in range(len(points))]
    del builds  # the points hold what is still to run
    batch = Batch(_run_point, payloads, names, interrupted=_cut_short, keep_interrupted=True, what="sweep", run_here=functools.partial(_run_point, notice=log))
    with Engine(Executor(jobs=max(1, jobs))) as engine:
        outcome = engine.run(batch, todo, finish, done=len(kept), progress=progress, log=log)
    _write_table(table, rows())
    return SweepOutcome(rows(), len(kept), outcome.interrupted, summaries)
