"""Responsibility rules: who yields, hysteresis, three robots close at once, bad names."""

import math

import numpy as np
import pytest

from sdreapf.avoidance.measure import SceneBuilder
from sdreapf.avoidance.responsibility import FartherYieldsRule, PriorityRule, make_rule
from sdreapf.errors import InputError
from sdreapf.models.geometry import SphereAtPoint


class _Point:
    def collision_point(self, x):
        return x[:2]


def _scene(rule, goals):
    n = len(goals)
    b = SceneBuilder([f"r{i}" for i in range(n)], [_Point()] * n, [SphereAtPoint()] * n, np.array(goals, dtype=float), [], rule, "surface", 0.01)
    b.reset()
    return b


def test_static_rule_is_the_paper_list():
    rule = make_rule("static", ["a", "b", "c"], responsible=["b"])
    b = _scene(rule, [[0, 0], [1, 0], [2, 0]])
    sc = b.measure(0, 0.0, [np.array([0.0, 0]), np.array([1.0, 0]), np.array([3.0, 0])])
    np.testing.assert_array_equal(sc.yields, [[0, 0, 0], [1, 0, 1], [0, 0, 0]])


def test_priority_lower_rank_yields_only_when_close():
    rule = make_rule("priority", ["a", "b", "c"], order=["c", "a"], range_m=1.5, hysteresis_m=0.2)
    b = _scene(rule, [[0, 0], [0, 0], [0, 0]])
    # a-b close (1 m), b-c far (5 m), a-c far
    sc = b.measure(0, 0.0, [np.array([0.0, 0]), np.array([1.0, 0]), np.array([6.0, 0])])
    # ranks: c = 0, a = 1, b = 2 (unnamed robots come last)
    np.testing.assert_array_equal(sc.yields, [[0, 0, 0], [1, 0, 0], [0, 0, 0]])
    # hysteresis: at 1.6 m (above range, below range + h) the pair stays close
    sc = b.measure(1, 0.01, [np.array([0.0, 0]), np.array([1.6, 0]), np.array([6.0, 0])])
    assert sc.yields[1, 0]
    sc = b.measure(2, 0.02, [np.array([0.0, 0]), np.array([1.8, 0]), np.array([6.0, 0])])
    assert not sc.yields.any()


def test_farther_from_goal_yields_with_hysteresis():
    rule = FartherYieldsRule(range_m=math.inf, hysteresis_m=0.1)
    b = _scene(rule, [[0.0, 0.0], [0.0, 0.0]])
    sc = b.measure(0, 0.0, [np.array([1.0, 0]), np.array([0.0, 1.05])])  # robot 1 is farther
    np.testing.assert_array_equal(sc.yields, [[0, 0], [1, 0]])
    # robot 0 becomes farther by 0.05 < h: the assignment is held
    sc = b.measure(1, 0.01, [np.array([1.1, 0]), np.array([0.0, 1.05])])
    np.testing.assert_array_equal(sc.yields, [[0, 0], [1, 0]])
    # by 0.15 > h: it switches
    sc = b.measure(2, 0.02, [np.array([1.2, 0]), np.array([0.0, 1.05])])
    np.testing.assert_array_equal(sc.yields, [[0, 1], [0, 0]])


@pytest.mark.parametrize("rule_name", ["priority", "farther-yields"])
def test_three_close_robots_get_a_strict_order(rule_name):
    rule = make_rule(rule_name, ["a", "b", "c"], order=["a", "b", "c"])
    b = _scene(rule, [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    sc = b.measure(0, 0.0, [np.array([0.3, 0]), np.array([0.0, 0.5]), np.array([-0.7, 0])])
    Y = sc.yields
    assert not np.any(Y & Y.T)  # never both
    assert np.all((Y | Y.T) == ~np.eye(3, dtype=bool))  # every pair decided
    assert sorted(Y.sum(axis=1)) == [0, 1, 2]  # one robot yields to nobody, one to one, one to both


def test_unknown_names_and_rules_are_errors():
    with pytest.raises(InputError, match=r"responsibility.order.0"):
        make_rule("priority", ["a", "b"], order=["z"])
    with pytest.raises(InputError, match=r"avoidance.responsible.1"):
        make_rule("static", ["a", "b"], responsible=["a", "q"])
    with pytest.raises(InputError, match="unknown rule"):
        make_rule("coin-flip", ["a", "b"])
    with pytest.raises(InputError, match="twice"):
        make_rule("priority", ["a", "b"], order=["a", "a"])
    with pytest.raises(InputError, match="range_m"):
        PriorityRule([0, 1], range_m=-1.0)
