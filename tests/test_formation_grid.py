"""The ``formation-grid`` generator and scenario: a square grid whose neighbouring rows exchange places (config/generators.py)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from sdreapf.config.catalog import builtin_scenarios
from sdreapf.config.generators import expand_generator, grid_row_targets, grid_rows
from sdreapf.config.scenario import build, load_scenario
from sdreapf.errors import ConfigError
from sdreapf.sim.simulate import cull_range, simulate

TEMPLATE = {
    "model": "hexarotor",
    "plant": "hover",
    "q": [1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0],
    "avoidance_entries": [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0],
    "r": [0.01, 0.01, 0.01, 1, 1, 1],
}
CONTACT_M = 2 * 0.325
"""Centre distance at which two of the team scenarios' hexarotors touch (protective spheres of 0.325 m)."""


def grid(**keys):
    doc = {"name": "t", "simulation": {"t_final_s": 1.0}, "generator": {"kind": "formation-grid", **keys}, "agent_template": copy.deepcopy(TEMPLATE)}
    return expand_generator(doc)


def starts_goals(doc):
    return np.array([a["initial_point"] for a in doc["agents"]]), np.array([a["goal_point"] for a in doc["agents"]])


def issues_of(**keys):
    with pytest.raises(ConfigError) as info:
        grid(**keys)
    return {i.path: i.message for i in info.value.issues}


def nearest_gap(points):
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


@pytest.mark.parametrize(("n", "side", "rows"), [(3, 2, 2), (4, 2, 2), (7, 3, 3), (9, 3, 3), (10, 4, 3), (16, 4, 4), (1089, 33, 33), (1090, 34, 33)])
def test_side_and_rows(n, side, rows):
    assert grid_rows(n) == (side, rows)
    assert side == math.ceil(math.sqrt(n)) and side * (rows - 1) < n <= side * rows


def test_row_permutation_swaps_pairs_and_rotates_an_odd_last_three():
    assert grid_row_targets(2) == [1, 0]
    assert grid_row_targets(3) == [1, 2, 0]
    assert grid_row_targets(4) == [1, 0, 3, 2]
    assert grid_row_targets(5) == [1, 0, 3, 4, 2]
    for rows in range(2, 40):
        target = grid_row_targets(rows)
        assert sorted(target) == list(range(rows)) and all(target[r] != r for r in range(rows))  # every row moves
        assert max(abs(target[r] - r) for r in range(rows)) <= 2  # no robot crosses more than two rows


@pytest.mark.parametrize("n", [4, 9, 16])
def test_starts_are_a_centred_grid_spacing_apart(n):
    out = grid(agents=n)
    starts, _ = starts_goals(out)
    side = math.isqrt(n)
    d = 2.0
    expected = [[(c - (side - 1) / 2) * d, (r - (side - 1) / 2) * d, 1.0] for r in range(side) for c in range(side)]
    np.testing.assert_allclose(starts, expected, atol=1e-12)
    np.testing.assert_allclose(nearest_gap(starts), d, atol=1e-12)  # every robot has a neighbour exactly d away
    np.testing.assert_allclose(starts.mean(axis=0), [0, 0, 1], atol=1e-12)
    assert out["generated"] == {
        "kind": "formation-grid",
        "agents": n,
        "spacing_m": 2.0,
        "offset_m": 0.5,
        "altitude_m": 1.0,
        "perturbation_m": 0.0,
        "seed": 0,
        "min_separation_m": 1.0,
    }


@pytest.mark.parametrize("n", [4, 9, 16])
def test_goals_exchange_rows_with_the_sideways_offset(n):
    starts, goals = starts_goals(grid(agents=n))
    side = math.isqrt(n)
    d, a = 2.0, 0.5
    ys = (np.arange(side) - (side - 1) / 2) * d
    target = grid_row_targets(side)
    for k in range(n):
        r, c = divmod(k, side)
        sign = 1.0 if target[r] > r else -1.0
        np.testing.assert_allclose(goals[k], [starts[k, 0] + sign * a, ys[target[r]], 1.0], atol=1e-12)
    # goals keep the spacing: d along a row, at least d across rows; every goal is a different place
    assert nearest_gap(goals).min() == pytest.approx(d)
    travel = np.linalg.norm(goals - starts, axis=1)
    crossed = np.abs(goals[:, 1] - starts[:, 1]) / d
    np.testing.assert_allclose(travel, np.sqrt((crossed * d) ** 2 + a**2), atol=1e-12)
    assert set(np.round(crossed).astype(int)) <= {1, 2} and travel.max() < 4.1  # a few metres: sqrt(d^2 + a^2) or sqrt(4 d^2 + a^2)


def straight_approach(starts, goals, steps=4001):
    """Per robot, the closest centre distance to any other robot when all fly straight at a common pace s in [0, 1]."""
    s = np.linspace(0.0, 1.0, steps)[:, None, None]
    paths = starts[None] + s * (goals - starts)[None]  # (S, N, 3)
    d = np.linalg.norm(paths[:, :, None, :] - paths[:, None, :, :], axis=3)
    d[:, np.arange(len(starts)), np.arange(len(starts))] = np.inf
    return d.min(axis=(0, 2))


@pytest.mark.parametrize("n", [4, 9, 16])
def test_every_robot_meets_a_neighbour_on_its_way(n):
    """Straight at a common pace every robot comes within half the spacing of another one (the starts are a full spacing apart)."""
    starts, goals = starts_goals(grid(agents=n))
    closest = straight_approach(starts, goals)
    assert np.all(closest < 0.5 * 2.0)
    d, a = 2.0, 0.5
    if n in (4, 16):  # rows swap in pairs: partners fly opposite headings that pass at a d / sqrt(a^2 + d^2), inside contact
        np.testing.assert_allclose(closest, a * d / math.hypot(a, d), rtol=1e-5)
        assert closest.max() < CONTACT_M


def test_a_partly_filled_last_row_and_odd_rows():
    starts, goals = starts_goals(grid(agents=10))  # side 4, rows 3 (they rotate): 4 + 4 + 2
    np.testing.assert_allclose(starts[8:, :2], [[-3.0, 2.0], [-1.0, 2.0]], atol=1e-12)
    assert nearest_gap(starts).min() == pytest.approx(2.0) and nearest_gap(goals).min() == pytest.approx(2.0)
    # the columns the last row fills meet on the way; in the others (2, 3) the rotating rows fly to places nobody leaves
    meets = straight_approach(starts, goals) < 1.0
    assert meets.tolist() == [True, True, False, False, True, True, False, False, True, True]


def test_options_scale_the_layout():
    out = grid(agents=9, spacing_m=3.0, altitude_m=2.5)
    starts, goals = starts_goals(out)
    assert out["generated"]["offset_m"] == 0.75  # the default follows the spacing: d / 4
    assert nearest_gap(starts).min() == pytest.approx(3.0) and np.all(starts[:, 2] == 2.5) and np.all(goals[:, 2] == 2.5)
    starts, goals = starts_goals(grid(agents=4, offset_m=0.0))
    np.testing.assert_array_equal(goals[:, 0], starts[:, 0])  # straight across: head-on
    base = starts_goals(grid(agents=16))
    moved = starts_goals(grid(agents=16, perturbation_m=0.01, seed=4))
    offsets = np.concatenate([moved[0] - base[0], moved[1] - base[1]])
    assert 0.0 < np.abs(offsets).max() < 0.06
    np.testing.assert_array_equal(moved[0], starts_goals(grid(agents=16, perturbation_m=0.01, seed=4))[0])


def test_bad_options_name_the_field_and_value():
    issues = issues_of(agents=2, spacing_m=-1.0, offset_m=-0.1, altitude_m="high", perturbation_m=-1.0, seed=-2, shape="hex")
    assert set(issues) == {
        "generator.agents",
        "generator.spacing_m",
        "generator.offset_m",
        "generator.altitude_m",
        "generator.perturbation_m",
        "generator.seed",
        "generator.shape",
    }
    assert issues["generator.agents"].startswith("need at least 3 robots") and "(got 2)" in issues["generator.agents"]
    assert "> 0" in issues["generator.spacing_m"] and "-1.0" in issues["generator.spacing_m"]
    assert ">= 0" in issues["generator.offset_m"] and "-0.1" in issues["generator.offset_m"]
    assert "unknown key" in issues["generator.shape"] and "spacing_m" in issues["generator.shape"] and "offset_m" in issues["generator.shape"]
    assert "whole number" in issues_of(agents=9.0)["generator.agents"]
    assert "<=" in issues_of(agents=10_001)["generator.agents"]
    assert "finite number" in issues_of(spacing_m=float("nan"))["generator.spacing_m"]
    assert "finite number" in issues_of(spacing_m=True)["generator.spacing_m"]
    message = issues_of(agents=9, spacing_m=0.5)["generator.min_separation_m"]  # closer than the default 1 m
    assert "0.5 m apart" in message and "generator.spacing_m" in message
    grid(agents=9, spacing_m=0.5, min_separation_m=0.5)  # allowed when asked for


def test_the_shipped_scenario_is_listed_and_is_the_team_set_up():
    assert "formation-grid" in builtin_scenarios()
    scenario = load_scenario("formation-grid", ["generator.agents=16"])
    assert scenario.generated["agents"] == 16 and scenario.generated["spacing_m"] == 2.0
    assert scenario.simulation.t_final_s == 10.0
    circle = load_scenario("circle-swap", ["generator.agents=16"])
    assert scenario.avoidance == circle.avoidance and scenario.responsibility == circle.responsibility and scenario.solver == circle.solver
    for mine, theirs in zip(scenario.agents, circle.agents, strict=True):  # the team scenarios' hexarotors
        assert (mine.model, mine.plant, mine.q, mine.r, mine.avoidance_entries) == (theirs.model, theirs.plant, theirs.q, theirs.r, theirs.avoidance_entries)
    built = build(scenario)
    assert not built.realism.active  # the ideal profile (the scenario file says why)
    assert built.world.rule.name == "farther-yields" and built.world.rule.range_m == pytest.approx(1.5 + 0.05)  # the range and its hysteresis
    realistic = build(load_scenario("formation-grid", ["generator.agents=9", "realism.profile=realistic"]))  # physical rotors when asked
    assert realistic.realism.profile == "realistic" and all(agent.kind.actuator_model is not None for agent in realistic.agents)


def test_the_loop_culls_and_culling_changes_nothing():
    """16 robots for 30 ms: pairs beyond the rule's range are not measured, and the trajectories are those of the full scene."""
    overrides = ["generator.agents=16", "simulation.t_final_s=0.03"]
    runs = {}
    for cull in (False, True):
        built = build(load_scenario("formation-grid", overrides))
        runs[cull] = simulate(built.agents, built.config, world=built.world, cull=cull)
    assert cull_range(built.agents, built.world.rule) == pytest.approx(1.5 + 0.05)
    full, culled = runs[False], runs[True]
    assert math.isinf(full.cull_range_m) and culled.cull_range_m == pytest.approx(1.55)
    for a, b in zip(full.agents, culled.agents, strict=True):
        np.testing.assert_allclose(b.states, a.states, rtol=0, atol=1e-12)
    # the culled loop had pairs to skip: diagonal neighbours (2 sqrt(2) m between centres) start beyond the range
    assert np.any(full.distances[0] > culled.cull_range_m) and np.any(full.distances[0] < culled.cull_range_m)
