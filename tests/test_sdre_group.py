"""SDREGroup: the SDRE robots of one kind stepped by one compiled call per sample.

Its reference twin is the per-robot path (each robot's SDREController stepped by a PerRobot
policy): every recorded series and every report of a group run must equal the per-robot run's,
bit for bit, including runs with declined warm solves, held gains, a failure that stops the run,
and solvers that lay out their warm state anew mid-run.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.config.scenario import build, load_scenario
from sdreapf.control.group import PerRobot
from sdreapf.control.limits import InputLimits, LimitedController
from sdreapf.control.sdre import SDREController
from sdreapf.control.sdre_group import SDREGroup, grouped
from sdreapf.errors import InputError, RiccatiError, RiccatiFailure
from sdreapf.riccati import compiled

from .helpers import assert_same_run

needs_numba = pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")


def _pair(name, overrides):
    """The scenario built twice: as built (SDRE groups) and with every robot on its own PerRobot policy."""
    grouped_run = build(load_scenario(name, overrides))
    reference = build(load_scenario(name, overrides))
    agents = [dataclasses.replace(a, policy=PerRobot(a.controller, a.policy.range_m)) for a in reference.agents]
    return grouped_run, dataclasses.replace(reference, agents=type(reference.agents)(agents))


def _groups(built):
    return list({id(a.policy): a.policy for a in built.agents if isinstance(a.policy, SDREGroup)}.values())


@needs_numba
@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("paper-uav", ["simulation.t_final_s=1.0"]),
        ("paper-arms-2", ["simulation.t_final_s=1.0"]),
        ("circle-swap", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=4.5"]),
        ("circle-swap", ["generator.agents=32", "realism.profile=ideal", "simulation.t_final_s=1.5"]),
        ("paper-uav-realistic", ["simulation.t_final_s=0.5"]),  # sensed states, a control period, actuators
        ("obstacle-field", ["simulation.t_final_s=0.5"]),  # the obstacle term: two terms per weight
    ],
)
def test_a_group_run_is_the_per_robot_run_bit_for_bit(name, overrides):
    group_built, reference = _pair(name, overrides)
    groups = _groups(group_built)
    assert len(groups) == 1 and len(groups[0].controllers) == len(group_built.agents)  # one kind: one group, one call per sample
    assert all(isinstance(a.controller, SDREController) for a in group_built.agents)  # reports, channels and goals stay the controller's
    calls = []
    step = groups[0]._step

    def counting(members, *args):
        calls.append(len(members))
        step(members, *args)

    groups[0]._step = counting
    ours, theirs = group_built.simulate(), reference.simulate()
    assert ours.status.value == "completed", ours.message
    assert_same_run(ours, theirs)
    assert calls and sum(calls) >= 0.9 * len(group_built.agents) * len(calls)  # the compiled group call stepped (nearly) every robot
    if "generator.agents=8" in overrides:  # the encounter makes warm solves decline: the continuation ran in the group too
        methods = [a.report.breakdown["methods"] for a in ours.agents]
        assert sum(m.get("hamiltonian-sign", 0) for m in methods) > len(ours.agents), methods


def _declining(every, relayout, decline_log):
    """Per robot: its c-th compiled attempt is declined when c % every == 0 (and its solver made to lay out new arrays)."""
    counts: dict[int, int] = {}

    def declined(k, solver):
        counts[k] = counts.get(k, 0) + 1
        if counts[k] % every:
            return False
        decline_log.append(k)
        if relayout:
            solver._compiled._layout = None  # the continuation's cold start allocates new warm-state arrays
        return True

    return declined


def _inject(built, per_robot, every, relayout, fail_every):
    """The same declines and failed continuations on either path; returns the log of declines."""
    log: list[int] = []
    declined = _declining(every, relayout, log)
    controllers = [a.controller for a in built.agents]
    for k, c in enumerate(controllers):
        continuation = c.solver.continue_after_compiled_failure
        count = [0]

        def failing(A, B, Q, R, continuation=continuation, count=count):
            count[0] += 1
            if fail_every and count[0] % fail_every == 0:
                raise RiccatiError(RiccatiFailure.SOLVER_FAILED, "injected by the test")
            return continuation(A, B, Q, R)

        c.solver.continue_after_compiled_failure = failing
        if per_robot:
            kernel = c._kernel

            def call(*args, kernel=kernel, k=k, solver=c.solver):
                return compiled.FAILED if declined(k, solver) else kernel(*args)

            c._kernel = call
    if not per_robot:
        (group,) = _groups(built)
        step = group._step
        solvers = [c.solver for c in controllers]

        def group_call(members, *args):
            codes = args[-1]
            kept = [k for k in members.tolist() if not declined(k, solvers[k])]
            step(np.array(kept, dtype=np.int64), *args)
            for k in set(members.tolist()) - set(kept):
                codes[k] = compiled.FAILED

        group._step = group_call
    return log


@needs_numba
@pytest.mark.parametrize(
    ("policy", "relayout", "fail_every"),
    [("hold", False, 2), ("hold", True, 3), ("stop", False, 4), ("stop", True, 0)],
)
def test_declines_held_gains_failures_and_new_layouts_match_the_per_robot_path(policy, relayout, fail_every):
    overrides = ["simulation.t_final_s=0.4", f"simulation.failure_policy={policy}"]
    group_built, reference = _pair("paper-uav", overrides)
    logs = [_inject(reference, True, 5, relayout, fail_every), _inject(group_built, False, 5, relayout, fail_every)]
    (group,) = _groups(group_built)
    adoptions = []
    adopt = group._adopt

    def counting(k, arrays):
        adoptions.append(k)
        return adopt(k, arrays)

    group._adopt = counting
    # sample by sample: the declines are injected into the group's own compiled call (fused segments have their own test, test_segment.py)
    theirs, ours = reference.simulate(), group_built.simulate(fused=False)
    # the same declines happened, robot by robot (a run that stops at a robot's failure: the group's call had already tried the robots after it)
    assert logs[0] and logs[1][: len(logs[0])] == logs[0] and len(logs[1]) - len(logs[0]) < (len(group_built.agents) if policy == "stop" else 1)
    assert_same_run(ours, theirs)
    if policy == "hold" and fail_every:
        assert ours.status.value == "completed" and all(a.report.counts["held_gains"] > 0 for a in ours.agents)
    if policy == "stop" and fail_every:
        assert ours.status.value == "riccati_failure"
    if relayout:  # new layouts were adopted again
        assert len(adoptions) > 2 * len(group_built.agents)
    else:
        assert sorted(adoptions) == list(range(len(group_built.agents)))  # adopted once, at the first warm sample


@needs_numba
def test_the_solvers_keep_views_of_the_groups_stacked_warm_state():
    built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.05"]))
    (group,) = _groups(built)
    assert built.simulate().status.value == "completed"
    for k, a in enumerate(built.agents):
        state = a.controller.solver._compiled
        assert state.arrays is group._held[k]
        for mine, stacked in zip(state.arrays[1:], group._stacked[1:], strict=True):
            assert mine.base is stacked and np.shares_memory(mine, stacked[k])
        assert state.ix is group._stacked[0]


@needs_numba
def test_only_sdre_controllers_with_a_compiled_step_are_grouped():
    built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.01"]))
    plain = build(load_scenario("paper-uav", ["solver.method=scipy", "simulation.t_final_s=0.01"]))
    assert all(type(a.policy) is PerRobot for a in plain.agents)  # no compiled step: no group key
    assert all(a.controller.group_key is None for a in plain.agents)
    first, second = (a.controller for a in built.agents)
    wrapped = LimitedController(second, InputLimits(np.full(4, -1e3), np.full(4, 1e3)))  # input limits: stays per robot
    # the SDRE method declares its regulator's key on the per-robot policy, and none for a wrapped one
    assert [a.policy.group_key for a in plain.agents] == [None, None]
    pairs = (
        (first, PerRobot(first, 0.0, group_key=first.group_key)),
        (wrapped, PerRobot(wrapped, 0.0)),
        (plain.agents[0].controller, PerRobot(plain.agents[0].controller, 0.0, group_key=plain.agents[0].controller.group_key)),
    )
    out = grouped(pairs)
    assert isinstance(out[0][1], SDREGroup) and out[0][1].controllers == (first,) and out[1:] == pairs[1:]
    with pytest.raises(InputError):
        SDREGroup([plain.agents[0].controller])
    with pytest.raises(InputError):
        SDREGroup([first, first])  # one solver for two robots
