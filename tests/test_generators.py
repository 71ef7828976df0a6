"""Generated teams: [generator] + [agent_template] expanded into [[agents]] (config/generators.py)."""

import copy
import itertools
import math
import tomllib
from importlib import resources

import numpy as np
import pytest
import tomli_w

from sdreapf.config.generators import (
    MAX_AGENTS,
    TEMPLATE_KEYS,
    default_circle_radius,
    expand_generator,
    known_generators,
    packing_bound,
)
from sdreapf.config.scenario import apply_overrides, read_document
from sdreapf.errors import ConfigError
from sdreapf.models.planar_arm import PlanarArmParams, link_points

TEMPLATE = {
    "model": "hexarotor",
    "plant": "hover",
    "q": [1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0],
    "avoidance_entries": [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0],
    "r": [0.01, 0.01, 0.01, 1, 1, 1],
}
GENERATED_FILES = ("three-close", "circle-swap", "random-encounters", "obstacle-field", "formation-grid")


def document(kind, template=TEMPLATE, **keys):
    return {"name": "t", "simulation": {"t_final_s": 1.0}, "generator": {"kind": kind, **keys}, "agent_template": copy.deepcopy(template)}


def expand(kind, **keys):
    return expand_generator(document(kind, **keys))


def starts_goals(doc):
    starts = np.array([a["initial_point"] for a in doc["agents"]])
    goals = np.array([a["goal_point"] for a in doc["agents"]])
    return starts, goals


def pairwise_min(points):
    return min(np.linalg.norm(a - b) for a, b in itertools.combinations(points, 2))


def issues_of(doc):
    with pytest.raises(ConfigError) as info:
        expand_generator(doc)
    return {i.path: i.message for i in info.value.issues}


# --- the document ---------------------------------------------------------------------------


def test_document_without_generator_comes_back_as_a_copy():
    doc = read_document("paper-uav")[0]
    out = expand_generator(doc)
    assert out == doc and out is not doc
    out["agents"][0]["q"][0] = 99
    assert doc["agents"][0]["q"][0] == 1


@pytest.mark.parametrize("kind", known_generators())
def test_expansion_fills_agents_removes_tables_and_records_parameters(kind):
    doc = document(kind)
    before = copy.deepcopy(doc)
    out = expand_generator(doc)
    assert doc == before  # pure: the input is not touched
    assert "generator" not in out and "agent_template" not in out
    assert out["name"] == "t" and out["simulation"] == {"t_final_s": 1.0}
    generated = out["generated"]
    assert generated["kind"] == kind
    n = generated["agents"]
    assert [a["name"] for a in out["agents"]] == [f"uav{k}" for k in range(1, n + 1)]
    for agent in out["agents"]:
        assert agent["model"] == "hexarotor" and agent["plant"] == "hover"
        assert agent["q"] == TEMPLATE["q"] and agent["r"] == TEMPLATE["r"] and agent["avoidance_entries"] == TEMPLATE["avoidance_entries"]
        assert len(agent["initial_point"]) == 3 and len(agent["goal_point"]) == 3  # the kind makes the state at rest, level
    out["agents"][0]["q"][0] = 99  # every robot has its own copy of the template
    assert out["agents"][1]["q"][0] == 1
    # the resolved document is plain TOML (no numpy scalars), as the results folder writes it
    assert tomllib.loads(tomli_w.dumps(out)) == out


SEEDED = (
    ("random-encounters", {}),
    ("circle-swap", {"perturbation_m": 0.01}),
    ("three-close", {"perturbation_m": 0.01}),
    ("obstacle-field", {}),
    ("formation-grid", {"perturbation_m": 0.01, "agents": 9}),
)
"""Every generator with a random draw, with the keys that make it draw."""


def drawn(doc):
    """What the generator drew: starts (N, 3), goals (N, 3) and pillar centres (K, 2) (not ``generated``, which records the seed)."""
    starts, goals = starts_goals(doc)
    pillars = np.array([o["centre_m"] for o in doc.get("obstacles", [])]).reshape(-1, 2)
    return starts, goals, pillars


@pytest.mark.parametrize(("kind", "keys"), SEEDED, ids=[k for k, _ in SEEDED])
def test_same_seed_same_team_other_seed_other_team(kind, keys):
    same = [drawn(expand(kind, seed=5, **keys)) for _ in range(2)]
    for a, b in zip(*same, strict=True):
        np.testing.assert_array_equal(a, b)
    # the placed team itself depends on the seed (the whole documents always differ: they record it)
    seeds = (5, 6, 2**63 - 1)
    for (sx, x), (sy, y) in itertools.combinations(zip(seeds, [drawn(expand(kind, seed=seed, **keys)) for seed in seeds], strict=True), 2):
        if kind == "obstacle-field":  # lanes are fixed; every pillar is jittered
            assert x[0].tolist() == y[0].tolist() and x[1].tolist() == y[1].tolist()
            assert np.all(np.any(x[2] != y[2], axis=1)), f"seeds {sx} and {sy}: a pillar at the same place"
        else:  # every start and every goal is drawn
            assert np.all(np.any(x[0] != y[0], axis=1)), f"seeds {sx} and {sy}: a start at the same place"
            assert np.all(np.any(x[1] != y[1], axis=1)), f"seeds {sx} and {sy}: a goal at the same place"


def test_generated_points_become_states_at_rest():
    """The hexarotor's kind maps a generated point to its state at rest: that position, level, still."""
    from sdreapf.config.scenario import build, load_scenario

    built = build(load_scenario("circle-swap", ["generator.agents=3", "simulation.t_final_s=0.01"]))
    for agent, spec in zip(built.agents, built.scenario.agents, strict=True):
        assert agent.x0[:3].tolist() == spec.initial_point and agent.x0[3:].tolist() == [0.0] * 9
        assert agent.controller.goal[:3].tolist() == spec.goal_point and agent.controller.goal[3:].tolist() == [0.0] * 9


def test_template_defaults_and_other_models():
    out = expand_generator(document("circle-swap", template={"q": [1] * 12, "r": [1] * 6}, agents=2))
    assert out["agents"][0]["model"] == "hexarotor" and "plant" not in out["agents"][0] and "params" not in out["agents"][0]
    # any model gets points, mapped by the model itself
    out = expand_generator(document("circle-swap", template={"model": "mypkg.robots:make", "params": {"k": 1}, "q": [1], "r": [1]}, agents=2))
    agent = out["agents"][0]
    assert agent["initial_point"] == [2.0, 0.0, 1.0] and agent["goal_point"] == [-2.0, 0.0, 1.0]
    assert "initial_state" not in agent and agent["params"] == {"k": 1}


def test_overrides_reach_the_generator():
    doc = apply_overrides(read_document("circle-swap")[0], ["generator.agents=16", "generator.seed=3", "generator.perturbation_m=0.01"])
    out = expand_generator(doc)
    assert len(out["agents"]) == 16
    assert out["generated"]["seed"] == 3 and out["generated"]["radius_m"] == pytest.approx(1 / math.sin(math.pi / 16))


def test_every_shipped_generator_file_expands():
    shipped = {e.name[:-5]: tomllib.loads(e.read_text(encoding="utf-8")) for e in resources.files("sdreapf.scenarios").iterdir() if e.name.endswith(".toml")}
    assert set(GENERATED_FILES) | {"paper-arms-links"} <= set(shipped)
    with_generator = {name for name, doc in shipped.items() if "generator" in doc}
    assert set(GENERATED_FILES) <= with_generator
    for name in sorted(with_generator):
        doc = shipped[name]
        out = expand_generator(doc, source=name)
        assert out["generated"]["kind"] == doc["generator"]["kind"] == name
        assert len(out["agents"]) == out["generated"]["agents"]
        assert all(out["generated"][k] == v for k, v in doc["generator"].items())  # the file's keys are kept as given
        assert doc["responsibility"] == {"rule": "farther-yields", "range_m": 1.5} and doc["avoidance"]["distance"] == "surface"
    assert len(expand_generator(shipped["obstacle-field"])["obstacles"]) == 14


# --- circles --------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 3, 4, 8, 16, 50])
def test_circle_swap_goals_are_the_antipodes_and_neighbours_2_m_apart(n):
    out = expand("circle-swap", agents=n)
    starts, goals = starts_goals(out)
    radius = out["generated"]["radius_m"]
    assert radius == pytest.approx(max(2.0, 1 / math.sin(math.pi / n))) == pytest.approx(default_circle_radius(n))
    np.testing.assert_allclose(np.linalg.norm(starts[:, :2], axis=1), radius, atol=1e-11)
    np.testing.assert_array_equal(goals[:, :2], -starts[:, :2])
    np.testing.assert_array_equal(starts[:, 2], 1.0)
    np.testing.assert_array_equal(goals[:, 2], 1.0)
    assert pairwise_min(starts) >= 2.0 - 1e-9
    assert starts[0][0] == pytest.approx(radius) and starts[0][1] == 0.0  # uav1 on +x


def test_three_close_paths_meet_at_one_point_at_one_time():
    out = expand("three-close")
    starts, goals = starts_goals(out)
    np.testing.assert_allclose(np.linalg.norm(starts[:, :2], axis=1), 2.0, atol=1e-11)
    angles = np.degrees(np.arctan2(starts[:, 1], starts[:, 0])) % 360
    np.testing.assert_allclose(angles, [0, 120, 240], atol=1e-9)
    lengths = np.linalg.norm(goals - starts, axis=1)
    np.testing.assert_allclose(lengths, 4.0, atol=1e-11)  # equal lengths: identical robots arrive together
    # p_k(s) = start + s (goal - start): all three coincide at s = 1/2, and only there
    s = np.linspace(0, 1, 2001)
    paths = starts[:, None, :] + s[None, :, None] * (goals - starts)[:, None, :]
    spread = np.max([np.linalg.norm(paths[i] - paths[j], axis=1) for i, j in itertools.combinations(range(3), 2)], axis=0)
    assert spread[1000] < 1e-11 and s[np.argmin(spread)] == 0.5
    np.testing.assert_allclose(paths[:, 1000], [[0, 0, 1]] * 3, atol=1e-11)
    # it is the 3-robot circle swap
    assert expand("circle-swap", agents=3)["agents"] == out["agents"]


def test_perturbation_is_small_seeded_gaussian():
    base = starts_goals(expand("circle-swap", agents=50))
    moved = starts_goals(expand("circle-swap", agents=50, perturbation_m=0.01, seed=2))
    offsets = np.concatenate([moved[0] - base[0], moved[1] - base[1]])
    assert 0.008 < offsets.std() < 0.012 and abs(offsets.mean()) < 0.003
    assert np.all(offsets[:, 2] != 0)  # all three coordinates, altitude included


# --- random encounters ----------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_random_encounters_keep_the_minimum_separation_inside_the_box(seed):
    out = expand("random-encounters", agents=24, seed=seed, min_separation_m=1.2)
    starts, goals = starts_goals(out)
    assert out["generated"]["box_origin_m"] == [-3.0, -3.0, 0.5]
    for points in (starts, goals):
        assert pairwise_min(points) >= 1.2
        assert np.all(points >= [-3, -3, 0.5]) and np.all(points <= [3, 3, 2.5])


def test_random_encounters_box_origin_and_flat_box():
    out = expand("random-encounters", agents=6, box_m=[4.0, 4.0, 0.0], box_origin_m=[10, 0, 2])
    starts, goals = starts_goals(out)
    for points in (starts, goals):
        assert np.all(points[:, 2] == 2.0) and np.all((points[:, 0] >= 10) & (points[:, 0] <= 14))


def test_packing_bound():
    assert packing_bound([3.0, 0.0, 0.0], 1.0) == 4
    assert packing_bound([0.0, 0.0, 0.0], 1.0) == 1
    # it never rules out a packing that exists: the cubic and square grids
    assert packing_bound([4.0, 4.0, 2.0], 1.0) >= 5 * 5 * 3
    assert packing_bound([4.0, 4.0, 0.0], 1.0) >= 5 * 5
    assert packing_bound([6.0, 6.0, 2.0], 1.0) == math.floor(math.sqrt(2) * 7 * 7 * 3)


def test_box_too_small_is_rejected_before_sampling():
    issues = issues_of(document("random-encounters", agents=40, box_m=[1.0, 1.0, 1.0]))
    assert list(issues) == ["generator.box_m"]
    assert "cannot hold 40 robots 1 m apart" in issues["generator.box_m"] and "[1.0, 1.0, 1.0]" in issues["generator.box_m"]


def test_sampling_gives_up_after_the_bounded_tries():
    # 10 points 1 m apart in a flat 2 x 2 m square pass the packing bound (10) but do not exist
    # (the best spread of 10 points in that square is 0.84 m), so sampling must give up
    doc = document("random-encounters", agents=10, box_m=[2.0, 2.0, 0.0], max_tries=300)
    issues = issues_of(doc)
    assert list(issues) == ["generator.min_separation_m"]
    assert "after max_tries = 300" in issues["generator.min_separation_m"] and "box_m = [2.0, 2.0, 0.0]" in issues["generator.min_separation_m"]
    assert issues_of(doc) == issues  # deterministic


# --- obstacle field -------------------------------------------------------------------------


def test_obstacle_field_pillars_clear_the_starts_and_goals():
    out = expand("obstacle-field")
    starts, goals = starts_goals(out)
    pillars = out["obstacles"]
    assert [p["name"] for p in pillars] == [f"pillar-{k}" for k in range(1, 15)]
    for p in pillars:
        assert set(p) == {"name", "kind", "centre_m", "radius_m", "z_min_m", "z_max_m"}
        assert p["kind"] == "cylinder" and p["radius_m"] == 0.15 and p["z_min_m"] == 0.0 and p["z_max_m"] == 3.0
    centres = np.array([p["centre_m"] for p in pillars])
    assert np.all(np.abs(centres[:, 0]) < 4.0)  # between the start line and the goal line
    np.testing.assert_array_equal(starts[:, 0], -4.0)
    np.testing.assert_array_equal(goals[:, 0], 4.0)
    np.testing.assert_array_equal(starts[:, 1:], goals[:, 1:])
    np.testing.assert_allclose(starts[:, 1], [-2.25, -0.75, 0.75, 2.25])
    ends = np.vstack([starts, goals])[:, :2]
    gaps = np.linalg.norm(ends[:, None, :] - centres[None, :, :], axis=2) - 0.15
    assert gaps.min() >= 1.0
    # every lane has a pillar within half a metre of its line: the field is in the way
    lane_offsets = np.abs(starts[:, 1][:, None] - centres[None, :, 1])
    assert np.all(lane_offsets.min(axis=1) <= 0.5)


def test_obstacle_field_keeps_the_documents_obstacles_and_scales():
    doc = document("obstacle-field", agents=8, clearance_m=1.5, seed=4)
    doc["obstacles"] = [{"name": "floor", "kind": "ground", "z_m": 0.0}]
    out = expand_generator(doc)
    assert out["obstacles"][0]["name"] == "floor" and len(out["obstacles"]) > 14
    starts, goals = starts_goals(out)
    centres = np.array([p["centre_m"] for p in out["obstacles"][1:]])
    ends = np.vstack([starts, goals])[:, :2]
    assert (np.linalg.norm(ends[:, None, :] - centres[None, :, :], axis=2) - 0.15).min() >= 1.5
    assert centres[:, 1].max() > starts[:, 1].max() and centres[:, 1].min() < starts[:, 1].min()
    doc["obstacles"] = [{"name": "pillar-3", "kind": "sphere", "centre_m": [0, 0, 9], "radius_m": 0.1}]
    assert "obstacles" in issues_of(doc)
    assert "generator.length_m" in issues_of(document("obstacle-field", length_m=2.0))


# --- errors ---------------------------------------------------------------------------------


def test_fewer_than_two_robots():
    for n in (1, 0, -3):
        issues = issues_of(document("circle-swap", agents=n))
        assert issues["generator.agents"].startswith("need at least 2 robots")
    assert "generator.agents" in issues_of(document("random-encounters", agents=MAX_AGENTS + 1))


def test_unknown_kind_lists_the_known_ones():
    message = issues_of(document("spiral"))["generator.kind"]
    assert "'spiral'" in message and all(k in message for k in known_generators())
    doc = document("circle-swap")
    del doc["generator"]["kind"]
    assert "required" in issues_of(doc)["generator.kind"]


def test_bad_keys_and_values_all_reported_at_once():
    issues = issues_of(document("circle-swap", radius_m=-1.0, perturbation_m=-0.1, seed=-1, altitude_m="high", agents=2.0, spin=True))
    assert set(issues) == {"generator.radius_m", "generator.perturbation_m", "generator.seed", "generator.altitude_m", "generator.agents", "generator.spin"}
    assert "unknown key" in issues["generator.spin"] and "radius_m" in issues["generator.spin"]
    assert "> 0" in issues["generator.radius_m"] and "-1.0" in issues["generator.radius_m"]
    assert ">= 0" in issues["generator.perturbation_m"]
    assert "unknown key" in issues_of(document("three-close", agents=4))["generator.agents"]  # always three
    assert "generator.radius_m" in issues_of(document("three-close", radius_m=True))


def test_template_errors():
    issues = issues_of(document("circle-swap", template={"q": [1] * 12, "name": "x", "goal": [0] * 12, "colour": "red"}))
    assert set(issues) == {"agent_template.r", "agent_template.name", "agent_template.goal", "agent_template.colour"}
    assert all(k in issues["agent_template.colour"] for k in TEMPLATE_KEYS)
    doc = document("circle-swap")
    del doc["agent_template"]
    assert "agent_template" in issues_of(doc)
    doc = read_document("paper-uav")[0]
    doc["agent_template"] = dict(TEMPLATE)
    assert "agent_template" in issues_of(doc)  # a template without a generator


def test_generated_documents_list_no_agents():
    doc = document("circle-swap")
    doc["agents"] = [{"name": "extra"}]
    doc["generated"] = {"kind": "circle-swap"}
    assert {"agents", "generated"} <= set(issues_of(doc))


def test_layouts_closer_than_the_minimum_separation():
    message = issues_of(document("circle-swap", radius_m=0.5))["generator.min_separation_m"]
    assert "starts of uav" in message and "generator.radius_m" in message
    message = issues_of(document("obstacle-field", lane_spacing_m=0.5))["generator.min_separation_m"]
    assert "0.5 m apart" in message and "lane_spacing_m" in message
    expand("circle-swap", radius_m=0.5, min_separation_m=0.38)  # allowed when asked for


def test_source_label_in_errors():
    with pytest.raises(ConfigError) as info:
        expand_generator(document("circle-swap", agents=1), source="my.toml")
    assert str(info.value).startswith("my.toml: 1 error")


# --- paper-arms-links -----------------------------------------------------------------------


def _segment_distance(p1, q1, p2, q2):
    d1, d2, r = q1 - p1, q2 - p2, p2 - p1
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) > 1e-15:
        t = (r[0] * d2[1] - r[1] * d2[0]) / den
        u = (r[0] * d1[1] - r[1] * d1[0]) / den
        if 0 <= t <= 1 and 0 <= u <= 1:
            return 0.0

    def to_segment(p, a, b):
        ab = b - a
        t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0, 1)
        return np.linalg.norm(p - (a + t * ab))

    return min(to_segment(p1, p2, q2), to_segment(q1, p2, q2), to_segment(p2, p1, q1), to_segment(q2, p1, q1))


def test_paper_arms_links_links_cross_while_end_effectors_stay_apart():
    doc = tomllib.loads(resources.files("sdreapf.scenarios").joinpath("paper-arms-links.toml").read_text(encoding="utf-8"))
    assert "generator" not in doc
    paper = tomllib.loads(resources.files("sdreapf.scenarios").joinpath("paper-arms-2.toml").read_text(encoding="utf-8"))
    left, right = doc["agents"]
    assert doc["avoidance"]["responsible"] == ["right"] and "avoidance_entries" not in left
    arms = []
    for agent, original in zip((left, right), paper["agents"], strict=True):
        assert agent["model"] == "planar-arm" and agent["params"]["collision_geometry"] == "links"
        same = ("base_m", "elbow_sign", "gravity_treatment")
        assert {k: agent["params"][k] for k in same} == {k: original["params"][k] for k in same}  # the same arms
        assert set(agent["params"]) == {*same, "collision_geometry"}
        arms.append((PlanarArmParams(base_m=tuple(agent["params"]["base_m"])), np.array(agent["initial_state"][:2]), np.array(agent["goal"][:2])))
        assert agent["initial_state"][2:] == [0, 0] and agent["goal"][2:] == [0, 0]
    assert arms[0][0].link_lengths_m == (0.5, 0.5) and arms[0][0].masses_kg == (5.0, 5.0)
    link_gap, tip_gap = [], []
    for s in np.linspace(0, 1, 401):  # the straight joint-space path, both arms on the same clock
        (pl, ql), (pr, qr) = [(params, start + s * (goal - start)) for params, start, goal in arms]
        a, b = link_points(pl, ql), link_points(pr, qr)
        link_gap.append(min(_segment_distance(a[i], a[i + 1], b[j], b[j + 1]) for i in range(2) for j in range(2)))
        tip_gap.append(np.linalg.norm(a[2] - b[2]))
    link_gap, tip_gap = np.array(link_gap), np.array(tip_gap)
    assert link_gap[0] > 0.4 and link_gap[-1] > 0.4  # clearly apart at start and goal
    assert np.count_nonzero(link_gap == 0.0) > 100  # the links cross over a good part of the path
    assert tip_gap.min() > 0.1  # the end-effectors never do (in fact > 0.76 m)


def test_overrides_address_the_generated_robots_by_index_and_name():
    from sdreapf.config.scenario import load_scenario

    base = load_scenario("circle-swap", ["generator.agents=4"])
    goal = [0.5, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    changed = load_scenario("circle-swap", ["agents.uav3.goal=" + str(goal), "generator.agents=4", "agents.0.r=[1, 1, 1, 2, 2, 2]"])
    assert len(changed.agents) == 4 and list(changed.agents[2].goal) == goal
    assert list(changed.agents[0].r) == [1, 1, 1, 2, 2, 2]
    for a, b in zip(base.agents, changed.agents, strict=True):  # nothing else moved
        if a.name not in ("uav1", "uav3"):
            assert a == b
    with pytest.raises(ConfigError, match="agents.uav9"):
        load_scenario("circle-swap", ["generator.agents=4", "agents.uav9.goal=[0]"])
