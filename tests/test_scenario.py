"""Scenario files: strict validation with dotted paths, overrides, build."""

import numpy as np
import pytest

from sdreapf.config.scenario import apply_overrides, build, builtin_scenarios, load_scenario, read_document, validate_document
from sdreapf.errors import ConfigError


def paper_doc():
    return read_document("paper-uav")[0]


def issues_of(doc):
    with pytest.raises(ConfigError) as info:
        build(validate_document(doc))
    return {i.path: i.message for i in info.value.issues}


def test_builtin_scenarios_listed_and_valid():
    names = builtin_scenarios()
    for required in ("paper-uav", "paper-uav-no-avoidance", "paper-uav-both-responsible"):
        assert required in names
    for name in names:
        build(load_scenario(name))


def test_paper_uav_matches_the_paper():
    built = build(load_scenario("paper-uav"))
    uav1, uav2 = built.agents
    assert built.config.dt_s == 1e-3 and built.config.t_final_s == 4.0
    assert built.config.safety_margin_m == 0.0
    assert [a.geometry.sphere_radius() for a in built.agents] == [pytest.approx(0.2 + 0.125)] * 2  # protective spheres
    assert built.world.distance == "centre" and built.world.rule.name == "static"
    np.testing.assert_array_equal(uav1.x0[:3], [1, 0, 0])
    np.testing.assert_array_equal(uav2.controller.goal[:6], [1, -1.5, 1.25, -0.05, -0.1, 0.125])
    assert not uav1.controller.weight.responsible and uav2.controller.weight.responsible
    assert uav2.controller.weight.law.power == 7
    np.testing.assert_array_equal(np.diag(uav2.controller.R), [0.01, 0.01, 0.01, 1, 1, 1])
    # Q2 = diag(q x 6, 0.5 x 3, 0 x 3); at d = 2 m, q = 2^7
    np.testing.assert_allclose(np.diag(uav2.controller.weight(2.0).Q), [128] * 6 + [0.5] * 3 + [0] * 3)


def test_all_errors_reported_at_once_with_dotted_paths():
    doc = paper_doc()
    doc["simulation"]["dt_s"] = -0.001
    doc["simulation"]["stop_on_colision"] = True
    doc["agents"][1]["r"] = "big"
    with pytest.raises(ConfigError) as info:
        validate_document(doc)
    paths = {i.path for i in info.value.issues}
    assert {"simulation.dt_s", "simulation.stop_on_colision", "agents.1.r"} <= paths
    assert len(str(info.value).splitlines()) == 1


def test_model_level_checks():
    doc = paper_doc()
    doc["agents"][0]["q"][1] = -1.0  # indefinite Q
    doc["agents"][1]["goal"] = [1.0, 2.0, 3.0]  # wrong length
    doc["agents"][0]["r"] = [0.01, 0.01, 0.0, 1, 1, 1]  # singular R
    doc["avoidance"]["responsible"] = ["uav2", "uav3"]
    issues = issues_of(doc)
    assert "positive semidefinite" in issues["agents.0.q"] or "positive" in issues["agents.0.r"]
    assert "12 states" in issues["agents.1.goal"]
    assert "avoidance.responsible.1" in issues


def test_responsible_agent_needs_entries():
    doc = paper_doc()
    del doc["agents"][1]["avoidance_entries"]
    assert "agents.1.avoidance_entries" in issues_of(doc)


def test_unknown_model_and_plant_and_param():
    doc = paper_doc()
    doc["agents"][0]["model"] = "submarine"
    doc["agents"][1]["plant"] = "wind-tunnel"
    issues = issues_of(doc)
    assert "agents.0.model" in issues and "agents.1.plant" in issues
    doc = paper_doc()
    doc["agents"][0]["params"] = {"mass": 1.0}
    assert "agents.0.params.mass" in issues_of(doc)
    doc["agents"][0]["params"] = {"mass_kg": -1.0}
    assert "agents.0.params.mass_kg" in issues_of(doc)


def test_non_finite_values_rejected():
    doc = paper_doc()
    doc["simulation"]["t_final_s"] = float("inf")
    doc["agents"][0]["initial_state"][0] = float("nan")
    with pytest.raises(ConfigError) as info:
        validate_document(doc)
    assert {"simulation.t_final_s", "agents.0.initial_state.0"} <= {i.path for i in info.value.issues}


def test_t_final_must_be_whole_steps():
    doc = paper_doc()
    doc["simulation"]["t_final_s"] = 0.0105
    assert "simulation.t_final_s" in issues_of(doc)


def test_overrides_by_index_name_and_type():
    overrides = ["avoidance.power=5", "agents.uav2.plant=rigid-body", "agents.0.goal=[0,0,1,0,0,0,0,0,0,0,0,0]"]
    doc = apply_overrides(paper_doc(), [*overrides, "simulation.stop_on_collision=true"])
    sc = validate_document(doc)
    assert sc.avoidance.power == 5.0
    assert sc.agents[1].plant == "rigid-body"
    assert sc.agents[0].goal[2] == 1.0
    assert sc.simulation.stop_on_collision is True


@pytest.mark.parametrize("bad", ["novalue", "agents.nobody.goal=[1]", "=3"])
def test_bad_overrides(bad):
    with pytest.raises(ConfigError):
        apply_overrides(paper_doc(), [bad])


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_scenario(tmp_path / "absent.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[simulation\nt_final_s = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(broken)


def test_a_scenario_loader_gives_what_load_scenario_gives():
    """The study's loader (file read once, expansions kept) equals load_scenario for every override list, in any order."""
    from sdreapf.config.loading import load_scenario, scenario_loader

    load = scenario_loader("circle-swap")
    cases = [
        [],
        ["generator.agents=4"],
        ["generator.agents=4", 'agents.uav2.controller.kind="lqr"'],
        ["generator.agents=4", "agents.uav3.r=[2, 2, 2, 2, 2, 2]"],
        ["generator.agents=4"],  # again: from the kept expansion, unchanged by the late overrides above
        ["generator.agents=5", "generator.perturbation_m=0.1", "generator.seed=3"],
    ]
    for overrides in cases + cases[::-1]:
        assert load(overrides) == load_scenario("circle-swap", overrides), overrides
