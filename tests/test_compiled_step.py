"""The compiled controller step (weights, SDC matrices, checked warm solve, feedback in one call).

It must give the general path's inputs (same method, different summation order), check every
solve (forward-error estimate at most ``accuracy_tol``), hand a declined solve to the general path
with nothing lost, and keep the controller's contract (channels, counts). The arm's compiled
kernels must match its numpy reference.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.avoidance.potentials import AvoidanceLaw
from sdreapf.avoidance.weights import StateWeight
from sdreapf.config.scenario import build, load_scenario
from sdreapf.control.group import PerRobot
from sdreapf.control.sdre import SDREController, compiled_step_of
from sdreapf.models.hexarotor import HexarotorHover
from sdreapf.models.planar_arm import GravityTreatment, PlanarArm, PlanarArmParams, forward_kinematics, link_points
from sdreapf.riccati import compiled
from sdreapf.riccati.core import RiccatiChecks
from sdreapf.sim.integrators import rk4_step

needs_numba = pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")


def _per_robot(built):
    """The built scenario with every robot stepped by its own controller (the per-robot compiled step these tests examine, not the SDRE group's)."""
    agents = [dataclasses.replace(a, policy=PerRobot(a.controller, a.policy.range_m)) for a in built.agents]
    return dataclasses.replace(built, agents=type(built.agents)(agents))


def _runs(name: str, overrides: list[str], wrap=None):
    """The scenario with the compiled step and with the general path (kernel switched off)."""
    out = []
    for use_kernel in (True, False):
        built = _per_robot(build(load_scenario(name, overrides)))
        for a in built.agents:
            c = a.controller
            assert isinstance(c, SDREController)
            if not use_kernel:
                c._kernel = None
            elif wrap is not None:
                c._kernel = wrap(c._kernel)
        out.append((built.simulate(), built))
    return out


@needs_numba
@pytest.mark.parametrize(("name", "t_final"), [("paper-uav", 0.6), ("paper-arms-2", 0.6), ("paper-uav-both-responsible", 0.4)])
def test_the_compiled_step_gives_the_general_paths_trajectory(name, t_final):
    calls = []

    def counting(kernel):
        def call(*args):
            code = kernel(*args)
            calls.append((code, args[-1][3]))  # info[3]: the forward-error estimate of the solve
            return code

        return call

    (fast, built), (general, _) = _runs(name, [f"simulation.t_final_s={t_final}"], counting)
    assert fast.status.value == general.status.value == "completed"
    ok = [estimate for code, estimate in calls if code == compiled.OK]
    assert len(ok) >= 0.95 * len(calls) > 0  # the compiled step really ran
    # every accepted compiled solve was checked: its forward-error estimate is within the tolerance
    assert max(ok) <= RiccatiChecks().accuracy_tol
    for a, b in zip(fast.agents, general.agents, strict=True):
        np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.inputs, b.inputs, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(a.channels[:, :-1], b.channels[:, :-1], rtol=1e-9, atol=0)  # apf.* channels
        # the last channel is the normalized residual: round-off on both paths, never above the tolerance
        assert a.channel_names[-1] == "riccati.residual"
        assert np.nanmax(a.channels[:, -1]) <= RiccatiChecks().residual_tol and np.nanmax(b.channels[:, -1]) <= RiccatiChecks().residual_tol
        assert a.report.counts == b.report.counts
        # Same solves; which ones a warm solve declines (its forward-error estimate just above
        # accuracy_tol, then a compiled cold start) may differ by rounding between the two paths.
        ma, mb = a.report.breakdown["methods"], b.report.breakdown["methods"]
        assert sum(ma.values()) == sum(mb.values()) == a.report.counts["solves"]
        for method in set(ma) | set(mb):
            assert abs(ma.get(method, 0) - mb.get(method, 0)) <= max(2, 0.01 * a.report.counts["solves"]), (ma, mb)


@needs_numba
def test_a_declined_compiled_step_continues_on_the_general_path():
    """Every third compiled step is declined (as if a block needed the pure path): same run."""

    def flaky(kernel):
        count = [0]

        def call(*args):
            count[0] += 1
            if count[0] % 3 == 0:
                return compiled.FAILED
            return kernel(*args)

        return call

    (fast, _), (general, _) = _runs("paper-uav", ["simulation.t_final_s=0.3"], flaky)
    assert fast.status.value == "completed"
    for a, b in zip(fast.agents, general.agents, strict=True):
        np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-9)
        assert a.report.counts["solves"] == b.report.counts["solves"]
        # a declined warm solve is taken over by the compiled cold start, not by the pure path
        methods = a.report.breakdown["methods"]
        assert methods.get("hamiltonian-sign", 0) >= a.report.counts["solves"] // 3 and "schur" not in methods, methods


@needs_numba
def test_the_compiled_step_follows_reallocated_warm_state_arrays():
    """The controller keeps the kernel's arguments between steps; when the solver allocates new
    warm-state arrays (here forced at every declined step), the next call must use the new ones."""
    general = _runs("paper-uav", ["simulation.t_final_s=0.3"])[1][0]
    built = _per_robot(build(load_scenario("paper-uav", ["simulation.t_final_s=0.3"])))
    seen = {"stale": 0, "calls": 0, "reallocated": 0}
    for a in built.agents:
        controller = a.controller
        kernel = controller._kernel

        def call(*args, kernel=kernel, solver=controller.solver):
            state = solver._compiled  # a new one at every reset
            seen["calls"] += 1
            seen["stale"] += any(x is not y for x, y in zip(args[7:16], state.arrays, strict=True))
            if seen["calls"] % 3 == 0:
                state._layout = None  # the cold start that follows allocates new arrays
                seen["reallocated"] += 1
                return compiled.FAILED
            return kernel(*args)

        controller._kernel = call
    fast = built.simulate()
    assert fast.status.value == "completed", fast.message
    assert seen["reallocated"] > 50 and seen["stale"] == 0
    for a, b in zip(fast.agents, general.agents, strict=True):
        np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-9)


@needs_numba
def test_the_compiled_step_is_offered_only_for_compiled_models_and_fast_solvers():
    assert compiled_step_of(HexarotorHover()) is not None
    assert compiled_step_of(HexarotorHover(compiled=False)) is None
    assert compiled_step_of(PlanarArm()) is not None
    assert compiled_step_of(PlanarArm(compiled=False)) is None
    built = build(load_scenario("paper-uav", ["solver.method=scipy", "simulation.t_final_s=0.01"]))
    assert all(a.controller._kernel is None for a in built.agents)  # type: ignore[attr-defined]


@needs_numba
@pytest.mark.parametrize("treatment", list(GravityTreatment))
def test_compiled_arm_kernels_match_the_numpy_model(treatment):
    params = PlanarArmParams(link_lengths_m=(0.5, 0.4), masses_kg=(5.0, 3.0), base_m=(0.3, -0.1))
    goal = np.array([0.4, -0.7, 0.0, 0.0])
    fast = PlanarArm(params, treatment, 0.05, goal)
    reference = PlanarArm(params, treatment, 0.05, goal, compiled=False)
    assert fast.uses_compiled_kernels and not reference.uses_compiled_kernels
    rng = np.random.default_rng(5)
    p, step = compiled_step_of(fast)[1], compiled_step_of(fast)[0]  # type: ignore[index]
    assert step is not None
    from sdreapf.models import planar_arm_kernels as k

    for _ in range(30):
        x = rng.normal(scale=2.0, size=4)
        if _ == 0:
            x[0] = 0.0  # the guard's centre
        u = rng.normal(scale=20.0, size=2)
        for got, want in zip(fast.sdc(x), reference.sdc(x), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(fast.f(x, u), reference.f(x, u), rtol=1e-12, atol=1e-12)
        u_ff = np.empty(2)
        k.arm_feedforward(x, p, u_ff)
        np.testing.assert_allclose(u_ff, reference.feedforward(x), rtol=1e-13, atol=1e-13)
        want = rk4_step(reference.f, rk4_step(reference.f, x, u, 5e-4), u, 5e-4)
        np.testing.assert_allclose(fast.compiled_rk4(x, u, 1e-3, 2), want, rtol=1e-12, atol=1e-12)  # type: ignore[misc]


def test_forward_kinematics_is_the_tip_of_link_points():
    params = PlanarArmParams(base_m=(-0.5, 0.25))
    for q in np.random.default_rng(2).uniform(-4, 4, size=(50, 2)):
        np.testing.assert_array_equal(forward_kinematics(params, q), link_points(params, q)[2])


def test_weight_coefficients_assemble_to_the_same_q_as_evaluate():
    law = AvoidanceLaw(power=7.0, gain=2.0, velocity_gain_s_per_m=0.3)
    weight = StateWeight(np.diag([1.0, 0, 2, 0]), law, [1.0, 1.0, 0.0, 3.0], obstacle_law=AvoidanceLaw(power=3.0), obstacle_entries=[0, 1, 1, 0])
    assert weight.diagonal_weights.shape == (2, 4)
    for d, closing, d_ob in [(0.5, 1.0, 2.0), (math.inf, 0.0, 0.2), (1e-300, -1.0, math.inf), (3.0, 0.0, 1e300)]:
        ch1, ch2, coefs = np.zeros(2), np.zeros(2), np.zeros(2)
        Q1 = weight.evaluate(d, closing, d_ob, 0.5, ch1)
        weight.coefficients(d, closing, d_ob, 0.5, ch2, coefs)
        np.testing.assert_array_equal(weight.assemble(coefs), Q1)
        np.testing.assert_array_equal(ch1, ch2)
