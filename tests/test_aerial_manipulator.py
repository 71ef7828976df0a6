"""The aerial manipulator (sdreapf.models.aerial_manipulator): the paper's hexarotor with a 2-DoF arm, from the shipped URDF.

* the robot: nq 9, nv 8, eight actuators (six rotors through the paper's allocation, two joint
  torques), 1.55 kg, the points body and tool, the shapes of the URDF;
* physics: with gravity, drag and inputs off a free flight conserves Pinocchio's centroidal momentum
  to 1e-12 over 2 s (RK4, 1 ms); at rest the feed-forward holds any attitude and arm pose
  (f(x, u_ff) = 0), with every rotor inside [0, 8] N over the arm's whole range;
* what the kind declares: actuators (limits, lag, the allocator over the 8 x 8 block mixer), sensors,
  wind, demand, drawing, the state at a point, the enclosing sphere, bad options;
* the scenarios: both build; the encounter's geometry is what its comment says (the bodies alone pass,
  the arms touch at an even crossing); the runs (slow): without avoidance the arms collide, with the
  shipped term the robots pass without contact and arrive (ideal profile); the pillar run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdreapf.config.build import BuiltScenario
from sdreapf.config.scenario import build, load_scenario
from sdreapf.errors import InputError
from sdreapf.models import aerial_manipulator as am
from sdreapf.models.actuators import ActuatorSettings
from sdreapf.models.geometry import surface_distance
from sdreapf.models.hexarotor import ALLOCATION_WEIGHTS, ROTOR_NAMES, HexarotorParams, RotorAllocation, rotation_zyx
from sdreapf.models.registry import BUILTIN_MODELS
from sdreapf.results.summary import RunSummary, summarize
from sdreapf.rk4 import rk4_step

pin = pytest.importorskip("pinocchio")

REACH = (-1.26, 0.0)  # the scenario's arm pose: shoulder 72 deg, elbow straight


@pytest.fixture(scope="module")
def kind() -> am.AerialManipulatorKind:
    return am.from_table({"arm_rest_rad": list(REACH)}, None)


def _state(kind: am.AerialManipulatorKind, *, p: object = (0.0, 0.0, 1.0), eta: object = (0.0, 0.0, 0.0), arm: object = REACH) -> np.ndarray:
    x = np.zeros(len(kind.plant.state_names))
    x[0:3], x[3:6], x[6:8] = p, eta, arm
    return x


# --- the robot ---------------------------------------------------------------------------------


def test_the_registry_builds_it_and_its_dimensions_are_the_issues(kind: am.AerialManipulatorKind) -> None:
    assert BUILTIN_MODELS[am.NAME] is am.from_table
    model = kind.urdf.pin_model
    assert (model.nq, model.nv) == (9, 8)
    assert kind.plant.state_names == ("x", "y", "z", "phi", "theta", "psi", "shoulder", "elbow", "u", "v", "w", "p", "q", "r", "dshoulder", "delbow")
    assert kind.plant.input_names == ("Fx", "Fy", "Fz", "tau_x", "tau_y", "tau_z", "tau_shoulder", "tau_elbow")
    assert kind.actuation.names == (*ROTOR_NAMES, "tau_shoulder", "tau_elbow")  # nu = nv - 6 + 6 rotors
    assert kind.actuation.idealized and kind.label == "aerial-manipulator" and kind.design is kind.urdf.design
    assert kind.urdf.total_mass_kg == pytest.approx(1.55, abs=1e-12)  # 1.2 body + 0.1 servo + 0.15 + 0.04 + 0.06
    assert [p.name for p in kind.points] == ["body", "tool"]
    assert kind.geometry.labels == ("body", "upper-arm", "forearm", "tool")
    assert kind.geometry.radius_m == (HexarotorParams().collision_radius_m, 0.025, 0.02, 0.03)
    assert kind.arrival_tolerance_m == 0.05 and kind.has_state_at_point


def test_the_mixer_is_the_papers_allocation_and_the_thrust_to_weight_is_about_three(kind: am.AerialManipulatorKind) -> None:
    mixer = kind.actuation.mixer
    np.testing.assert_array_equal(mixer[0:6, 0:6], RotorAllocation(HexarotorParams()).matrix)
    np.testing.assert_array_equal(mixer[6:, 6:], np.eye(2))
    assert not np.any(mixer[0:6, 6:]) and not np.any(mixer[6:, 0:6])
    thrust = 6 * 8.0 * math.cos(math.radians(20.0))
    assert thrust / (1.55 * 9.81) == pytest.approx(2.97, abs=0.005)


def test_the_points_are_the_body_origin_and_the_tool_frame(kind: am.AerialManipulatorKind) -> None:
    x = _state(kind, p=(0.5, -0.2, 1.3), arm=(0.0, 0.0))
    body, tool = (p.position(x) for p in kind.points)
    np.testing.assert_allclose(body, [0.5, -0.2, 1.3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(tool, [0.5, -0.2, 1.3 - 0.06 - 0.22 - 0.2], rtol=0, atol=1e-15)  # hanging straight down
    x = _state(kind, arm=(-math.pi / 2, 0.0))  # stretched toward body -y
    np.testing.assert_allclose(kind.points[1].position(x), [0.0, -0.42, 1.0 - 0.06], rtol=0, atol=1e-15)


# --- physics -----------------------------------------------------------------------------------


def test_a_free_flight_conserves_the_centroidal_momentum() -> None:
    """Gravity, drag and inputs off, 2 s of RK4 at 1 ms from a tumbling start: Pinocchio's h_G (linear, angular) within 1e-12."""
    free = am.from_table({"gravity_m_s2": [0, 0, 0], "base_drag_kg_per_s": [0, 0, 0]}, None)
    model, plant = free.urdf.pin_model, free.urdf.model
    data = model.createData()

    def momentum(x: np.ndarray) -> np.ndarray:
        h = pin.computeCentroidalMomentum(model, data, plant.configuration(x), plant.velocity(x))
        return np.concatenate([h.linear, h.angular])

    rng = np.random.default_rng(1)
    x = _state(free, p=(0.3, -0.2, 1.0), eta=(0.1, -0.2, 0.3), arm=(0.7, -1.1))
    x[8:16] = np.concatenate([rng.normal(0, 0.5, 6), rng.normal(0, 1.0, 2)])
    h0, u = momentum(x), np.zeros(8)
    worst = 0.0
    for _ in range(2000):
        x = rk4_step(free.plant.f, x, u, 1e-3)
        worst = max(worst, float(np.max(np.abs(momentum(x) - h0))))
    assert np.abs(h0).max() > 0.3  # a real motion: the body and the arm tumble
    assert abs(x[6] - 0.7) > 0.1  # the arm moved
    assert worst <= 1e-12


@pytest.mark.parametrize("eta", [(0.0, 0.0, 0.0), (0.2, -0.15, 0.8)])
@pytest.mark.parametrize("arm", [(0.0, 0.0), REACH, (1.7, -2.5)])
def test_the_feedforward_holds_any_pose_at_rest(kind: am.AerialManipulatorKind, eta: tuple[float, float, float], arm: tuple[float, float]) -> None:
    x = _state(kind, eta=eta, arm=arm)
    u_ff = kind.design.feedforward(x)
    xdot = kind.plant.f(x, u_ff)
    assert np.max(np.abs(xdot)) <= 1e-12 * (1.0 + np.max(np.abs(u_ff)))
    A, B = kind.design.sdc(x)
    np.testing.assert_allclose(A @ x, np.zeros_like(x), atol=1e-12)  # at rest: the SDC error form has no drift


def test_the_hover_thrusts_are_inside_the_rotor_range_over_the_arms_whole_range(kind: am.AerialManipulatorKind) -> None:
    weight_share = 1.55 * 9.81 / (6 * math.cos(math.radians(20.0)))
    np.testing.assert_allclose(am.hover_thrusts(kind, _state(kind, arm=(0.0, 0.0))), [weight_share] * 6, rtol=1e-12)  # 2.70 N each
    thrusts = np.array([am.hover_thrusts(kind, _state(kind, arm=(s, e))) for s in np.linspace(-1.745, 1.745, 15) for e in np.linspace(-2.618, 2.618, 15)])
    assert thrusts.min() > 1.7 and thrusts.max() < 3.7  # measured: 1.77 .. 3.62 N
    low, high = am.ROTOR_THRUST_N
    assert low < thrusts.min() and thrusts.max() < high


# --- what the kind declares --------------------------------------------------------------------


def test_the_realistic_actuators(kind: am.AerialManipulatorKind) -> None:
    model = kind.actuators()
    a = model.actuation
    np.testing.assert_array_equal(a.lower, [0.0] * 6 + [-4.1, -4.1])
    np.testing.assert_array_equal(a.upper, [8.0] * 6 + [4.1, 4.1])
    assert model.lag.up_s == model.lag.down_s == 0.03
    assert "XM430-W350" in a.source and "30 ms" in a.source and "[0, 8] N" in a.source
    np.testing.assert_array_equal(model.allocate.weights, [*ALLOCATION_WEIGHTS, 1e4, 1e4])
    # a command the actuators can give is realized exactly (the hover), one they cannot stays inside the limits
    x = _state(kind)
    u = kind.design.feedforward(x)
    a_hover = model.allocate(u)
    np.testing.assert_allclose(a.mixer @ a_hover, u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a_hover[6:], u[6:], rtol=0, atol=1e-15)
    too_much = model.allocate(u + np.array([300.0, 0, 0, 0, 0, 0, 9.0, 0]))
    assert np.all(too_much >= a.lower - 1e-12) and np.all(too_much <= a.upper + 1e-12)
    assert too_much[6] == pytest.approx(4.1)
    overridden = kind.actuators(ActuatorSettings(upper=10.0, time_constant_up_s=0.0))
    assert overridden.actuation.upper[0] == 10.0 and overridden.lag.up_s == 0.0 and "realism.actuators.upper" in overridden.actuation.source


def test_the_sensors_the_wind_and_the_demand(kind: am.AerialManipulatorKind) -> None:
    assert set(kind.sensors) == {"position", "attitude", "velocity", "angular_velocity", "joints", "joint_rates"}
    assert kind.sensors["joints"].std == 1e-4 and kind.sensors["position"].std == 1e-3
    eta = np.array([0.1, -0.2, 0.7])
    x = _state(kind, eta=eta)
    wind = np.array([1.0, -2.0, 0.5])
    expected = np.concatenate([rotation_zyx(eta).T @ (0.25 * wind), np.zeros(5)])
    np.testing.assert_allclose(kind.wind_inputs(x, wind), expected, rtol=0, atol=1e-15)
    u_ff = kind.design.feedforward(_state(kind))
    phrase = kind.describe_demand(np.vstack([u_ff, u_ff]))
    thrusts = am.hover_thrusts(kind, _state(kind))
    rotor = int(np.argmax(thrusts))
    assert phrase is not None and phrase.startswith(
        f"peak rotor thrust {thrusts[rotor]:.3g} N ({ROTOR_NAMES[rotor]}; a rotor gives 0..8 N); peak body force 15.2 N"
    )
    assert "joint tau_shoulder" in phrase
    assert kind.describe_demand(np.full((2, 8), np.nan)) is None


def test_the_drawing_is_the_rotorcraft_with_its_links(kind: am.AerialManipulatorKind) -> None:
    record = kind.drawing.record()
    assert record["body"] == "links" and record["shapes"] == ["body", "upper-arm", "forearm", "tool"] and record["dim"] == 3
    assert record["rotorcraft"] == {"rotors": 6, "arm_length_m": 0.2, "rotor_radius_m": 0.125, "position": ["x", "y", "z"], "attitude": ["phi", "theta", "psi"]}
    assert kind.outputs is not None and kind.outputs.output_names[0] == "shape.body.ax" and len(kind.outputs.output_names) == 4 * 6


def test_the_state_at_a_point_and_the_mechanism(kind: am.AerialManipulatorKind) -> None:
    x = kind.state_at_point(np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(x, _state(kind, p=(1.0, 2.0, 3.0)))
    with pytest.raises(InputError, match="3 finite numbers"):
        kind.state_at_point(np.array([1.0, 2.0]))
    mech = kind.mechanism
    assert mech is not None and mech.floating and [h.name for h in mech.links] == ["shoulder", "elbow"] and kind.plant_is_mechanism
    assert mech.base is not None and mech.base.mass_kg == pytest.approx(1.3)  # the body and the shoulder servo, merged
    assert mech.base_drag_kg_per_s == (0.25, 0.25, 0.25) and mech.gravity_m_s2 == (0.0, 0.0, -9.81)


def test_the_enclosing_sphere_holds_every_shape_and_touches_the_stretched_arm() -> None:
    sphere = am.from_table({"collision_geometry": "sphere"}, None)
    geometry = sphere.geometry
    assert geometry.sphere_radius() == pytest.approx(0.06 + 0.22 + 0.2 + 0.03, abs=1e-12)  # 0.51 m
    (entry,) = geometry.describe()
    assert entry["kind"] == "sphere" and entry["encloses"] == ["body", "upper-arm", "forearm", "tool"] and "enclosing sphere" in entry["note"]
    shapes = sphere.urdf.link_shapes
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = _state(sphere, p=rng.normal(0, 1, 3), eta=rng.uniform(-0.5, 0.5, 3), arm=rng.uniform(-math.pi, math.pi, 2))
        a, b = shapes.ends(x)
        reach = np.maximum(np.linalg.norm(a - x[0:3], axis=1), np.linalg.norm(b - x[0:3], axis=1)) + np.asarray(shapes.radius_m)
        assert reach.max() <= geometry.sphere_radius() + 1e-12
    a, _ = shapes.ends(_state(sphere, arm=(0.0, 0.0)))
    assert np.linalg.norm(a[3] - [0, 0, 1.0]) + 0.03 == pytest.approx(geometry.sphere_radius(), abs=1e-12)  # tight: the hanging arm
    assert sphere.drawing.record()["shapes"] == ["body", "upper-arm", "forearm", "tool"]  # the arm is still recorded and drawn


@pytest.mark.parametrize(
    ("params", "plant", "field"),
    [
        ({"collision_geometry": "links"}, None, "params.collision_geometry"),
        ({"arm_rest_rad": [0.1]}, None, "params.arm_rest_rad"),
        ({"arm_rest_rad": [0.1, math.nan]}, None, "params.arm_rest_rad[1]"),
        ({"mass_kg": 2.0}, None, "params.mass_kg"),
        ({}, "hover", "plant"),
        ({"gravity_treatment": "sdc"}, None, "params.gravity_treatment"),
    ],
)
def test_bad_options_name_their_field(params: dict[str, object], plant: str | None, field: str) -> None:
    with pytest.raises(InputError) as err:
        am.from_table(params, plant)
    assert err.value.field == field


# --- the scenarios -----------------------------------------------------------------------------


def test_both_scenarios_build_and_cbf_and_orca_accept_the_enclosing_sphere() -> None:
    built = build(load_scenario("aerial-manipulators"))
    assert [a.kind.label for a in built.agents] == ["aerial-manipulator"] * 2
    assert built.world.distance == "surface" and built.world.rule.name == "static"
    am2 = built.agents[1].controller
    assert am2.weight.responsible and not built.agents[0].controller.weight.responsible
    attitude = list(built.agents[1].kind.layout["attitude"].indices)
    np.testing.assert_array_equal(np.diag(am2.weight(0.5).Q)[attitude], [10, 10, 10])  # the term never touches the attitude
    spheres = ["agents.am1.params.collision_geometry=sphere", "agents.am2.params.collision_geometry=sphere"]
    for method in ("cbf-qp", "orca"):
        team = build(load_scenario("aerial-manipulators", [f"controller.kind={method}", *spheres]))
        assert [a.geometry.sphere_radius() for a in team.agents] == [pytest.approx(0.51)] * 2
    pillar = build(load_scenario("aerial-manipulator-pillar"))
    assert [o.describe()["kind"] for o in pillar.world.obstacles] == ["cylinder"]


def test_the_encounter_geometry_bodies_pass_arms_touch() -> None:
    """At the crossing (equal x): the spheres 0.15 m apart, each tool 0.087 m outside the other body, the arms overlapping by 0.06 m at equal heights."""
    built = build(load_scenario("aerial-manipulators"))
    one, other = built.agents

    def gap(z_one: float, z_other: float, labels: tuple[str, str] | None = None) -> float:
        x1, x2 = one.x0.copy(), other.x0.copy()
        x1[0] = x2[0] = 0.0
        x1[2], x2[2] = z_one, z_other
        s1, s2 = (a.geometry.shapes(x, x[0:3]) for a, x in ((one, x1), (other, x2)))
        if labels is not None:
            keep = [a.geometry.labels.index(label) for a, label in zip((one, other), labels, strict=True)]
            s1, s2 = (type(s)(s.a[[k]], s.b[[k]], s.radius_m[[k]]) for s, k in zip((s1, s2), keep, strict=True))
        return surface_distance(s1, s2)

    assert gap(1.2, 1.2, ("body", "body")) == pytest.approx(0.8 - 2 * 0.325, abs=1e-12)
    assert gap(1.2, 1.2, ("tool", "body")) == pytest.approx(0.087, abs=0.001)
    assert gap(1.2, 1.2) == pytest.approx(-0.06, abs=0.001)  # the forearms and tools overlap
    assert gap(1.2, 1.2 - 0.055) < 0 < gap(1.2, 1.2 - 0.065)  # about 6 cm of height between them clears the arms


def _run(overrides: list[str]) -> tuple[object, RunSummary]:
    built = build(load_scenario("aerial-manipulators", overrides))
    result = built.simulate()
    return result, summarize(result, "aerial-manipulators")


def test_without_avoidance_the_arms_collide() -> None:
    result, summary = _run(["avoidance.gain=0", "simulation.t_final_s=3"])
    assert summary.complete and summary.collision
    assert summary.min_distance_m is not None and summary.min_distance_m < -0.02


@pytest.mark.slow
def test_with_the_term_the_responsible_robot_passes_first_without_contact() -> None:
    result, summary = _run([])
    assert summary.complete and not summary.collision and summary.arrived_all
    assert summary.min_distance_m is not None and summary.min_distance_m > 0.05


@pytest.mark.slow
def test_the_pillar_run_clears_the_pillar_and_arrives() -> None:
    built = build(load_scenario("aerial-manipulator-pillar"))
    result = built.simulate()
    summary = summarize(result, "aerial-manipulator-pillar")
    assert summary.complete and summary.arrived_all
    assert all(o.min_distance_m is not None and o.min_distance_m > 0 for o in summary.obstacles)


SPHERES = ["agents.am1.params.collision_geometry=sphere", "agents.am2.params.collision_geometry=sphere"]


def _orca_built() -> BuiltScenario:
    """aerial-manipulators flown by ORCA around the enclosing spheres, with its trackers checked: the declared floating-base LQR, stable."""
    from sdreapf.control.orca import FLOATING_BASE_LQR, FloatingBaseVelocityTracker

    assert am.AerialManipulatorKind().velocity_tracker == FLOATING_BASE_LQR
    built = build(load_scenario("aerial-manipulators", ["controller.kind=orca", *SPHERES]))
    policy = built.agents[0].policy
    assert all(isinstance(t, FloatingBaseVelocityTracker) for t in policy.trackers)
    assert all(t.spectral_abscissa < 0 for t in policy.trackers)
    return built


def test_orca_gets_the_declared_floating_base_tracker_and_it_is_stable() -> None:
    """The default run's share of the flight below: what ORCA is built with (the flight itself is a whole scenario)."""
    _orca_built()


@pytest.mark.slow  # the whole scenario; the test above checks the trackers it is built with by default
def test_orca_flies_it_with_the_floating_base_tracker_without_tumbling() -> None:
    """ORCA's point tracker let the bodies tumble (diverged at 0.28 s): the declared floating-base LQR keeps them level; they pass and arrive."""
    built = _orca_built()
    result = built.simulate()
    summary = summarize(result, "aerial-manipulators")
    assert summary.complete and not summary.collision and summary.arrived_all
    assert summary.min_distance_m is not None and summary.min_distance_m > 0  # between the enclosing spheres
    for trace in result.agents:
        attitude = np.asarray(trace.states)[:, 3:5]
        assert np.all(np.isfinite(attitude)) and float(np.max(np.abs(attitude))) < 0.1  # roll and pitch, rad (measured 0.0032)


def test_the_console_says_the_collision_shape_is_the_enclosing_sphere() -> None:
    from sdreapf.results.summary import console_lines

    result = build(load_scenario("aerial-manipulators", ["controller.kind=lqr", "simulation.t_final_s=0.01", SPHERES[0]])).simulate()
    summary = summarize(result, "aerial-manipulators")
    assert set(summary.enclosing_spheres) == {"am1"}  # am2 keeps its capsules
    lines = console_lines(RunSummary.from_json(summary.to_json()))  # what the results record, read back
    expected = "  am1: collision shape: the enclosing sphere (0.51 m) of body, upper-arm, forearm, tool, not its shapes"
    assert expected in lines
    assert not any(line.startswith("  am2: collision shape") for line in lines)
    plain = summarize(build(load_scenario("aerial-manipulators", ["controller.kind=lqr", "simulation.t_final_s=0.01"])).simulate(), "aerial-manipulators")
    assert plain.enclosing_spheres == {} and "enclosing_spheres" not in plain.to_dict()
