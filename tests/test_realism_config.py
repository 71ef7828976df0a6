"""The ``[realism]`` section: profiles, their defaults, overrides, where the Realism travels, and bad input.

* ``ideal`` (the default, and every paper scenario) adds nothing: no kind is wrapped, the Realism
  is inactive and a run is bit-identical to one without the section;
* ``realistic`` wraps every robot's kind with its sourced actuators and fills in the wind, the
  noise, the 10 ms delay and the 5 ms control period; each value is overridable with ``--set``;
* the team scenarios say ``realistic`` and take ``--set realism.profile=ideal``; every study file
  names its profile;
* each bad input is one line naming the field and value, exit code 2, nothing created (CLI), or a
  :class:`~sdreapf.errors.ConfigError` at that path (library).
"""

from __future__ import annotations

import json
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from sdreapf.config.build import build
from sdreapf.config.loading import load_scenario, validate_document
from sdreapf.config.schema import REALISTIC_CONTROL_PERIOD_S, REALISTIC_DELAY_S
from sdreapf.errors import ConfigError
from sdreapf.experiments.study import load_study, plan_study
from sdreapf.models.actuators import ActuatorSettings, SensorNoise
from sdreapf.models.registry import build_kind
from sdreapf.sim.realism import Realism, WindSettings

from .helpers import run_cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
STUDIES = ROOT / "studies"
SHIPPED = {
    e.name.removesuffix(".toml"): tomllib.loads(e.read_text(encoding="utf-8"))
    for e in resources.files("sdreapf.scenarios").iterdir()
    if e.name.endswith(".toml")
}
TEAM = ("circle-swap", "three-close", "random-encounters", "obstacle-field")
REALISTIC_PAPER = ("paper-uav-realistic", "paper-uav-realistic-no-avoidance", "paper-arms-2-realistic")
SHORT = "simulation.t_final_s=0.02"


def issues(name: str, overrides: list[str]) -> dict[str, str]:
    """The issues (path -> message) of loading and building ``name`` with ``overrides``."""
    with pytest.raises(ConfigError) as info:
        build(load_scenario(name, overrides))
    return {i.path: i.message for i in info.value.issues}


# --- the ideal profile -----------------------------------------------------------------------------


def test_a_scenario_without_the_section_is_ideal_and_its_kinds_are_not_wrapped():
    scenario = load_scenario("paper-uav")
    assert scenario.realism is None and "realism" not in scenario.model_dump(mode="json", exclude_none=True)
    built = build(scenario)
    assert built.realism == Realism() and not built.realism.active
    assert all(agent.kind.actuator_model is None for agent in built.agents)


def test_every_paper_scenario_stays_ideal():
    paper = [name for name in SHIPPED if name.startswith("paper-") and name not in REALISTIC_PAPER]
    assert len(paper) == 9  # the 8 golden ones and paper-arms-links
    for name in paper:
        assert "realism" not in SHIPPED[name], name  # the golden trajectories (tests/golden) are of the ideal loop


def test_an_explicit_ideal_profile_runs_bit_identically_to_none():
    plain = build(load_scenario("paper-uav", [SHORT])).simulate()
    named = build(load_scenario("paper-uav", [SHORT, "realism.profile=ideal"]))
    assert not named.realism.active and all(agent.kind.actuator_model is None for agent in named.agents)
    again = named.simulate()
    for a, b in zip(plain.agents, again.agents, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.inputs, b.inputs)


# --- the realistic profile -------------------------------------------------------------------------


def test_the_realistic_profile_fills_in_every_default():
    built = build(load_scenario("paper-uav-realistic"))
    r = built.realism
    assert r.profile == "realistic" and r.active
    assert r.seed == 0  # no generator: 0
    assert r.delay_s == REALISTIC_DELAY_S == 0.01 and r.control_period_s == REALISTIC_CONTROL_PERIOD_S == 0.005
    assert r.wind == WindSettings() and r.noise and not r.noise_overrides
    assert r.actuators == ActuatorSettings()
    assert r.check(built.config.dt_s) == (5, 10)  # 5 integration steps per control period, 10 of delay
    sourced = build_kind("hexarotor", {}, "hover").actuators(ActuatorSettings())
    for agent in built.agents:
        model = agent.kind.actuator_model
        assert model is not None and model.record() == sourced.record()
        assert agent.kind.actuation.names == tuple(f"rotor{i}" for i in range(1, 7))
    # the documented defaults (docs/realism.md): [0, 8] N per rotor, 30 ms both ways
    record = sourced.record()
    assert record["lower"] == [0.0] * 6 and record["upper"] == [8.0] * 6 and record["unit"] == "N"
    assert record["time_constant_up_s"] == record["time_constant_down_s"] == 0.03


def test_the_paper_arm_under_the_realistic_profile():
    built = build(load_scenario("paper-arms-2-realistic"))
    assert built.realism.profile == "realistic"
    for agent in built.agents:
        record = agent.kind.actuator_model.record()
        assert record["names"] == ["tau1", "tau2"] and record["unit"] == "N m"
        assert record["lower"] == [-87.0, -87.0] and record["upper"] == [87.0, 87.0]  # Franka Emika Panda joints 1-4
        assert set(agent.kind.sensors) <= set(agent.kind.layout)


@pytest.mark.parametrize("name", REALISTIC_PAPER)
def test_a_realistic_paper_scenario_is_its_ideal_twin_plus_the_profile(name):
    twin = {"paper-uav-realistic": "paper-uav", "paper-uav-realistic-no-avoidance": "paper-uav-no-avoidance", "paper-arms-2-realistic": "paper-arms-2"}[name]
    doc, base = SHIPPED[name], SHIPPED[twin]
    assert doc["realism"] == {"profile": "realistic"}
    for key in set(doc) | set(base):
        if key not in ("name", "description", "realism"):
            assert doc[key] == base[key], (name, key)


def test_every_value_is_overridable():
    overrides = [
        "realism.seed=7",
        "realism.delay_s=0.02",
        "realism.control_period_s=0.002",
        "realism.actuators.lower=0.5",
        "realism.actuators.upper=[6, 6, 6, 6, 6, 7]",
        "realism.actuators.time_constant_s=0.05",
        "realism.actuators.time_constant_up_s=0.01",  # wins over time_constant_s for the rising side
        "realism.wind.mean_m_s=[1, 0, 0]",
        "realism.wind.sigma_m_s=0.5",
        "realism.wind.length_scale_m=[5, 6, 7]",
        "realism.wind.airspeed_m_s=2",
        "realism.noise.position.std=0.003",
        "realism.noise.attitude.std=0.001",
    ]
    built = build(load_scenario("paper-uav-realistic", overrides))
    r = built.realism
    assert (r.seed, r.delay_s, r.control_period_s) == (7, 0.02, 0.002)
    assert r.wind == WindSettings(mean_m_s=(1.0, 0.0, 0.0), sigma_m_s=(0.5, 0.5, 0.5), length_scale_m=(5.0, 6.0, 7.0), airspeed_m_s=2.0)
    sensors = build_kind("hexarotor", {}, "hover").sensors
    # a field left out is the kind's: the attitude keeps its gyroscope's bias walk
    assert r.noise_overrides == {
        "position": SensorNoise(0.003, sensors["position"].density, sensors["position"].bias_walk),
        "attitude": SensorNoise(0.001, 0.0, sensors["attitude"].bias_walk),
    }
    assert sensors["attitude"].bias_walk > 0
    for agent in built.agents:
        record = agent.kind.actuator_model.record()
        assert record["lower"] == [0.5] * 6 and record["upper"] == [6.0] * 5 + [7.0]
        assert (record["time_constant_up_s"], record["time_constant_down_s"]) == (0.01, 0.05)
    assert r.actuators == ActuatorSettings(lower=0.5, upper=(6, 6, 6, 6, 6, 7), time_constant_up_s=0.01, time_constant_down_s=0.05)


def test_the_wind_length_scales_can_come_from_an_altitude():
    from sdreapf.sim.realism import low_altitude_length_scales

    built = build(load_scenario("paper-uav-realistic", ["realism.wind.altitude_m=10"]))
    assert built.realism.wind.length_scale_m == low_altitude_length_scales(10.0)
    both = issues("paper-uav-realistic", ["realism.wind.altitude_m=10", "realism.wind.length_scale_m=5"])
    assert list(both) == ["realism.wind.altitude_m"] and "not both" in both["realism.wind.altitude_m"]


def test_the_profile_is_set_from_the_command_line_like_any_value():
    from_cli = build(load_scenario("paper-uav", ["realism.profile=realistic"]))
    from_file = build(load_scenario("paper-uav-realistic"))
    assert from_cli.realism == from_file.realism
    assert [a.kind.actuator_model.record() for a in from_cli.agents] == [a.kind.actuator_model.record() for a in from_file.agents]


def test_each_part_switches_on_and_off_on_its_own():
    off = build(load_scenario("paper-uav-realistic", ["realism.wind.enabled=false", "realism.noise.enabled=false", "realism.actuators.enabled=false"]))
    assert off.realism.wind is None and not off.realism.noise and off.realism.actuators is None
    assert all(agent.kind.actuator_model is None for agent in off.agents)
    assert off.realism.delay_s == 0.01 and off.realism.active  # the loop's timing is still the profile's
    one = build(load_scenario("paper-uav", ["realism.actuators.enabled=true"]))
    assert one.realism.profile == "ideal" and one.realism.wind is None and not one.realism.noise and one.realism.delay_s == 0.0
    assert all(agent.kind.actuator_model is not None for agent in one.agents)


def test_values_for_a_part_that_is_off_are_refused():
    found = issues("paper-uav", ["realism.actuators.upper=10", "realism.wind.sigma_m_s=2", "realism.noise.position.std=0.01"])
    assert set(found) == {"realism.actuators.upper", "realism.wind.sigma_m_s", "realism.noise.position"}
    assert all("off (realism.profile = 'ideal')" in message for message in found.values())
    found = issues("paper-uav-realistic", ["realism.wind.enabled=false", "realism.wind.mean_m_s=[1, 0, 0]"])
    assert found == {"realism.wind.mean_m_s": "is set, but the wind is off (realism.wind.enabled = false): set realism.wind.enabled = true, or remove it"}


def test_a_noise_table_names_a_state_group_of_the_robots():
    found = issues("paper-uav-realistic", ["realism.noise.joints.std=0.1"])
    assert list(found) == ["realism.noise.joints"]
    assert "no robot has a state group 'joints'" in found["realism.noise.joints"] and "position" in found["realism.noise.joints"]


def test_the_seed_is_the_generators_unless_given():
    assert build(load_scenario("three-close", ["generator.seed=5"])).realism.seed == 5
    assert build(load_scenario("three-close", ["generator.seed=5", "realism.seed=9"])).realism.seed == 9
    assert build(load_scenario("paper-uav-realistic")).realism.seed == 0


def test_the_section_round_trips_through_a_resolved_scenario():
    scenario = load_scenario("paper-uav-realistic", ["realism.actuators.upper=6", "realism.noise.position.std=0.002", "realism.wind.sigma_m_s=[1, 1, 0.5]"])
    document = scenario.model_dump(mode="json", exclude_none=True)
    assert document["realism"] == {
        "profile": "realistic",
        "actuators": {"upper": 6.0},
        "wind": {"sigma_m_s": [1.0, 1.0, 0.5]},
        "noise": {"position": {"std": 0.002}},
    }
    assert validate_document(document) == scenario
    assert build(validate_document(document)).realism == build(scenario).realism


def test_built_simulate_passes_its_realism_on():
    built = build(load_scenario("paper-uav-realistic", [SHORT]))
    result = built.simulate()
    assert result.realism == built.realism.record()
    ideal = built.simulate(realism=Realism())  # a keyword replaces it
    assert ideal.realism is None


def test_sdreapf_run_flies_and_records_the_profile(tmp_path, capsys):
    # the CLI's run (experiments.runner) simulates with the built scenario's realism, its warm-up and column check too
    out = tmp_path / "out"
    code, _, err = run_cli(["run", "paper-uav-realistic", "--out", str(out), "--no-plot", "--no-view", "--set", SHORT], capsys)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    built = build(load_scenario("paper-uav-realistic", [SHORT]))
    assert summary["realism"] == json.loads(json.dumps(built.realism.record()))
    assert summary["agents"]["uav1"]["actuation"]["names"] == [f"rotor{i}" for i in range(1, 7)]


# --- the team scenarios and the studies --------------------------------------------------------------


@pytest.mark.parametrize("name", TEAM)
def test_a_team_scenario_is_realistic_and_takes_the_ideal_profile(name):
    assert SHIPPED[name]["realism"] == {"profile": "realistic"}
    small = ["generator.agents=2"] if name != "three-close" else []
    realistic = build(load_scenario(name, small))
    assert realistic.realism.profile == "realistic" and all(agent.kind.actuator_model is not None for agent in realistic.agents)
    ideal = build(load_scenario(name, [*small, "realism.profile=ideal"]))
    assert ideal.realism.profile == "ideal" and not ideal.realism.active
    assert all(agent.kind.actuator_model is None for agent in ideal.agents)


def test_a_users_generated_scenario_takes_the_section(tmp_path):
    doc = dict(SHIPPED["circle-swap"])
    doc.pop("realism")
    lines = [f"name = {json.dumps(doc['name'])}", "[simulation]", "t_final_s = 1.0", "[generator]", 'kind = "circle-swap"', "agents = 2", "seed = 4"]
    lines += ["[agent_template]", "q = [1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0]", "r = [0.01, 0.01, 0.01, 1, 1, 1]"]
    path = tmp_path / "mine.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    assert build(load_scenario(str(path))).realism == Realism(seed=4)
    realistic = build(load_scenario(str(path), ["realism.profile=realistic"]))
    assert realistic.realism.profile == "realistic" and realistic.realism.seed == 4


def _named_profiles(path: Path) -> set[str | None]:
    """The profiles a study file names: in its ``[overrides]``, else in every scenario entry's, else in every method's (None: not named)."""
    study = load_study(path)
    if "realism.profile" in study.overrides:
        return {str(study.overrides["realism.profile"])}
    for tables in ([entry.overrides for entry in study.scenarios], list(study.methods.values())):
        if all("realism.profile" in table for table in tables):
            return {str(table["realism.profile"]) for table in tables}
    return {None}


def test_every_study_file_names_its_profile():
    profiles = {path.stem: _named_profiles(path) for path in sorted(STUDIES.glob("*.toml"))}
    assert all(named <= {"ideal", "realistic"} for named in profiles.values()), profiles
    # the files of the ideal tables (docs/teams.md, docs/benchmarks.md, docs/studies.md, docs/architecture.md) stay ideal
    ideal = [name for name in profiles if name.startswith(("teams-", "benchmarks-")) and "-realistic" not in name]
    assert len(ideal) == 10 and all(profiles[name] == {"ideal"} for name in ideal)
    assert profiles["smoke"] == profiles["throughput-1000"] == profiles["new-method"] == {"ideal"}
    assert profiles["benchmarks-circle-swap-realistic"] == profiles["benchmarks-random-encounters-realistic"] == {"realistic"}
    smoke = plan_study(load_study(STUDIES / "smoke.toml"), STUDIES)
    assert {spec.document["realism"]["profile"] for spec in smoke} == {"ideal"}


def test_a_realistic_benchmark_file_plans_the_runs_of_its_ideal_twin_under_real_flight():
    def plan(name: str) -> list[dict]:
        study = load_study(STUDIES / name)
        small = study.model_copy(
            update={"scenarios": [study.scenarios[0].model_copy(update={"agents": [2]})], "seeds": study.seeds.model_copy(update={"count": 2})}
        )
        return [spec.document for spec in plan_study(small, STUDIES)]

    ideal, realistic = plan("benchmarks-circle-swap.toml"), plan("benchmarks-circle-swap-realistic.toml")
    assert len(ideal) == len(realistic) > 0
    for a, b in zip(ideal, realistic, strict=True):
        assert a["realism"] == {"profile": "ideal"} and b["realism"] == {"profile": "realistic"}
        assert {k: v for k, v in a.items() if k != "realism"} == {k: v for k, v in b.items() if k != "realism"}


# --- bad input -------------------------------------------------------------------------------------

REALISTIC = ["--set", "realism.profile=realistic"]
BAD = [
    ("f_max <= 0", [*REALISTIC, "--set", "realism.actuators.upper=0"], "realism.actuators.upper: 0.0: must be > 0"),
    (
        "f_max < 0 for one rotor",
        [*REALISTIC, "--set", "realism.actuators.upper=[8, 8, 8, 8, 8, -1]"],
        "realism.actuators.upper: [8.0, 8.0, 8.0, 8.0, 8.0, -1.0]: must be > 0",
    ),
    ("f_min > f_max", [*REALISTIC, "--set", "realism.actuators.lower=9"], "realism.actuators.lower: 9.0: must be <= upper"),
    (
        "limits of the wrong length",
        [*REALISTIC, "--set", "realism.actuators.upper=[8, 8]"],
        "realism.actuators.upper: [8.0, 8.0]: must be one finite number or 6",
    ),
    ("negative time constant", [*REALISTIC, "--set", "realism.actuators.time_constant_s=-0.01"], "realism.actuators.time_constant_s"),
    ("negative down time constant", [*REALISTIC, "--set", "realism.actuators.time_constant_down_s=-1"], "realism.actuators.time_constant_down_s"),
    ("negative delay", ["--set", "realism.delay_s=-0.01"], "realism.delay_s"),
    ("delay not a multiple of dt", ["--set", "realism.delay_s=0.0015"], "realism.delay_s: 0.0015: must be a multiple of the integration step"),
    ("control period not a multiple of dt", [*REALISTIC, "--set", "realism.control_period_s=0.0025"], "realism.control_period_s: 0.0025"),
    ("control period below dt", ["--set", "realism.control_period_s=0.0001"], "realism.control_period_s: 0.0001"),
    ("sigma nan", [*REALISTIC, "--set", "realism.wind.sigma_m_s=nan"], "realism.wind.sigma_m_s: Input should be a finite number (got nan)"),
    ("sigma negative", [*REALISTIC, "--set", "realism.wind.sigma_m_s=-1"], "realism.wind.sigma_m_s: Input should be greater than or equal to 0 (got -1)"),
    ("one sigma negative", [*REALISTIC, "--set", "realism.wind.sigma_m_s=[1, -1, 1]"], "realism.wind.sigma_m_s.1"),
    ("sensor std nan", [*REALISTIC, "--set", "realism.noise.position.std=nan"], "realism.noise.position.std"),
    ("unknown profile", ["--set", "realism.profile=windy"], "realism.profile: 'windy': unknown profile; known: ideal, realistic"),
    ("unknown key", ["--set", "realism.gusts=1"], "realism.gusts"),
    ("a value for a part that is off", ["--set", "realism.actuators.upper=10"], "realism.actuators.upper: is set, but the actuators are off"),
]


@pytest.mark.parametrize("label, args, fragment", BAD, ids=[b[0] for b in BAD])
def test_bad_realism_input_is_one_line_and_exit_2(label, args, fragment, tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run_cli(["run", "paper-uav", "--out", str(out), "--no-plot", "--no-view", *args], capsys)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1, err
    assert fragment in lines[0] and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    "overrides, field, value",
    [(["realism.profile=realistic"], "realism.profile", "'realistic'"), (["realism.actuators.enabled=true"], "realism.actuators.enabled", "True")],
)
def test_actuators_on_a_model_that_declares_none_are_refused(overrides, field, value, monkeypatch, tmp_path, capsys):
    monkeypatch.syspath_prepend(str(EXAMPLES))
    scenario = str(EXAMPLES / "double_integrators.toml")
    expected = (
        f"{value} simulates every robot through its actuators, and 'double_integrators:make_bundle' declares none (limits, lag; RobotKind.actuators): "
        "use a model that declares them, or set realism.actuators.enabled = false"
    )
    assert issues(scenario, overrides) == {field: expected}  # once for the two robots of that model
    args = [arg for o in overrides for arg in ("--set", o)]
    code, _, err = run_cli(["run", scenario, "--out", str(tmp_path / "out"), "--no-plot", "--no-view", *args], capsys)
    assert code == 2 and err.strip().splitlines() == [f"error: double-integrators: 1 error: {field}: {expected}"]
    assert not (tmp_path / "out").exists()
    # without actuators the rest of the profile applies to any model: its sensors (none declared), the delay, the period
    quiet = build(
        load_scenario(scenario, ["realism.profile=realistic", "realism.actuators.enabled=false", "realism.control_period_s=0.01", "realism.delay_s=0.01"])
    )
    assert quiet.realism.profile == "realistic" and all(agent.kind.actuator_model is None for agent in quiet.agents)


def test_bad_limits_name_the_field_and_the_value_given():
    # the value as the section holds it (one number for every rotor), not the kind's expanded vector; once for the team
    assert issues("paper-uav-realistic", ["realism.actuators.upper=0"]) == {
        "realism.actuators.upper": "0.0: must be > 0 for every actuator (an actuator that can give nothing) (hexarotor)"
    }
    found = issues("paper-uav-realistic", ["realism.actuators.lower=9"])
    assert list(found) == ["realism.actuators.lower"] and found["realism.actuators.lower"].startswith("9.0: must be <= upper [8.0")


def test_the_profiles_period_and_delay_go_to_the_nearest_multiple_of_the_step():
    # a scenario whose step does not divide the defaults (5 ms, 10 ms) gets the nearest multiples; a value given must be one
    built = build(load_scenario("paper-uav-realistic", ["simulation.dt_s=0.003", "simulation.t_final_s=3.0"]))
    assert built.realism.control_period_s == pytest.approx(0.006) and built.realism.delay_s == pytest.approx(0.009)
    with pytest.raises(ConfigError, match="realism.delay_s"):
        build(load_scenario("paper-uav-realistic", ["simulation.dt_s=0.003", "simulation.t_final_s=3.0", "realism.delay_s=0.01"]))
