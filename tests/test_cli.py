"""Command line: one readable line and exit 2 for bad input; a short run writes its files."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sdreapf.results.files import load_results

from .helpers import run_cli

SHORT = ["--set", "simulation.t_final_s=0.02"]
REPO = Path(__file__).resolve().parents[1]


def test_list(capsys):
    code, out, _ = run_cli(["list"], capsys)
    assert code == 0 and "paper-uav " in out and "paper-uav-no-avoidance" in out


def test_short_run_writes_results(tmp_path, capsys):
    code, out, _ = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", *SHORT], capsys)
    assert code == 0
    assert "closest approach" in out and "NOT ARRIVED" in out  # 0.02 s is not enough to arrive: no success claimed
    summary = json.loads((tmp_path / "summary.json").read_text())
    required = ("scenario", "status", "n_agents", "outcome", "min_distance_m", "t_min_distance_s", "min_centre_distance_m", "collision", "safety_margin_m")
    required += ("pairs", "agents", "riccati", "wall_time_s", "dt_s", "t_final_s", "arrived_all")
    for key in required:
        assert key in summary
    assert summary["status"] == "completed" and summary["riccati"]["solves"] == 2 * 21 and summary["n_agents"] == 2
    assert summary["outcome"] == "not-arrived" and summary["arrived_all"] is False
    for agent in ("uav1", "uav2"):
        keys = {"arrived", "arrival_time_s", "final_position_error_m", "final_attitude_error_rad", "control_effort", "control_effort_unit"}
        assert keys <= summary["agents"][agent].keys()
    run = load_results(tmp_path)
    assert run.t.shape == (21,)
    assert np.all(np.isfinite(run.pair_distances()["uav1-uav2"])) and np.all(np.isfinite(run.centre_distances()["uav1-uav2"]))
    assert run.scenario["name"] == "paper-uav"
    assert run.channels("uav2")["apf.q"][0] == pytest.approx(2.0**7)
    assert "uav1.x.q" in run.columns and "uav1.apf.q" in run.columns  # the pitch rate and the APF scalar no longer share a name


def test_full_paper_uav_summary(tmp_path, capsys):
    code, out, _ = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot"], capsys)
    s = load_results(tmp_path).run_summary
    assert code == 0 and s.outcome == "success" and s.arrived_all and not s.collision
    assert s.min_centre_distance_m == pytest.approx(0.9668, abs=5e-4)
    assert s.agents["uav2"].arrival_time_s < s.agents["uav1"].arrival_time_s  # uav2, not the responsible one, arrives first
    assert "no collision" in out and "arrival order: uav2" in out


def test_paper_arms_2_right_arm_reaches_its_goal_first(tmp_path, capsys):
    code, out, _ = run_cli(["run", "paper-arms-2", "--out", str(tmp_path), "--no-plot"], capsys)
    s = load_results(tmp_path).run_summary
    assert code == 0 and s.agents["left"].arrived and s.agents["right"].arrived
    assert s.agents["right"].arrival_time_s < s.agents["left"].arrival_time_s
    assert s.agents["right"].arrival_tolerance_m == 0.02  # the planar arm's default
    assert "arrival order: right" in out


def test_version(capsys):
    from sdreapf import __version__

    code, out, _ = run_cli(["--version"], capsys)
    assert code == 0 and out.strip() == f"sdreapf {__version__}"


def test_rerun_replaces_the_folder_content(tmp_path, capsys):
    run_cli(["run", "paper-uav", "--out", str(tmp_path), *SHORT], capsys)
    assert (tmp_path / "fig_q.png").is_file()
    (tmp_path / "fig_stale.png").write_bytes(b"from another run")
    code, _, _ = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", *SHORT], capsys)
    assert code == 0 and not (tmp_path / "fig_stale.png").exists() and not (tmp_path / "fig_q.png").exists()
    assert json.loads((tmp_path / ".sdreapf-run").read_text())["kind"] == "run"


def test_foreign_folder_is_refused_unless_overwrite(tmp_path, capsys):
    (tmp_path / "thesis.tex").write_text("precious")
    code, _, err = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", *SHORT], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--overwrite" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]
    code, _, _ = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", "--overwrite", *SHORT], capsys)
    assert code == 0 and (tmp_path / "summary.json").is_file() and (tmp_path / "thesis.tex").read_text() == "precious"


def test_rejected_input_creates_nothing(tmp_path, capsys):
    out = tmp_path / "new" / "folder"
    code, _, _ = run_cli(["run", "paper-uav", "--out", str(out), "--set", "simulation.dt_s=-1"], capsys)
    assert code == 2 and not (tmp_path / "new").exists()
    code, _, err = run_cli(["run", "paper-uav", "--out", str(out), "--arrival-tolerance", "0"], capsys)
    assert code == 2 and "--arrival-tolerance" in err and not (tmp_path / "new").exists()


def test_arrival_tolerance_option(tmp_path, capsys):
    code, out, _ = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", "--arrival-tolerance", "5", *SHORT], capsys)
    s = load_results(tmp_path).run_summary
    assert code == 0 and s.arrival_tolerance_m == 5.0 and s.agents["uav1"].arrival_tolerance_m == 5.0 and s.arrived_all
    assert "within 5 m" in out


def test_compile_notice_is_printed_without_a_terminal(tmp_path, capsys, monkeypatch):
    from sdreapf import accel
    from sdreapf.experiments import runner

    if not accel.AVAILABLE:
        pytest.skip("no compiled kernels")

    class FiresAtOnce:
        """threading.Timer whose time is already up when it starts: any warm-up counts as a compile here.

        (A real timer of 0 s raced the warm-up: 20 cached control periods can end before its thread runs.)
        """

        def __init__(self, interval, function):
            self.function, self.daemon = function, True

        def start(self):
            self.function()

        def cancel(self):
            pass

    monkeypatch.setattr(runner.threading, "Timer", FiresAtOnce)
    for numba_imported, notice, other in ((True, runner.COMPILE_NOTICE, runner.WARM_UP_NOTICE), (False, runner.WARM_UP_NOTICE, runner.COMPILE_NOTICE)):
        monkeypatch.setattr(runner, "_numba_imported", lambda answer=numba_imported: answer)
        code, _, err = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", "--overwrite", *SHORT], capsys)
        said = " ".join(err.split())  # the console wraps at its width
        assert code == 0 and notice in said and other not in said  # a compile is named as one, a slow warm-up without numba is not


def test_plot_command_draws_the_figures(tmp_path, capsys):
    run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", *SHORT], capsys)
    code, out, _ = run_cli(["plot", str(tmp_path)], capsys)
    assert code == 0
    for name in ("positions", "attitudes", "paths", "distance", "q"):
        assert (tmp_path / f"fig_{name}.png").stat().st_size > 10_000
        assert (tmp_path / f"fig_{name}.pdf").is_file()


def test_resolved_scenario_reruns_identically(tmp_path, capsys):
    first, second = tmp_path / "a", tmp_path / "b"
    run_cli(["run", "paper-uav", "--out", str(first), "--no-plot", *SHORT, "--set", "avoidance.power=5"], capsys)
    run_cli(["run", str(first / "scenario.toml"), "--out", str(second), "--no-plot"], capsys)
    a, b = load_results(first), load_results(second)
    assert b.scenario["avoidance"]["power"] == 5
    assert a.columns.keys() == b.columns.keys()
    for name in a.columns:
        np.testing.assert_array_equal(a.columns[name], b.columns[name], err_msg=name)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["run", "paper-uav", "--set", "simulation.stop_on_colision=true"], "simulation.stop_on_colision"),
        (["run", "paper-uav", "--set", "simulation.dt_s=-0.001"], "simulation.dt_s"),
        (["run", "paper-uav", "--set", "agents.uav1.q=[1,-1,1,1,1,1,0.5,0.5,0.5,0,0,0]"], "agents.0.q"),
        (["run", "paper-uav", "--set", "agents.uav2.goal=[1,-1.5,1.25]"], "agents.1.goal"),
        (["run", "no-such-scenario"], "no scenario named"),
        (["run", "paper-uav", "--bogus"], "--bogus"),
        (["plot", "/nonexistent/folder"], "not a results folder"),
        (["run", "paper-uav", "--arrival-tolerance", "-1"], "--arrival-tolerance"),
        (["sweep", "paper-uav", "--grid", "avoidance.power=[1, -1]"], "avoidance.power"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, fragment, capsys, tmp_path):
    if args[0] in ("run", "sweep") and "--out" not in args:
        args = [*args, "--out", str(tmp_path / "out")]
    code, _, err = run_cli(args, capsys)
    assert not (tmp_path / "out").exists()  # nothing is created for a rejected input
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert fragment in lines[0] and "Traceback" not in err


def test_unwritable_out_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run_cli(["run", "paper-uav", "--out", str(blocker / "sub"), *SHORT], capsys)
    assert code == 2 and "--out" in err and len(err.strip().splitlines()) == 1


def test_python_dash_m_entry_point():
    proc = subprocess.run([sys.executable, "-m", "sdreapf", "list"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "paper-uav" in proc.stdout


def test_rotor_allocation_reports_thrusts(tmp_path, capsys):
    from sdreapf.models.hexarotor import RotorAllocation

    code, _, _ = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", *SHORT, "--set", "agents.uav1.params.rotor_allocation=true"], capsys)
    assert code == 0
    run = load_results(tmp_path)
    thrusts = np.column_stack([run.outputs("uav1")[f"thrust_{i}"] for i in range(1, 7)])
    wrench = np.column_stack([run.inputs("uav1")[n] for n in ("Fx", "Fy", "Fz", "tau_x", "tau_y", "tau_z")])
    np.testing.assert_allclose(thrusts @ RotorAllocation().matrix.T, wrench, atol=1e-6)
    assert run.outputs("uav2") == {} and "uav1.y.thrust_1" in run.columns


@pytest.mark.skipif(shutil.which("sdreapf") is None, reason="console script not installed")
def test_console_script_imports_a_custom_model_from_the_working_directory(tmp_path):
    (tmp_path / "my_team_model.py").write_text("from tests.test_results import make_bundle\n")
    lines = ['name = "m"', "[simulation]", "t_final_s = 0.05", "dt_s = 0.01", "[[agents]]", 'name = "a"', 'model = "my_team_model:make_bundle"']
    lines += ["initial_state = [0.0, 0.0, 0, 0]", "goal = [1.0, 0, 0, 0]", "q = [1, 1, 1, 1]", "r = [1, 1]"]
    (tmp_path / "s.toml").write_text("\n".join(lines) + "\n")
    env = {**os.environ, "PYTHONPATH": str(REPO), "SDREAPF_NUMBA": "0"}
    proc = subprocess.run(["sdreapf", "run", "s.toml", "--out", "o", "--no-plot"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "o" / "summary.json").is_file()


def test_run_whose_figures_cannot_be_drawn_says_so_in_one_line_and_keeps_the_results(tmp_path, capsys, monkeypatch):
    from sdreapf.viz import figures

    def full_disk(run, folder):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(figures, "save_figures", full_disk)
    code, out, err = run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-view", *SHORT], capsys)
    assert code == 1
    assert err.strip().count("\n") == 0 and "No space left on device" in err and "results are written" in err and "Traceback" not in err
    assert "closest approach" in out and (tmp_path / "summary.json").is_file() and (tmp_path / "timeseries.csv").is_file()


def test_a_full_disk_while_writing_the_timeseries_is_one_line_and_keeps_the_rest(tmp_path, capsys, monkeypatch):
    import errno

    from sdreapf.results import files as results

    real = results.atomic_write_text

    def full_disk(path, text):
        if path.name == "timeseries.csv":
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, text)

    monkeypatch.setattr(results, "atomic_write_text", full_disk)
    code, out, err = run_cli(["run", "paper-uav", "--out", str(tmp_path), *SHORT], capsys)
    assert code == 1 and "Traceback" not in err
    assert err.strip().splitlines() == [
        f"error: cannot write the results in {tmp_path}: timeseries.csv: No space left on device (the other files are written; summary.json records it)"
    ]
    assert "closest approach" in out and "NOT WRITTEN: timeseries.csv (No space left on device)" in out  # the run's summary is still shown
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["unwritten"] == {"timeseries.csv": "No space left on device"} and summary["status"] == "completed"
    assert (tmp_path / "scenario.toml").is_file() and not (tmp_path / "timeseries.csv").exists() and not list(tmp_path.glob("fig_*"))
    code, _, err = run_cli(["plot", str(tmp_path)], capsys)
    assert code == 2 and "missing timeseries.csv" in err


def test_bench_refuses_an_unwritable_report_before_benchmarking(tmp_path, capsys, monkeypatch):
    import errno

    from sdreapf.experiments import bench
    from sdreapf.results import files as results

    def no_benchmark(**kwargs):
        raise AssertionError("benchmark reached")

    monkeypatch.setattr(bench, "run_benchmark", no_benchmark)
    (tmp_path / "a-file").write_text("x")
    cases = [
        (tmp_path / "a-file" / "bench.json", f"{tmp_path / 'a-file'} exists and is not a folder"),
        (tmp_path, "is a folder; give the report's file name (e.g. bench.json in it)"),
    ]
    for out, said in cases:
        code, stdout, err = run_cli(["bench", "--quick", "--parts", "solve", "--out", str(out)], capsys)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: --out = '") and lines[0].endswith(f": {said}") and stdout == ""

    def read_only(**kwargs):  # what root meets on a read-only mount or /proc, where os.access says yes
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(results.tempfile, "mkdtemp", read_only)
    code, _, err = run_cli(["bench", "--quick", "--parts", "solve", "--out", str(tmp_path / "bench.json")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and err.strip().endswith(f": cannot write in {tmp_path}: Read-only file system")
    assert sorted(tmp_path.iterdir()) == [tmp_path / "a-file"]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("short") / "run"
    with pytest.raises(SystemExit) as info:
        from sdreapf.cli.commands import main

        main(["run", "paper-uav", "--out", str(folder), "--no-plot", "--no-view", *SHORT])
    assert info.value.code == 0
    return folder


@pytest.mark.parametrize("command", ["plot", "view", "animate"])
def test_a_foreign_or_cut_short_folder_is_named_in_one_line(command, short_run, tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "summary.json").write_text('{"name": "another tool", "runs": 3}\n')
    (foreign / "timeseries.csv").write_text("time,x\n0,1\n1,2\n")
    cut = tmp_path / "cut"
    shutil.copytree(short_run, cut)
    text = (cut / "timeseries.csv").read_text()
    (cut / "timeseries.csv").write_text(text[: len(text) // 2])
    rows = text[: len(text) // 2].count("\n") - 1  # whole rows after the header
    for folder, said in (
        (foreign, f"{foreign} is not a results folder of sdreapf (summary.json has no 'scenario')"),
        (cut, f"{cut}: timeseries.csv ends at row {rows} of 21 (truncated?)"),
    ):
        code, out, err = run_cli([command, str(folder)], capsys)
        assert code == 2 and err.strip().splitlines() == [f"error: {said}"] and out == ""
    assert sorted(p.name for p in cut.iterdir() if not p.name.startswith(".")) == ["geometry.json", "scenario.toml", "summary.json", "timeseries.csv"]


def test_run_of_a_folder_says_what_to_do_with_it(short_run, tmp_path, capsys):
    code, _, err = run_cli(["run", str(short_run), "--out", str(tmp_path / "o")], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "no such file" not in err
    assert f"is a results folder, not a scenario: see it with `sdreapf plot {short_run}` or `sdreapf view {short_run}`" in lines[0]
    assert f"rerun its scenario: `sdreapf run {short_run / 'scenario.toml'}`" in lines[0]
    code, _, err = run_cli(["sweep", str(tmp_path), "--grid", "avoidance.power=[1, 2]", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "is a folder, not a scenario: give a built-in name" in err and not (tmp_path / "o").exists()


def test_inputs_saturated_under_limits_are_on_the_console(tmp_path, capsys):
    limits = ["--set", "controller.limits.upper=[20, 20, 20, 1, 1, 1]", "--set", "controller.limits.lower=[-20, -20, -20, -1, -1, -1]"]
    code, out, _ = run_cli(["run", "paper-uav", "--out", str(tmp_path / "limited"), "--no-plot", "--no-view", *SHORT, *limits], capsys)
    counts = {a: v["controller"]["counts"]["saturated_samples"] for a, v in json.loads((tmp_path / "limited" / "summary.json").read_text())["agents"].items()}
    assert code == 0 and counts["uav2"] > 0
    for agent, count in counts.items():
        assert f"  {agent}: inputs saturated in {count} of 21 samples (controller.limits)" in out.splitlines()
    code, out, _ = run_cli(["run", "paper-uav", "--out", str(tmp_path / "free"), "--no-plot", "--no-view", *SHORT], capsys)
    assert code == 0 and "inputs saturated" not in out
