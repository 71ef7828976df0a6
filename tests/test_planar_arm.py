"""Planar 2-link arm: mechanics, kinematics, SDC factorizations and the scenario entry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdreapf.avoidance.weights import StateWeight
from sdreapf.blas import single_blas_thread
from sdreapf.config.scenario import build, load_scenario
from sdreapf.control.sdre import SDREController
from sdreapf.errors import ConfigError, InputError
from sdreapf.models.mechanical import inverse_dynamics_blocks, second_order_sdc
from sdreapf.models.planar_arm import GravityTreatment, PlanarArm, PlanarArmParams, forward_kinematics, inverse_kinematics
from sdreapf.models.registry import build_kind
from sdreapf.sim.integrators import rk4_step

from .helpers import lone_step

RNG = np.random.default_rng(20261214)
# Uniform-rod defaults plus a lopsided arm, so that no identity holds only by symmetry of a1 = a2.
PARAMS = [
    PlanarArmParams(),
    PlanarArmParams(link_lengths_m=(0.7, 0.3), masses_kg=(2.0, 0.8), com_distances_m=(0.25, 0.2), inertias_kg_m2=(0.03, 0.004), base_m=(0.4, -0.1)),
]
STATES = [np.concatenate([RNG.uniform(-np.pi, np.pi, 2), RNG.normal(scale=3.0, size=2)]) for _ in range(20)]


def mirror(x: np.ndarray) -> np.ndarray:
    """The state of the mirror-image arm (x -> -x): (pi - th1, -th2, -dth1, -dth2)."""
    return np.array([math.pi - x[0], -x[1], -x[2], -x[3]])


@pytest.mark.parametrize("params", PARAMS)
def test_mass_matrix_is_symmetric_positive_definite(params):
    arm = PlanarArm(params)
    for x in STATES:
        M = arm.mass_matrix(x[:2])
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 1e-3 * np.linalg.eigvalsh(M).max()


def test_mass_matrix_of_uniform_rods_matches_hand_values():
    # a = 0.5, m = 5: I = 5 * 0.25 / 12, lc = 0.25. At theta2 = 0:
    # M11 = 2 I + m lc^2 + m (a^2 + lc^2 + 2 a lc) = 0.2083 + 0.3125 + 2.8125; M22 = I + m lc^2.
    M = PlanarArm().mass_matrix(np.array([0.3, 0.0]))
    rod = 5 * 0.25 / 12
    np.testing.assert_allclose(M, [[2 * rod + 0.3125 + 2.8125, rod + 0.3125 + 0.625], [rod + 0.3125 + 0.625, rod + 0.3125]], rtol=1e-14)


@pytest.mark.parametrize("params", PARAMS)
def test_mdot_minus_2c_is_skew_symmetric(params):
    arm = PlanarArm(params)
    h = 1e-6
    for x in STATES:
        q, qd = x[:2], x[2:]
        M_dot = (arm.mass_matrix(q + h * qd) - arm.mass_matrix(q - h * qd)) / (2 * h)
        N = M_dot - 2 * arm.coriolis_matrix(q, qd)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-7 * (1 + np.abs(M_dot).max()))
        assert np.abs(N).max() > 0 or np.abs(qd[1]) < 1e-9  # not trivially zero


@pytest.mark.parametrize("params", PARAMS)
def test_gravity_is_the_gradient_of_the_potential(params):
    arm = PlanarArm(params)
    h = 1e-6
    for x in STATES[:5]:
        q = x[:2]
        grad = [(arm.energy(np.r_[q + h * e, 0, 0]) - arm.energy(np.r_[q - h * e, 0, 0])) / (2 * h) for e in np.eye(2)]
        np.testing.assert_allclose(arm.gravity_vector(q), grad, rtol=1e-7, atol=1e-7)


def _energy_drift(arm: PlanarArm, x0: np.ndarray, h: float, t_end: float = 2.0) -> float:
    x, e0, worst = x0.copy(), arm.energy(x0), 0.0
    for _ in range(int(round(t_end / h))):
        x = rk4_step(arm.f, x, np.zeros(2), h)
        worst = max(worst, abs(arm.energy(x) - e0))
    return worst / abs(e0)


@pytest.mark.parametrize("params", PARAMS)
def test_energy_is_conserved_without_torque_or_gravity_and_drift_shrinks_with_the_step(params):
    weightless = PlanarArmParams(**{**{f: getattr(params, f) for f in params.__slots__}, "gravity_m_s2": 0.0})
    arm = PlanarArm(weightless)
    x0 = np.array([0.4, 1.1, 3.0, -5.0])
    coarse, fine = _energy_drift(arm, x0, 4e-3), _energy_drift(arm, x0, 2e-3)
    assert coarse < 1e-5
    # RK4 energy error is O(h^4): halving h must shrink it by about 16 (at least 8 allowed).
    assert fine < coarse / 8


def test_energy_with_gravity_is_conserved_too():
    assert _energy_drift(PlanarArm(), np.array([0.2, -0.7, 2.0, 1.0]), 1e-3) < 1e-6


@pytest.mark.parametrize("treatment", list(GravityTreatment))
def test_gravity_compensation_holds_a_static_pose(treatment):
    plant = PlanarArm()
    x_goal = np.array([1.0, -1.4, 0.0, 0.0])
    design = PlanarArm(gravity=treatment).regulated_to(x_goal)
    np.testing.assert_allclose(plant.f(x_goal, design.feedforward(x_goal)), 0.0, atol=1e-13)
    controller = SDREController(design, x_goal, StateWeight(np.ones(4)), np.ones(2))
    x = x_goal.copy()
    with single_blas_thread():
        for _ in range(200):
            x = rk4_step(plant.f, x, lone_step(controller, x), 1e-3)
    np.testing.assert_allclose(x, x_goal, atol=1e-12)


def test_without_compensation_the_pose_sags():
    x = np.array([1.0, -1.4, 0.0, 0.0])
    assert np.abs(PlanarArm().f(x, np.zeros(2))[2:]).min() > 1.0  # so the hold test above can fail


@pytest.mark.parametrize("treatment", list(GravityTreatment))
@pytest.mark.parametrize("params", PARAMS)
def test_sdc_identity_in_error_coordinates_for_both_gravity_treatments(treatment, params):
    x_goal = np.array([2.0, 1.9, 0.0, 0.0])
    arm = PlanarArm(params, treatment).regulated_to(x_goal)
    for x in STATES:
        u = RNG.normal(size=2)
        lhs = arm.f(x, arm.feedforward(x) + u)
        rhs = arm.A(x) @ (x - x_goal) + arm.B(x) @ u
        np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-12 * (1 + np.abs(lhs).max()))


def test_sdc_treatment_puts_gravity_in_a_and_compensate_does_not():
    x = np.array([0.8, 0.5, 0.3, -0.2])
    A_sdc = PlanarArm(gravity=GravityTreatment.SDC).A(x)
    A_comp = PlanarArm().A(x)
    np.testing.assert_array_equal(A_comp[2:, :2], 0.0)
    assert np.abs(A_sdc[2:, :2]).max() > 1.0
    np.testing.assert_allclose(A_sdc[2:, 2:], A_comp[2:, 2:], rtol=1e-14)


def test_sdc_guard_is_the_paper_factor_away_from_zero_and_bounded_at_zero():
    arm = PlanarArm(gravity=GravityTreatment.SDC, sdc_guard_rad=0.05)
    q = np.array([1.2, -0.4])
    paper = np.outer(arm.gravity_vector(q), [1.0, 0.0]) / q[0]
    np.testing.assert_allclose(arm.gravity_factor(q), paper, rtol=(0.05 / 1.2) ** 2 * 1.01)
    for t1 in (0.0, 1e-9, -0.05, 0.05):
        G = arm.gravity_factor(np.array([t1, 0.3]))
        assert np.all(np.isfinite(G)) and np.abs(G).max() <= np.abs(arm.gravity_vector(np.array([t1, 0.3]))).max() / (2 * 0.05) + 1e-12
    unguarded = PlanarArm(gravity=GravityTreatment.SDC, sdc_guard_rad=0.0)
    assert not np.all(np.isfinite(unguarded.gravity_factor(np.array([0.0, 0.3]))))


@pytest.mark.parametrize("params", PARAMS)
@pytest.mark.parametrize("elbow_sign", [1, -1])
def test_inverse_kinematics_inverts_forward_kinematics_on_the_branch(params, elbow_sign):
    for _ in range(50):
        q = np.array([RNG.uniform(-np.pi, np.pi), elbow_sign * RNG.uniform(0.05, np.pi - 0.05)])
        q_back = inverse_kinematics(params, forward_kinematics(params, q), elbow_sign)
        np.testing.assert_allclose(q_back, q, atol=1e-9)


def test_inverse_kinematics_other_branch_reaches_the_same_point_with_other_angles():
    p = np.array([0.3, 0.4])
    up, down = inverse_kinematics(PlanarArmParams(), p, -1), inverse_kinematics(PlanarArmParams(), p, 1)
    assert up[1] < 0 < down[1]
    np.testing.assert_allclose(forward_kinematics(PlanarArmParams(), up), p, atol=1e-12)
    np.testing.assert_allclose(forward_kinematics(PlanarArmParams(), down), p, atol=1e-12)


def test_inverse_kinematics_returns_theta1_in_the_chosen_turn():
    params = PlanarArmParams(base_m=(0.5, 0.0))
    p = np.array([-0.05, 0.0])
    default = inverse_kinematics(params, p, -1)  # theta1 = -123.4 deg
    shifted = inverse_kinematics(params, p, -1, theta1_min_rad=0.0)  # the same pose as +236.6 deg
    assert -np.pi <= default[0] < 0 <= shifted[0] < 2 * np.pi
    assert shifted[0] - default[0] == pytest.approx(2 * np.pi, abs=1e-12) and shifted[1] == default[1]
    with pytest.raises(InputError) as err:
        inverse_kinematics(params, p, -1, theta1_min_rad=float("nan"))
    assert err.value.field == "theta1_min_rad"


def test_mirror_image_states_are_mirror_solutions():
    left = PlanarArmParams(base_m=(-0.5, 0.0))
    right = PlanarArmParams(base_m=(0.5, 0.0))
    q_left = inverse_kinematics(left, np.array([0.05, 0.0]), -1)
    q_right = inverse_kinematics(right, np.array([-0.05, 0.0]), 1)
    np.testing.assert_allclose(q_right, mirror(np.r_[q_left, 0, 0])[:2], atol=1e-14)
    # The mirror map is affine with linear part -I, and gravity flips sign under it, so the
    # mirror-image arm with mirrored torque -tau has the mirrored derivative -x_dot.
    arm = PlanarArm(right)
    for x in STATES:
        tau = RNG.normal(size=2)
        np.testing.assert_allclose(arm.f(mirror(x), -tau), -arm.f(x, tau), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(forward_kinematics(left, mirror(x)) * [-1, 1], forward_kinematics(right, x), atol=1e-14)


@pytest.mark.parametrize(
    ("point", "fragment"),
    [([2.0, 0.0], "unreachable"), ([np.nan, 0.0], "finite")],
)
def test_inverse_kinematics_rejects_bad_points_with_a_clear_error(point, fragment):
    with pytest.raises(InputError) as err:
        inverse_kinematics(PlanarArmParams(), np.array(point), 1)
    assert err.value.field == "point" and fragment in err.value.reason


def test_inverse_kinematics_of_an_unequal_arm_rejects_points_inside_the_hole():
    params = PlanarArmParams(link_lengths_m=(0.7, 0.3))
    with pytest.raises(InputError, match=r"reach is \[0.4, 1\]"):
        inverse_kinematics(params, np.array([0.1, 0.1]), 1)


@pytest.mark.parametrize("sign", [0, 2, True])
def test_inverse_kinematics_requires_an_explicit_branch(sign):
    with pytest.raises(InputError) as err:
        inverse_kinematics(PlanarArmParams(), np.array([0.3, 0.3]), sign)
    assert err.value.field == "elbow_sign"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"link_lengths_m": (0.5, 0.0)}, "link_lengths_m[1]"),
        ({"masses_kg": (-1.0, 1.0)}, "masses_kg[0]"),
        ({"com_distances_m": (0.6, 0.2)}, "com_distances_m[0]"),
        ({"gravity_m_s2": -9.81}, "gravity_m_s2"),
        ({"base_m": (0.0,)}, "base_m"),
        ({"inertias_kg_m2": (0.0, 1.0)}, "inertias_kg_m2[0]"),
    ],
)
def test_params_are_validated_with_the_field_named(kwargs, field):
    with pytest.raises(InputError) as err:
        PlanarArmParams(**kwargs)
    assert err.value.field == field


def test_inverse_dynamics_blocks_match_explicit_inverse():
    M = np.array([[3.0, 0.4, 0.1], [0.4, 2.0, 0.2], [0.1, 0.2, 1.0]])
    C = RNG.normal(size=(3, 3))
    G = RNG.normal(size=(3, 3))
    blocks = inverse_dynamics_blocks(M, C, G)
    M_inv = np.linalg.inv(M)
    np.testing.assert_allclose(blocks.M_inv, M_inv, rtol=1e-13)
    np.testing.assert_allclose(blocks.minus_Minv_C, -M_inv @ C, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(blocks.minus_Minv_G, -M_inv @ G, rtol=1e-12, atol=1e-13)
    A, B = second_order_sdc(M, C)
    np.testing.assert_array_equal(A[:3, 3:], np.eye(3))
    np.testing.assert_array_equal(A[3:, :3], 0.0)
    np.testing.assert_allclose(B[3:], M_inv, rtol=1e-13)


def test_kind_options_and_errors():
    bundle = build_kind("planar-arm", {"base_m": [0.5, 0.0], "elbow_sign": 1, "gravity_treatment": "sdc", "masses_kg": [4, 4]}, None)
    assert bundle.design.gravity is GravityTreatment.SDC and bundle.plant.params.masses_kg == (4, 4)
    x = bundle.state_at_point(np.array([-0.05, 0.0]))
    np.testing.assert_allclose(forward_kinematics(bundle.plant.params, x), [-0.05, 0.0], atol=1e-14)
    assert x[1] > 0 and np.all(x[2:] == 0)
    goal_design = bundle.design_regulating_to(x)
    np.testing.assert_allclose(goal_design.feedforward(x), bundle.plant.gravity_vector(x[:2]), rtol=1e-14)
    bad = (({"gravity_treatment": "paper"}, "params.gravity_treatment"), ({"mass": 1}, "params.mass"), ({"masses_kg": [1, 0]}, "params.masses_kg[1]"))
    for params, field in bad:
        with pytest.raises(InputError) as err:
            build_kind("planar-arm", params, None)
        assert err.value.field == field
    with pytest.raises(InputError, match="elbow_sign"):
        build_kind("planar-arm", {}, None).state_at_point(np.array([0.3, 0.3]))


def test_scenario_reports_unreachable_goal_and_missing_branch_with_paths():
    with pytest.raises(ConfigError) as err:
        build(load_scenario("paper-arms-2", ["agents.left.goal_point=[3.0, 0.0]", "agents.right.params={base_m = [0.5, 0.0]}"]))
    text = str(err.value)
    assert "agents.0.goal_point" in text and "unreachable" in text
    assert "agents.1.initial_point" in text and "elbow_sign" in text
