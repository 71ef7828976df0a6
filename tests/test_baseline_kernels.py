"""The compiled steps of APF-force, LQR and ORCA's hover tracker against their numpy reference twins.

The compiled kernels do the same arithmetic as the numpy code, but through other copies of the
libraries it calls (numba's BLAS ``gemv`` and LAPACK ``gelsd`` are SciPy's, NumPy has its own;
a short vector's norm is a sum in order where NumPy calls BLAS ``ddot``): the tests allow the
rounding those builds may differ by, relative to the size of the result (1e-13 for products and
sums, 1e-12 for the least-squares solve, whose SVD-based rounding depends on the LAPACK build).
"""

from __future__ import annotations

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.config.build import build
from sdreapf.config.scenario import load_scenario
from sdreapf.control import apf_force_kernels
from sdreapf.control.apf_force import APFForceController, APFForceParams
from sdreapf.control.lqr import LQRController
from sdreapf.control.orca import HoverVelocityTracker, ORCAParams
from sdreapf.models.geometry import SphereObstacle
from sdreapf.models.hexarotor import HexarotorHover, hover_point_dynamics

needs_numba = pytest.mark.skipif(not accel.AVAILABLE, reason="the compiled paths need numba (extra 'fast')")

Q_HEX = np.array([1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0], dtype=float)
R_HEX = np.array([0.01, 0.01, 0.01, 1, 1, 1])


def _close(fast, slow, rtol):
    scale = max(1.0, float(np.max(np.abs(slow))))
    np.testing.assert_allclose(fast, slow, rtol=0, atol=rtol * scale)


def _state(rng, position=None):
    x = np.zeros(12)
    x[0:3] = rng.uniform(-3, 3, 3) if position is None else position
    x[3:6] = rng.uniform(-0.6, 0.6, 3)
    x[6:12] = rng.normal(scale=1.0, size=6)
    return x


class _Scene:
    """The parts of a scene APF-force reads: points, surface distances, obstacles."""

    def __init__(self, points, radius, obstacles=()):
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        centre = np.linalg.norm(self.points[:, None, :] - self.points[None, :, :], axis=2)
        self.surface = centre - 2 * radius
        np.fill_diagonal(self.surface, np.inf)
        self.obstacle_names = tuple(o.name for o in obstacles)
        rows = [[float(o.signed_distance(p[None, :])[0]) - radius for o in obstacles] for p in self.points]
        self.obstacle_surface = np.array(rows).reshape(len(points), len(obstacles))


def _apf(model, goal, obstacles, compiled):
    nominal = LQRController(model, goal, Q_HEX, R_HEX, compiled=False)  # reads nothing of the scene
    return APFForceController(nominal, model, APFForceParams(), obstacles, compiled=compiled)


@needs_numba
def test_the_compiled_apf_demand_equals_the_numpy_demand_with_and_without_the_cap():
    rng = np.random.default_rng(7)
    params = APFForceParams()
    total = np.zeros(3)
    capped_seen = uncapped_seen = 0
    for _ in range(300):
        n = int(rng.integers(2, 12))
        points = rng.uniform(-1.0, 1.0, (n, 3)) * rng.uniform(0.3, 2.0)
        if n > 3:
            points[3] = points[2]  # coincident points: no direction, nothing pushes
        scene = _Scene(points, 0.2)
        ctrl = _apf(HexarotorHover(), np.zeros(12), (), compiled=False)
        for i in range(n):
            a_ref, capped_ref = ctrl.demand(i, scene)  # type: ignore[arg-type]
            p = params
            size, capped = apf_force_kernels.demand(i, scene.points, scene.surface[i], p.gain_m4_s2, p.d0_m, p.d_floor_m, p.max_accel_m_s2, total)
            assert capped == capped_ref
            _close(total, a_ref, 1e-13)
            assert size == pytest.approx(float(np.linalg.norm(a_ref)), rel=1e-13, abs=1e-300)
            capped_seen += capped
            uncapped_seen += not capped and size > 0
    assert capped_seen > 50 and uncapped_seen > 50  # both branches exercised


@needs_numba
def test_the_compiled_input_solves_the_same_least_squares_as_lstsq():
    rng = np.random.default_rng(8)
    params = HexarotorHover().params
    u_out = np.empty(6)
    for _ in range(500):
        Bp = hover_point_dynamics(params, _state(rng)).Bp
        a = rng.normal(size=3) * 20
        u_nom = rng.normal(size=6)
        apf_force_kernels.add_input(np.ascontiguousarray(Bp), a, apf_force_kernels.lstsq_rcond(Bp), u_nom, u_out)
        _close(u_out, u_nom + np.linalg.lstsq(Bp, a, rcond=None)[0], 1e-12)
    rank_one = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0]])  # a rank-deficient B_p: the minimum-norm solution, as lstsq
    a = np.array([1.0, -1.0])
    out = np.empty(3)
    apf_force_kernels.add_input(rank_one, a, apf_force_kernels.lstsq_rcond(rank_one), np.zeros(3), out)
    _close(out, np.linalg.lstsq(rank_one, a, rcond=None)[0], 1e-12)


@needs_numba
def test_the_compiled_apf_step_equals_the_numpy_step_with_obstacles():
    rng = np.random.default_rng(9)
    model = HexarotorHover()
    ball = SphereObstacle("ball", centre_m=(0.0, 0.0, 1.0), radius_m=0.4)
    for _ in range(40):
        states = [_state(rng, rng.uniform(-0.9, 0.9, 3) + [0.0, 0.0, 1.0]) for _ in range(4)]
        scene = _Scene(np.array([x[0:3] for x in states]), 0.2, (ball,))
        for i, x in enumerate(states):
            fast, slow = (_apf(model, np.zeros(12), (ball,), compiled=c) for c in (True, False))
            row_fast, row_slow = np.zeros(len(fast.channel_names)), np.zeros(len(slow.channel_names))
            out_fast = fast.step(i, x, scene, row_fast)  # type: ignore[arg-type]
            out_slow = slow.step(i, x, scene, row_slow)  # type: ignore[arg-type]
            _close(out_fast.u, out_slow.u, 1e-12)
            np.testing.assert_array_equal(out_fast.u_ff, out_slow.u_ff)  # the nominal's, untouched
            _close(row_fast, row_slow, 1e-13)
            assert fast.report().counts == slow.report().counts
            assert fast.report().maxima["max_magnitude_m_s2"] == pytest.approx(slow.report().maxima["max_magnitude_m_s2"], rel=1e-13)


@needs_numba
def test_the_compiled_lqr_step_equals_the_numpy_step():
    rng = np.random.default_rng(10)
    model = HexarotorHover()
    goal = np.zeros(12)
    goal[0:3], goal[5] = [1.0, -2.0, 1.5], 0.7
    fast, slow = (LQRController(model, goal, Q_HEX, R_HEX, compiled=c) for c in (True, False))
    assert fast.compiled and not slow.compiled
    for _ in range(300):
        x = _state(rng)
        a, b = fast.step(0, x, None, np.zeros(0)), slow.step(0, x, None, np.zeros(0))  # type: ignore[arg-type]
        _close(a.u, b.u, 1e-13)
        _close(a.u_ff, b.u_ff, 1e-13)
    # a model without compiled kernels has nothing to compile: the numpy step
    assert not LQRController(model.with_compiled(False), goal, Q_HEX, R_HEX).compiled


@needs_numba
def test_the_compiled_hover_tracker_equals_the_numpy_tracker():
    rng = np.random.default_rng(11)
    model = HexarotorHover()
    goal = np.zeros(12)
    goal[0:3], goal[5] = [0.5, 0.5, 1.0], -0.4
    tracker = HoverVelocityTracker(model, goal, ORCAParams())
    assert tracker.compiled
    for _ in range(300):
        x, v_star = _state(rng), rng.normal(size=3)
        tracker.compiled = True
        u_fast, ff_fast = tracker(x, v_star)
        tracker.compiled = False
        u_slow, ff_slow = tracker(x, v_star)
        _close(u_fast, u_slow, 1e-13)
        _close(ff_fast, ff_slow, 1e-13)
    assert not HoverVelocityTracker(model.with_compiled(False), goal, ORCAParams()).compiled


def _switch(built, on):
    """Set ``compiled`` on every controller, policy and tracker of a built scenario that has one; how many were set."""
    seen = {}
    for agent in built.agents:
        for part in (agent.controller, agent.policy, *getattr(agent.policy, "trackers", ())):
            if part is not None and "compiled" in vars(part):
                seen[id(part)] = part
    for part in seen.values():
        part.compiled = on
    return len(seen)


@needs_numba
@pytest.mark.parametrize("kind", ["apf-force", "lqr", "orca"])
def test_a_team_run_on_the_compiled_steps_follows_the_numpy_run(kind):
    overrides = ["realism.profile=ideal", "generator.agents=6", f"controller.kind={kind}", "simulation.t_final_s=0.3"]
    runs = []
    for on in (True, False):
        built = build(load_scenario("random-encounters", overrides))
        assert _switch(built, on) > 0
        runs.append(built.simulate())
    fast, slow = runs
    assert fast.status == slow.status
    for a, b in zip(fast.agents, slow.agents, strict=True):
        _close(a.states, b.states, 1e-9)  # rounding of another library build, if any, stays rounding over 300 steps
        _close(a.inputs, b.inputs, 1e-7)
        assert a.report.counts == b.report.counts
