"""Point dynamics p'' = a0 + Bp u against the simulated flow (analytic hexarotors, numerical arm)."""

from __future__ import annotations

import numpy as np
import pytest

from sdreapf.errors import InputError
from sdreapf.models.hexarotor import HexarotorHover, HexarotorRigidBody
from sdreapf.models.kinematics import _numerical, point_dynamics
from sdreapf.models.planar_arm import PlanarArm, PlanarArmParams
from sdreapf.sim.integrators import rk4_step


def _flow(model, x, u, t, steps=40):
    h = t / steps
    for _ in range(steps):
        x = rk4_step(model.f, x, u, h)
    return x


def _flow_derivatives(model, x, u, delta):
    """First and second derivative of h(x(t)) at t = 0 with u held: central differences + Richardson."""

    def central(d):
        plus = model.collision_point(_flow(model, x, u, d))
        minus = model.collision_point(_flow(model, x, u, -d))
        mid = model.collision_point(x)
        return (plus - minus) / (2 * d), (plus - 2 * mid + minus) / d**2

    v1, a1 = central(delta)
    v2, a2 = central(delta / 2)
    return (4 * v2 - v1) / 3, (4 * a2 - a1) / 3


def _hex_state(rng):
    x = rng.normal(size=12)
    x[3:6] = rng.uniform(-0.6, 0.6, size=3)
    return x


def _arm_state(rng):
    return np.concatenate([rng.uniform(-np.pi, np.pi, size=2), rng.normal(scale=2.0, size=2)])


CASES = [
    ("hover", HexarotorHover(), _hex_state, 6, 3e-3),
    ("hover-numpy", HexarotorHover(compiled=False), _hex_state, 6, 3e-3),
    ("rigid-body", HexarotorRigidBody(), _hex_state, 6, 3e-3),
    ("planar-arm", PlanarArm(PlanarArmParams(base_m=(0.3, -0.2))), _arm_state, 2, 3e-3),
]


@pytest.mark.parametrize(("name", "model", "sample", "m", "delta"), CASES, ids=[c[0] for c in CASES])
def test_point_acceleration_matches_the_simulated_flow(name, model, sample, m, delta):
    rng = np.random.default_rng(31)
    worst = 0.0
    for _ in range(8):
        x = sample(rng)
        u = rng.normal(scale=5.0, size=m)
        if m == 6:
            u[3:] *= 0.02  # torques of 0.1 N m: angular accelerations of ~30 rad/s^2 keep the flow smooth over delta
        pd = point_dynamics(model, x)
        v_fd, a_fd = _flow_derivatives(model, x, u, delta)
        np.testing.assert_array_equal(pd.p, model.collision_point(x))
        scale = 1.0 + float(np.max(np.abs(a_fd)))
        worst = max(worst, float(np.max(np.abs(pd.acceleration(u) - a_fd))) / scale)
        assert np.max(np.abs(pd.v - v_fd)) <= 1e-7 * (1.0 + np.max(np.abs(v_fd)))
    assert worst <= 1e-6, f"{name}: relative acceleration error {worst:.3g}"


class _Generic:
    """A hexarotor seen only through the Plant protocol: exercises the numerical fallback."""

    def __init__(self, inner, point=None):
        self.inner = inner
        self.state_names = inner.state_names
        self.input_names = inner.input_names
        self.state_groups = inner.state_groups
        self._point = point

    def f(self, x, u):
        return self.inner.f(x, u)

    def collision_point(self, x):
        return self.inner.collision_point(x) if self._point is None else self._point(x)


@pytest.mark.parametrize("inner", [HexarotorHover(), HexarotorRigidBody()], ids=["hover", "rigid-body"])
def test_numerical_fallback_agrees_with_the_analytic_hexarotor(inner):
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = _hex_state(rng)
        exact = point_dynamics(inner, x)
        approx = point_dynamics(_Generic(inner), x)
        np.testing.assert_allclose(approx.v, exact.v, rtol=0, atol=1e-8)
        np.testing.assert_allclose(approx.a0, exact.a0, rtol=0, atol=1e-6 * (1 + np.max(np.abs(exact.a0))))
        # a column's error scales with the size of the input's effect on the state (J^-1 ~ 300 for torques)
        G = np.array([inner.f(x, e) - inner.f(x, np.zeros(6)) for e in np.eye(6)])
        column_scale = 1.0 + np.max(np.abs(G), axis=1)
        assert np.all(np.max(np.abs(approx.Bp - exact.Bp), axis=0) <= 1e-7 * column_scale)


def test_a_point_the_input_moves_directly_is_rejected():
    # a point that includes the body velocity has relative degree 1 in the force
    plant = _Generic(HexarotorRigidBody(), point=lambda x: x[0:3] + 0.1 * x[6:9])
    with pytest.raises(InputError, match="relative degree 2"):
        point_dynamics(plant, np.zeros(12))


def test_bad_state_is_an_input_error():
    with pytest.raises(InputError, match="12 finite numbers"):
        point_dynamics(HexarotorHover(), np.zeros(11))
    with pytest.raises(InputError, match="finite"):
        point_dynamics(HexarotorHover(), np.full(12, np.nan))


def test_hover_at_rest_with_feedforward_has_zero_acceleration():
    model = HexarotorHover()
    x = np.zeros(12)
    x[3:6] = [0.2, -0.1, 0.7]
    pd = point_dynamics(model, x)
    np.testing.assert_allclose(pd.acceleration(model.feedforward(x)), 0.0, atol=1e-12)


def test_numerical_path_is_used_for_the_arm():
    # the arm is not special-cased: the result equals the private numerical routine's
    arm = PlanarArm()
    x = np.array([0.3, 0.5, 1.0, -0.4])
    a = point_dynamics(arm, x)
    b = _numerical(arm, x, 4, 2)
    np.testing.assert_array_equal(a.Bp, b.Bp)
