"""Every method for every model whose point has relative degree 2, and what a scenario build checks first.

* ``examples/double_integrators.toml`` (a user's point masses) runs with each of the five methods;
  ORCA's point tracker gives the point the acceleration (v* - v) / tau through p'' = a0 + Bp u; a
  planar ORCA team keeps its discs apart; a kinematic model (relative degree 1) is refused by the
  methods that act on the point's acceleration, with the rule;
* the replacement form of ``q`` (position weights 0): one rule for every method, checked when the
  scenario is built, naming ``agents.<i>.q``, its value and what to write instead (library: a
  typed error; command line: one line, exit 2, nothing written);
* a user model whose ``A``, ``B``, ``f`` or feed-forward has the wrong shape at the initial state,
  and a user factory that raises, are refused the same way.
"""

from __future__ import annotations

import copy
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from sdreapf.config.build import build
from sdreapf.config.loading import validate_document
from sdreapf.control.lqr import LQRController
from sdreapf.control.orca import ORCAParams, PointVelocityTracker, orca_team
from sdreapf.control.registry import METHODS
from sdreapf.errors import ConfigError, InputError
from sdreapf.models.base import StateGroup
from sdreapf.models.geometry import SphereAtPoint
from sdreapf.models.kinematics import point_dynamics
from sdreapf.models.registry import ModelBundle
from sdreapf.sim.config import Agent, SimulationConfig
from sdreapf.sim.simulate import simulate

from .helpers import run_cli

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
KINDS = list(METHODS)  # every registered method: a new one joins these tests by registering
HERE = __name__  # this module, importable as 'tests.test_every_method' for the 'module:callable' models below


@pytest.fixture
def examples_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))


def _example() -> dict:
    return tomllib.loads((EXAMPLES / "double_integrators.toml").read_text(encoding="utf-8"))


def _with(doc: dict, kind: str | None = None, **agent_1) -> dict:
    doc = copy.deepcopy(doc)
    if kind is not None:
        doc["controller"] = {"kind": kind}
    doc["agents"][1].update(agent_1)
    return doc


def _issues(doc: dict) -> dict[str, str]:
    with pytest.raises(ConfigError) as info:
        build(validate_document(doc))
    return {issue.path: issue.message for issue in info.value.issues}


def _cli_refuses(doc: dict, tmp_path: Path, capsys) -> str:
    """Run ``doc`` on the command line: exit 2, one line on stderr, no results folder; return the line."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "scenario.toml"
    path.write_text(tomli_w.dumps(doc))
    out = tmp_path / "out"
    code, _, err = run_cli(["run", str(path), "--out", str(out), "--no-plot", "--no-view"], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert not out.exists()
    return lines[0]


# --- the user's point masses fly every method ------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_the_double_integrator_example_runs_with_every_method(kind, examples_path):
    if kind == "cbf-qp":
        pytest.importorskip("daqp")
    result = build(validate_document(_with(_example(), kind))).simulate()
    assert result.status.value == "completed" and result.n_samples == 801, result.message
    errors = [float(np.linalg.norm(a.points[-1] - a.goal[:2])) for a in result.agents]
    if kind in ("apf-force", "cbf-qp"):
        # the crossing is symmetric about y = x and both robots react alike: the classic deadlock, short of contact
        assert np.nanmin(result.distances) > 0.04 and min(errors) > 0.5
    else:
        assert max(errors) < 0.01
    if kind == "orca":
        assert result.agents[0].report.maxima["tracker_spectral_abscissa"] == -1.0 / ORCAParams().tracker_time_constant_s


def test_the_point_tracker_gives_the_point_the_commanded_acceleration(examples_path):
    from double_integrators import PointMass

    model = PointMass(mass_kg=2.0, drag_kg_per_s=0.3)
    params = ORCAParams(tracker_time_constant_s=0.2)
    tracker = PointVelocityTracker(model, np.zeros(4), params, 0.01)
    x, v_star = np.array([0.3, -0.2, 0.5, 1.0]), np.array([1.5, -0.5])
    u, u_ff = tracker(x, v_star)
    point = point_dynamics(model, x)
    np.testing.assert_allclose(point.acceleration(u), (v_star - x[2:4]) / 0.2, rtol=1e-6)
    np.testing.assert_array_equal(u_ff, np.zeros(2))
    with pytest.raises(InputError) as info:
        PointVelocityTracker(model, np.zeros(4), params, 0.25)
    assert info.value.field == "tracker_time_constant_s"


def test_a_planar_orca_team_keeps_its_discs_apart_and_arrives(examples_path):
    from double_integrators import PointMass

    model, r = PointMass(), 0.1
    starts = [np.array([-1.0, 0.01, 0, 0]), np.array([1.0, -0.01, 0, 0])]
    goals = [np.array([1.0, 0.01, 0, 0]), np.array([-1.0, -0.01, 0, 0])]
    policy = orca_team([model] * 2, goals, [r] * 2, [None] * 2, ORCAParams(), 0.01)
    agents = [Agent(f"m{i}", model, c, s, geometry=SphereAtPoint(r), policy=policy) for i, (c, s) in enumerate(zip(policy.members, starts, strict=True))]
    result = simulate(agents, SimulationConfig(t_final_s=6.0, dt_s=0.01))
    assert result.status.value == "completed"
    assert result.centre_distances.min() > 2 * r * 0.95  # head-on, 2 cm apart: ORCA steers them around each other
    assert max(float(np.linalg.norm(a.states[-1] - g)) for a, g in zip(result.agents, goals, strict=True)) < 0.01


def test_a_planar_orca_robot_flies_around_a_disc(examples_path):
    from double_integrators import PointMass

    from sdreapf.models.geometry import SphereObstacle
    from sdreapf.sim.config import World

    model, r, disc = PointMass(), 0.1, SphereObstacle("disc", centre_m=(0.0, 0.0), radius_m=0.3)
    goal = np.array([1.5, 0.02, 0.0, 0.0])
    policy = orca_team([model], [goal], [r], [None], ORCAParams(), 0.01, obstacles=[disc])
    agent = Agent("m", model, policy.members[0], np.array([-1.5, 0.02, 0.0, 0.0]), geometry=SphereAtPoint(r), policy=policy)
    result = simulate([agent], SimulationConfig(t_final_s=6.0, dt_s=0.01), world=World(obstacles=(disc,)))
    assert result.status.value == "completed" and result.first_collision_s is None
    assert result.obstacle_distances.min() > -0.01 * r  # slides along the disc within a sample's motion
    assert np.linalg.norm(result.agents[0].states[-1] - goal) < 0.01
    with pytest.raises(InputError) as info:  # a planar team has no ground, no vertical cylinder
        from sdreapf.models.geometry import GroundObstacle

        orca_team([model], [goal], [r], [None], ORCAParams(), 0.01, obstacles=[GroundObstacle("floor")])
    assert info.value.field == "obstacles[0]" and "planar" in info.value.reason


@dataclass(frozen=True)
class SingleIntegrator:
    """A kinematic point p' = u: relative degree 1 (the input moves the velocity directly)."""

    state_names: tuple[str, ...] = ("px", "py")
    input_names: tuple[str, ...] = ("vx", "vy")
    state_groups: tuple[StateGroup, ...] = (StateGroup("position", (0, 1), "m"),)

    def A(self, x):
        return np.zeros((2, 2))

    def B(self, x):
        return np.eye(2)

    def feedforward(self, x):
        return np.zeros(2)

    def f(self, x, u):
        return np.asarray(u, dtype=float).copy()

    def collision_point(self, x):
        return x[0:2]


def single_integrator(params, plant):
    model = SingleIntegrator()
    return ModelBundle(plant=model, design=model, state_from_point=lambda p: np.asarray(p, dtype=float))


def _kinematic_doc(kind: str) -> dict:
    agent = {"model": f"{HERE}:single_integrator", "q": [1.0, 1.0], "r": [1.0, 1.0]}
    return {
        "name": "kinematic",
        "simulation": {"t_final_s": 1.0, "dt_s": 0.01},
        "controller": {"kind": kind},
        "agents": [{**agent, "name": "a", "initial_point": [-1.0, 0.0], "goal_point": [1.0, 0.0]}],
    }


def test_a_kinematic_model_is_refused_by_the_point_methods_with_the_rule(tmp_path, capsys):
    with pytest.raises(InputError) as info:
        orca_team([SingleIntegrator()], [np.zeros(2)], [0.1], [None], ORCAParams(), 0.01)
    assert info.value.field == "models[0]" and "relative degree 2" in info.value.reason and "input vx" in info.value.reason
    for kind in ("apf-force", "cbf-qp", "orca"):
        issues = _issues(_kinematic_doc(kind))
        assert list(issues) == ["agents.0.model"]
        assert f"{kind} acts on the point's acceleration" in issues["agents.0.model"] and "relative degree 2" in issues["agents.0.model"]
    for kind in ("sdre", "lqr"):  # the regulators do not need the point's dynamics
        assert build(validate_document(_kinematic_doc(kind))).simulate().status.value == "completed"
    line = _cli_refuses(_kinematic_doc("orca"), tmp_path, capsys)
    assert "agents.0.model" in line and "relative degree 2" in line


# --- the weight rule, for every method -------------------------------------------------------

REPLACEMENT = [0.0, 0.0, 0.1, 0.1]


def _replacement(kind: str) -> dict:
    """The example with b's position weights 0 (the replacement form) and the method ``kind``."""
    doc = _with(_example(), kind, q=REPLACEMENT)
    if kind == "sdre":  # b carries the term at every sample only under the static rule, as responsible: make it yield sometimes
        doc["responsibility"] = {"rule": "farther-yields"}
        doc["agents"][0]["avoidance_entries"] = [1.0, 1.0, 0.0, 0.0]
    return doc


@pytest.mark.parametrize("kind", ["sdre", "lqr", "apf-force", "cbf-qp"])
def test_zero_position_weights_are_refused_for_a_regulator_that_runs_on_q_alone(kind, examples_path, tmp_path, capsys):
    issues = _issues(_replacement(kind))
    assert list(issues) == ["agents.1.q"]
    message = issues["agents.1.q"]
    assert message.startswith(f"{REPLACEMENT!r}: q[0] (px), q[1] (py) are 0 and ")
    assert "write a weight > 0 there, e.g. q = [1.0, 1.0, 0.1, 0.1]" in message
    reason = {
        "sdre": "under the 'farther-yields' rule b carries the APF term only while it yields",
        "lqr": "lqr regulates on q alone",
        "apf-force": "the nominal SDRE of apf-force regulates on q alone (nominal_avoidance = false)",
        "cbf-qp": "the nominal SDRE of cbf-qp regulates on q alone (nominal_avoidance = false)",
    }[kind]
    assert reason in message
    if kind in ("apf-force", "cbf-qp"):
        assert "or set controller.nominal_avoidance = true" in message
    line = _cli_refuses(_replacement(kind), tmp_path, capsys)
    assert "agents.1.q" in line and f"{REPLACEMENT!r}" in line


@pytest.mark.parametrize("kind", KINDS)
def test_the_replacement_form_builds_where_the_apf_term_always_weighs_the_position(kind, examples_path):
    # static rule, b responsible: its SDRE (or a nominal SDRE that keeps the term) always has q(d) > 0 on the position;
    # orca does not read q (its tracker has its own weights)
    if kind == "cbf-qp":
        pytest.importorskip("daqp")
    doc = _with(_example(), kind, q=REPLACEMENT)
    if kind == "lqr":
        assert "agents.1.q" in _issues(doc)  # lqr has no APF term: refused whatever the rule
        return
    if kind in ("apf-force", "cbf-qp"):
        doc["controller"]["nominal_avoidance"] = True
    doc["simulation"]["t_final_s"] = 0.5
    assert build(validate_document(doc)).simulate().status.value == "completed"


def test_a_robot_that_does_not_carry_the_term_needs_its_own_weights(examples_path):
    doc = _with(_example(), None)
    doc["agents"][0]["q"] = REPLACEMENT  # a is not responsible: its SDRE runs on q alone
    message = _issues(doc)["agents.0.q"]
    assert "a is not in avoidance.responsible" in message and "or list 'a' in avoidance.responsible" not in message  # a has no avoidance_entries
    doc["agents"][0]["avoidance_entries"] = [1.0, 1.0, 0.0, 0.0]
    assert "or list 'a' in avoidance.responsible" in _issues(doc)["agents.0.q"]


def test_the_lqr_refuses_undetectable_weights_as_a_library(examples_path):
    from double_integrators import PointMass

    with pytest.raises(InputError) as info:
        LQRController(PointMass(), np.array([0.0, 1.0, 0.0, 0.0]), REPLACEMENT, [0.1, 0.1])
    assert info.value.field == "Q" and info.value.value == REPLACEMENT and "px, py" in info.value.reason


# --- the user's model, evaluated once at the initial state -------------------------------------


@dataclass(frozen=True)
class Misshapen:
    """A point mass whose ``which`` function returns an array of the wrong shape (or raises)."""

    which: str = "A"
    state_names: tuple[str, ...] = ("px", "py", "vx", "vy")
    input_names: tuple[str, ...] = ("Fx", "Fy")
    state_groups: tuple[StateGroup, ...] = ()

    def A(self, x):
        if self.which == "raise":
            raise RuntimeError("A is not written yet")
        A = np.zeros((4, 4))
        A[0:2, 2:4] = np.eye(2)
        return A[:3] if self.which == "A" else A

    def B(self, x):
        B = np.vstack([np.zeros((2, 2)), np.eye(2)])
        return B.T if self.which == "B" else B

    def feedforward(self, x):
        return np.zeros(3 if self.which == "feedforward" else 2)

    def f(self, x, u):
        xdot = np.concatenate([x[2:4], u[:2]])
        return xdot[:2] if self.which == "f" else xdot

    def collision_point(self, x):
        return x[0:2]


def misshapen(params, plant):
    model = Misshapen(**params)
    return ModelBundle(plant=model, design=model, state_from_point=lambda p: np.r_[p, 0.0, 0.0])


@pytest.mark.parametrize(
    "which, fragment",
    [
        ("A", "A(x) at the initial state has shape (3, 4), expected (4, 4) (n = 4 states, m = 2 inputs)"),
        ("B", "B(x) at the initial state has shape (2, 4), expected (4, 2)"),
        ("feedforward", "feedforward(x) at the initial state has shape (3,), expected (2,)"),
        ("f", "f(x, u) at the initial state has shape (2,), expected (4,)"),
        ("raise", "A(x), B(x) at the initial state raised RuntimeError: A is not written yet"),
    ],
)
def test_a_user_model_of_the_wrong_shape_is_refused_before_anything_runs(which, fragment, examples_path, tmp_path, capsys):
    doc = _example()
    for agent in doc["agents"]:
        agent["model"], agent["params"] = f"{HERE}:misshapen", {"which": which}
    issues = _issues(doc)
    assert set(issues) == {"agents.0.model", "agents.1.model"}
    assert issues["agents.0.model"].startswith(f"'{HERE}:misshapen': {fragment}")
    line = _cli_refuses(doc, tmp_path, capsys)
    assert fragment in line


def raising_factory(params, plant):
    raise RuntimeError("licence server unreachable")


def test_a_factory_that_raises_is_one_typed_error_naming_the_factory(tmp_path, capsys, monkeypatch):
    doc = _kinematic_doc("sdre")
    doc["agents"][0]["model"] = f"{HERE}:raising_factory"
    assert _issues(doc) == {"agents.0.model": f"'{HERE}:raising_factory': the factory raised RuntimeError: licence server unreachable"}
    line = _cli_refuses(doc, tmp_path / "factory", capsys)
    assert line.endswith(f"agents.0.model: '{HERE}:raising_factory': the factory raised RuntimeError: licence server unreachable")
    # a module that fails while it is imported is reported the same way
    (tmp_path / "broken_at_import.py").write_text("raise RuntimeError('no GPU here')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    doc["agents"][0]["model"] = "broken_at_import:make"
    assert _issues(doc) == {"agents.0.model": "'broken_at_import:make': importing 'broken_at_import' raised RuntimeError: no GPU here"}
    sys.modules.pop("broken_at_import", None)
