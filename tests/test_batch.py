"""The batch engine (sdreapf.experiments.batch) and building once: results, lost workers, interrupts, a run after its warm-up.

The engine's jobs here are small functions of this module (pickled by reference to the pool
workers). The interrupt tests hold a job in progress until a signal reaches it: what the test
sees never depends on the machine's speed. The last section checks that a run of robots that
already ran (the warm-up, the column check) is the run of a fresh build, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from sdreapf.config.scenario import build, load_scenario
from sdreapf.experiments import runner
from sdreapf.experiments.batch import MAX_POOL_RESTARTS, Batch, ClientOnly, Engine, Executor, kept_results
from sdreapf.sim.simulate import simulate

# --- jobs (module level: the pool workers unpickle them by name) ---------------------------------


def square(x: int) -> int:
    return x * x


def dies_once(job: tuple[str, int]) -> int:
    """Kill its worker the first time (the marker file does not exist yet), then return the value."""
    marker, value = job
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return value
    os._exit(1)


def always_dies(_: int) -> int:
    os._exit(1)


def raises_for_odd(x: int) -> int:
    if x % 2:
        raise ValueError(f"odd {x}")
    return x


def _wait_for_file(path: Path) -> None:
    while not path.exists():  # a condition the test's other job sets, polled
        time.sleep(0.01)


def held(job: tuple[str, int]) -> str:
    """Job 0 returns once job 1 is in progress; job 1 waits for a signal; any other job records that it ran."""
    folder, index = Path(job[0]), job[1]
    if index == 0:
        _wait_for_file(folder / "started-1")
        return "zero"
    if index == 1:
        (folder / "started-1.tmp").write_text(f"{os.getpid()}\n")
        os.replace(folder / "started-1.tmp", folder / "started-1")
        try:
            while True:  # only a signal whose handler raises ends this
                signal.pause()
        except KeyboardInterrupt:
            return "interrupted-1"
    (folder / f"ran-{index}").write_text("")
    try:
        while True:
            signal.pause()
    except KeyboardInterrupt:
        return f"interrupted-{index}"


def _toy(run, payloads, **options) -> Batch:
    return Batch(run, payloads, [f"job-{i}" for i in range(len(payloads))], interrupted=lambda r: isinstance(r, str) and r.startswith("interrupted"), **options)


def _run(batch: Batch, jobs: int, todo=None, **options):
    results: dict[int, object] = {}
    said: list[str] = []
    with Engine(Executor(jobs=jobs)) as engine:
        outcome = engine.run(batch, range(len(batch.payloads)) if todo is None else todo, results.__setitem__, log=said.append, **options)
    return outcome, results, said


# --- results, progress, resume -------------------------------------------------------------------


@pytest.mark.parametrize("jobs", [1, 2])
def test_every_job_gives_its_result_once_and_progress_counts_the_kept_ones(jobs):
    seen = []
    outcome, results, said = _run(_toy(square, list(range(7))), jobs, todo=[0, 2, 3, 5, 6], done=2, progress=lambda done, total: seen.append((done, total)))
    assert results == {i: i * i for i in (0, 2, 3, 5, 6)} and not outcome.interrupted and outcome.undone == () and said == []
    assert seen == [(k, 7) for k in range(2, 8)]  # at the start, then after every result


def test_kept_results_are_the_jobs_found_written():
    assert kept_results(5, lambda i: f"row {i}" if i in (1, 4) else None) == {1: "row 1", 4: "row 4"}


def test_a_client_only_value_arrives_empty_in_another_process_and_is_handed_over_once():
    holder = ClientOnly([1, 2, 3])
    assert pickle.loads(pickle.dumps(holder)).peek() is None
    assert holder.peek() == [1, 2, 3] and holder.take() == [1, 2, 3]
    assert holder.take() is None and holder.peek() is None


@pytest.mark.parametrize("jobs", [1, 2])
def test_an_exception_is_the_jobs_error_result_or_ends_the_batch(jobs):
    batch = _toy(raises_for_odd, [0, 1, 2, 3], on_error=lambda i, err: f"error {i}: {err}")
    _, results, _ = _run(batch, jobs)
    assert results == {0: 0, 1: "error 1: odd 1", 2: 2, 3: "error 3: odd 3"}
    with pytest.raises(ValueError, match=r"odd [13]"):  # the first to fail, in the order they end
        _run(_toy(raises_for_odd, [0, 1, 2, 3]), jobs)


# --- lost workers --------------------------------------------------------------------------------


def test_a_pool_whose_worker_dies_is_restarted_and_the_lost_jobs_resubmitted(tmp_path):
    payloads = [(str(tmp_path / f"marker-{i}"), 10 * i) for i in range(4)]
    (tmp_path / "marker-0").touch()
    (tmp_path / "marker-2").touch()
    (tmp_path / "marker-3").touch()  # only job 1 kills its worker, once
    outcome, results, said = _run(_toy(dies_once, payloads), 2)
    assert results == {0: 0, 1: 10, 2: 20, 3: 30} and outcome.undone == () and not outcome.interrupted
    assert len(said) == 1 and said[0].startswith(f"a worker process died; restarting the pool (1/{MAX_POOL_RESTARTS}) and resubmitting ")


def test_a_job_that_always_kills_its_worker_is_left_undone_after_the_restarts():
    outcome, results, said = _run(_toy(always_dies, [0], what="toy"), 2)
    assert results == {} and outcome.undone == (0,) and not outcome.interrupted
    restarts = range(1, MAX_POOL_RESTARTS + 1)
    assert said[:-1] == [f"a worker process died; restarting the pool ({k}/{MAX_POOL_RESTARTS}) and resubmitting 1 run(s)" for k in restarts]
    assert said[-1] == f"a worker process died {MAX_POOL_RESTARTS + 1} times; stopping with 1 run(s) not done (run the toy again to resume)"


# --- interrupts ----------------------------------------------------------------------------------


def _interrupt_after_first(results: dict[int, object]):
    def on_result(i: int, result: object) -> None:
        results[i] = result
        if i == 0:
            raise KeyboardInterrupt  # as a Ctrl-C in the client while job 1 is in progress

    return on_result


def _gone(pid: int) -> bool:
    """Whether ``pid`` has ended (or is a zombie), polled until then."""
    while True:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split()[2]
        except OSError:
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.01)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("keep_interrupted", [True, False], ids=["runs-in-progress-end-interrupted", "runs-in-progress-are-killed"])
def test_an_interrupt_stops_the_queue_and_ends_the_runs_in_progress(tmp_path, keep_interrupted):
    payloads = [(str(tmp_path), i) for i in range(4)]
    results: dict[int, object] = {}
    with Engine(Executor(jobs=2)) as engine:
        outcome = engine.run(_toy(held, payloads, keep_interrupted=keep_interrupted), range(4), _interrupt_after_first(results))
    assert outcome.interrupted and 3 in outcome.undone and not (tmp_path / "ran-3").exists()  # the queue never started
    holder = int((tmp_path / "started-1").read_text())
    if keep_interrupted:  # job 1 took the SIGINT sent to the pid its worker reported, and its result was kept
        assert results[0] == "zero" and results[1] == "interrupted-1" and results.get(2) in (None, "interrupted-2")
    else:  # job 1's worker was killed: no result
        assert results == {0: "zero"} and 1 in outcome.undone
    if Path("/proc").is_dir():
        assert _gone(holder)


def test_an_interrupt_in_the_client_ends_a_serial_batch_keeping_or_dropping_the_interrupted_result():
    def run_here(x: int) -> object:
        if x == 1:
            return "interrupted-1"  # a run whose loop took the Ctrl-C
        return x

    for keep, expected in ((True, {0: 0, 1: "interrupted-1"}), (False, {0: 0})):
        outcome, results, _ = _run(_toy(square, [0, 1, 2], keep_interrupted=keep, run_here=run_here), 1)
        assert outcome.interrupted and results == expected and 2 in outcome.undone


# --- building once: a run after its warm-up and column check is the run of a fresh build --------

T_FINAL = ["simulation.t_final_s=0.06"]
TEAMS = [
    ("paper-uav", []),
    ("circle-swap", ["generator.agents=4", "controller.kind=orca"]),
    ("circle-swap", ["generator.agents=4", "controller.kind=lqr"]),
    ("circle-swap", ["generator.agents=4", "controller.kind=apf-force"]),
    ("circle-swap", ["generator.agents=4", "controller.kind=cbf-qp"]),
    ("circle-swap", ["generator.agents=4", "controller.kind=cbf-qp", "controller.cbf.mode=centralized"]),
    ("random-encounters", ["generator.agents=4", "responsibility.rule=farther-yields"]),
]
_TIMES = ("wall_time_s", "wall_s")


def _same_bits(a: object, b: object, where: str = "result") -> None:
    """Assert ``a`` and ``b`` are equal bit for bit (arrays: dtype, shape and bytes), timings aside."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            if f.name not in _TIMES:
                _same_bits(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            if "time" not in str(key):  # e.g. max_qp_time_us: a clock, not a result
                _same_bits(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _same_bits(x, y, f"{where}[{k}]")
    elif isinstance(a, float):
        assert isinstance(b, float) and (np.float64(a).tobytes() == np.float64(b).tobytes() or (math.isnan(a) and math.isnan(b))), where
    else:
        assert a == b, where


@pytest.mark.timeout(600)
@pytest.mark.parametrize("name, overrides", TEAMS, ids=["sdre", "orca", "lqr", "apf-force", "cbf-qp", "cbf-qp-centralized", "farther-yields"])
def test_a_run_after_the_warm_up_and_the_column_check_on_the_same_robots_is_a_fresh_builds_run(name, overrides, tmp_path):
    scenario = load_scenario(name, [*overrides, *T_FINAL])
    fresh = build(scenario).simulate()
    assert fresh.n_samples > runner.WARM_UP_PERIODS + 1
    built = build(scenario)
    config = built.config
    for periods in (runner.WARM_UP_PERIODS, 1):  # what run_scenario simulates before the run, on the same robots
        simulate(built.agents, dataclasses.replace(config, t_final_s=periods * config.dt_s, stop_on_collision=False), world=built.world)
    _same_bits(built.simulate(), fresh)
    _same_bits(runner.run_scenario(scenario, tmp_path / "run").result, fresh)  # and the run `sdreapf run` writes


def test_sdreapf_run_builds_the_scenario_once(tmp_path, monkeypatch):
    builds = []
    real = runner.build

    def counting(scenario):
        builds.append(scenario.name)
        return real(scenario)

    monkeypatch.setattr(runner, "build", counting)
    outcome = runner.run_scenario(load_scenario("paper-uav", T_FINAL), tmp_path)
    assert builds == ["paper-uav"] and outcome.summary.status == "completed"
