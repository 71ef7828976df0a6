"""Studies: grid expansion and seeds, resume after SIGKILL, identical rows on every executor, bad inputs, failed runs as rows.

The kill and interrupt tests run a study whose runs wait at a gate the test opens
(tests.test_interrupt.GatedPlant): how many rows exist when a signal lands is set by the test.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sdreapf.experiments import study as st
from sdreapf.experiments import study_metrics as sm
from sdreapf.experiments import study_report as sr

from .helpers import run_cli, write_dedented
from .test_interrupt import allow_through_gate

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "studies" / "smoke.toml"


def write_study(folder: Path, body: str, name: str = "study.toml") -> Path:
    return write_dedented(folder, body, name)


TINY = """
    name = "tiny"
    [seeds]
    count = 2
    root = 7
    [overrides]
    "simulation.t_final_s" = {t}
    [[scenarios]]
    base = "random-encounters"
    agents = [2, 3]
    [methods.sdre]
    [methods.velocity]
    "avoidance.velocity_gain_s_per_m" = 0.5
"""


def tiny(folder: Path, t_final_s: float = 0.1, seeds: int = 2) -> Path:
    return write_study(folder, TINY.format(t=t_final_s).replace("count = 2", f"count = {seeds}"))


def without_timing(rows):
    return [{k: v for k, v in r.items() if k not in sm.TIMING_COLUMNS} for r in rows]


def row_files(out: Path) -> dict[str, str]:
    return {p.stem: p.read_text(encoding="utf-8") for p in sorted((out / "runs").glob("*.json"))}


# --- grid and seeds ------------------------------------------------------------------------------


def test_the_grid_expands_scenario_by_size_by_method_by_seed_with_paired_seeds(tmp_path):
    study = st.load_study(tiny(tmp_path))
    specs = st.plan_study(study, tmp_path)
    labels = [(s.labels["N"], s.labels["method"], s.labels["seed"]) for s in specs]
    assert labels == [(n, m, s) for n in (2, 3) for m in ("sdre", "velocity") for s in (0, 1)]
    for spec in specs:
        sequence = np.random.SeedSequence([7, spec.labels["seed"]])
        assert spec.labels["generator_seed"] == int(sequence.generate_state(1, np.uint64)[0]) & (2**63 - 1)
        assert spec.document["generated"]["seed"] == spec.labels["generator_seed"]
        assert json.loads(spec.labels["seed_entropy"]) == [7, spec.labels["seed"]] and spec.labels["seed_spawn_key"] == "[]"
        assert len(spec.document["agents"]) == spec.labels["N"]
    # a seed index is the same draw for every method (paired), and another root is another draw
    assert len({s.labels["generator_seed"] for s in specs}) == 2
    assert len({s.run_id for s in specs}) == len(specs)
    assert [s.run_id for s in st.plan_study(study, tmp_path)] == [s.run_id for s in specs]
    other = st.plan_study(study.model_copy(update={"seeds": st.SeedSection(count=2, root=8)}), tmp_path)
    assert not {s.run_id for s in other} & {s.run_id for s in specs}
    # the shared expansion of a team gives what loading the scenario with every override gives
    from sdreapf.config.scenario import load_scenario

    spec = specs[-1]
    overrides = ["simulation.t_final_s=0.1", "generator.agents=3", "avoidance.velocity_gain_s_per_m=0.5", f"generator.seed={spec.labels['generator_seed']}"]
    assert spec.document == load_scenario("random-encounters", overrides).model_dump(mode="json", exclude_none=True)
    # the method's override reached the document, the study's too
    assert {s.document["avoidance"]["velocity_gain_s_per_m"] for s in specs if s.labels["method"] == "velocity"} == {0.5}
    assert {s.document["simulation"]["t_final_s"] for s in specs} == {0.1}


def test_the_shipped_study_files_plan(tmp_path):
    for path in sorted((ROOT / "studies").glob("*.toml")):
        study = st.load_study(path)
        assert study.methods and study.seeds.count >= 1, path
    smoke = st.plan_study(st.load_study(SMOKE), SMOKE.parent)
    assert len(smoke) == 8


@pytest.mark.slow  # plans the 3,200 runs of the full benchmark study
def test_the_partial_benchmark_files_plan_runs_of_the_200_seed_study():
    # docs/benchmarks.md's random-encounter tables come from these files; the full study must keep their rows
    def plan(name):
        path = ROOT / "studies" / name
        return {s.run_id: s.labels for s in st.plan_study(st.load_study(path), path.parent)}

    full = plan("benchmarks-random-encounters.toml")
    assert len(full) == 3200
    for name, n, seeds in (("benchmarks-random-encounters-n8-first100.toml", 8, 100), ("benchmarks-random-encounters-n16-first40.toml", 16, 40)):
        part = plan(name)
        assert len(part) == 8 * seeds and part.items() <= full.items(), name
        assert {labels["seed"] for labels in part.values()} == set(range(seeds)) and {labels["N"] for labels in part.values()} == {n}


def test_a_method_override_of_a_generated_robot_applies_as_set_does(tmp_path):
    # agents.* in a generated scenario address the robots the generator wrote: after the expansion, as `sdreapf run --set`
    from sdreapf.config.scenario import build, load_scenario, validate_document

    r = [0.02, 0.02, 0.02, 1, 1, 1]
    study = write_study(
        tmp_path,
        f"""
        name = "robots"
        [seeds]
        count = 2
        [overrides]
        "simulation.t_final_s" = 0.05
        [[scenarios]]
        base = "circle-swap"
        agents = [4]
        [methods.sdre]
        [methods.uav2-lqr]
        "agents.uav2.controller.kind" = "lqr"
        "agents.uav3.r" = {r}
        """,
    )
    specs = [s for s in st.plan_study(st.load_study(study), tmp_path) if s.labels["method"] == "uav2-lqr"]
    assert len(specs) == 2
    for spec in specs:
        overrides = ["simulation.t_final_s=0.05", "generator.agents=4", 'agents.uav2.controller.kind="lqr"', f"agents.uav3.r={r}"]
        overrides.append(f"generator.seed={spec.labels['generator_seed']}")
        expected = load_scenario("circle-swap", overrides)
        assert spec.document == expected.model_dump(mode="json", exclude_none=True)
        built, fresh = build(validate_document(spec.document)), build(expected)
        assert [a.controller.kind for a in built.agents] == [a.controller.kind for a in fresh.agents] == ["sdre", "lqr", "sdre", "sdre"]
        assert [a.controller.goal.tolist() for a in built.agents] == [a.controller.goal.tolist() for a in fresh.agents]
        assert st.run_one(spec)["status"] == "completed"


def test_a_run_is_built_once_in_the_process_that_planned_it(tmp_path, monkeypatch):
    # the plan builds every first seed to validate it; the client's run of that spec uses that build, the warm-up builds no copy
    from sdreapf.config import build as config_build
    from sdreapf.experiments import runner

    builds = []
    real = config_build.build

    def counting(scenario):
        builds.append(json.dumps(scenario.model_dump(mode="json", exclude_none=True), sort_keys=True))
        return real(scenario)

    monkeypatch.setattr(st, "build", counting)
    monkeypatch.setattr(runner, "build", counting)
    specs = st.plan_study(st.load_study(tiny(tmp_path, t_final_s=0.03)), tmp_path)
    assert len(builds) == 4  # 2 team sizes x 2 methods, their first seeds
    rows = [st.run_one(spec) for spec in specs]
    assert all(r["status"] == "completed" for r in rows)
    assert len(builds) == len(specs) == len(set(builds))  # each run's document built once


# --- executors -----------------------------------------------------------------------------------


@pytest.mark.slow  # three whole studies, one on a local Dask cluster that starts its own worker processes
def test_rows_are_identical_in_process_on_a_pool_and_on_a_dask_local_cluster(tmp_path, capsys):
    pytest.importorskip("distributed")
    path = tiny(tmp_path)
    tables = {}
    for name, options in (("serial", ["--jobs", "1"]), ("pool", ["--jobs", "2"]), ("dask", ["--dask-local", "--jobs", "2"])):
        out = tmp_path / name
        code, stdout, err = run_cli(["study", str(path), "--out", str(out), *options], capsys)
        assert code == 0, err
        assert "8/8 runs have a row" in stdout
        tables[name] = st.read_tables(out)
        assert len(tables[name]) == 8
    assert without_timing(tables["serial"]) == without_timing(tables["pool"]) == without_timing(tables["dask"])
    assert all(r["status"] == "completed" and r["compute_us_per_agent_step"] > 0 for r in tables["serial"])
    # the CSV reads back as the Parquet file does
    (tmp_path / "pool" / "rows.parquet").unlink()
    assert without_timing(st.read_tables(tmp_path / "pool")) == without_timing(tables["serial"])


# --- kills and interrupts ------------------------------------------------------------------------


GATED_RUNS = 16


def gated(folder: Path) -> tuple[Path, Path]:
    """A study of 16 runs of one gated double integrator (tests.test_interrupt.GatedPlant) and its gate folder, nobody let through yet."""
    gate = folder / "gate"
    gate.mkdir()
    allow_through_gate(gate, 0)
    scenario = write_dedented(
        folder,
        f"""
        name = "gated"
        [simulation]
        t_final_s = 1.0
        dt_s = 0.01
        [[agents]]
        name = "di"
        model = "tests.test_interrupt:make_bundle"
        plant = "gated"
        params = {{ gate_dir = "{gate.as_posix()}" }}
        initial_state = [0.0, 0.0]
        goal = [1.0, 0.0]
        q = [1, 1]
        r = [1]
        """,
        "gated.toml",
    )
    study = f"""
        name = "gated"
        [seeds]
        count = {GATED_RUNS}
        root = 7
        [[scenarios]]
        base = "{scenario.as_posix()}"
        [methods.sdre]
    """
    return write_study(folder, study), gate


def _at_gate(gate: Path) -> int:
    return len(list(gate.glob("slot-*")))


def _start(path: Path, out: Path, *options: str) -> subprocess.Popen[str]:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH", "")])))
    return subprocess.Popen(
        [sys.executable, "-m", "sdreapf", "study", str(path), "--out", str(out), *options],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_until(proc: subprocess.Popen[str], done, what: str, timeout_s: float = 120.0) -> None:
    """Poll ``done()`` until it is true; fail if the study ends first or after ``timeout_s`` (only a safety net against a hang)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if done():
            return
        if proc.poll() is not None:
            pytest.fail(f"the study ended before {what}: {proc.communicate()}")
        time.sleep(0.02)
    proc.kill()
    pytest.fail(f"not {what} within {timeout_s} s")


def _wait_for_rows(out: Path, proc: subprocess.Popen[str], at_least: int) -> None:
    _wait_until(proc, lambda: len(list((out / "runs").glob("*.json"))) >= at_least, f"{at_least} rows")


def _wait_for_new_workers(proc: subprocess.Popen[str], old: set[int]) -> None:
    _wait_until(proc, lambda: bool(set(_workers(proc.pid)) - old), "a new pool worker")


def _workers(pid: int) -> list[int]:
    """The pool workers of a client: its children running the same command line."""
    try:
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        own = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return []
    out = []
    for child in children:
        try:
            if Path(f"/proc/{child}/cmdline").read_bytes() == own:
                out.append(int(child))
        except OSError:
            pass
    return out


def _gone(pids: list[int], timeout_s: float = 60.0) -> bool:
    """Whether every process of ``pids`` has ended (or is a zombie), polled until then; ``timeout_s`` is only a safety net."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        alive = []
        for pid in pids:
            try:
                state = Path(f"/proc/{pid}/stat").read_text().split()[2]
            except OSError:
                continue
            if state != "Z":
                alive.append(pid)
        if not alive:
            return True
        time.sleep(0.1)
    return False


def _check_complete(out: Path, planned: int) -> list[dict]:
    rows = st.read_tables(out)
    ids = [r["run_id"] for r in rows]
    assert len(ids) == planned == len(set(ids)) == len(row_files(out))
    return rows


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")
def test_sigkill_of_a_worker_then_of_the_client_then_resume_gives_every_row_once(tmp_path, capsys):
    # The runs pass a gate in the order they reach it (tests.test_interrupt.GatedPlant), so how many
    # rows exist when a signal lands is set by the test, not by the machine's speed.
    path, gate = gated(tmp_path)
    out = tmp_path / "out"
    allow_through_gate(gate, 2)
    proc = _start(path, out, "--jobs", "2")
    _wait_for_rows(out, proc, 2)
    _wait_until(proc, lambda: _at_gate(gate) >= 4, "both workers waiting at the gate")  # tickets 2 and 3: no other row can appear
    workers = _workers(proc.pid)
    assert len(workers) == 2 and len(row_files(out)) == 2
    os.kill(workers[0], signal.SIGKILL)  # the pool is restarted, the lost runs resubmitted
    # the client logs the death before it starts the new pool: wait for a new worker
    _wait_for_new_workers(proc, set(workers))
    # tickets 2 and 3 may both be lost with the old pool: tickets 4-6 give at least 3 more rows, at most 5 in all
    allow_through_gate(gate, 7)
    _wait_for_rows(out, proc, 5)
    _wait_until(proc, lambda: _at_gate(gate) >= 9, "the new pool's workers waiting at the gate")
    workers = _workers(proc.pid)
    proc.send_signal(signal.SIGKILL)
    _, stderr = proc.communicate(timeout=60)
    assert "a worker process died; restarting the pool (1/3)" in stderr
    assert _gone(workers), "pool workers outlived their client"
    before = row_files(out)
    assert 5 <= len(before) <= 7
    allow_through_gate(gate, 10**6)
    code, stdout, err = run_cli(["study", str(path), "--out", str(out), "--jobs", "2"], capsys)
    assert code == 0, err
    assert f"kept {len(before)} row(s) of {GATED_RUNS}" in err
    _check_complete(out, GATED_RUNS)
    after = row_files(out)
    assert {k: after[k] for k in before} == before  # a finished run is never run again


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")
def test_sigint_ends_the_study_keeping_finished_rows_and_the_resume_completes(tmp_path, capsys):
    path, gate = gated(tmp_path)
    out = tmp_path / "out"
    allow_through_gate(gate, 2)
    proc = _start(path, out, "--jobs", "2")
    _wait_for_rows(out, proc, 2)
    _wait_until(proc, lambda: _at_gate(gate) >= 4, "both workers waiting at the gate")
    workers = _workers(proc.pid)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert _gone(workers)
    kept = row_files(out)
    assert "run(s) without a row (interrupted)" in stdout
    assert len(st.read_tables(out)) == len(kept) == 2  # the tables hold exactly what finished
    allow_through_gate(gate, 10**6)
    code, _, err = run_cli(["study", str(path), "--out", str(out), "--jobs", "1"], capsys)
    assert code == 0, err
    _check_complete(out, GATED_RUNS)


# --- failures are rows ---------------------------------------------------------------------------


def test_a_failed_run_and_a_raising_worker_are_rows_with_their_status(tmp_path, capsys, monkeypatch):
    path = write_study(
        tmp_path,
        """
        name = "failing"
        [seeds]
        count = 1
        [overrides]
        "simulation.t_final_s" = 0.05
        [[scenarios]]
        base = "random-encounters"
        agents = [2, 3]
        [methods.sdre]
        [methods.impossible]
        "solver.residual_tol" = 1e-300
        """,
    )
    real = sm.measured_row

    def raising(result, **kwargs):
        if len(result.agents) == 3:
            raise RuntimeError("metrics exploded")
        return real(result, **kwargs)

    monkeypatch.setattr(sm, "measured_row", raising)
    out = tmp_path / "out"
    code, stdout, err = run_cli(["study", str(path), "--out", str(out), "--jobs", "1"], capsys)
    assert code == 0, err  # a failed run is a result
    rows = {(r["N"], r["method"]): r for r in st.read_tables(out)}
    assert len(rows) == 4
    assert rows[2, "sdre"]["status"] == "completed"
    failed = rows[2, "impossible"]
    assert failed["status"] == "riccati_failure" and failed["success"] is False and failed["samples"] == 0
    for method in ("sdre", "impossible"):
        error = rows[3, method]
        assert error["status"] == "error" and error["message"] == "RuntimeError: metrics exploded" and error["collision"] is None
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "riccati_failure 1" in report and "error 1" in report


def test_without_avoidance_the_swap_collides_and_the_row_measures_it(tmp_path):
    path = write_study(
        tmp_path,
        """
        name = "crash"
        [seeds]
        count = 1
        [[scenarios]]
        base = "circle-swap"
        agents = [2]
        overrides = { "simulation.t_final_s" = 2.5, "realism.profile" = "ideal" }
        [methods.no-avoidance]
        "avoidance.gain" = 0.0
        """,
    )
    (spec,) = st.plan_study(st.load_study(path), tmp_path)
    row = st.run_one(spec)
    assert row["status"] == "completed" and row["collision"] is True and row["contacts"] == 1
    assert row["safe_rate"] == 0.0 and row["success"] is False and row["time_below_safety_s"] > 0
    radius = 0.325  # the hexarotor's protective sphere
    assert row["min_separation_m"] < 0
    assert row["penetration"] == pytest.approx(-row["min_separation_m"] / (2 * radius), rel=1e-12)
    assert row["min_centre_distance_m"] == pytest.approx(row["min_separation_m"] + 2 * radius, abs=1e-9)
    assert row["path_length_ratio"] == pytest.approx(1.0, abs=0.05)  # straight through each other
    assert row["deadlock"] is False


def test_deadlock_needs_every_robot_still_for_the_hold_while_one_is_away():
    dt = 0.01
    t = np.arange(0, 1.0 + dt / 2, dt)
    still = [np.zeros((t.size, 3)), np.ones((t.size, 3))]
    far = [np.full(t.size, 1.0), np.full(t.size, 0.0)]
    assert sm._deadlock_time(t, still, far, [0.05, 0.05], dt) == pytest.approx(dt)
    assert sm._deadlock_time(t, still, [np.zeros(t.size)] * 2, [0.05, 0.05], dt) is None  # all at their goals
    moving = [np.outer(t, [1e-2, 0, 0]), still[1]]  # 1 cm/s > 1 mm/s
    assert sm._deadlock_time(t, moving, far, [0.05, 0.05], dt) is None
    short = t[: int(sm.DEADLOCK_HOLD_S / dt)]  # stuck, but for less than the hold
    assert sm._deadlock_time(short, [p[: short.size] for p in still], [e[: short.size] for e in far], [0.05, 0.05], dt) is None


# --- bad inputs ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("case", "body", "expect"),
    [
        pytest.param(
            "unknown method kind",
            TINY.replace("[methods.velocity]", '[methods.bogus]\n    "controller.kind" = "telepathy"\n    [methods.velocity]'),
            "method bogus",
            id="unknown method kind",
        ),
        pytest.param(
            "a typo in an override",
            TINY.replace('"avoidance.velocity_gain_s_per_m"', '"avoidance.velocity_gain_s_per_mm"'),
            "velocity_gain_s_per_mm",
            id="a typo in an override",
        ),
        pytest.param("empty grid", TINY.replace("count = 2", "count = 0"), "empty grid", id="empty grid"),
        pytest.param("no methods", TINY.split("[methods.sdre]")[0] + "[methods]\n", "methods", id="no methods"),
        pytest.param("negative seed count", TINY.replace("count = 2", "count = -3"), "seeds.count", id="negative seed count"),
        pytest.param("unknown study key", TINY.replace("[seeds]", "colour = 1\n[seeds]"), "colour", id="unknown study key"),
        pytest.param("identical methods", TINY + '[methods.same]\n"avoidance.velocity_gain_s_per_m" = 0.5\n', "same runs", id="identical methods"),
        pytest.param("unknown scenario", TINY.replace('"random-encounters"', '"no-such-scenario"'), "no-such-scenario", id="unknown scenario"),
        pytest.param("team size without a generator", TINY.replace('"random-encounters"', '"paper-uav"'), "no [generator]", id="team size without a generator"),
    ],
)
def test_bad_study_files_give_one_line_and_exit_2_creating_nothing(tmp_path, capsys, case, body, expect):
    path = write_study(tmp_path, body.format(t=0.1))
    out = tmp_path / "out"
    code, stdout, err = run_cli(["study", str(path), "--out", str(out), "--jobs", "1"], capsys)
    assert code == 2, (case, stdout, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and expect in lines[0], (case, err)
    assert not out.exists()


def test_an_unreachable_scheduler_gives_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    distributed = pytest.importorskip("distributed")
    # --connect-timeout reaches the client (what it waits is Dask's business, not timed here)
    timeouts = []
    real = distributed.Client

    def recording(*args, **kwargs):
        timeouts.append(kwargs.get("timeout"))
        return real(*args, **kwargs)

    monkeypatch.setattr(distributed, "Client", recording)
    out = tmp_path / "out"
    code, _, err = run_cli(["study", str(tiny(tmp_path)), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--scheduler" in err and "cannot connect" in err
    assert timeouts == ["1.0s"]
    assert not out.exists()


@pytest.mark.parametrize(
    "options",
    [["--jobs", "0"], ["--dask-local", "--scheduler", "tcp://127.0.0.1:9"], ["--scheduler", "tcp://127.0.0.1:9", "--jobs", "2"]],
)
def test_bad_executor_options_exit_2(tmp_path, capsys, options):
    code, _, err = run_cli(["study", str(tiny(tmp_path)), "--out", str(tmp_path / "out"), *options], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1


# --- report --------------------------------------------------------------------------------------


def test_the_report_counts_each_relaxed_qp_once():
    # a controller reports qp_infeasible = qp_relaxed + qp_fallbacks: the table must not add the two
    base = {"N": 4, "method": "cbf-qp", "generator": "circle-swap", "status": "completed", "success": True, "collision": False}
    rows = [base | {"qp_relaxed": 3, "qp_infeasible": 5, "qp_fallbacks": 2, "lp_fallbacks": 0}, base | {"qp_relaxed": 1, "qp_infeasible": 1, "lp_fallbacks": 4}]
    (group,) = sr.groups(rows)
    assert sr.table_row(group)[-2] == "4 / 6"


def test_wilson_intervals_match_the_reference_values():
    lo, hi = sr.wilson(0, 16)
    assert lo == pytest.approx(0.0, abs=1e-12) and hi == pytest.approx(0.194, abs=5e-4)
    lo, hi = sr.wilson(100, 100)
    assert lo == pytest.approx(0.963, abs=5e-4) and hi == pytest.approx(1.0)


def test_a_rerun_keeps_every_row_the_report_redraws_from_the_rows_and_keep_runs_saves_run_folders(tmp_path, capsys):
    from sdreapf.results.files import load_results

    path, out = tiny(tmp_path), tmp_path / "out"
    assert run_cli(["study", str(path), "--out", str(out), "--jobs", "1", "--keep-runs"], capsys)[0] == 0
    before = row_files(out)
    code, stdout, err = run_cli(["study", str(path), "--out", str(out), "--jobs", "1"], capsys)
    assert code == 0 and "8 kept from before" in stdout and "kept 8 row(s) of 8, running 0" in err
    assert row_files(out) == before
    report = (out / "report.md").read_text(encoding="utf-8")
    for name in sr.FIGURES:
        (out / name).unlink()
    (out / "report.md").unlink()
    (out / "rows.parquet").unlink()
    code, stdout, err = run_cli(["study", "--report", str(out)], capsys)
    assert code == 0, err
    assert (out / "report.md").read_text(encoding="utf-8") == report
    assert all((out / name).stat().st_size > 0 for name in sr.FIGURES)
    assert "| 3 | velocity | 2 |" in report
    row = st.read_tables(out)[0]
    run = load_results(out / "kept" / row["run_id"])
    assert run.run_summary.min_distance_m == pytest.approx(row["min_separation_m"])
    code, _, err = run_cli(["study", "--report", str(tmp_path)], capsys)
    assert code == 2 and "rows.csv" in err
