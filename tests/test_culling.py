"""Neighbour culling: the scene measures only pairs within range, and nothing a controller reads changes."""

import math

import numpy as np
import pytest

from sdreapf.avoidance.measure import SceneBuilder
from sdreapf.avoidance.responsibility import FartherYieldsRule, PriorityRule, StaticRule
from sdreapf.config.scenario import build, load_scenario
from sdreapf.models.geometry import SphereAtPoint
from sdreapf.sim.simulate import cull_range, simulate
from sdreapf.sim.termination import collision_event


class _Point:
    def collision_point(self, x):
        return x[:3]


def _pair(rule_factory, n, radii, kind, cull):
    goals = np.random.default_rng(5).uniform(-4, 4, size=(n, 3))
    geometries = [SphereAtPoint(r) for r in radii]
    rule = rule_factory()
    builder = SceneBuilder([f"r{i}" for i in range(n)], [_Point()] * n, geometries, goals, [], rule, kind, 0.01, cull_range_m=cull, margin_m=0.05)
    builder.reset()
    return builder


@pytest.mark.parametrize("kind", ["surface", "centre"])
@pytest.mark.parametrize("which", ["farther-yields", "priority"])
def test_culled_scene_gives_what_controllers_read_bit_for_bit(kind, which):
    """Random walkers in a box: pairs keep entering and leaving the range; every read of a controller matches."""
    n = 24
    radii = np.random.default_rng(1).uniform(0.1, 0.4, size=n)
    if which == "farther-yields":

        def rule():
            return FartherYieldsRule(range_m=1.0, hysteresis_m=0.2)
    else:
        order = np.random.default_rng(2).permutation(n)

        def rule():
            return PriorityRule(list(order), range_m=1.0, hysteresis_m=0.2)

    full = _pair(rule, n, radii, kind, math.inf)
    culled = _pair(rule, n, radii, kind, rule().range_m)
    assert culled.culled and not full.culled
    rng = np.random.default_rng(3)
    x = rng.uniform(-3, 3, size=(n, 3))
    v = rng.normal(scale=1.0, size=(n, 3))
    entered = left = 0
    was_near = None
    for k in range(300):
        v += rng.normal(scale=0.5, size=(n, 3))
        x = np.clip(x + 0.02 * v, -3, 3)
        states = [row.copy() for row in x]
        a, b = full.measure(k, k * 0.01, states), culled.measure(k, k * 0.01, states)
        np.testing.assert_array_equal(a.yields, b.yields)
        np.testing.assert_array_equal(a.nearest, b.nearest)
        np.testing.assert_array_equal(a.nearest_partner, b.nearest_partner)
        np.testing.assert_array_equal(a.nearest_closing, b.nearest_closing)
        assert a.closest_pair() == b.closest_pair()
        assert collision_event(a, 0.05) == collision_event(b, 0.05)
        # measured entries are exact, the others inf; every pair within range is measured
        measured = np.isfinite(b.avoidance)
        np.testing.assert_array_equal(b.avoidance[measured], a.avoidance[measured])
        np.testing.assert_array_equal(b.closing[measured], a.closing[measured])
        assert np.all(a.avoidance[~measured] >= culled.rule.range_m)
        near = a.avoidance < culled.rule.range_m
        if was_near is not None:
            entered += int(np.sum(near & ~was_near))
            left += int(np.sum(~near & was_near))
        was_near = near
    assert entered > 20 and left > 20  # the walk really moves pairs across the range


def test_culling_changes_no_trajectory_of_a_team():
    """Six hexarotors swap a 2 m circle (velocity term on): culled against full, pairs enter and leave the range."""
    overrides = [
        "generator.agents=6",
        "generator.perturbation_m=0.02",
        "simulation.t_final_s=2.5",
        "simulation.dt_s=0.002",
        "avoidance.velocity_gain_s_per_m=0.5",
        "realism.profile=ideal",  # the layout is made for the ideal dynamics: pairs come within range and leave
    ]
    runs = {}
    for cull in (False, True):
        built = build(load_scenario("circle-swap", overrides))
        runs[cull] = simulate(built.agents, built.config, world=built.world, cull=cull)
    full, culled = runs[False], runs[True]
    assert math.isinf(full.cull_range_m) and culled.cull_range_m == pytest.approx(1.55)
    worst = max(float(np.abs(a.states - b.states).max()) for a, b in zip(full.agents, culled.agents, strict=True))
    assert worst <= 1e-12
    for a, b in zip(full.agents, culled.agents, strict=True):
        np.testing.assert_allclose(b.channels, a.channels, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(full.yields, culled.yields)
    np.testing.assert_allclose(culled.distances, full.distances, rtol=0, atol=1e-12)  # the record is every pair either way
    # the scenario exercises culling: some pair starts out of range, comes within it, and leaves again
    near = full.distances < culled.cull_range_m
    crossings = np.abs(np.diff(near.astype(int), axis=0)).sum(axis=0)
    assert np.any(~near[0] & (crossings >= 2))
    assert np.any(full.yields != 0)


def test_cull_range_comes_from_the_rule_and_the_controllers():
    built = build(load_scenario("circle-swap", ["generator.agents=3", "simulation.t_final_s=0.01"]))
    assert cull_range(built.agents, built.world.rule) == pytest.approx(1.5 + 0.05)
    assert math.isinf(cull_range(built.agents, StaticRule([0], 3)))  # a responsible robot measures every other one
    assert cull_range(built.agents, StaticRule([], 3)) == 0.0

    import dataclasses

    from sdreapf.control.group import PerRobot

    first = built.agents[0]

    def team(policy):
        # the others on their own per-robot policies of the rule's reach (built, they share one group policy)
        others = [dataclasses.replace(a, policy=PerRobot(a.controller, 0.0)) for a in built.agents[1:]]
        return [dataclasses.replace(first, policy=policy), *others]

    assert cull_range(team(PerRobot(first.controller, range_m=4.0)), built.world.rule) == 4.0
    assert math.isinf(cull_range(team(PerRobot(first.controller)), built.world.rule))  # a policy that does not say how far it looks sees every pair
    assert math.isinf(cull_range(team(None), built.world.rule))  # nor does a robot without a policy


def test_non_sphere_geometries_are_never_culled():
    from sdreapf.models.geometry import Capsules

    capsule = Capsules(chain=lambda x: np.array([np.zeros(3), x[:3]]), link_radius_m=0.05, tip_radius_m=0.1)
    b = SceneBuilder(["a", "b"], [_Point()] * 2, [capsule] * 2, np.zeros((2, 3)), [], FartherYieldsRule(1.0, 0.1), "surface", 0.01, cull_range_m=1.1)
    assert not b.culled and not b.scene.culled
