"""APFForceGroup: the APF-force robots of one nominal SDRE kind stepped together (one SDRE group, compiled team force).

Its reference twin is the per-robot path (each robot's APFForceController stepped by a PerRobot
policy, as the method makes them one at a time): every recorded series and every report of a
group run must equal the per-robot run's, bit for bit, including runs whose nominal SDREs decline
warm solves, hold gains or stop the run, runs with obstacles, and samples where a point reader fails.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.config.scenario import build, load_scenario
from sdreapf.control import apf_force
from sdreapf.control.apf_force import APFForceController, APFForceGroup, group_key, grouped
from sdreapf.control.group import PerRobot
from sdreapf.control.limits import InputLimits, LimitedController
from sdreapf.control.registry import METHODS
from sdreapf.control.sdre_group import SDREGroup
from sdreapf.errors import InputError, RiccatiError, RiccatiFailure

from .helpers import assert_same_run, without_team_readers

needs_numba = pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")


def _built(monkeypatch, name, overrides, *, together, team_readers=True):
    """The scenario flown by apf-force: its robots in APF-force groups (``together``), or each on its own PerRobot policy (the reference).

    ``team_readers=False``: the groups read each robot's point dynamics with its own reader (what a test that breaks one reader needs).
    """
    method = METHODS["apf-force"]  # the method groups its robots; without its ``together`` each stays on its PerRobot
    chosen = method if together else dataclasses.replace(method, together=None)
    if not team_readers:
        chosen = dataclasses.replace(chosen, factory=without_team_readers(method.factory))
    with monkeypatch.context() as m:
        m.setitem(METHODS, "apf-force", chosen)
        return build(load_scenario(name, ["controller.kind=apf-force", *overrides]))


def _pair(monkeypatch, name, overrides, *, team_readers=True):
    ours = _built(monkeypatch, name, overrides, together=True, team_readers=team_readers)
    theirs = _built(monkeypatch, name, overrides, together=False, team_readers=team_readers)
    assert all(type(a.policy) is PerRobot for a in theirs.agents)
    return ours, theirs


def _groups(built):
    return list({id(a.policy): a.policy for a in built.agents if isinstance(a.policy, APFForceGroup)}.values())


@needs_numba
@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("random-encounters", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=1.0"]),
        ("random-encounters", ["generator.agents=16", "realism.profile=ideal", "simulation.t_final_s=0.5"]),
        ("circle-swap", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=3.0"]),
        ("random-encounters", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=1.5", "controller.nominal_avoidance=true"]),
        ("obstacle-field", ["simulation.t_final_s=0.5"]),  # the obstacles' demands between the pairs' and the cap
    ],
)
def test_a_group_run_is_the_per_robot_run_bit_for_bit(monkeypatch, name, overrides):
    ours_built, theirs_built = _pair(monkeypatch, name, overrides)
    groups = _groups(ours_built)
    assert len(groups) == 1 and groups[0].controllers == tuple(a.controller for a in ours_built.agents)
    assert all(isinstance(a.controller, APFForceController) for a in ours_built.agents)  # goals, channels, reports stay the controller's
    calls = []
    team_add_inputs = apf_force._kernels.team_add_inputs

    def counting(members, *args):
        calls.append(len(members))
        team_add_inputs(members, *args)

    monkeypatch.setattr(apf_force._kernels, "team_add_inputs", counting)
    # the group's own step at every sample (it counts the Python path's calls; tests/test_segment.py compares the fused samples to it)
    ours, theirs = ours_built.simulate(fused=False), theirs_built.simulate()
    assert ours.status.value == "completed", ours.message
    assert_same_run(ours, theirs)
    assert calls and sum(calls) == sum(a.report.counts["active_samples"] for a in ours.agents) > 0  # every push went through the team call


def _failing_continuations(built, fail_every):
    """Every robot's solver raises at each ``fail_every``-th continuation after a declined warm solve (the same calls on either path)."""
    for a in built.agents:
        solver = a.controller.nominal.solver
        continuation = solver.continue_after_compiled_failure
        count = [0]

        def failing(A, B, Q, R, continuation=continuation, count=count):
            count[0] += 1
            if count[0] % fail_every == 0:
                raise RiccatiError(RiccatiFailure.SOLVER_FAILED, "injected by the test")
            return continuation(A, B, Q, R)

        solver.continue_after_compiled_failure = failing


@needs_numba
@pytest.mark.parametrize(("policy", "fail_every"), [("hold", 2), ("stop", 3)])
def test_declined_solves_held_gains_and_a_stopping_failure_match_the_per_robot_path(monkeypatch, policy, fail_every):
    # the APF term in the nominal SDREs' Q makes warm solves decline in the encounters: their continuation runs in the group too
    overrides = [
        "generator.agents=8",
        "realism.profile=ideal",
        "simulation.t_final_s=2.0",
        "controller.nominal_avoidance=true",
        f"simulation.failure_policy={policy}",
    ]
    ours_built, theirs_built = _pair(monkeypatch, "random-encounters", overrides)
    _failing_continuations(ours_built, fail_every)
    _failing_continuations(theirs_built, fail_every)
    ours, theirs = ours_built.simulate(), theirs_built.simulate()
    assert_same_run(ours, theirs)
    if policy == "hold":
        assert ours.status.value == "completed" and sum(a.report.counts["held_gains"] for a in ours.agents) > 0
    else:
        assert ours.status.value == "riccati_failure", ours.message
        assert sum(a.report.counts["active_samples"] for a in ours.agents) > 0


@needs_numba
@pytest.mark.parametrize("defect", ["raises", "nan"])
def test_a_failing_point_reader_ends_the_run_as_on_the_per_robot_path(monkeypatch, defect):
    overrides = ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=1.0"]
    ours_built, theirs_built = _pair(monkeypatch, "random-encounters", overrides, team_readers=False)  # the broken reader is read in both
    for built in (ours_built, theirs_built):
        victim = built.agents[5].controller
        read = victim.point
        count = [0]

        def defective(x, read=read, count=count):
            count[0] += 1
            out = read(x)
            if count[0] < 300:
                return out
            if defect == "raises":
                raise FloatingPointError("injected by the test")
            return dataclasses.replace(out, Bp=np.full_like(out.Bp, np.nan))

        victim.point = defective
    ours, theirs = ours_built.simulate(), theirs_built.simulate()
    assert_same_run(ours, theirs)
    assert ours.status.value == "numerical_failure" and ours_built.agents[5].name in ours.message, ours.message


@needs_numba
def test_only_unwrapped_compiled_apf_force_controllers_with_a_grouped_nominal_are_grouped(monkeypatch):
    built = _built(monkeypatch, "random-encounters", ["generator.agents=3", "simulation.t_final_s=0.01"], together=True)
    first, second, third = (a.controller for a in built.agents)
    assert group_key(first, first.nominal) is not None and group_key(first, second.nominal) is None  # the key is its own nominal's
    twin = APFForceController(first.nominal, first.model, first.params, first.obstacles, first.point, compiled=False)
    assert group_key(twin, first.nominal) is None  # the numpy reference twin steps alone
    wrapped = LimitedController(second, InputLimits(np.full(6, -1e3), np.full(6, 1e3)))
    pairs = (
        (first, PerRobot(first, math.inf, group_key=group_key(first, first.nominal))),
        (wrapped, PerRobot(wrapped, math.inf)),
        (third, PerRobot(third, math.inf, group_key=group_key(third, third.nominal))),
    )
    out = grouped(pairs)
    assert isinstance(out[0][1], APFForceGroup) and out[0][1] is out[2][1] and out[0][1].controllers == (first, third)
    assert out[1] == pairs[1]
    assert out[0][1].range_m == math.inf and out[0][1].kind == "apf-force"
    with pytest.raises(InputError):
        APFForceGroup([])
    with pytest.raises(InputError):
        APFForceGroup([twin])
    plain = _built(monkeypatch, "random-encounters", ["generator.agents=2", "simulation.t_final_s=0.01", "solver.method=scipy"], together=True)
    assert all(type(a.policy) is PerRobot for a in plain.agents)  # a nominal without the compiled step: no key, per robot
    assert not any(isinstance(a.policy, SDREGroup) for a in plain.agents)
