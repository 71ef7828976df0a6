"""``sdreapf study``: seeded Monte Carlo studies (:mod:`sdreapf.experiments.study`) and their reports."""

from __future__ import annotations

import os
import signal
from collections.abc import Mapping
from pathlib import Path
from types import FrameType
from typing import Annotated, Literal

import typer

from ..errors import SdreapfError
from .common import OVERWRITE_HELP, err_console, fail, out_console


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.command()(study)


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def _default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def study(
    file: Annotated[Path | None, typer.Argument(help="A study file (.toml; see studies/ and docs/studies.md).")] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Study folder: runs/<id>.json, rows.csv, rows.parquet, report.md, figures.")] = None,
    jobs: Annotated[int | None, typer.Option("--jobs", "-j", help="Local worker processes (default: the CPUs available; 1 runs in this process).")] = None,
    dask_local: Annotated[bool, typer.Option("--dask-local", help="Run on a Dask LocalCluster of --jobs single-threaded worker processes.")] = False,
    scheduler: Annotated[str | None, typer.Option("--scheduler", metavar="ADDRESS", help="Run on an existing Dask cluster (tcp://host:8786).")] = None,
    connect_timeout: Annotated[float, typer.Option("--connect-timeout", metavar="S", help="Seconds to wait for --scheduler.")] = 5.0,
    keep_runs: Annotated[bool, typer.Option("--keep-runs", help="Also save every run's results folder under OUT/kept/<id> (for the viewer).")] = False,
    report: Annotated[Path | None, typer.Option("--report", metavar="DIR", help="Redraw the tables and figures of the study folder DIR from its rows.")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help=OVERWRITE_HELP)] = False,
) -> None:
    """Run every combination of scenarios, team sizes, methods and seeds of FILE; one row per run.

    Resumable: run the same command again after an interrupt or a crash; finished runs are kept
    (each exactly once). A run that failed is a row with its status. Exit codes: 0 every run has
    a row, 1 some run has none (a worker was lost; run again), 2 bad input, 130 interrupted.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from ..experiments import study_report
    from ..experiments.study import Executor, load_study, plan_study, run_study

    if report is not None:
        if file is not None or out is not None:
            raise fail("--report DIR redraws an existing study: give no FILE or --out with it")
        try:
            paths = study_report.redraw(report)
        except SdreapfError as err:
            raise fail(str(err)) from None
        for path in paths:
            out_console.print(str(path), markup=False)
        return
    if file is None or out is None:
        raise fail("give a study FILE and --out DIR (or --report DIR)")
    if dask_local and scheduler is not None:
        raise fail("--dask-local and --scheduler exclude each other")
    if scheduler is not None and jobs is not None:
        raise fail("--jobs does not apply to --scheduler (the cluster has its workers)")
    if jobs is not None and jobs < 1:
        raise fail(f"--jobs = {jobs}: must be >= 1")
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        kind: Literal["local", "dask-local", "scheduler"] = "scheduler" if scheduler is not None else "dask-local" if dask_local else "local"
        executor = Executor(kind, jobs if jobs is not None else _default_jobs(), scheduler, connect_timeout)
        definition = load_study(file)
        specs = plan_study(definition, file.parent, keep_dir=(out / "kept").resolve() if keep_runs else None)
        show = err_console.is_terminal
        with Progress(
            TextColumn(definition.name),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[counts]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=err_console.console,
            disable=not show,
        ) as bar:
            task = bar.add_task("study", total=len(specs), counts="")

            def progress(done: int, total: int, counts: Mapping[str, int]) -> None:
                bar.update(task, completed=done, total=total, counts=" ".join(f"{k} {v}" for k, v in sorted(counts.items())))

            outcome = run_study(
                definition, specs, out, executor, progress=progress, log=lambda line: err_console.print(line, markup=False, soft_wrap=True), overwrite=overwrite
            )
        written = study_report.write_report(out, outcome.rows, title=definition.name)
    except SdreapfError as err:
        raise fail(str(err)) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    tally = ", ".join(f"{v} {k}" for k, v in sorted(outcome.counts.items()))
    kept = f"; {outcome.kept} kept from before" if outcome.kept else ""
    out_console.print(f"{definition.name}: {len(outcome.rows)}/{outcome.planned} runs have a row ({tally}){kept}; {outcome.wall_s:.1f} s", markup=False)
    for line in study_report.console_lines(outcome.rows):
        out_console.print(line, markup=False)
    if outcome.missing:
        why = "interrupted" if outcome.interrupted else "workers lost"
        out_console.print(f"{outcome.missing} run(s) without a row ({why}): run the same command again to resume", markup=False)
    out_console.print(f"rows: {out / 'rows.csv'}", markup=False)
    for path in written:
        out_console.print(f"report: {path}", markup=False)
    if outcome.exit_code:
        raise typer.Exit(outcome.exit_code)
