"""Baselines: LQR, APF-force, input limits, and their selection in a scenario ([controller])."""

from __future__ import annotations

import copy
import importlib.util
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sdreapf.avoidance.weights import StateWeight
from sdreapf.config.build import build
from sdreapf.config.loading import validate_document
from sdreapf.config.scenario import load_scenario
from sdreapf.control.apf_force import APFForceController, APFForceParams, obstacle_normal
from sdreapf.control.limits import InputLimits, LimitedController
from sdreapf.control.lqr import LQRController, goal_linearization
from sdreapf.control.registry import METHODS
from sdreapf.control.sdre import SDREController
from sdreapf.errors import ConfigError, InputError
from sdreapf.models.geometry import SphereAtPoint, SphereObstacle
from sdreapf.models.hexarotor import HexarotorHover
from sdreapf.riccati.core import normalized_residual
from sdreapf.sim.config import Agent, SimulationConfig
from sdreapf.sim.simulate import simulate
from sdreapf.sim.trajectory import RunStatus

from .helpers import run_cli

Q_HEX = np.array([1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0], dtype=float)
R_HEX = np.array([0.01, 0.01, 0.01, 1, 1, 1])


def _goal(p, yaw=0.0):
    g = np.zeros(12)
    g[0:3] = p
    g[5] = yaw
    return g


# --- LQR ------------------------------------------------------------------------------------


def test_lqr_gain_solves_the_care_of_the_goal_linearization():
    model = HexarotorHover()
    goal = _goal([1.0, -2.0, 1.5], yaw=0.7)
    lqr = LQRController(model, goal, Q_HEX, R_HEX)
    A, B = lqr.A_goal, lqr.B_goal
    K, Rm = lqr.result.K, np.diag(R_HEX)
    residual = A.T @ K + K @ A - K @ B @ np.linalg.solve(Rm, B.T @ K) + np.diag(Q_HEX)
    assert np.max(np.abs(residual)) <= 1e-9 * (1 + np.max(np.abs(K)))
    assert normalized_residual(A, B, np.diag(Q_HEX), Rm, K) < 1e-12
    np.testing.assert_allclose(lqr.gain, np.linalg.solve(Rm, B.T @ K), rtol=1e-12, atol=1e-12)
    assert np.max(np.linalg.eigvals(A - B @ lqr.gain).real) < 0
    # at a goal at rest the linearization of f(x, u_ff(x)) is the SDC pair (the docstring's claim)
    A_sdc, B_sdc = model.sdc(goal)
    np.testing.assert_allclose(A, A_sdc, rtol=0, atol=1e-7)
    np.testing.assert_allclose(B, B_sdc, rtol=0, atol=1e-7)


def test_goal_linearization_keeps_the_attitude_coupling_of_a_tilted_feedforward():
    # at a tilted goal the Jacobian of f(x, u_ff(x)) differs from the one at a fixed u_ff(x_g)
    model = HexarotorHover()
    goal = _goal([0.0, 0.0, 1.0])
    goal[3] = 0.3
    A, _ = goal_linearization(model, goal)
    fixed = model.feedforward(goal)
    h = 1e-6
    plus, minus = goal.copy(), goal.copy()
    plus[3] += h
    minus[3] -= h
    column_fixed = (model.f(plus, fixed) - model.f(minus, fixed)) / (2 * h)
    assert np.max(np.abs(A[6:9, 3])) < 1e-7  # compensated at every attitude: no pull from the tilt
    assert np.max(np.abs(column_fixed[6:9])) > 1.0  # a held force tilts with the body


def test_lqr_regulates_a_single_hexarotor_to_its_goal():
    model = HexarotorHover()
    goal = _goal([1.0, -0.5, 1.5], yaw=0.3)
    x0 = _goal([0.0, 0.0, 1.0])
    lqr = LQRController(model, goal, Q_HEX, R_HEX)
    result = simulate([Agent("uav", model, lqr, x0)], SimulationConfig(t_final_s=6.0, dt_s=0.005))
    final = result.agents[0].states[-1]
    assert np.linalg.norm(final[0:3] - goal[0:3]) < 0.01
    assert abs(final[5] - goal[5]) < 0.01
    assert result.agents[0].report.counts["solves"] == 1


def test_lqr_without_avoidance_collides_on_the_circle_swap():
    scenario = load_scenario("circle-swap", ['controller.kind="lqr"', "generator.agents=4", "simulation.t_final_s=1.5", "simulation.dt_s=0.005"])
    built = build(scenario)
    assert {a.controller.kind for a in built.agents} == {"lqr"}
    result = built.simulate()
    assert np.nanmin(result.distances) < 0
    assert result.first_collision_s is not None


# --- APF-force ------------------------------------------------------------------------------


def _head_on(kind: str, offset_m: float, t_final_s: float = 3.0, dt_s: float = 0.005) -> dict:
    """Two hexarotors flying head-on along x, each on its own line y = +-offset (start y = goal y)."""
    template = {
        "model": "hexarotor",
        "plant": "hover",
        "q": Q_HEX.tolist(),
        "r": R_HEX.tolist(),
        "avoidance_entries": [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0],
    }
    agents = [
        {**copy.deepcopy(template), "name": "west", "initial_point": [-2.0, offset_m, 1.0], "goal_point": [2.0, offset_m, 1.0]},
        {**copy.deepcopy(template), "name": "east", "initial_point": [2.0, -offset_m, 1.0], "goal_point": [-2.0, -offset_m, 1.0]},
    ]
    return {
        "name": f"head-on-{kind}",
        "simulation": {"t_final_s": t_final_s, "dt_s": dt_s},
        "avoidance": {"power": 7, "gain": 1.0, "d_ref_m": 1.0, "switched": True, "d_floor_m": 0.01, "distance": "surface"},
        "responsibility": {"rule": "farther-yields"},
        "controller": {"kind": kind},
        "agents": agents,
    }


def _lateral_deviation(result, offset_m):
    west, east = result.agents
    return max(np.max(np.abs(west.points[:, 1] - offset_m)), np.max(np.abs(east.points[:, 1] + offset_m)))


def test_apf_force_pushes_head_on_robots_apart_sideways_where_the_sdre_term_in_q_does_not():
    offset = 0.05
    # 1 ms as in the shipped swaps: the APF term in Q drives the SDRE's gains up near contact
    force = build(validate_document(_head_on("apf-force", offset, t_final_s=1.5, dt_s=0.001))).simulate()
    in_q = build(validate_document(_head_on("sdre", offset, t_final_s=1.5, dt_s=0.001))).simulate()
    assert force.status.value == in_q.status.value == "completed"
    deviation_force = _lateral_deviation(force, offset)
    deviation_q = _lateral_deviation(in_q, offset)
    assert deviation_force > 0.10, deviation_force
    assert deviation_q < 1e-6, deviation_q  # Q only rescales gains: the y error stays zero
    assert np.nanmin(force.distances) > 0  # and here the sideways push clears the pair (measured 0.09 m)
    magnitude = force.agents[0].channel("apf_force.magnitude")
    assert np.max(magnitude) > 0 and force.agents[0].report.counts["active_samples"] > 0
    assert force.agents[0].report.kind == "apf-force"


def test_apf_force_demand_follows_khatib_and_is_capped():
    params = APFForceParams(gain_m4_s2=1.0, d0_m=1.0, d_floor_m=0.02, max_accel_m_s2=50.0)
    assert params.magnitude(1.0) == 0.0 and params.magnitude(2.0) == 0.0
    assert params.magnitude(0.5) == pytest.approx((1 / 0.5 - 1) / 0.25)
    assert params.magnitude(-0.3) == params.magnitude(0.02)  # overlap counts as the floor
    with pytest.raises(InputError, match="d_floor_m"):
        APFForceParams(d0_m=0.01)
    with pytest.raises(InputError, match="gain_m4_s2"):
        APFForceParams(gain_m4_s2=-1.0)


def test_apf_force_direction_is_away_from_the_other_robot_and_from_obstacles():
    model = HexarotorHover()
    ball = SphereObstacle("ball", centre_m=(0.0, 0.0, 0.0), radius_m=0.5)
    n = obstacle_normal(ball, np.array([0.0, 0.6, 0.8]))
    np.testing.assert_allclose(n, [0.0, 0.6, 0.8], atol=1e-8)
    nominal = SDREController(model, _goal([0, 0, 1]), StateWeight(np.diag(Q_HEX)), R_HEX)
    ctrl = APFForceController(nominal, model, APFForceParams(), [ball])

    class _Scene:
        points = np.array([[0.0, 0.0, 2.0], [0.0, 0.8, 2.0]])
        surface = np.array([[np.inf, 0.15], [0.15, np.inf]])
        obstacle_names = ("ball",)
        obstacle_surface = np.array([[5.0], [5.0]])

    a, capped = ctrl.demand(0, _Scene())  # type: ignore[arg-type]
    assert a[1] < 0 and abs(a[0]) < 1e-12 and abs(a[2]) < 1e-12  # pushed along -y, away from robot 1
    assert capped and np.linalg.norm(a) == pytest.approx(50.0)


# --- input limits ---------------------------------------------------------------------------

LOWER = [-4.0, -4.0, 0.0, -0.02, -0.02, -0.02]
UPPER = [4.0, 4.0, 14.0, 0.02, 0.02, 0.02]
KINDS = list(METHODS)  # every registered method: a new one joins these tests by registering


def _available(kind):
    module = {"cbf-qp": "sdreapf.control.cbf", "orca": "sdreapf.control.orca"}.get(kind)
    return module is None or importlib.util.find_spec(module) is not None


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_respects_the_input_limits(kind):
    if not _available(kind):
        pytest.skip(f"{kind} is not in this checkout")
    if kind == "cbf-qp":
        pytest.importorskip("daqp")
    doc = _head_on(kind, 0.05, t_final_s=0.5)
    doc["controller"]["limits"] = {"lower": LOWER, "upper": UPPER}
    result = build(validate_document(doc)).simulate()
    assert result.status.value == "completed", result.message
    for agent in result.agents:
        u = agent.inputs
        assert np.all(u <= np.array(UPPER) + 1e-12) and np.all(u >= np.array(LOWER) - 1e-12)
    if kind in ("sdre", "lqr", "apf-force"):  # the clipping wrapper: it did clip (the limits bind here)
        report = result.agents[0].report
        assert report.counts["saturated_samples"] > 0
        assert np.max(result.agents[0].channel("limits.saturated")) == 1.0


# Tight on all six inputs: the hover thrust (11.8 N) fits in [11, 12.5] N, the torques' 5 mN m is far below what the
# regulators ask for the tilted start and the yaw turn of _tilted_head_on
TIGHT_HEX = ([-1.0, -1.0, 11.0, -0.005, -0.005, -0.005], [1.0, 1.0, 12.5, 0.005, 0.005, 0.005])
TIGHT_DI = ([-0.4, -0.3], [0.4, 0.3])  # N, on the point masses of examples/double_integrators.toml
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _tilted_head_on(kind: str) -> dict:
    """The head-on pair, started rolled and pitched by 0.05 rad and turning 0.3 rad in yaw: every input is asked for."""
    doc = _head_on(kind, 0.05, t_final_s=0.5)
    for agent, yaw in zip(doc["agents"], (0.3, -0.3), strict=True):
        start, goal = agent.pop("initial_point"), agent.pop("goal_point")
        agent["initial_state"] = [*start, 0.05, -0.05, 0.0] + [0.0] * 6
        agent["goal"] = [*goal, 0.0, 0.0, yaw] + [0.0] * 6
    return doc


def _double_integrators(kind: str) -> dict:
    doc = tomllib.loads((EXAMPLES / "double_integrators.toml").read_text(encoding="utf-8"))
    doc["controller"] = {"kind": kind}
    doc["simulation"]["t_final_s"] = 3.0
    return doc


@pytest.mark.parametrize("model", ["hexarotor", "double-integrator"])
@pytest.mark.parametrize("kind", KINDS)
def test_every_applied_input_of_every_method_stays_within_tight_limits(kind, model, monkeypatch):
    # the CBF-QP puts the limits of the inputs in its QP as bounds and must clip the others (the hexarotor's torques,
    # which enter no row) itself; the others clip after the fact: whichever way, no applied input leaves the box
    if kind == "cbf-qp":
        pytest.importorskip("daqp")
    if model == "hexarotor":
        doc, (lower, upper), binding = _tilted_head_on(kind), TIGHT_HEX, [0, 1, 3, 4, 5]
    else:
        monkeypatch.syspath_prepend(str(EXAMPLES))
        doc, (lower, upper), binding = _double_integrators(kind), TIGHT_DI, [0, 1]
    doc["controller"]["limits"] = {"lower": lower, "upper": upper}
    result = build(validate_document(doc)).simulate()
    assert result.status.value == "completed", result.message
    lo, hi = np.array(lower), np.array(upper)
    slack = 1e-9 * (1.0 + np.abs(hi))  # the QP's bounds hold to its tolerance, not to the bit
    reached = np.zeros(lo.shape[0], dtype=bool)
    for agent in result.agents:
        u = agent.inputs
        assert np.all(u <= hi + slack) and np.all(u >= lo - slack), f"{agent.name}: {u.min(axis=0)} .. {u.max(axis=0)}"
        reached |= np.any(np.isclose(u, hi, rtol=0, atol=1e-9) | np.isclose(u, lo, rtol=0, atol=1e-9), axis=0)
    # the limits bind on these inputs (the torques included): else the test could not tell a clip from no clip
    assert reached[binding].all(), reached


def test_input_limits_are_validated():
    with pytest.raises(InputError, match=r"lower\[1\]"):
        InputLimits(np.array([0.0, 2.0]), np.array([1.0, 1.0]))
    with pytest.raises(InputError, match="entries like lower"):
        InputLimits(np.zeros(2), np.ones(3))
    with pytest.raises(InputError, match="nan"):
        InputLimits(np.array([np.nan]), np.array([1.0]))
    with pytest.raises(InputError, match="excludes"):
        InputLimits(np.array([np.inf]), np.array([np.inf]))
    lim = InputLimits(np.array([-np.inf, -1.0]), np.array([1.0, np.inf]))
    np.testing.assert_array_equal(lim.clip(np.array([5.0, -5.0])), [1.0, -1.0])
    np.testing.assert_array_equal(lim.clip(np.array([-5.0, 5.0])), [-5.0, 5.0])


def test_limited_controller_checks_the_input_count():
    model = HexarotorHover()
    lqr = LQRController(model, _goal([0, 0, 1]), Q_HEX, R_HEX)
    wrapped = LimitedController(lqr, InputLimits.symmetric(np.full(6, 1.0)))
    assert wrapped.kind == "lqr" and wrapped.goal is lqr.goal and wrapped.channel_names == ("limits.saturated",)
    # limits of another size end the run at its first sample, saying so (build refuses them before: test_bad_controller_sections_name_their_dotted_path)
    wrong = LimitedController(LQRController(model, _goal([0, 0, 1]), Q_HEX, R_HEX), InputLimits(np.zeros(2), np.ones(2)))
    result = simulate([Agent("uav", model, wrong, _goal([0, 0, 0]))], SimulationConfig(t_final_s=0.01))
    assert result.status is RunStatus.CONTROL_FAILURE and "limits have 2 entries, the controller's input 6" in result.message
    assert result.n_samples == 0


# --- configuration ---------------------------------------------------------------------------


def test_a_per_agent_controller_replaces_the_scenario_one():
    doc = _head_on("apf-force", 0.05)
    doc["controller"]["apf_force"] = {"d0_m": 0.8}
    doc["agents"][1]["controller"] = {"kind": "lqr"}  # no apf_force section inherited: replaced as a whole
    built = build(validate_document(doc))
    kinds = [a.controller.kind for a in built.agents]
    assert kinds == ["apf-force", "lqr"]
    assert built.agents[0].controller.params.d0_m == 0.8  # type: ignore[attr-defined]


def _issues(doc):
    with pytest.raises(ConfigError) as info:
        build(validate_document(doc))
    return {issue.path: issue.message for issue in info.value.issues}


def test_bad_controller_sections_name_their_dotted_path():
    doc = _head_on("lqr", 0.05)
    doc["controller"]["limits"] = {"upper": [1.0, 2.0]}
    doc["controller"]["cbf"] = {"mode": "centralized"}
    issues = _issues(doc)
    assert "controller.cbf" in issues and "lqr" in issues["controller.cbf"]
    doc = _head_on("lqr", 0.05)
    doc["controller"]["limits"] = {"upper": [1.0, 2.0]}
    assert "6 inputs" in _issues(doc)["controller.limits.upper"]
    doc["controller"]["limits"] = {"lower": [0.0] * 6, "upper": [1, 1, -1, 1, 1, 1]}
    assert "upper[2]" in _issues(doc)["controller.limits.lower[2]"]
    doc = _head_on("apf-force", 0.05)
    doc["agents"][0]["controller"] = {"kind": "apf-force", "apf_force": {"d0_m": -1.0, "colour": 3}}
    issues = _issues(doc)
    assert "agents.0.controller.apf_force.colour" in issues
    doc["agents"][0]["controller"] = {"kind": "apf-force", "apf_force": {"d0_m": -1.0}}
    assert "agents.0.controller.apf_force.d0_m" in _issues(doc)
    doc["agents"][0]["controller"] = {"kind": "lqr", "nominal_avoidance": True}
    assert "agents.0.controller.nominal_avoidance" in _issues(doc)


def test_an_unknown_kind_is_a_schema_error_at_controller_kind():
    doc = _head_on("bogus", 0.05)
    with pytest.raises(ConfigError) as info:
        validate_document(doc)
    assert [i.path for i in info.value.issues] == ["controller.kind"]


def test_team_methods_cannot_be_mixed_with_single_robot_kinds():
    if not _available("orca"):
        pytest.skip("orca is not in this checkout")
    doc = _head_on("orca", 0.05)
    doc["agents"][1]["controller"] = {"kind": "sdre"}
    issues = _issues(doc)
    assert "whole team" in issues["agents.1.controller.kind"]


def test_unknown_controller_kind_on_the_command_line_is_one_line_and_exit_2(capsys, tmp_path):
    code, _, err = run_cli(["run", "circle-swap", "--set", 'controller.kind="bogus"', "--out", str(tmp_path / "x"), "--no-plot"], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "controller.kind" in err


def test_agent_refuses_a_controller_whose_goal_is_not_a_plant_state():
    # a library user who pairs a plant with a controller designed for another model is told before the run
    # (by the goal's size; a scenario is checked in full before: check_model_shapes)
    from sdreapf.models.planar_arm import PlanarArm

    lqr = LQRController(PlanarArm(), np.array([0.3, 0.2, 0.0, 0.0]), [1, 1, 0.1, 0.1], [1, 1])
    with pytest.raises(InputError, match=r"arm.controller.goal .* must be 12 numbers"):
        Agent("arm", HexarotorHover(), LimitedController(lqr, InputLimits.symmetric(np.ones(2))), np.zeros(12), geometry=SphereAtPoint())
