r"""Seeded Monte Carlo studies: every combination of scenarios, team sizes, methods and seeds.

A **study file** (TOML, :class:`StudyFile`) names base scenarios (built-in names or paths relative
to the study file, usually generators such as ``circle-swap`` or ``random-encounters``), team
sizes (``generator.agents``), **methods** (named sets of ``--set``-style overrides, e.g.
``"controller.kind" = "lqr"`` or ``"responsibility.rule" = "farther-yields"``), a seed count and
root, and overrides for every run. :func:`plan_study` expands it, scenario by scenario, team size
by team size, method by method, seed by seed, into :class:`RunSpec` s; overrides apply in the order
study, scenario, team size, method, seed (a later one wins).

**Seeds.** Seed index ``s`` of the study (0 .. count - 1) is ``SeedSequence([root, s])``; its
``generate_state`` (63 bits) is the run's ``generator.seed``. Every method and team size sees the
same seed sequence for a given ``s`` (a paired comparison), and no seed depends on the order or
the number of workers. The entropy and spawn key are stored in the row.

**Run id** = the first 16 hex digits of the SHA-256 of the canonical JSON (sorted keys) of
``{"scenario": the validated scenario document after every override, "seed": [root, s],
"arrival_tolerance_m": ...}``: the same run has the same id in any study and on any machine;
two methods that would give the same run are refused.

**Folder** ``DIR`` (marker kind ``study``): ``study.json`` (the study and the plan), one row per run
in ``runs/<run id>.json`` (written by the client: temporary file, fsync, ``os.replace``),
``rows.csv`` and ``rows.parquet`` (the planned runs' rows in plan order), the report
(:mod:`.study_report`) and, with ``keep_runs``, the run folders ``kept/<run id>/``.

**Resume.** A run whose row file exists is not run again, so a study killed at any point (client
or worker, SIGKILL included) resumes by running the same command: each run once, none lost. A run
that fails (Riccati failure, divergence, an exception in the worker) is a row with its status; only
a run cut short by an interrupt or a lost worker has no row (and runs on the resume).

**Executors** (:class:`Executor`): the client process itself (``jobs = 1``), a local process pool
(``jobs > 1``; a pool whose worker dies is restarted and the lost runs resubmitted, up to
:data:`MAX_POOL_RESTARTS` times), a Dask ``LocalCluster`` or an existing Dask scheduler. Every
executor runs :func:`run_one` on the same specs, so the rows are identical but for
:data:`~.study_metrics.TIMING_COLUMNS`. BLAS is limited to one thread in every run.
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import os
import signal
import threading
import time
import uuid
from collections import Counter, deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..config.build import build
from ..config.loading import apply_overrides, expand_document, read_document, validate_document
from ..config.schema import Scenario
from ..errors import ConfigError, ConfigIssue, InputError, SdreapfError
from ..results.files import atomic_write_text, check_folder, claim_folder
from ..riccati.core import single_blas_thread
from . import study_metrics

STUDY_RECORD = "study.json"
RUNS_FOLDER = "runs"
KEPT_FOLDER = "kept"
MAX_POOL_RESTARTS = 3
"""A local pool whose worker died is restarted this many times at most, then the study ends."""
_MAX_SEED = 2**63 - 1

OverrideValue = str | int | float | bool | list[Any]


# --- the study file ----------------------------------------------------------------------------


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class ScenarioEntry(_Strict):
    """``[[scenarios]]``: a base scenario, its team sizes and its own overrides."""

    base: str
    """Built-in scenario name or a ``.toml`` path (relative to the study file)."""
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")] | None = None
    """Label in the rows (``generator`` column); default: the base's name."""
    agents: list[Annotated[int, Field(ge=1)]] = []
    """Team sizes (``generator.agents``); empty: the base's own team."""
    overrides: dict[str, OverrideValue] = {}

    @property
    def label(self) -> str:
        """The name in the rows."""
        return self.name or (Path(self.base).stem if self.base.endswith(".toml") else self.base)


class SeedSection(_Strict):
    """``[seeds]``: ``count`` seeds per combination, drawn from ``SeedSequence([root, index])``."""

    count: Annotated[int, Field(ge=0)]
    root: Annotated[int, Field(ge=0)] = 0


class StudyFile(_Strict):
    """A whole study document."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")]
    description: str = ""
    scenarios: list[ScenarioEntry]
    methods: dict[Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")], dict[str, OverrideValue]]
    """Method name -> ``--set``-style overrides (an empty table is the scenario as it is)."""
    seeds: SeedSection
    overrides: dict[str, OverrideValue] = {}
    """Applied to every run, first."""
    arrival_tolerance_m: Annotated[float, Field(gt=0)] | None = None
    """Arrival tolerance of the rows (m); default: the models' own."""


def load_study(path: Path) -> StudyFile:
    """Read and validate a study file; ConfigError (every problem, dotted paths) on bad input."""
    import tomllib

    source = str(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError([ConfigIssue("", f"cannot read {path}: {err.strerror or err}")], source) from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError([ConfigIssue("", f"not valid TOML: {err}")], source) from None
    try:
        return StudyFile.model_validate(document)
    except ValidationError as err:
        issues = [
            ConfigIssue(".".join(str(p) for p in e["loc"] if not str(p).startswith(("list[", "dict[")) and p not in _TAGS), _message(e)) for e in err.errors()
        ]
        raise ConfigError(list({str(i): i for i in issues}.values()), source) from None


_TAGS = ("str", "int", "float", "bool", "function-after", "constrained-str")


def _message(error: Any) -> str:
    return "required field missing" if error["type"] == "missing" else f"{error['msg']} (got {error.get('input')!r})"


# --- the plan ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: its labels (the row's first columns), its scenario document, where to keep it."""

    run_id: str
    labels: dict[str, Any]
    document: dict[str, Any] = field(repr=False)
    arrival_tolerance_m: float | None = None
    keep_dir: str | None = None
    """Folder under which :func:`run_one` saves the run's results folder (``<keep_dir>/<run id>``), or None."""


def seed_of(root: int, index: int) -> tuple[np.random.SeedSequence, int]:
    """The seed sequence of seed index ``index`` and the ``generator.seed`` drawn from it (63 bits)."""
    sequence = np.random.SeedSequence([root, index])
    return sequence, int(sequence.generate_state(1, np.uint64)[0]) & _MAX_SEED


def _entropy(sequence: np.random.SeedSequence) -> list[int]:
    entropy = sequence.entropy
    return [int(entropy)] if isinstance(entropy, int) else [int(v) for v in entropy or []]


def run_id(document: Mapping[str, Any], root: int, index: int, arrival_tolerance_m: float | None) -> str:
    """The run id: 16 hex digits of SHA-256 over the canonical JSON of the document, the seed and the tolerance."""
    canonical = json.dumps({"scenario": document, "seed": [root, index], "arrival_tolerance_m": arrival_tolerance_m}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:16]


def _assignments(overrides: Mapping[str, OverrideValue]) -> list[str]:
    return [f"{key}={json.dumps(value)}" for key, value in overrides.items()]


def _base_path(base: str, study_dir: Path) -> str:
    path = Path(base)
    if base.endswith(".toml") and not path.is_absolute():
        return str(study_dir / path)
    return base


_BEFORE_EXPANSION = ("generator", "agent_template", "agents", "obstacles", "generated")
"""Sections a generator reads or writes: their overrides apply before it runs, the others' after (same result)."""


def _split(assignments: Sequence[str]) -> tuple[list[str], list[str]]:
    before = [a for a in assignments if a.partition("=")[0].strip().split(".")[0] in _BEFORE_EXPANSION]
    return before, [a for a in assignments if a not in before]


def _patched(document: Mapping[str, Any], assignments: Sequence[str]) -> dict[str, Any]:
    """``apply_overrides`` copying only the sections the assignments touch (the team is shared, not copied)."""
    touched = {a.partition("=")[0].strip().split(".")[0] for a in assignments}
    return {**document, **apply_overrides({k: document[k] for k in touched if k in document}, assignments)}


def plan_study(study: StudyFile, study_dir: Path, *, keep_dir: Path | None = None) -> list[RunSpec]:
    """Expand a study into its runs (see the module docstring); ConfigError on a bad combination.

    Every combination of scenario, team size and method is built once (its first seed) so that
    a typo in an override fails here, before anything runs. A generated team is expanded once
    per scenario, team size and seed (:data:`_BEFORE_EXPANSION`) and shared by the methods.
    """
    total = sum(len(e.agents) or 1 for e in study.scenarios) * len(study.methods) * study.seeds.count
    if total == 0:
        empty = [what for what, n in (("scenarios", len(study.scenarios)), ("methods", len(study.methods)), ("seeds.count", study.seeds.count)) if n == 0]
        raise ConfigError([ConfigIssue(", ".join(empty), "the study has no runs (empty grid)")], study.name)
    tolerance = study.arrival_tolerance_m
    specs: list[RunSpec] = []
    seen: dict[str, str] = {}
    for entry in study.scenarios:
        base = _base_path(entry.base, study_dir)
        raw, source = read_document(base)
        generated = "generator" in raw
        expanded: dict[str, dict[str, Any]] = {}
        if entry.agents and not generated:
            raise ConfigError([ConfigIssue("agents", f"{entry.base} has no [generator]: team sizes cannot be set")], f"{study.name}: scenario {entry.label}")
        team_sizes: list[int | None] = list(entry.agents) or [None]
        for n in team_sizes:
            for method, overrides in study.methods.items():
                where = f"{study.name}: scenario {entry.label}" + (f", N = {n}" if n is not None else "") + f", method {method}"
                common = _assignments(study.overrides) + _assignments(entry.overrides) + ([f"generator.agents={n}"] if n is not None else [])
                common += _assignments(overrides)
                for index in range(study.seeds.count):
                    sequence, seed = seed_of(study.seeds.root, index)
                    before, after = _split(common + ([f"generator.seed={seed}"] if generated else []))
                    try:
                        key = json.dumps(before)
                        if key not in expanded:  # the team of this size and seed, shared by the methods
                            expanded[key] = expand_document(apply_overrides(raw, before), source)
                        scenario = validate_document(_patched(expanded[key], after), where)
                        if index == 0:
                            with single_blas_thread():  # small CAREs: threaded BLAS only slows them
                                build(scenario)
                    except ConfigError as err:
                        raise ConfigError(err.issues, where) from None
                    document = scenario.model_dump(mode="json", exclude_none=True)
                    rid = run_id(document, study.seeds.root, index, tolerance)
                    labels = {
                        "study": study.name,
                        "generator": entry.label,
                        "method": method,
                        "N": len(scenario.agents),
                        "seed": index,
                        "seed_root": study.seeds.root,
                        "seed_entropy": json.dumps(_entropy(sequence)),
                        "seed_spawn_key": json.dumps(list(sequence.spawn_key)),
                        "generator_seed": seed if generated else None,
                        "run_id": rid,
                    }
                    if rid in seen:
                        raise ConfigError([ConfigIssue("methods", f"{method!r} gives the same runs as {seen[rid]!r} (identical scenario and seed)")], where)
                    seen[rid] = f"{method}" if n is None else f"{method} (N = {n})"
                    specs.append(RunSpec(rid, labels, document, tolerance, None if keep_dir is None else str(keep_dir)))
    return specs


# --- one run (in any worker) ---------------------------------------------------------------------

_WARMED: set[str] = set()


def _warm_key(document: Mapping[str, Any]) -> str:
    """What decides which compiled kernels a run loads: the robots' models and plants, the controller section."""
    agents = sorted({(str(a.get("model", "")), str(a.get("plant", ""))) for a in document.get("agents", [])})
    return json.dumps([agents, document.get("controller")], sort_keys=True)


def _warm_up(scenario: Scenario, document: Mapping[str, Any]) -> None:
    """Load the compiled kernels once per process and kind of team, so that no run's wall time includes it.

    Pool workers forked after the client warmed up inherit the loaded kernels (and this record).
    """
    from .runner import warm_up_kernels

    key = _warm_key(document)
    if key not in _WARMED:
        with single_blas_thread():
            warm_up_kernels(scenario)
        _WARMED.add(key)


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Run one spec and return its row (labels, then :data:`~.study_metrics.MEASURED_COLUMNS`); never raises an Exception.

    An exception of the build, the run or the metrics becomes a row of status ``error``. An
    interrupt inside the loop gives status ``interrupted`` (the client does not keep such a row).
    """
    started = time.perf_counter()
    with single_blas_thread():
        try:
            scenario = validate_document(spec.document, spec.run_id)
            built = build(scenario)
            _warm_up(scenario, spec.document)
            result = built.simulate()
            row = study_metrics.measured_row(result, arrival_tolerance_m=spec.arrival_tolerance_m)
            if spec.keep_dir is not None and result.status.value != "interrupted":
                from ..results.files import save_run

                try:
                    save_run(result, Path(spec.keep_dir) / spec.run_id, scenario, overwrite=True, arrival_tolerance_m=spec.arrival_tolerance_m)
                except (OSError, SdreapfError) as err:
                    row["message"] = f"{row['message']}; run folder not kept: {err}"
        except Exception as err:  # noqa: BLE001 - whatever a run raises is its row's status, never a lost row
            row = study_metrics.error_row(f"{type(err).__name__}: {err}")
    row["run_wall_s"] = time.perf_counter() - started
    return spec.labels | row


# --- executors -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Executor:
    """Where the runs go: ``local`` (``jobs`` processes; 1 = the client itself), ``dask-local`` or ``scheduler``."""

    kind: Literal["local", "dask-local", "scheduler"] = "local"
    jobs: int = 1
    address: str | None = None
    connect_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise InputError("--jobs", self.jobs, "must be >= 1")
        if self.kind == "scheduler" and not self.address:
            raise InputError("--scheduler", self.address, "needs an address (tcp://host:8786)")
        if not self.connect_timeout_s > 0:
            raise InputError("--connect-timeout", self.connect_timeout_s, "must be > 0")

    @property
    def option(self) -> str:
        """The command-line option that chose it."""
        return {"local": "--jobs", "dask-local": "--dask-local", "scheduler": "--scheduler"}[self.kind]


OnRow = Callable[[RunSpec, dict[str, Any]], None]


class _Interrupted(Exception):
    """A run ended as interrupted inside the client (jobs = 1)."""


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:  # the client died (SIGKILL): a worker must not outlive it
            os._exit(1)
        time.sleep(0.5)


def _worker_init(parent: int) -> None:
    """Pool worker: SIGINT is the client's to handle, BLAS has one thread, exit with the client."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from threadpoolctl import threadpool_limits

    global _LIMITS
    _LIMITS = threadpool_limits(limits=1, user_api="blas")
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


_LIMITS: Any = None


def _serial(todo: Sequence[RunSpec], on_row: OnRow) -> list[RunSpec]:
    for spec in todo:
        row = run_one(spec)
        if row["status"] == "interrupted":
            raise KeyboardInterrupt
        on_row(spec, row)
    return []


def _pool_processes(pool: ProcessPoolExecutor) -> list[int]:
    return [p.pid for p in list(getattr(pool, "_processes", {}).values()) if p.pid is not None]


def _kill(pids: Sequence[int]) -> None:
    for pid in pids:  # the pool's own workers, by pid
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


def _local_pool(todo: Sequence[RunSpec], jobs: int, on_row: OnRow, log: Callable[[str], None]) -> list[RunSpec]:
    """Run ``todo`` on a process pool, ``2 jobs`` runs in flight; return the runs left undone (workers lost)."""
    pending = deque(todo)
    restarts = 0
    context = multiprocessing.get_context()
    if context.get_start_method() == "fork":  # the workers inherit what the client loads once
        for document in {_warm_key(s.document): s.document for s in todo}.values():
            _warm_up(validate_document(document, "warm-up"), document)
    while pending:
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_worker_init, initargs=(os.getpid(),))
        inflight: dict[Future[dict[str, Any]], RunSpec] = {}
        broken = False
        try:
            while pending or inflight:
                while pending and len(inflight) < 2 * jobs and not broken:
                    spec = pending.popleft()
                    try:
                        inflight[pool.submit(run_one, spec)] = spec
                    except BrokenProcessPool:
                        pending.appendleft(spec)
                        broken = True
                if not inflight:
                    break
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for future in done:
                    spec = inflight.pop(future)
                    try:
                        row = future.result()
                    except BrokenProcessPool:
                        pending.appendleft(spec)
                        broken = True
                        continue
                    except Exception as err:  # noqa: BLE001 - e.g. a result that cannot be unpickled: the run's row says so
                        row = spec.labels | study_metrics.error_row(f"{type(err).__name__}: {err}")
                    on_row(spec, row)
                if broken:
                    break
        except BaseException:
            _kill(_pool_processes(pool))
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        if broken:
            pending.extendleft(reversed(list(inflight.values())))
            _kill(_pool_processes(pool))
        pool.shutdown(wait=True, cancel_futures=True)
        if broken:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                log(f"a worker process died {restarts} times; stopping with {len(pending)} run(s) not done (run the study again to resume)")
                return list(pending)
            log(f"a worker process died; restarting the pool ({restarts}/{MAX_POOL_RESTARTS}) and resubmitting {len(pending)} run(s)")
    return []


class _Dask:
    """A Dask client (and the LocalCluster it owns, if any)."""

    def __init__(self, executor: Executor) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise InputError(executor.option, executor.address or True, "needs Dask: pip install 'sdreapf[dask]'") from None
        self.cluster: Any = None
        if executor.kind == "dask-local":
            try:
                self.cluster = LocalCluster(n_workers=executor.jobs, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR)
            except RuntimeError as err:  # its workers are spawned: they import the caller's __main__ again
                hint = '; a script that starts one needs `if __name__ == "__main__":` around it'
                raise InputError("--dask-local", executor.jobs, f"the Dask LocalCluster did not start ({err}){hint}") from None
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(executor.address, timeout=f"{executor.connect_timeout_s}s")
            except (OSError, TimeoutError, ValueError) as err:
                raise InputError("--scheduler", executor.address, f"cannot connect: {err}") from None

    def close(self) -> None:
        """Close the client and the cluster it started."""
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def run(self, todo: Sequence[RunSpec], on_row: OnRow, log: Callable[[str], None]) -> list[RunSpec]:
        """Run ``todo``, ``2 x threads`` runs in flight; return the runs left undone (a task killed its workers)."""
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        window = max(2, 2 * sum(self.client.nthreads().values()))
        pending = deque(todo)
        lost: list[RunSpec] = []
        by_key: dict[str, RunSpec] = {}
        futures = as_completed()

        def submit() -> None:
            spec = pending.popleft()
            key = f"sdreapf-run-{spec.run_id}-{uuid.uuid4().hex[:8]}"  # unique: identical calls must not merge
            by_key[key] = spec
            futures.add(self.client.submit(run_one, spec, key=key, pure=False))

        try:
            while pending and len(by_key) < window:
                submit()
            for future in futures:
                spec = by_key.pop(future.key)
                try:
                    row = future.result()
                except KilledWorker:
                    lost.append(spec)
                    log(f"run {spec.run_id} killed its workers; left for the resume")
                    row = None
                except Exception as err:  # noqa: BLE001 - the run's row says what went wrong
                    row = spec.labels | study_metrics.error_row(f"{type(err).__name__}: {err}")
                future.release()
                if row is not None:
                    on_row(spec, row)
                if pending:
                    submit()
        except BaseException:
            for f in list(futures.futures):
                f.cancel()
            raise
        return lost


# --- the study -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyOutcome:
    """What a study did: the planned runs' rows (plan order), and counts."""

    rows: list[dict[str, Any]]
    planned: int
    kept: int
    """Rows of an earlier (interrupted) study that were kept."""
    missing: int
    """Planned runs without a row (interrupted, or lost workers)."""
    interrupted: bool
    wall_s: float

    @property
    def counts(self) -> Counter[str]:
        """Rows per status."""
        return Counter(str(r["status"]) for r in self.rows)

    @property
    def exit_code(self) -> int:
        """130 interrupted, 1 some run has no row (lost workers), else 0 (failed runs are rows: results)."""
        return 130 if self.interrupted else (1 if self.missing else 0)


def row_path(out_dir: Path, rid: str) -> Path:
    """Where a run's row is written."""
    return out_dir / RUNS_FOLDER / f"{rid}.json"


def read_row(path: Path) -> dict[str, Any] | None:
    """A row file, or None if absent, unreadable or of another row version (then the run is redone)."""
    try:
        row = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(row, dict) or row.get("row_version") != study_metrics.ROW_VERSION:
        return None
    return row


def study_record(study: StudyFile, specs: Sequence[RunSpec]) -> dict[str, Any]:
    """The ``study.json`` document: the study as read and the plan (labels of every run)."""
    return {"study": study.model_dump(mode="json"), "runs": [s.labels for s in specs]}


def planned_rows(out_dir: Path, specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """The rows of ``specs`` found in ``out_dir``, in plan order, labelled by the current plan."""
    rows = []
    for spec in specs:
        row = read_row(row_path(out_dir, spec.run_id))
        if row is not None:
            rows.append(study_metrics.typed(row | spec.labels))
    return rows


def check_study_folder(out_dir: Path, *, overwrite: bool = False) -> None:
    """Raise unless ``out_dir`` can hold a study (missing, empty, or a study folder); creates nothing."""
    check_folder(out_dir, "study", overwrite=overwrite)


def run_study(
    study: StudyFile,
    specs: Sequence[RunSpec],
    out_dir: Path,
    executor: Executor,
    *,
    progress: Callable[[int, int, Mapping[str, int]], None] | None = None,
    log: Callable[[str], None] | None = None,
    overwrite: bool = False,
) -> StudyOutcome:
    """Run every spec without a row in ``out_dir`` on ``executor``; write the tables (see the module docstring).

    Raises InputError before anything is created for an unusable folder, a missing Dask or an
    unreachable scheduler. An interrupt (KeyboardInterrupt) ends the study keeping every
    finished row; the tables are written either way.
    """
    say = log or (lambda line: None)
    started = time.perf_counter()
    check_study_folder(out_dir, overwrite=overwrite)
    dask = _Dask(executor) if executor.kind != "local" else None
    interrupted = False
    try:
        claim_folder(out_dir, "study", overwrite=overwrite, clear=False)
        atomic_write_text(out_dir / STUDY_RECORD, json.dumps(study_record(study, specs), indent=1) + "\n")
        (out_dir / RUNS_FOLDER).mkdir(exist_ok=True)
        todo = [s for s in specs if read_row(row_path(out_dir, s.run_id)) is None]
        kept = len(specs) - len(todo)
        counts: Counter[str] = Counter(str(r["status"]) for r in planned_rows(out_dir, specs)) if kept else Counter()
        if kept:
            say(f"resuming the study in {out_dir}: kept {kept} row(s) of {len(specs)}, running {len(todo)}")
        done = kept
        if progress is not None:
            progress(done, len(specs), counts)

        def on_row(spec: RunSpec, row: dict[str, Any]) -> None:
            nonlocal done
            if row["status"] == "interrupted":  # a worker's run cut short by a signal: not a result, it runs again
                return
            atomic_write_text(row_path(out_dir, spec.run_id), json.dumps(study_metrics.typed(row), allow_nan=False) + "\n")
            done += 1
            counts[str(row["status"])] += 1
            if progress is not None:
                progress(done, len(specs), counts)

        try:
            if dask is not None:
                dask.run(todo, on_row, say)
            elif executor.jobs == 1:
                _serial(todo, on_row)
            else:
                _local_pool(todo, executor.jobs, on_row, say)
        except KeyboardInterrupt:
            interrupted = True
    finally:
        if dask is not None:
            dask.close()
    rows = planned_rows(out_dir, specs)
    write_tables(out_dir, rows)
    return StudyOutcome(rows, len(specs), kept, len(specs) - len(rows), interrupted, time.perf_counter() - started)


# --- tables --------------------------------------------------------------------------------------


def _csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    import csv
    import io

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(study_metrics.COLUMNS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row[k] for k in study_metrics.COLUMNS})
    return buf.getvalue()


def _arrow() -> tuple[Any, Any]:
    """``pyarrow`` and ``pyarrow.parquet`` (the optional ``parquet`` extra; untyped, hence Any); ImportError without it."""
    import importlib

    return importlib.import_module("pyarrow"), importlib.import_module("pyarrow.parquet")


_ARROW_TYPES = {"str": "string", "int": "int64", "float": "float64", "bool": "bool"}


def write_tables(out_dir: Path, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """Write ``rows.csv`` and, with pyarrow installed, ``rows.parquet`` (atomically); return the paths written."""
    written = [out_dir / "rows.csv"]
    atomic_write_text(written[0], _csv_text(rows))
    try:
        pa, pq = _arrow()
    except ImportError:
        return written
    schema = pa.schema([(k, pa.type_for_alias(_ARROW_TYPES[t])) for k, t in study_metrics.COLUMNS.items()])
    table = pa.Table.from_pylist([study_metrics.typed(r) for r in rows], schema=schema)
    path = out_dir / "rows.parquet"
    tmp = out_dir / f".rows.parquet.{os.getpid()}.tmp"
    pq.write_table(table, tmp)
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    written.append(path)
    return written


def read_tables(out_dir: Path) -> list[dict[str, Any]]:
    """The rows of a study folder: ``rows.parquet`` when it and pyarrow are there, else ``rows.csv``."""
    parquet, text = out_dir / "rows.parquet", out_dir / "rows.csv"
    if parquet.is_file():
        try:
            _, pq = _arrow()
        except ImportError:
            pass
        else:
            return [study_metrics.typed(r) for r in pq.read_table(parquet).to_pylist()]
    if not text.is_file():
        raise InputError("--report", str(out_dir), "holds no rows.csv or rows.parquet (not a study folder)")
    import csv

    with open(text, encoding="utf-8", newline="") as fh:
        return [study_metrics.typed(r) for r in csv.DictReader(fh)]
