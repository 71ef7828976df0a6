"""Results folders: every column round-trips, names never clash, summaries cover every pair and agent.

The small models below are reached from scenario files as ``model = "tests.test_results:make_bundle"``
(``params.names = "channels"`` gives states named like diagnostic channels).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import FrozenInstanceError, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sdreapf import build, load_scenario, simulate
from sdreapf.cli.commands import main
from sdreapf.models.base import StateGroup
from sdreapf.models.registry import ModelBundle
from sdreapf.results import metrics
from sdreapf.results.files import MARKER, ColumnClash, FolderInUse, check_unique, claim_folder, load_results, save_run, timeseries_columns
from sdreapf.results.summary import RunSummary, summarize

PLAIN_NAMES = ("x", "y", "vx", "vy")
CHANNEL_LIKE_NAMES = ("apf.q", "riccati.residual", "u.ax", "p.0")


@dataclass(frozen=True)
class PointMass2D:
    """x'' = a in the plane; the collision point is (x, y)."""

    state_names: tuple[str, ...] = PLAIN_NAMES
    input_names: tuple[str, ...] = ("ax", "ay")
    state_groups: tuple[StateGroup, ...] = (StateGroup("position", (0, 1), "m"), StateGroup("velocity", (2, 3), "m/s"))

    def A(self, x):
        return np.block([[np.zeros((2, 2)), np.eye(2)], [np.zeros((2, 4))]])

    def B(self, x):
        return np.vstack([np.zeros((2, 2)), np.eye(2)])

    def feedforward(self, x):
        return np.zeros(2)

    def f(self, x, u):
        return np.r_[x[2:], u]

    def collision_point(self, x):
        return np.asarray(x[:2], dtype=np.float64)


def make_bundle(params: Mapping[str, Any], plant: str | None) -> ModelBundle:
    """Scenario factory: ``params.names = "channels"`` names the states like channels."""
    model = PointMass2D(CHANNEL_LIKE_NAMES if params.get("names") == "channels" else PLAIN_NAMES)
    return ModelBundle(model, model)


def scenario_file(
    tmp_path: Path, agents: list[tuple[str, list[float], list[float]]], *, names: str = "plain", t_final_s: float = 3.0, margin_m: float = 0.1
) -> Path:
    """A scenario of point masses: (name, initial_state, goal) per agent, no avoidance."""
    lines = ['name = "points"', "[simulation]", f"t_final_s = {t_final_s}", "dt_s = 0.01", f"safety_margin_m = {margin_m}"]
    for name, x0, goal in agents:
        lines += ["[[agents]]", f'name = "{name}"', 'model = "tests.test_results:make_bundle"', f'params = {{ names = "{names}" }}']
        lines += [f"initial_state = {x0}", f"goal = {goal}", "q = [1, 1, 1, 1]", "r = [1, 1]"]
    path = tmp_path / "points.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


THREE = [
    ("a", [0.0, 0.0, 0, 0], [1.0, 0.0, 0, 0]),  # far from the others
    ("b", [10.0, 0.0, 0, 0], [11.0, 0.0, 0, 0]),
    ("c", [11.0, 0.05, 0, 0], [10.0, 0.05, 0, 0]),  # swaps with b: the closest pair is the last one
]


def _simulate(path: Path, *overrides: str):
    spec = load_scenario(str(path), list(overrides))
    built = build(spec)
    return spec, simulate(built.agents, built.config, world=built.world)


def test_every_column_round_trips_against_the_trajectory(tmp_path):
    spec, result = _simulate(scenario_file(tmp_path, THREE))
    save_run(result, tmp_path / "out", spec)
    run = load_results(tmp_path / "out")
    np.testing.assert_allclose(run.t, result.t, rtol=1e-9)
    expected = {"t"}
    for tr in result.agents:
        checks = [
            ("states", run.states(tr.name), tr.state_names, tr.states, "x"),
            ("inputs", run.inputs(tr.name), tr.input_names, tr.inputs, "u"),
            ("feedforward", run.feedforward(tr.name), tr.input_names, tr.feedforward, "uff"),
        ]
        channel_names, channels = metrics.trace_channels(tr)
        for what, loaded, names, values, prefix in checks:
            assert list(loaded) == list(names), what
            for k, name in enumerate(names):
                np.testing.assert_allclose(loaded[name], values[:, k], rtol=1e-9, atol=1e-300, err_msg=f"{tr.name} {what} {name}")
                expected.add(f"{tr.name}.{prefix}.{name}")
        assert list(run.channels(tr.name)) == list(channel_names)
        for k, name in enumerate(channel_names):
            np.testing.assert_allclose(run.channels(tr.name)[name], channels[:, k], rtol=1e-9, equal_nan=True, err_msg=f"{tr.name} {name}")
            expected.add(f"{tr.name}.{name}")
        np.testing.assert_allclose(run.points(tr.name), tr.points, rtol=1e-9)
        expected |= {f"{tr.name}.p.{k}" for k in range(tr.points.shape[1])}
        assert run.outputs(tr.name) == {}
    # the agents' inputs differ from each other: a column filled with the first agent's data would show
    assert not np.allclose(run.inputs("b")["ax"], run.inputs("c")["ax"])
    keys = [f"{result.agents[i].name}-{result.agents[j].name}" for i, j in result.pairs]
    assert list(run.pair_distances()) == keys == list(run.centre_distances()) == ["a-b", "a-c", "b-c"]
    for p, key in enumerate(keys):
        np.testing.assert_allclose(run.pair_distances()[key], metrics.surface_distances(result)[:, p], rtol=1e-9)
        np.testing.assert_allclose(run.centre_distances()[key], metrics.centre_distances(result)[:, p], rtol=1e-9)
        expected |= {f"d.{key}", f"dc.{key}"}
    yields = metrics.pair_yields(result)
    if yields is not None:
        for p, key in enumerate(keys):
            np.testing.assert_array_equal(run.yields()[key], yields[:, p])
            expected.add(f"yields.{key}")
    assert set(run.columns) == expected  # nothing unaccounted for
    assert run.agent_names() == ["a", "b", "c"] and run.model("a") == "tests.test_results:make_bundle"


def test_rotor_thrust_outputs_round_trip(tmp_path):
    spec = load_scenario("paper-uav", ["simulation.t_final_s=0.02", "agents.uav2.params.rotor_allocation=true"])
    built = build(spec)
    result = simulate(built.agents, built.config, world=built.world)
    save_run(result, tmp_path, spec)
    run = load_results(tmp_path)
    tr = result.agents[1]
    assert list(run.outputs("uav2")) == list(tr.output_names) and len(tr.output_names) == 6
    for k, name in enumerate(tr.output_names):
        np.testing.assert_allclose(run.outputs("uav2")[name], tr.outputs[:, k], rtol=1e-9)
    assert run.outputs("uav1") == {}
    assert "attitude" in [g["name"] for g in run.summary["agents"]["uav1"]["state_groups"]]


def test_summary_covers_every_pair_of_three_agents(tmp_path):
    spec, result = _simulate(scenario_file(tmp_path, THREE))
    s = summarize(result, "points")
    d = metrics.surface_distances(result)
    assert s.n_agents == 3 and [p.pair for p in s.pairs] == [("a", "b"), ("a", "c"), ("b", "c")]
    assert s.min_distance_pair == ("b", "c") and s.min_distance_m == pytest.approx(float(np.min(d)))
    assert s.min_distance_m < 0.1 < float(np.min(d[:, 0]))  # the first pair alone would miss it
    bc = s.pairs[2]
    assert bc.contacts == 1 and bc.first_contact_s is not None and bc.first_contact_s < s.t_min_distance_s
    assert s.pairs[0].contacts == 0 and s.pairs[0].first_contact_s is None and s.pairs[0].max_penetration_m == 0
    assert s.collision and s.contacts == 1 and s.first_collision_s == bc.first_contact_s
    assert s.outcome == "collision"
    doc = json.loads(s.to_json())
    assert doc["n_agents"] == 3 and doc["pairs"][2]["pair"] == ["b", "c"] and doc["pairs"][2]["contacts"] == 1


def test_episodes_count_runs_below_the_margin_and_the_deepest_overlap():
    t = np.arange(10.0)
    d = np.array([1.0, 0.05, -0.02, 0.5, 0.5, -0.1, -0.3, 0.2, 0.01, 0.4])
    ep = metrics.episodes(t, d, 0.1)
    assert ep.count == 3 and ep.first_s == 1.0 and ep.max_penetration_m == pytest.approx(0.3) and ep.t_min_distance_s == 6.0
    none = metrics.episodes(t, np.full(10, 2.0), 0.0)
    assert none.count == 0 and none.first_s is None and none.max_penetration_m == 0.0


def test_arrival_time_is_when_the_point_enters_the_band_for_good():
    t = np.arange(6.0)
    assert metrics.arrival_time(t, np.array([1.0, 0.01, 0.2, 0.04, 0.03, 0.0]), 0.05) == 3.0
    assert metrics.arrival_time(t, np.array([1.0, 0.01, 0.0, 0.0, 0.0, 0.2]), 0.05) is None  # left again at the end
    assert metrics.arrival_time(t, np.array([0.0, 0.0, 0.0, 0.0, 0.0, np.nan]), 0.05) is None
    assert metrics.arrival_time(t[:0], np.zeros(0), 0.05) is None


def test_arrival_tolerance_defaults_per_model_and_option(tmp_path):
    from sdreapf.models.kind import DEFAULT_ARRIVAL_TOLERANCE_M
    from sdreapf.models.registry import build_kind

    assert build_kind("hexarotor", {}, None).arrival_tolerance_m == 0.05 and build_kind("planar-arm", {}, None).arrival_tolerance_m == 0.02
    spec, result = _simulate(scenario_file(tmp_path, THREE, t_final_s=8.0))
    trace = result.agents[0]
    assert trace.arrival_tolerance_m == DEFAULT_ARRIVAL_TOLERANCE_M == 0.05  # a user's bundle declares none: the default
    assert metrics.arrival_tolerance_m(trace) == 0.05 and metrics.arrival_tolerance_m(trace, 0.3) == 0.3
    strict = summarize(result, "p")
    assert strict.agents["a"].arrival_tolerance_m == 0.05 == strict.agents["b"].arrival_tolerance_m  # a model with no default of its own
    loose = summarize(result, "p", arrival_tolerance_m=0.5)
    for name in ("a", "b", "c"):
        a, b = strict.agents[name], loose.agents[name]
        assert b.arrival_tolerance_m == 0.5 and b.arrived
        assert b.arrival_time_s <= a.arrival_time_s if a.arrived else True
        err = np.linalg.norm(result.agents["abc".index(name)].points - result.agents["abc".index(name)].goal_point, axis=1)
        k = int(np.searchsorted(result.t, b.arrival_time_s))
        assert np.all(err[k:] <= 0.5) and err[k - 1] > 0.5  # in the band from there on, outside just before
        assert b.final_position_error_m == pytest.approx(float(err[-1]))
        assert b.final_attitude_error_rad is None  # no "attitude" state group
        assert b.control_effort_unit == "(u)^2 s" and b.control_effort == pytest.approx(sum(b.control_effort_by_input.values()))
    with pytest.raises(ValueError, match="arrival_tolerance_m"):
        summarize(result, "p", arrival_tolerance_m=0.0)


def test_attitude_error_and_effort_units_of_a_hexarotor(tmp_path):
    spec = load_scenario("paper-uav", ["simulation.t_final_s=0.05"])
    built = build(spec)
    result = simulate(built.agents, built.config, world=built.world)
    s = save_run(result, tmp_path, spec)
    uav = s.agents["uav1"]
    tr = result.agents[0]
    att = [tr.state_names.index(n) for n in ("phi", "theta", "psi")]
    expected = np.linalg.norm(np.angle(np.exp(1j * (tr.states[-1, att] - tr.goal[att]))))
    assert uav.final_attitude_error_rad == pytest.approx(expected, abs=1e-12)
    assert uav.final_position_error_m == pytest.approx(float(np.linalg.norm(tr.points[-1] - tr.goal_point)))
    assert uav.control_effort_by_unit.keys() == {"N^2 s", "(N m)^2 s"} and uav.control_effort_unit.startswith("mixed")
    assert uav.arrival_tolerance_m == 0.05 and uav.model == "hexarotor"


def test_wrapped_attitude_difference():
    assert metrics._wrap(np.array([2 * math.pi - 0.1, -2 * math.pi + 0.1, math.pi]))[:2] == pytest.approx([-0.1, 0.1])


def test_state_named_like_a_channel_gets_its_own_column(tmp_path):
    agents = [("a", [0.0, 0.0, 0, 0], [1.0, 0.0, 0, 0]), ("b", [0.0, 3.0, 0, 0], [1.0, 3.0, 0, 0])]
    spec, result = _simulate(scenario_file(tmp_path, agents, names="channels", t_final_s=0.5))
    save_run(result, tmp_path / "out", spec)
    run = load_results(tmp_path / "out")
    assert "a.x.apf.q" in run.columns and "a.apf.q" in run.columns and "a.x.u.ax" in run.columns and "a.u.ax" in run.columns
    np.testing.assert_allclose(run.states("a")["apf.q"], result.agents[0].states[:, 0], rtol=1e-9)
    np.testing.assert_allclose(run.states("a")["p.0"], result.agents[0].states[:, 3], rtol=1e-9)
    names, channels = metrics.trace_channels(result.agents[0])
    np.testing.assert_allclose(run.channels("a")["apf.q"], channels[:, names.index("apf.q")], rtol=1e-9)


def test_a_clash_of_column_names_is_an_error(tmp_path, capsys):
    # d.<a>-<b>: the pairs (a-b, c) and (a, b-c) would both be "d.a-b-c"
    agents = [(n, [float(i), 5.0 * i, 0, 0], [float(i), 5.0 * i, 0, 0]) for i, n in enumerate(["a-b", "c", "a", "b-c"])]
    path = scenario_file(tmp_path, agents, t_final_s=0.05)
    spec, result = _simulate(path)
    with pytest.raises(ColumnClash, match="d.a-b-c"):
        timeseries_columns(result)
    with pytest.raises(ColumnClash):
        save_run(result, tmp_path / "lib", spec)
    out = tmp_path / "cli"
    with pytest.raises(SystemExit) as info:
        main(["run", str(path), "--out", str(out), "--no-plot"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "d.a-b-c" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # checked before the run: nothing created


def test_check_unique():
    check_unique(["t", "a.x.p", "a.p.0"])
    with pytest.raises(ColumnClash, match="a.x.p"):
        check_unique(["t", "a.x.p", "a.x.p"])


def test_run_summary_is_typed_and_round_trips(tmp_path):
    spec, result = _simulate(scenario_file(tmp_path, THREE, t_final_s=0.5))
    s = save_run(result, tmp_path / "out", spec)
    assert isinstance(s, RunSummary)
    again = RunSummary.from_json((tmp_path / "out" / "summary.json").read_text())
    assert again == s and load_results(tmp_path / "out").run_summary == s
    with pytest.raises(FrozenInstanceError):
        s.status = "x"  # type: ignore[misc]
    doc = json.loads(s.to_json())
    for key in ("n_agents", "outcome", "arrived_all", "contacts", "max_penetration_m", "min_centre_distance_m", "pairs", "safety_margin_m"):
        assert key in doc
    for key in ("arrived", "arrival_time_s", "arrival_tolerance_m", "final_position_error_m", "final_attitude_error_rad", "control_effort_unit"):
        assert key in doc["agents"]["a"]


def test_save_run_without_a_scenario_is_plotted_by_the_cli(tmp_path, capsys):
    spec = load_scenario("paper-uav", ["simulation.t_final_s=0.05"])
    built = build(spec)
    result = simulate(built.agents, built.config, world=built.world)
    save_run(result, tmp_path)
    assert not (tmp_path / "scenario.toml").exists() and (tmp_path / MARKER).is_file()
    run = load_results(tmp_path)
    assert run.agent_names() == ["uav1", "uav2"] and run.scenario["agents"][0]["name"] == "uav1"
    with pytest.raises(SystemExit) as info:
        main(["plot", str(tmp_path)])
    out, err = capsys.readouterr()
    assert info.value.code == 0, err
    assert (tmp_path / "fig_distance.png").stat().st_size > 10_000 and "fig_distance.png" in out


def test_geometry_json_lists_models_shapes_and_obstacles(tmp_path):
    spec = load_scenario("paper-uav", ["simulation.t_final_s=0.02"])
    built = build(spec)
    result = simulate(built.agents, built.config, world=built.world)
    save_run(result, tmp_path, spec)
    geometry = load_results(tmp_path).geometry
    assert geometry["agents"]["uav1"]["model"] == "hexarotor"
    assert geometry["agents"]["uav1"]["shapes"][0]["kind"] == "sphere" and geometry["agents"]["uav1"]["shapes"][0]["radius_m"] > 0
    assert isinstance(geometry["obstacles"], list)


def test_folder_ownership(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(FolderInUse, match="not empty"):
        claim_folder(foreign, "run")
    claim_folder(foreign, "run", overwrite=True)
    assert (foreign / "notes.txt").read_text() == "mine"  # only sdreapf's own files are ever removed
    (foreign / "fig_old.png").write_bytes(b"stale")
    claim_folder(foreign, "run")  # owned now: a rerun replaces the result files
    assert not (foreign / "fig_old.png").exists() and (foreign / "notes.txt").exists()
    with pytest.raises(FolderInUse, match="holds a run folder"):
        claim_folder(foreign, "sweep")
    empty = tmp_path / "empty"
    empty.mkdir()
    claim_folder(empty, "sweep")
    assert json.loads((empty / MARKER).read_text())["kind"] == "sweep"


def test_obstacle_distances_round_trip_and_every_agent_obstacle_pair_is_summarized(tmp_path):
    spec = load_scenario("obstacle-field", ["simulation.t_final_s=0.2"])
    built = build(spec)
    result = simulate(built.agents, built.config, world=built.world)
    s = save_run(result, tmp_path, spec)
    run = load_results(tmp_path)
    names, od = metrics.obstacle_distances(result)
    assert od is not None and len(names) > 1 and run.obstacle_names() == list(names)
    for a, tr in enumerate(result.agents):
        loaded = run.obstacle_distances(tr.name)
        assert list(loaded) == list(names)
        for o, name in enumerate(names):
            np.testing.assert_allclose(loaded[name], od[:, a, o], rtol=1e-9, err_msg=f"{tr.name} {name}")
    assert [(o.agent, o.obstacle) for o in s.obstacles] == [(tr.name, n) for tr in result.agents for n in names]
    for o in s.obstacles:
        a = [tr.name for tr in result.agents].index(o.agent)
        assert o.min_distance_m == pytest.approx(float(np.min(od[:, a, names.index(o.obstacle)])))
    assert s.first_collision_s == result.first_collision_s  # the summary agrees with the loop's own detection
    assert [o["name"] for o in run.geometry["obstacles"]] == list(names)


def test_first_collision_agrees_with_the_loop(tmp_path):
    spec = load_scenario("paper-uav-no-avoidance")
    built = build(spec)
    result = simulate(built.agents, built.config, world=built.world)
    s = summarize(result, spec.name)
    assert result.first_collision_s is not None and s.first_collision_s == result.first_collision_s
    assert s.collision and s.outcome == "collision" and s.max_penetration_m == pytest.approx(-float(np.min(result.distances)))
    assert s.pairs[0].contacts >= 1


def test_arm_geometry_has_capsules(tmp_path):
    spec = load_scenario("paper-arms-links", ["simulation.t_final_s=0.01"])
    built = build(spec)
    save_run(simulate(built.agents, built.config, world=built.world), tmp_path, spec)
    geometry = load_results(tmp_path).geometry
    kinds = [shape["kind"] for shape in geometry["agents"]["left"]["shapes"]]
    assert geometry["agents"]["left"]["model"] == "planar-arm" and "capsule" in kinds


def _saved(tmp_path: Path) -> Path:
    spec, result = _simulate(scenario_file(tmp_path, THREE, t_final_s=0.2))
    save_run(result, tmp_path / "out", spec)
    return tmp_path / "out"


def test_a_cut_short_or_damaged_timeseries_says_where(tmp_path):
    from sdreapf.results.files import ResultsFolderError

    folder = _saved(tmp_path)
    csv = folder / "timeseries.csv"
    whole = csv.read_text()
    lines = whole.splitlines(keepends=True)
    cases = [
        (len(lines[0]) + len(lines[1]) + len(lines[2]) + 5, "timeseries.csv ends at row 2 of 21 (truncated?)"),  # inside row 3
        ("".join(lines[:11]), "timeseries.csv ends at row 10 of 21 (truncated?)"),  # at the end of a row
        ("".join(lines[:4]) + "1,2\n" + "".join(lines[5:]), "timeseries.csv row 4 has 2 values"),
        ("".join(lines[:4]) + lines[4].replace(",", ",abc", 1) + "".join(lines[5:]), "timeseries.csv is damaged"),
    ]
    for cut, message in cases:
        csv.write_text(whole[:cut] if isinstance(cut, int) else cut)
        with pytest.raises(ResultsFolderError) as info:
            load_results(folder)
        assert str(info.value).startswith(f"{folder}: {message}"), str(info.value)
        assert info.value.field == "folder"
    csv.write_text(whole)
    assert load_results(folder).t.size == 21


def test_a_folder_of_another_tool_is_named_as_such(tmp_path):
    from sdreapf.results.files import ResultsFolderError, require_results_folder

    folder = _saved(tmp_path)
    summary = json.loads((folder / "summary.json").read_text())
    cases = [
        ('{"runs": 3}', "timeseries.csv", "(summary.json has no 'scenario')"),
        ("[1, 2]", "timeseries.csv", "(summary.json is not a JSON object)"),
        ("not json", "timeseries.csv", "(summary.json is not JSON: "),
        (json.dumps(summary), "time,x\n0,1\n", "(timeseries.csv has no column 't')"),
    ]
    for text, series, why in cases:
        other = tmp_path / "other"
        other.mkdir(exist_ok=True)
        for name, content in (("summary.json", text), ("timeseries.csv", series)):
            (other / name).unlink(missing_ok=True)
            if content:
                (other / name).write_text(content)
        if series == "timeseries.csv":
            (other / "timeseries.csv").write_text((folder / "timeseries.csv").read_text())
        with pytest.raises(ResultsFolderError) as info:
            load_results(other)
        assert str(info.value).startswith(f"{other} is not a results folder of sdreapf {why}"), str(info.value)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError):  # as before: a missing file is an OSError of load_results
        load_results(empty)
    with pytest.raises(ResultsFolderError, match=r"empty is not a results folder of sdreapf \(missing summary.json, timeseries.csv\)"):
        require_results_folder(empty)


def test_a_file_that_cannot_be_written_is_recorded_and_the_others_are_kept(tmp_path, monkeypatch):
    import errno
    import pickle

    from sdreapf.results import files as results
    from sdreapf.results.files import ResultsNotWritten

    spec, result = _simulate(scenario_file(tmp_path, THREE, t_final_s=0.2))
    folder = tmp_path / "out"
    save_run(result, folder, spec)
    stale = (folder / "timeseries.csv").read_text()
    real = results.atomic_write_text

    def full_disk(path: Path, text: str) -> None:
        if path.name == "timeseries.csv":
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, text)

    monkeypatch.setattr(results, "atomic_write_text", full_disk)
    with pytest.raises(ResultsNotWritten) as info:
        results.write_results(folder, result, spec.model_dump(mode="json", exclude_none=True), "points")  # over the earlier run
    err = info.value
    assert err.unwritten == {"timeseries.csv": "No space left on device"} and "summary.json records it" in str(err)
    assert not (folder / "timeseries.csv").exists() and stale  # the earlier run's copy is not left next to the new summary
    on_disk = RunSummary.from_json((folder / "summary.json").read_text())
    assert on_disk.unwritten == {"timeseries.csv": "No space left on device"} and on_disk == err.summary
    assert (folder / "scenario.toml").is_file() and (folder / "geometry.json").is_file()
    again = pickle.loads(pickle.dumps(err))  # a sweep's worker sends it to the parent
    assert str(again) == str(err) and again.summary == err.summary
    monkeypatch.undo()
    assert json.loads(save_run(result, tmp_path / "fine", spec).to_json())["unwritten"] == {}


def test_check_writable_probes_the_folder_itself(tmp_path, monkeypatch):
    import errno

    from sdreapf.errors import InputError
    from sdreapf.results import files as results

    results.check_writable(tmp_path)
    results.check_writable(tmp_path / "new" / "deeper")
    assert list(tmp_path.iterdir()) == []  # nothing created

    def read_only(**kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(results.tempfile, "mkdtemp", read_only)  # what root meets where os.access says yes
    with pytest.raises(InputError, match=f"cannot write in {tmp_path}: Read-only file system"):
        results.check_writable(tmp_path, "--out")
    with pytest.raises(InputError, match="cannot create the folder: Read-only"):
        results.check_writable(tmp_path / "new", "--out")


def test_the_arrival_order_line_of_a_big_team_names_the_first_and_the_last(monkeypatch):
    from sdreapf.results import summary as summary_module

    scenario = load_scenario("formation-grid", ["generator.agents=4", "simulation.t_final_s=8", "recording.every=1"])
    s = summarize(build(scenario).simulate(), "formation-grid")
    order = sorted((a.arrival_time_s, n) for n, a in s.agents.items() if a.arrived)
    assert len(order) == 4  # every robot arrives
    whole = next(line for line in summary_module.console_lines(s) if "arrival order" in line)
    assert all(n in whole for _, n in order) and "more" not in whole
    monkeypatch.setattr(summary_module, "ARRIVAL_ORDER_SHOWN", 2)
    short = next(line for line in summary_module.console_lines(s) if "arrival order" in line)
    assert short.startswith(f"  arrival order: {order[0][1]} (") and short.rstrip().endswith(f"{order[-1][1]} ({order[-1][0]:.3f} s)")
    assert "... 2 more ..." in short and order[1][1] + " (" not in short
