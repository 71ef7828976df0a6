"""The ``sdreapf`` command line: a thin shell over the library.

Errors a user can cause (bad scenario, bad option, unreadable file, unwritable or foreign output
folder) print one line on stderr and exit with code 2; nothing is created for a rejected input.
A run that ends early still writes its results; its exit code says how it ended: 0 completed (a
collision is a result, not an error), 1 diverged, numerical, control or Riccati failure (a
sweep: any of its runs), 130 interrupted (SIGINT or SIGTERM).
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Annotated, Protocol, cast

import typer

from ..errors import InputError, SdreapfError
from .common import (
    EXIT_FAILED_RUN,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    OVERWRITE_HELP,
    TOLERANCE_HELP,
    err_console,
    out_console,
)
from .common import fail as _fail
from .common import load_run as _load_run

if TYPE_CHECKING:
    from ..results.files import LoadedRun
    from ..results.summary import RunSummary

# Heavy parts (SciPy, numba, matplotlib, the pydantic schema, rich's progress bars) are imported
# inside the commands that need them: `sdreapf list` and `--help` load none of them.

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="SDRE control of robot teams with APF collision avoidance.",
)


class _UsageError(Protocol):
    """What typer's and click's usage errors share (both have ``format_message``)."""

    def format_message(self) -> str: ...


def _usage_error_types() -> tuple[type[Exception], ...]:
    """The usage errors, looked up when an exception reaches ``main`` (an except clause's types are evaluated then)."""
    # typer >= 0.29 vendors click (its errors derive from TyperException); older typer imports
    # click, and only code that imported click can raise its errors: no import here.
    types: list[type[Exception]] = [typer.TyperException]
    click = sys.modules.get("click")
    if click is not None:
        types.append(click.ClickException)
    return tuple(types)


def _version(value: bool) -> None:
    if value:
        from .._version import __version__

        out_console.print(f"sdreapf {__version__}", markup=False)
        raise typer.Exit(0)


@app.callback()
def _main_options(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")] = False,
) -> None:
    """SDRE control of robot teams with APF collision avoidance."""


METHODS_T_FINAL_S = 2.0
"""Simulated s of the bench's methods part: the 16 random encounters meet within it (their first 0.2 s,
before the robots come close, made the CBF-QP look 1.7x the SDRE instead of 3.2x)."""


@app.command("list")
def list_scenarios() -> None:
    """List the scenarios shipped with sdreapf."""
    from ..config.catalog import builtin_scenarios

    for name, description in builtin_scenarios().items():
        print(f"{name:32s} {description}")  # plain text: importing rich would double this command's time


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="Built-in scenario name (see `sdreapf list`) or a .toml file.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Results folder (created; a folder of an earlier run is replaced).")] = Path("results"),
    set_: Annotated[list[str] | None, typer.Option("--set", help="Override a key: --set avoidance.power=5 (repeatable).")] = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="Draw the figures after the run.")] = True,
    view: Annotated[bool, typer.Option("--view/--no-view", help="Write view.html, the offline interactive 3-D page of the run.")] = True,
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar (only on a terminal).")] = True,
    overwrite: Annotated[bool, typer.Option("--overwrite", help=OVERWRITE_HELP)] = False,
    arrival_tolerance: Annotated[float | None, typer.Option("--arrival-tolerance", metavar="M", help=TOLERANCE_HELP)] = None,
) -> None:
    """Run a scenario and write summary.json, timeseries.csv, scenario.toml, figures and view.html to OUT.

    Exit codes: 0 completed (also with a collision: it is a result), 1 the run failed (diverged,
    numerical, control or Riccati failure; its results are written) or its figures or page could
    not be drawn (one line; the results are written), 2 bad input (also: OUT holds
    files of something else, without --overwrite), 130 interrupted.
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from ..config.scenario import load_scenario
    from ..experiments.runner import run_scenario
    from ..results.files import ResultsNotWritten, check_folder, load_results

    try:
        _check_tolerance(arrival_tolerance)
        spec = load_scenario(scenario, set_ or [])
        check_folder(out, "run", overwrite=overwrite)
    except SdreapfError as err:
        raise _fail(str(err)) from None
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        show = progress and err_console.is_terminal
        with Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=err_console.console,
            disable=not show,
            transient=True,
        ) as bar:
            task = bar.add_task(f"{spec.name}: loading", total=1.0)

            def advance(fraction: float) -> None:
                bar.update(task, completed=fraction, description=spec.name)

            def compiling(notice: str) -> None:
                if show:
                    bar.update(task, description=f"{spec.name}: {notice}")
                else:  # a log or a pipe: one line, so that a long silence is explained
                    err_console.print(notice, markup=False)

            outcome = run_scenario(spec, out, progress=advance, on_warm_up=compiling, overwrite=overwrite, arrival_tolerance_m=arrival_tolerance)
    except ResultsNotWritten as err:  # e.g. a full disk: the files that could be written are, summary.json says which are not
        _print_summary(err.summary, out)
        raise _fail(str(err), EXIT_FAILED_RUN) from None
    except SdreapfError as err:
        raise _fail(str(err)) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    _print_summary(outcome.summary, out)
    if (plot or view) and outcome.result.n_samples > 1:
        try:
            written = _draw_folder(out, load_results(out), figures=plot, page=view)
        except (OSError, ValueError, KeyError, TypeError, RuntimeError) as err:  # e.g. a full disk: the results are kept
            raise _fail(f"drawing the figures or the page of {out} failed: {err} (the results are written)", EXIT_FAILED_RUN) from None
        for path in written:
            if path.suffix == ".html":
                out_console.print(f"  3-D page: {path} (open it in a browser; `sdreapf view --help`)", markup=False)
    if outcome.summary.interrupted:
        raise typer.Exit(EXIT_INTERRUPTED)
    if outcome.summary.failed:
        raise typer.Exit(EXIT_FAILED_RUN)


def _check_tolerance(value: float | None) -> None:
    import math

    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError("--arrival-tolerance", value, "must be a finite number of metres > 0")


def _print_summary(summary: RunSummary, out: Path) -> None:
    from ..results.summary import console_lines

    for line in console_lines(summary):
        out_console.print(line, markup=False)
    out_console.print(f"  results in {out}", markup=False)


def _draw_folder(folder: Path, run: LoadedRun, *, figures: bool, page: bool) -> list[Path]:
    """Figures and/or the viewer page of the results folder ``folder`` (read once, ``run``); the paths written."""
    written: list[Path] = []
    if figures:
        from ..viz.figures import save_figures

        written += save_figures(run, folder)
    if page:
        from ..viz.viewer import write_page

        written.append(write_page(folder, run=run))
    return written


@app.command()
def plot(folder: Annotated[Path, typer.Argument(help="A results folder written by `sdreapf run`.")]) -> None:
    """Draw the figures of a results folder (PNG and PDF next to the data)."""
    run = _load_run(folder)
    samples = run.run_summary.samples
    if samples < 2:  # a run that failed at once: there is no curve to draw
        raise _fail(f"cannot plot {folder}: the run recorded {samples} sample(s)")
    try:
        written = _draw_folder(folder, run, figures=True, page=False)
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise _fail(f"cannot plot {folder}: {err}") from None
    for path in written:
        if path.suffix == ".png":
            out_console.print(str(path), markup=False)


@app.command()
def sweep(
    scenario: Annotated[str, typer.Argument(help="Built-in scenario name or a .toml file.")],
    grid: Annotated[list[str], typer.Option("--grid", help="Swept key as a TOML array: --grid 'avoidance.power=[1, 3, 5]' (repeatable: Cartesian product).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Sweep folder: sweep.csv, sweep.json and one run-NNNN folder per point.")] = Path("results/sweep"),
    set_: Annotated[list[str] | None, typer.Option("--set", help="Override applied to every run (repeatable).")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Runs in parallel (processes).")] = 1,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace a sweep of another grid (or foreign files) in OUT.")] = False,
    arrival_tolerance: Annotated[float | None, typer.Option("--arrival-tolerance", metavar="M", help=TOLERANCE_HELP)] = None,
) -> None:
    """Run a scenario over a grid of overrides; resumable (finished runs of the same grid are kept).

    Every run's status is in the table (sweep.csv) and the console; failed, interrupted and
    unfinished runs are counted. Exit codes: 0 every run ended (completed or collided), 1 some run
    failed (diverged, numerical, control or Riccati failure), 2 bad input (also: OUT holds a sweep of another
    grid, without --overwrite), 130 interrupted (run again to resume).
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..experiments.sweep import parse_grid, run_sweep
    from ..results.files import ResultsNotWritten

    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        _check_tolerance(arrival_tolerance)
        axes = [parse_grid(g) for g in grid]
        show = err_console.is_terminal
        with Progress(
            TextColumn("sweep"), BarColumn(), TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(), console=err_console.console, disable=not show
        ) as bar:
            task = bar.add_task("sweep", total=None)
            outcome = run_sweep(
                scenario,
                axes,
                out,
                fixed=set_ or [],
                jobs=jobs,
                progress=lambda done, total: bar.update(task, completed=done, total=total),
                log=lambda line: err_console.print(line, markup=False, soft_wrap=True),
                overwrite=overwrite,
                arrival_tolerance_m=arrival_tolerance,
            )
    except ResultsNotWritten as err:  # a run's files (e.g. a full disk): run the sweep again to resume once there is room
        raise _fail(str(err), EXIT_FAILED_RUN) from None
    except SdreapfError as err:
        raise _fail(str(err)) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    keys = [a.key for a in axes]
    agents: list[str] = []
    for s in outcome.summaries:
        if s is not None:
            agents = list(s.agents)
            break
    for row in outcome.rows:
        out_console.print(_sweep_line(row, keys, agents), markup=False)
    counts = {k: outcome.count(k) for k in ("success", "collision", "not-arrived", "failed", "interrupted", "unfinished")}
    tally = ", ".join(f"{v} {k}" for k, v in counts.items() if v)
    kept = f"; {outcome.kept} kept from an earlier sweep" if outcome.kept else ""
    out_console.print(f"{len(outcome.rows)} runs: {tally}{kept}", markup=False)
    if counts["failed"]:
        out_console.print(f"FAILED: {counts['failed']} run(s) ended diverged or on a numerical/Riccati failure (see their summary.json)", markup=False)
    out_console.print(f"table: {out / 'sweep.csv'}", markup=False)
    numeric = len(axes) == 1 and all(isinstance(v, int | float) and not isinstance(v, bool) for v in axes[0].values)
    drawable = [row["run"] for row, s in zip(outcome.rows, outcome.summaries, strict=True) if s is not None and s.samples > 0]
    if numeric and drawable:
        _sweep_figure(outcome.rows, axes[0].key, out, out / str(drawable[0]))
        out_console.print(f"figure: {out / 'fig_sweep.png'}", markup=False)
    if outcome.exit_code:
        raise typer.Exit(outcome.exit_code)


def _sweep_figure(rows: list[dict[str, object]], key: str, out: Path, first_run: Path) -> None:
    """``fig_sweep``: in the distance the run's figures use (centre for hexarotor teams, else surface)."""
    import matplotlib.pyplot as plt

    from ..results.files import load_results
    from ..viz.common import distance_view
    from ..viz.figures import sweep_figure

    run = load_results(first_run)
    view = distance_view(run)
    if view is not None and view.kind == "centre":
        fig = sweep_figure(rows, key, distance="centre", contact_m=view.contact_m)
    else:
        fig = sweep_figure(rows, key, run.run_summary.safety_margin_m)
    for fmt in ("png", "pdf"):
        fig.savefig(out / f"fig_sweep.{fmt}")
    plt.close(fig)


def _sweep_line(row: dict[str, object], keys: list[str], agents: list[str]) -> str:
    values = ", ".join(f"{k}={row[k]}" for k in keys)
    parts = [str(row["run"]), values, f"{str(row['status']).upper() if row['outcome'] in ('failed', 'interrupted', 'unfinished') else row['status']}"]
    if row["outcome"] == "unfinished":
        return "  ".join(parts)
    d, dc = row.get("min_distance_m"), row.get("min_centre_distance_m")
    parts.append(f"min distance surface {'n/a' if d is None else f'{d:.4f} m'}, centre {'n/a' if dc is None else f'{dc:.4f} m'}")
    parts.append("COLLISION" if row["collision"] else ("no collision" if row["status"] in ("completed", "collided") else "no collision so far"))
    arrivals = []
    for name in agents:
        if f"{name}.arrived" not in row:
            continue
        t = row[f"{name}.arrival_time_s"]
        arrivals.append(f"{name} {'at ' + format(t, '.3f') + ' s' if row[f'{name}.arrived'] else 'NOT ARRIVED'}")
    if arrivals:
        parts.append("arrived: " + ", ".join(arrivals))
    parts.append(f"-> {row['outcome']}")
    return "  ".join(parts)


@app.command()
def validate(
    scenario: Annotated[str, typer.Argument(help="Built-in scenario name (see `sdreapf list`) or a .toml file.")],
    engine: Annotated[str, typer.Option("--engine", help="The independent physics engine that re-simulates the robots: mujoco.")] = "mujoco",
    set_: Annotated[list[str] | None, typer.Option("--set", help="Override a key: --set avoidance.power=5 (repeatable).")] = None,
    t_final: Annotated[float | None, typer.Option("--t-final", metavar="S", help="Simulated seconds (default: the scenario's simulation.t_final_s).")] = None,
    tolerance_m: Annotated[float, typer.Option("--tolerance-m", metavar="M", help="Agreement asked of positions and minimum distances (m).")] = 1e-9,
) -> None:
    """Re-simulate a scenario with an independent physics engine as every robot's plant and compare with the package's own run.

    Prints, per robot, the largest difference of its reference points' positions and of its state
    over the run, the minimum-distance difference of the two runs, and the verdict against
    --tolerance-m. Robots whose scenario plant is not a rigid body (the hexarotor's hover model)
    fly the rigid-body plant in both runs, as the output says. Exit codes: 0 the runs agree, 1
    they differ or a run failed, 2 bad input (also: the engine is not installed, a robot declares
    no mechanism), 130 interrupted.
    """
    import math

    from ..config.scenario import load_scenario
    from ..experiments.validate import report_lines
    from ..experiments.validate import validate as validate_scenario

    try:
        if t_final is not None and not (math.isfinite(t_final) and t_final > 0):
            raise InputError("--t-final", t_final, "must be a finite number of seconds > 0")
        if not (math.isfinite(tolerance_m) and tolerance_m > 0):
            raise InputError("--tolerance-m", tolerance_m, "must be a finite number of metres > 0")
        overrides = [*(set_ or []), *([f"simulation.t_final_s={t_final!r}"] if t_final is not None else [])]
        spec = load_scenario(scenario, overrides)
    except SdreapfError as err:
        raise _fail(str(err)) from None
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)  # an interrupted run stops the validation (exit 130, from main)
    try:
        report = validate_scenario(spec, engine, tolerance_m=tolerance_m)
    except SdreapfError as err:
        raise _fail(str(err)) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    for line in report_lines(report):
        out_console.print(line, markup=False)
    if not report.agrees:
        raise typer.Exit(EXIT_FAILED_RUN)


@app.command()
def bench(
    out: Annotated[Path, typer.Option("--out", "-o", help="JSON report (written; folders created).")] = Path("results/bench.json"),
    quick: Annotated[bool, typer.Option("--quick", help="Tiny sizes: checks the code path in seconds, the numbers mean nothing.")] = False,
    steps: Annotated[int, typer.Option("--steps", min=2, help="Trajectory steps per per-solve problem set.")] = 400,
    repeats: Annotated[int, typer.Option("--repeats", min=1, help="Timed passes per method (the best counts).")] = 5,
    parts: Annotated[
        str | None,
        typer.Option(
            "--parts",
            help=(
                "Comma-separated parts: solve, end-to-end, scaling, team, methods, realism, multibody, study, compile, user, memory"
                " (default all; --quick: not compile, user)."
            ),
        ),
    ] = None,
    big_team_t_final: Annotated[float, typer.Option("--team-t-final", min=0.001, help="Simulated s of the 100-robot circle-swap (its scenario: 10).")] = 1.0,
    study_runs: Annotated[int, typer.Option("--study-runs", min=1, help="Runs of the random-encounters study per process count.")] = 8,
    memory_t_final: Annotated[float, typer.Option("--memory-t-final", min=0.001, help="Simulated s of the 100-robot run whose memory is measured.")] = 10.0,
    swarm_memory_whole: Annotated[
        bool,
        typer.Option("--swarm-memory-whole", help="Run the memory part's 1,089-robot swarm to its end (minutes), not only until its record is allocated."),
    ] = False,
) -> None:
    """Benchmark the fast path: per solve, end to end, scaling to 1,089 robots, every method, studies, compile, waiting, memory; print tables, write JSON."""
    import json

    from ..experiments.bench import PARTS, format_tables, run_benchmark
    from ..results.files import check_writable

    chosen = tuple(p.strip() for p in parts.split(",") if p.strip()) if parts else None
    unknown = sorted(set(chosen or ()) - set(PARTS))
    if unknown:
        raise _fail(f"--parts: unknown {', '.join(unknown)}; known: {', '.join(PARTS)}")
    try:  # before any benchmarking: a report that cannot be written is found in a second, not after the run
        if out.is_dir():
            raise InputError("--out", str(out), "is a folder; give the report's file name (e.g. bench.json in it)")
        check_writable(out.parent, "--out", str(out))
        out.parent.mkdir(parents=True, exist_ok=True)
    except SdreapfError as err:
        raise _fail(str(err)) from None
    except OSError as err:
        raise _fail(f"cannot create {out.parent}: {err.strerror}") from None
    if quick:
        report = run_benchmark(
            steps=5,
            repeats=1,
            t_final_s=0.01,
            team_counts=(2, 4, 40),
            team_t_final_s=0.005,
            parts=chosen or tuple(p for p in PARTS if p not in ("compile", "user")),
            big_team=40,
            big_team_t_final_s=0.005,
            study_runs=2,
            study_t_final_s=0.01,
            memory_t_final_s=0.2,
        )
    else:
        report = run_benchmark(
            steps=steps,
            repeats=repeats,
            parts=chosen or PARTS,
            big_team_t_final_s=big_team_t_final,
            study_runs=study_runs,
            memory_t_final_s=memory_t_final,
            methods_t_final_s=METHODS_T_FINAL_S,
            swarm_memory_whole=swarm_memory_whole,
        )
    for line in format_tables(report):
        out_console.print(line, markup=False)
    try:
        out.write_text(json.dumps(report, indent=2, default=float) + "\n", encoding="utf-8")
    except OSError as err:
        raise _fail(f"cannot write {out}: {err.strerror}") from None
    out_console.print(f"report: {out}", markup=False)


from . import study as _study_command  # noqa: E402  (the commands that live in their own modules)
from . import view as _view_command  # noqa: E402

_view_command.register(app)
_study_command.register(app)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the console script; ``argv`` defaults to ``sys.argv[1:]``.

    Usage errors (unknown option, missing argument) are printed as one line, exit code 2.
    """
    # Figures are files here: a non-interactive backend unless the user chose one (only the CLI decides).
    os.environ.setdefault("MPLBACKEND", "Agg")
    # A scenario's model = "module:callable" imports from the working directory as `python -m sdreapf`
    # does; the console script's sys.path starts with its own bin folder instead. Last, so that it
    # never shadows an installed package.
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.append(os.getcwd())
    args = sys.argv[1:] if argv is None else argv
    if args == ["list"]:  # no options to parse: typer's parameter machinery alone would load pydantic
        list_scenarios()
        sys.exit(0)
    command = typer.main.get_command(app)
    try:
        code = command.main(args=args, prog_name="sdreapf", standalone_mode=False)
    except _usage_error_types() as err:
        text = cast(_UsageError, err).format_message()  # every usage error type has it
        bare_help = type(err).__name__ == "NoArgsIsHelpError"
        err_console.print(text if bare_help else f"error: {text}", markup=False, soft_wrap=True)
        sys.exit(getattr(err, "exit_code", EXIT_USAGE))
    except (KeyboardInterrupt, typer.Abort):
        err_console.print("interrupted", markup=False)
        sys.exit(EXIT_INTERRUPTED)
    sys.exit(code if isinstance(code, int) else 0)
