"""Input units: a model declares them (``input_units``), the summaries give the effort in them.

An input without a declared unit counts as ``u`` (effort in ``(u)^2 s``); the built-in models
declare theirs in their own modules.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sdreapf import Agent, SDREController, SimulationConfig, StateGroup, StateWeight, simulate
from sdreapf.errors import InputError
from sdreapf.models.hexarotor import HexarotorHover, HexarotorRigidBody
from sdreapf.models.kind import input_units_of
from sdreapf.models.planar_arm import PlanarArm
from sdreapf.results import metrics
from sdreapf.results.files import save_run
from sdreapf.results.summary import console_lines, summarize


class Cart:
    """A cart on a line with a wheel: x = [p, v, angle, rate] (m, m/s, rad, rad/s), u = [F, tau] (N, N m), unit mass and inertia."""

    state_names = ("p", "v", "angle", "rate")
    input_names = ("F", "tau")
    state_groups = (StateGroup("position", (0,), "m"), StateGroup("velocity", (1,), "m/s"))

    def A(self, x):
        A = np.zeros((4, 4))
        A[0, 1] = A[2, 3] = 1.0
        return A

    def B(self, x):
        B = np.zeros((4, 2))
        B[1, 0] = B[3, 1] = 1.0
        return B

    def feedforward(self, x):
        return np.zeros(2)

    def f(self, x, u):
        return self.A(x) @ x + self.B(x) @ u

    def collision_point(self, x):
        return np.array([x[0], 0.0])


class CartWithUnits(Cart):
    input_units = ("N", "N m")


def _run(model):
    controller = SDREController(model, np.zeros(4), StateWeight(np.eye(4)), np.eye(2))
    return simulate([Agent("cart", model, controller, np.array([1.0, 0.0, 0.5, 0.0]))], SimulationConfig(t_final_s=0.2, dt_s=0.01))


def test_a_user_model_declaring_units_gets_them_in_its_summary(tmp_path):
    result = _run(CartWithUnits())
    s = save_run(result, tmp_path / "run")
    cart = s.agents["cart"]
    assert cart.control_effort_by_unit.keys() == {"N^2 s", "(N m)^2 s"}
    assert cart.control_effort_unit == "mixed: N^2 s + (N m)^2 s"
    assert cart.control_effort_by_unit["N^2 s"] == cart.control_effort_by_input["F"] > 0
    assert cart.control_effort_by_unit["(N m)^2 s"] == cart.control_effort_by_input["tau"] > 0
    written = json.loads((tmp_path / "run" / "summary.json").read_text())["agents"]["cart"]
    assert written["control_effort_unit"] == "mixed: N^2 s + (N m)^2 s"
    assert written["control_effort_by_unit"].keys() == {"N^2 s", "(N m)^2 s"}
    line = next(line for line in console_lines(s) if line.strip().startswith("cart:"))
    assert "N^2 s + " in line and "(N m)^2 s" in line, line


def test_a_user_model_without_units_keeps_the_unknown_unit():
    cart = summarize(_run(Cart()), "cart").agents["cart"]
    assert cart.control_effort_unit == "(u)^2 s"
    assert cart.control_effort_by_unit.keys() == {"(u)^2 s"}
    assert cart.control_effort_by_unit["(u)^2 s"] == pytest.approx(cart.control_effort)


def test_units_given_to_the_summary_replace_the_recorded_ones():
    trace = _run(Cart()).agents[0]
    s = metrics.agent_summary(trace, np.arange(trace.states.shape[0]) * 0.01, 0.01, input_units=("N", "N"))
    assert s.control_effort_unit == "N^2 s" and s.control_effort_by_unit.keys() == {"N^2 s"}
    with pytest.raises(InputError, match="input_units"):
        metrics.agent_summary(trace, np.arange(trace.states.shape[0]) * 0.01, 0.01, input_units=("N",))


def test_the_built_in_models_declare_their_units():
    force_torque = ("N", "N", "N", "N m", "N m", "N m")
    assert input_units_of(HexarotorHover()) == force_torque == input_units_of(HexarotorRigidBody())
    assert input_units_of(PlanarArm()) == ("N m", "N m")
    assert input_units_of(Cart()) == (None, None)


@pytest.mark.parametrize("bad", ["N", ("N",), ("N", "N m", "N"), ("N", 3), ("N", "")], ids=repr)
def test_a_malformed_declaration_is_refused_naming_the_field(bad):
    class Bad(Cart):
        input_units = bad

    with pytest.raises(InputError, match="input_units") as info:
        input_units_of(Bad())
    assert info.value.field == "input_units"
