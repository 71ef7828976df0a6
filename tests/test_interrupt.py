"""Runs that end early keep their results: Riccati failure, divergence, SIGINT, SIGTERM.

The interruption tests start a real ``sdreapf run`` process, let it simulate, send the signal
and then read the folder back: results up to the last good sample, status "interrupted", a
non-zero exit code and only whole files (no temporary leftovers, summary consistent with the
time series). The failing runs use the small models below, reached from a scenario file as
``model = "tests.test_interrupt:make_bundle"``.

The signal is sent on a condition, never after a wait: the run's plant (:class:`BeatingPlant`)
writes a file once the loop has run a hundred control periods and then waits for the signal, so
the signal always lands mid-run with samples recorded, however slow the machine.
"""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sdreapf.avoidance.weights import StateWeight
from sdreapf.cli.commands import main
from sdreapf.control.sdre import FailurePolicy, SDREController
from sdreapf.errors import RiccatiFailure
from sdreapf.experiments.runner import signals_deferred
from sdreapf.models.base import StateGroup
from sdreapf.models.registry import ModelBundle
from sdreapf.results.files import atomic_write_text, load_results, write_results
from sdreapf.riccati.core import ScipyCareSolver
from sdreapf.riccati.select import METHODS, make_solver
from sdreapf.sim.config import Agent, SimulationConfig
from sdreapf.sim.integrators import Integrator
from sdreapf.sim.simulate import simulate
from sdreapf.sim.trajectory import RunStatus

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class CutoffDoubleIntegrator:
    """p' = v, v' = b(p) u with b = 1 below ``cutoff_m`` and 0 from there on (not stabilizable)."""

    cutoff_m: float = math.inf
    state_names: tuple[str, ...] = ("p", "v")
    input_names: tuple[str, ...] = ("a",)
    state_groups: tuple[StateGroup, ...] = (StateGroup("position", (0,), "m"),)

    def A(self, x):
        return np.array([[0.0, 1.0], [0.0, 0.0]])

    def B(self, x):
        return np.array([[0.0], [1.0 if x[0] < self.cutoff_m else 0.0]])

    def feedforward(self, x):
        return np.zeros(1)

    def f(self, x, u):
        return self.A(x) @ x + self.B(x) @ u

    def collision_point(self, x):
        return np.array([x[0], 0.0])


@dataclass(frozen=True)
class ExplosivePlant(CutoffDoubleIntegrator):
    """The same layout with v' = u + 1e3 p^3: finite escape time once p is away from 0."""

    def f(self, x, u):
        return np.array([x[1], u[0] + 1e3 * x[0] ** 3])


@dataclass(frozen=True)
class _TriggeredPlant(CutoffDoubleIntegrator):
    """The design model as plant; its ``after``-th evaluation of ``f`` calls :meth:`_trigger` first.

    The count includes the short runs ``sdreapf run`` makes on the same robots before its loop (the
    one-period column check: 4 evaluations; the 20-period warm-up when compiled kernels are on: 80),
    so the trigger fires 1 to 21 periods earlier in the run itself than ``after`` alone says.
    """

    after: int = 400  # RK4: 4 evaluations per control period, so 100 periods
    calls: list[int] = field(default_factory=lambda: [0], compare=False, repr=False)

    def f(self, x, u):
        self.calls[0] += 1
        if self.calls[0] == self.after:
            self._trigger()
        return super().f(x, u)

    def _trigger(self) -> None:
        raise NotImplementedError


@dataclass(frozen=True)
class BeatingPlant(_TriggeredPlant):
    """Writes ``beat_file`` after 100 control periods and waits for a signal.

    A test that sends its signal once the file exists knows the run is in its loop with samples
    recorded. A handled signal raises (KeyboardInterrupt) out of the wait, as it would out of any
    other point of the loop.
    """

    beat_file: str = ""

    def _trigger(self) -> None:
        Path(self.beat_file).write_text(f"{os.getpid()}\n")
        while True:  # only a signal whose handler raises ends this
            signal.pause()


@dataclass(frozen=True)
class GatedPlant(_TriggeredPlant):
    """Takes a ticket after 50 control periods and waits for its turn.

    The tickets are the files ``slot-0``, ``slot-1``, ... of ``gate_dir``, each created by exactly
    one run (O_EXCL), in the order the runs get there; a run whose ticket is not below the number in
    ``gate_dir/allowed`` waits (polling the file) until it is. A study test can then let exactly so
    many runs finish, however fast or slow the machine: what it sees never depends on the clock.
    """

    gate_dir: str = ""
    after: int = 200  # 50 periods

    def _trigger(self) -> None:
        gate, ticket = Path(self.gate_dir), 0
        while True:
            try:
                os.close(os.open(gate / f"slot-{ticket}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
                break
            except FileExistsError:
                ticket += 1
        while ticket >= int((gate / "allowed").read_text()):
            time.sleep(0.01)


def allow_through_gate(gate_dir: Path, runs: int) -> None:
    """Let the runs holding tickets below ``runs`` pass :class:`GatedPlant`'s gate (written atomically)."""
    atomic_write_text(gate_dir / "allowed", f"{runs}\n")


def make_bundle(params: Mapping[str, Any], plant: str | None) -> ModelBundle:
    """Scenario factory: params ``cutoff_m`` (m), ``beat_dir`` and ``beat`` (plant ``beating``), ``gate_dir`` (plant ``gated``).

    Plant ``explosive``, ``beating``, ``gated`` or the design model itself.
    """
    design = CutoffDoubleIntegrator(float(params.get("cutoff_m", math.inf)))
    if plant == "beating":
        return ModelBundle(BeatingPlant(beat_file=str(Path(params["beat_dir"]) / str(params.get("beat", "beat")))), design)
    if plant == "gated":
        return ModelBundle(GatedPlant(gate_dir=str(params["gate_dir"])), design)
    return ModelBundle(ExplosivePlant() if plant == "explosive" else design, design)


def _agent(plant, design, x0=(0.0, 0.0), policy=FailurePolicy.STOP, solver=None):
    controller = SDREController(design, np.array([1.0, 0.0]), StateWeight(np.eye(2)), np.eye(1), failure_policy=policy, solver=solver)
    return Agent("di", plant, controller, np.array(x0))


def _assert_prefix_is_clean(result, config):
    n = result.n_samples
    np.testing.assert_allclose(result.t, np.arange(n) * config.dt_s, rtol=0, atol=1e-12)
    for trace in result.agents:
        assert trace.states.shape[0] == n and np.all(np.isfinite(trace.states)) and np.all(np.isfinite(trace.inputs))


@pytest.mark.parametrize("method", METHODS)
def test_riccati_failure_mid_run_keeps_the_good_samples(method):
    design = CutoffDoubleIntegrator(cutoff_m=0.5)
    config = SimulationConfig(t_final_s=5.0, dt_s=0.01)
    result = simulate([_agent(design, design, solver=make_solver(method))], config)
    assert result.status is RunStatus.RICCATI_FAILURE
    _assert_prefix_is_clean(result, config)
    assert 10 < result.n_samples < config.n_steps  # failed mid-run, everything before it is kept
    last_p = result.agents[0].states[-1, 0]
    assert last_p < 0.5  # the last recorded sample is the last one the controller could serve
    t_fail = result.n_samples * config.dt_s
    assert f"t = {t_fail:.6g} s" in result.message and re.search(r"\bdi\b", result.message) and "x = [" in result.message
    assert result.riccati.failures == 1 and result.riccati.failure_reasons == {RiccatiFailure.NOT_STABILIZABLE.value: 1}


class DefectiveSolver(ScipyCareSolver):
    """A solver with a bug: raises a plain ZeroDivisionError once the pair is not stabilizable."""

    name = "defective"

    def solve(self, A, B, Q, R):
        if not np.any(B):
            raise ZeroDivisionError("complex division by zero")
        return super().solve(A, B, Q, R)


def test_solver_defect_ends_as_diagnosed_riccati_failure_not_a_traceback():
    design = CutoffDoubleIntegrator(cutoff_m=0.5)
    result = simulate([_agent(design, design, solver=DefectiveSolver())], SimulationConfig(t_final_s=5.0, dt_s=0.01))
    assert result.status is RunStatus.RICCATI_FAILURE and "defective raised ZeroDivisionError" in result.message
    assert result.riccati.failure_reasons == {RiccatiFailure.NOT_STABILIZABLE.value: 1}


def test_hold_policy_counts_every_held_gain():
    design = CutoffDoubleIntegrator(cutoff_m=0.5)
    config = SimulationConfig(t_final_s=3.0, dt_s=0.01)
    result = simulate([_agent(design, design, policy=FailurePolicy.HOLD)], config)
    assert result.status is RunStatus.COMPLETED and result.n_samples == config.n_steps + 1
    held = result.riccati.held_gains
    assert held > 0 and held == result.riccati.failures == result.riccati.failure_reasons[RiccatiFailure.NOT_STABILIZABLE.value]
    assert held == int(np.sum(np.isnan(result.agents[0].residual)))  # each held sample is marked
    assert held + result.riccati.solves == result.n_samples
    first = int(np.argmax(np.isnan(result.agents[0].residual)))
    assert [e for e in result.events if e.startswith(f"di: holding the last gain from t = {first * config.dt_s:.6g} s: (A, B) not stabilizable")]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("integrator", list(Integrator), ids=lambda i: i.value)
def test_divergence_is_reported_with_its_time_and_keeps_the_finite_samples(integrator):
    # A finite escape time: RK4 overflows, the adaptive reference gives up; neither hangs nor warns.
    config = SimulationConfig(t_final_s=5.0, dt_s=0.01, integrator=integrator)
    result = simulate([_agent(ExplosivePlant(), CutoffDoubleIntegrator())], config)
    assert result.status is RunStatus.DIVERGED and "after t = " in result.message
    _assert_prefix_is_clean(result, config)
    assert 1 < result.n_samples < config.n_steps


def _scenario_file(tmp_path: Path, agent_line: str, t_final_s: float = 5.0) -> Path:
    lines = [
        'name = "cutoff"',
        "[simulation]",
        f"t_final_s = {t_final_s}",
        "dt_s = 0.01",
        "[[agents]]",
        'name = "di"',
        'model = "tests.test_interrupt:make_bundle"',
        agent_line,
    ]
    lines += ["initial_state = [0.0, 0.0]", "goal = [1.0, 0.0]", "q = [1, 1]", "r = [1]"]
    path = tmp_path / "cutoff.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _sdreapf(*args: str) -> subprocess.Popen[str]:
    # Without compiled kernels: nothing to compile on a first use (this model has none anyway).
    env = {**os.environ, "SDREAPF_NUMBA": "0", "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH", "")]))}
    return subprocess.Popen([sys.executable, "-m", "sdreapf", *args], cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(proc: subprocess.Popen[str], done: Callable[[], bool], what: str, timeout_s: float = 120.0) -> None:
    """Poll ``done()`` until it holds; fail if the process ends first (``timeout_s``: only a safety net against a hang)."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if proc.poll() is not None:
            pytest.fail(f"sdreapf ended before {what}: {proc.communicate()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"not {what} within {timeout_s} s: {proc.communicate()}")
        time.sleep(0.02)


def _beating(beat_dir: Path) -> str:
    """The agent line of a run on :class:`BeatingPlant` writing into ``beat_dir``."""
    beat_dir.mkdir(exist_ok=True)
    return f'plant = "beating"\nparams = {{ beat_dir = "{beat_dir.as_posix()}" }}'


def _assert_whole_folder(out: Path, status: str) -> dict[str, Any]:
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    run = load_results(out)
    summary = run.summary
    assert summary["status"] == status
    t = run.columns["t"]
    assert summary["samples"] == t.shape[0] > 0 and summary["t_end_s"] == pytest.approx(t[-1])
    for name, column in run.columns.items():
        assert column.shape == t.shape, name
    return summary


@pytest.mark.timeout(120)
@pytest.mark.parametrize("agent_line, status", [("params = { cutoff_m = 0.5 }", "riccati_failure"), ('plant = "explosive"', "diverged")])
def test_cli_failed_run_writes_results_and_exits_1(tmp_path, agent_line, status):
    out = tmp_path / "out"
    proc = _sdreapf("run", str(_scenario_file(tmp_path, agent_line)), "--out", str(out), "--no-plot")
    _, err = proc.communicate(timeout=100)
    assert proc.returncode == 1 and "Traceback" not in err, err
    summary = _assert_whole_folder(out, status)
    assert "t = " in summary["message"] and summary["t_end_s"] < 5.0


@pytest.mark.timeout(300)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_during_run_keeps_results(tmp_path, signum):
    out, beats = tmp_path / "out", tmp_path / "beats"
    # 1e5 control periods: the plant stops at the 100th and waits, so the signal lands mid-run
    proc = _sdreapf("run", str(_scenario_file(tmp_path, _beating(beats), t_final_s=1000.0)), "--out", str(out), "--no-plot")
    try:
        _wait_for(proc, (beats / "beat").is_file, "the run's 100th control period")
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err, err
    summary = _assert_whole_folder(out, "interrupted")
    assert 0 < summary["t_end_s"] < 1000 and not summary["complete"]
    assert summary["samples"] >= 99  # every period before the signal was recorded
    assert f"interrupted after t = {summary['t_end_s']:.6g} s" in summary["message"]


def test_signal_while_writing_is_delivered_after_the_files(tmp_path):
    # A second Ctrl-C while the results are written must not cut them short.
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            signal.raise_signal(signal.SIGINT)  # handled before this returns: without the deferral, KeyboardInterrupt here
            atomic_write_text(tmp_path / "done.txt", "whole\n")
    assert (tmp_path / "done.txt").read_text() == "whole\n"


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    atomic_write_text(target, "old\n")

    def killed(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(target, "new and longer\n")
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_interrupted_folder_write_never_pairs_old_summary_with_new_data(tmp_path, monkeypatch):
    design = CutoffDoubleIntegrator()
    config = SimulationConfig(t_final_s=0.05, dt_s=0.01)
    result = simulate([_agent(design, design)], config)
    write_results(tmp_path, result, {"name": "x"}, "x")
    assert load_results(tmp_path).summary["samples"] == 6

    import sdreapf.results.files as results

    real = results.atomic_write_text

    def dies_before_summary(path, text):
        if path.name == "summary.json":
            raise KeyboardInterrupt
        real(path, text)

    monkeypatch.setattr(results, "atomic_write_text", dies_before_summary)
    with pytest.raises(KeyboardInterrupt):
        write_results(tmp_path, simulate([_agent(design, design)], SimulationConfig(t_final_s=0.02, dt_s=0.01)), {"name": "x"}, "x")
    assert not (tmp_path / "summary.json").exists()  # the folder does not load as a whole run
    with pytest.raises(FileNotFoundError):
        load_results(tmp_path)


def test_result_files_are_readable_like_any_other_file(tmp_path):
    atomic_write_text(tmp_path / "f.txt", "x")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == 0o666 & ~mask


@pytest.mark.timeout(120)
def test_failure_at_the_first_sample_still_writes_a_loadable_folder(tmp_path, capsys):
    # No sample at all: the summary has no numbers to give (None, not NaN that JSON cannot hold).
    out = tmp_path / "out"
    proc = _sdreapf("run", str(_scenario_file(tmp_path, "params = { cutoff_m = -1.0 }")), "--out", str(out), "--no-plot")
    _, err = proc.communicate(timeout=100)
    assert proc.returncode == 1 and "Traceback" not in err, err
    run = load_results(out)
    assert run.summary["status"] == "riccati_failure" and run.summary["samples"] == 0 and "t = 0 s" in run.summary["message"]
    assert run.summary["agents"]["di"]["final_error"] is None and run.columns["t"].shape == (0,)
    with pytest.raises(SystemExit) as info:  # nothing to draw: one line, exit 2
        main(["plot", str(out)])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.strip().count("\n") == 0 and "0 sample" in err


@pytest.mark.timeout(300)
@pytest.mark.parametrize("jobs", [1, 2])
def test_signal_during_sweep_marks_interrupted_and_unfinished_runs(tmp_path, jobs):
    out, beats = tmp_path / "sweep", tmp_path / "beats"
    scenario = _scenario_file(tmp_path, _beating(beats), t_final_s=1000.0)
    # each point's plant stops at its 100th control period and waits: the points in progress are
    # mid-run when the signal lands, the one never started stays unfinished
    proc = _sdreapf("sweep", str(scenario), "--grid", 'agents.di.params.beat=["a", "b", "c"]', "--out", str(out), "--jobs", str(jobs))
    try:
        _wait_for(proc, lambda: all((beats / b).is_file() for b in "ab"[:jobs]), f"{jobs} run(s) in their loop")
        proc.send_signal(signal.SIGINT)
        stdout, err = proc.communicate(timeout=150)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err, err
    with (out / "sweep.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    statuses = [r["status"] for r in rows]
    assert statuses == ["interrupted"] * jobs + ["unfinished"] * (3 - jobs), statuses
    for i in range(jobs):
        _assert_whole_folder(out / f"run-{i:04d}", "interrupted")
    assert not (beats / "c").exists()
    assert f"{jobs} interrupted" in stdout and f"{3 - jobs} unfinished" in stdout


@pytest.mark.timeout(120)
def test_failed_run_console_says_so(tmp_path):
    out = tmp_path / "out"
    proc = _sdreapf("run", str(_scenario_file(tmp_path, "params = { cutoff_m = 0.5 }")), "--out", str(out), "--no-plot")
    stdout, err = proc.communicate(timeout=100)
    assert proc.returncode == 1
    assert "RUN FAILED at t = " in stdout and "NOT ARRIVED" in stdout
    summary = load_results(out).run_summary
    assert summary.failed and summary.outcome == "failed" and summary.samples > 10
