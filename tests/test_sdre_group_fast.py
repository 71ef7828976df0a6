"""The SDRE group's bulk twins: the team's weight coefficients and the accepts of compiled OKs.

:class:`~sdreapf.avoidance.weights.TeamCoefficients` (one compiled call for a team) against each
weight's :meth:`~sdreapf.avoidance.weights.StateWeight.coefficients` (the reference twin): the same
coefficients, ``apf.*`` values and guard counters, bit for bit, over distances that hit every
branch of the law (floor, cap, switch, velocity factor, inactive terms, NaN). And
:func:`~sdreapf.control.sdre.accept_compiled_team` against each controller's
:meth:`~sdreapf.control.sdre.SDREController.accept_compiled`: the same reports, channels, held gains.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdreapf.avoidance.potentials import AvoidanceLaw
from sdreapf.avoidance.weights import StateWeight, TeamCoefficients
from sdreapf.config.scenario import build, load_scenario
from sdreapf.control.sdre import accept_compiled_team
from sdreapf.errors import InputError
from tests.test_sdre_group import needs_numba

N_STATES = 4


def _weights():
    """Weights of every shape a team can mix: one term, two terms, none, velocity factors, unswitched laws, integer parameters."""
    w = np.array([1.0, 0.0, 2.0, 0.5])
    return [
        StateWeight(np.eye(N_STATES), AvoidanceLaw(power=7.0), w),
        StateWeight(np.eye(N_STATES), AvoidanceLaw(power=3, gain=2, d_ref_m=0.5, q_max=1e4), w, obstacle_law=AvoidanceLaw(power=2.5, d_floor_m=0.2)),
        StateWeight(np.eye(N_STATES)),
        StateWeight(
            np.eye(N_STATES), AvoidanceLaw(power=5.0, velocity_gain_s_per_m=0.7, q_max=1e3), w, obstacle_law=AvoidanceLaw(power=4.0, velocity_gain_s_per_m=2.0)
        ),
        StateWeight(np.eye(N_STATES), AvoidanceLaw(power=2.0, switched=False, d_floor_m=0.05, q_max=1e6), w),
        StateWeight(np.eye(N_STATES), obstacle_law=AvoidanceLaw(power=6.0), obstacle_entries=w),
    ]


def _per_robot(weights, rows, nearest, closing, obstacle, obstacle_closing):
    coefs = np.zeros((len(weights), 2))
    channels = np.full((len(weights), 2), -7.0)
    for k, (weight, i) in enumerate(zip(weights, rows, strict=True)):
        row = np.full(len(weight.channel_names), -7.0)
        out = np.zeros(len(weight.terms))
        weight.coefficients(float(nearest[i]), float(closing[i]), float(obstacle[i]), float(obstacle_closing[i]), row, out)
        coefs[k, : out.shape[0]] = out
        channels[k, : row.shape[0]] = row
    return coefs, channels


DISTANCES = [0.0, -0.3, 1e-300, 0.009, 0.01, 0.05, 0.2, 0.5, 0.999999, 1.0, 1.0000001, 2.0, 7.3, 1e3, 1e300, math.inf, math.nan]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_team_coefficients_are_each_weights_coefficients_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    weights, twins = _weights(), _weights()
    M = 3 * len(weights)  # the scene's rows: the team's robots are a scattered few of them
    rows = rng.permutation(M)[: len(weights)].astype(np.int64)
    out = np.zeros((len(weights), 3))  # wider than every weight's terms: the entries past them stay untouched
    team = TeamCoefficients(weights, out)
    for _ in range(60):
        nearest, obstacle = rng.choice(DISTANCES, M), rng.choice(DISTANCES, M)
        closing, obstacle_closing = rng.choice([-1.0, 0.0, 0.3, 5.0, 1e3, math.inf], M), rng.choice([-2.0, 0.0, 0.8, 50.0], M)
        team.compute(rows, nearest, closing, obstacle, obstacle_closing)
        coefs, channels = _per_robot(twins, rows, nearest, closing, obstacle, obstacle_closing)
        assert np.array_equal(out[:, :2], coefs) and not out[:, 2].any()
        for k, count in enumerate(team.channel_counts):
            assert np.array_equal(team.q[k, :count], channels[k, :count], equal_nan=True)
        assert [(w.floor_activations, w.cap_activations) for w in weights] == [(w.floor_activations, w.cap_activations) for w in twins]
    assert sum(w.floor_activations for w in weights) > 0 and sum(w.cap_activations for w in weights) > 0  # the guards acted


def test_team_coefficients_reject_a_table_that_does_not_fit():
    with pytest.raises(InputError):
        TeamCoefficients(_weights(), np.zeros((6, 1)))  # fewer columns than the two-term weights
    with pytest.raises(InputError):
        TeamCoefficients(_weights(), np.zeros((5, 2)))


@needs_numba
def test_bulk_accepts_are_each_controllers_accept():
    built = [build(load_scenario("paper-uav", ["simulation.t_final_s=0.02"])) for _ in range(2)]
    for b in built:
        assert b.simulate().status.value == "completed"  # warm solvers, gains and tallies to continue from
    ours, theirs = ([a.controller for a in b.agents] for b in built)
    scene = type("Scene", (), {"t": 0.25})()
    rows = (1, 0)
    ratios = [0.5, 3.0]  # the second one too long a control period: an event, once
    for step in range(3):
        residuals = [1e-9 * (step + 1), 1e-12]
        apf = [[1.5 + step, 1.0], [1.0, 1.0]]
        mine, yours = [np.full(len(c.channel_names), -1.0) for c in ours], [np.full(len(c.channel_names), -1.0) for c in theirs]
        gains = [c.solver.compiled_warm_state().gain_out for c in ours]
        accept_compiled_team(ours, rows, scene, mine, gains, residuals, ratios, apf)
        for k, (c, i) in enumerate(zip(theirs, rows, strict=True)):
            yours[i][0] = apf[k][0]
            c.accept_compiled(scene, yours[i], c.solver.compiled_warm_state().gain_out, residuals[k], ratios[k])
        for a, b in zip(mine, yours, strict=True):
            assert np.array_equal(a, b)
    for a, b, gain in zip(ours, theirs, gains, strict=True):
        assert a.report() == b.report()
        assert a._last_gain is gain and np.array_equal(a._last_gain, b._last_gain)
    assert ours[1].report().counts["undersampled_samples"] == 3 and len(ours[1].report().events) == 1
