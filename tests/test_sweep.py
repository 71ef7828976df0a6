"""Sweeps: grid expansion order, validation up front, resume, status of every run, folder ownership."""

import csv
import json

import pytest

from sdreapf.errors import ConfigError
from sdreapf.experiments.sweep import GridAxis, expand, parse_grid, run_sweep
from sdreapf.results.files import FolderInUse

from .helpers import run_cli
from .test_interrupt import _scenario_file

SHORT = ["simulation.t_final_s=0.01"]


def read_table(folder):
    with (folder / "sweep.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_expand_is_cartesian_in_stable_order():
    axes = [GridAxis("a", (1, 2)), GridAxis("b", ("x", "y", "z"))]
    points = expand(axes)
    assert len(points) == 6
    assert points[0] == ["a=1", 'b="x"'] and points[1] == ["a=1", 'b="y"'] and points[-1] == ["a=2", 'b="z"']


@pytest.mark.parametrize("bad", ["avoidance.power", "avoidance.power=5", "avoidance.power=[]", "=[1]"])
def test_parse_grid_rejects(bad):
    with pytest.raises(ConfigError):
        parse_grid(bad)


def test_bad_grid_value_fails_before_any_run(tmp_path):
    with pytest.raises(ConfigError, match="avoidance.power"):
        run_sweep("paper-uav", [GridAxis("avoidance.power", (5, -1))], tmp_path / "sweep", fixed=SHORT)
    assert not any(tmp_path.iterdir())  # nothing created


def test_sweep_writes_table_and_resumes(tmp_path):
    axes = [parse_grid("avoidance.power=[3, 7]")]
    first = run_sweep("paper-uav", axes, tmp_path, fixed=SHORT)
    assert [r["avoidance.power"] for r in first.rows] == [3, 7] and first.kept == 0 and first.exit_code == 0
    table = read_table(tmp_path)
    assert len(table) == 2 and table[1]["status"] == "completed" and table[1]["outcome"] == "not-arrived"
    assert {"status", "outcome", "collision", "arrived_all", "uav1.arrived", "uav1.arrival_time_s", "uav2.final_position_error_m"} <= table[0].keys()
    assert json.loads((tmp_path / "sweep.json").read_text())["grid"] == [{"key": "avoidance.power", "values": [3, 7]}]
    stamp = (tmp_path / "run-0001" / "summary.json").stat().st_mtime_ns
    said = []
    again = run_sweep("paper-uav", axes, tmp_path, fixed=SHORT, log=said.append)
    assert (tmp_path / "run-0001" / "summary.json").stat().st_mtime_ns == stamp
    assert again.rows == first.rows and again.kept == 2
    assert said and "kept 2 finished run(s) of 2" in said[0]


def test_changed_base_is_rerun_not_kept(tmp_path):
    axes = [parse_grid("avoidance.power=[3, 7]")]
    run_sweep("paper-uav", axes, tmp_path, fixed=SHORT)
    # same grid and overrides, another tolerance: the summaries would differ, so the runs are redone
    again = run_sweep("paper-uav", axes, tmp_path, fixed=SHORT, arrival_tolerance_m=5.0)
    assert again.kept == 0 and all(r["arrived_all"] for r in again.rows)


def test_a_different_grid_is_refused_and_overwrite_leaves_no_orphans(tmp_path, capsys):
    run_sweep("paper-uav", [parse_grid("avoidance.power=[3, 5, 7]")], tmp_path, fixed=SHORT)
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(FolderInUse, match="another sweep"):
        run_sweep("paper-uav", [parse_grid("avoidance.power=[1, 9]")], tmp_path, fixed=SHORT)
    code, _, err = run_cli(["sweep", "paper-uav", "--grid", "avoidance.power=[1, 9]", "--out", str(tmp_path), "--set", SHORT[0]], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--overwrite" in err
    outcome = run_sweep("paper-uav", [parse_grid("avoidance.power=[1, 9]")], tmp_path, fixed=SHORT, overwrite=True)
    assert [r["avoidance.power"] for r in outcome.rows] == [1, 9]
    assert sorted(p.name for p in tmp_path.glob("run-*")) == ["run-0000", "run-0001"]  # run-0002 of the old grid is gone
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_a_run_folder_is_not_a_sweep_folder(tmp_path, capsys):
    run_cli(["run", "paper-uav", "--out", str(tmp_path), "--no-plot", "--set", SHORT[0]], capsys)
    code, _, err = run_cli(["sweep", "paper-uav", "--grid", "avoidance.power=[1, 9]", "--out", str(tmp_path)], capsys)
    assert code == 2 and "holds a run folder" in err and not (tmp_path / "sweep.csv").exists()


@pytest.mark.timeout(300)
def test_failed_runs_are_marked_counted_and_exit_1(tmp_path, capsys):
    scenario = _scenario_file(tmp_path, "params = { cutoff_m = 100.0 }")
    out = tmp_path / "sweep"
    code, stdout, _ = run_cli(["sweep", str(scenario), "--grid", "agents.di.params.cutoff_m=[0.5, 100.0]", "--out", str(out)], capsys)
    assert code == 1
    table = read_table(out)
    assert [r["status"] for r in table] == ["riccati_failure", "completed"]
    assert [r["outcome"] for r in table] == ["failed", "success"]
    assert table[0]["di.arrived"] == "False" and table[1]["di.arrived"] == "True"
    lines = stdout.splitlines()
    assert "RICCATI_FAILURE" in lines[0] and "no collision so far" in lines[0] and "-> failed" in lines[0]
    assert "2 runs: 1 success, 1 failed" in stdout and "FAILED: 1 run(s)" in stdout
    assert (out / "fig_sweep.png").is_file()


def test_sweep_help_documents_the_exit_codes(capsys):
    code, out, _ = run_cli(["sweep", "--help"], capsys)
    assert code == 0 and "1 some run failed" in " ".join(out.split())


@pytest.mark.parametrize(
    "grids, fixed, said",
    [
        (["avoidance.power=[3, 5]", "avoidance.power=[7]"], [], "avoidance.power is swept by two --grid options"),
        (["avoidance.power=[3, 3]"], [], "avoidance.power=[3, 3] repeats 3 (the same run twice)"),
        (["avoidance.power=[3, 3.0]"], [], "avoidance.power=3 and avoidance.power=3.0 give the same scenario"),
        (["agents.uav1.r=[[0.01, 0.01, 0.01, 1, 1, 1], [0.1, 0.1, 0.1, 1, 1, 1]]", "agents.0.r=[[1, 1, 1, 1, 1, 1]]"], [], "give the same scenario"),
        (["avoidance.power=[3, 5]"], ["avoidance.power=2"], "avoidance.power is both swept and set by --set avoidance.power=2"),
    ],
    ids=["key in two grids", "repeated value", "equal values", "one key spelled two ways", "swept and set"],
)
def test_a_grid_that_would_lose_or_repeat_runs_is_refused(grids, fixed, said, tmp_path, capsys):
    with pytest.raises(ConfigError, match="--grid") as info:
        run_sweep("paper-uav", [parse_grid(g) for g in grids], tmp_path / "lib", fixed=[*SHORT, *fixed])
    assert said in str(info.value)
    args = ["sweep", "paper-uav", "--out", str(tmp_path / "cli"), "--set", SHORT[0]]
    args += [a for g in grids for a in ("--grid", g)] + [a for f in fixed for a in ("--set", f)]
    code, out, err = run_cli(args, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and said in err and "Traceback" not in err and out == ""
    assert not any(tmp_path.iterdir())  # nothing created, nothing run


def test_a_run_whose_files_could_not_be_written_stops_the_sweep_and_is_run_again(tmp_path, capsys, monkeypatch):
    import errno

    from sdreapf.results import files as results

    real = results.atomic_write_text

    def full_disk(path, text):
        if path.name == "timeseries.csv" and path.parent.name == "run-0001":
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, text)

    monkeypatch.setattr(results, "atomic_write_text", full_disk)
    args = ["sweep", "paper-uav", "--grid", "avoidance.power=[3, 7]", "--out", str(tmp_path), "--set", SHORT[0]]
    code, _, err = run_cli(args, capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1 and "run-0001: timeseries.csv: No space left on device" in err and "Traceback" not in err
    assert json.loads((tmp_path / "run-0001" / "summary.json").read_text())["unwritten"] == {"timeseries.csv": "No space left on device"}
    monkeypatch.undo()
    said = []
    again = run_sweep("paper-uav", [parse_grid("avoidance.power=[3, 7]")], tmp_path, fixed=SHORT, log=said.append)
    assert again.kept == 1 and "kept 1 finished run(s) of 2" in said[0]  # run-0001 is run again, not kept without its timeseries
    assert (tmp_path / "run-0001" / "timeseries.csv").is_file() and again.exit_code == 0
