"""paper-arms-links (docs/teams.md, "Arm links"): the shipped link scenario can do what it is for, and does.

* geometry, no simulation: along the straight joint-space paths a right-first order is collision
  free: the responsible right arm's whole path clears the left arm standing at its start, and the
  left arm's whole path clears the right arm at its goal. An APF inside Q(x) only changes how fast
  the responsible arm regulates, not where it goes, so without such an order no setting of the term
  can avoid the contact (the first version of the scenario had none and collided whatever the weights);
* sampling, no simulation: at the cap q = q_max the right arm's LQR gain at every elbow angle keeps
  the sampling ratio ||K B|| dt below the controller's limit, so the 1 ms zero-order hold resolves the
  closed loop for any q the law can produce (with paper-arms-2's Q = diag(q, q, q, q) the ratio is
  121 at q_max = 1e8: the first version diverged to 4e23 at 0.70 s and ended in a Riccati failure);
* the run: it completes without a contact and both arms arrive; with the term off (Q_r = I4, as
  paper-arms-2-off) the links collide while the end-effectors stay apart.

The runs assert outcomes (status, contact or not, arrivals), not the distances of docs/teams.md.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_continuous_are

from sdreapf.config.scenario import BuiltScenario, build, load_scenario
from sdreapf.control.sdre import SAMPLING_RATIO_LIMIT, SDREController
from sdreapf.models.geometry import surface_distance
from sdreapf.results.summary import summarize
from sdreapf.sim.config import Agent

NAME = "paper-arms-links"
OFF = ["avoidance.gain=0", "agents.right.q=[1, 1, 1, 1]"]  # nobody carries the term, Q_r = Q_l = I4


def _surface(one: Agent, x_one: np.ndarray, other: Agent, x_other: np.ndarray) -> float:
    shapes = [a.geometry.shapes(x, a.plant.collision_point(x)) for a, x in ((one, x_one), (other, x_other))]
    return float(surface_distance(*shapes))


def _sdre(agent: Agent) -> SDREController:
    assert isinstance(agent.controller, SDREController)
    return agent.controller


def _path(agent: Agent, initial: np.ndarray, s: float) -> np.ndarray:
    return np.asarray(initial + s * (_sdre(agent).goal - initial))


def right_first_margins(built: BuiltScenario, samples: int = 201) -> tuple[float, float]:
    """Smallest surface distance (m) of the right arm's path to the left arm at its start, and of the left arm's path to the right arm at its goal."""
    left, right = built.agents
    x_left, x_right = (np.asarray(a.initial_state, dtype=np.float64) for a in built.scenario.agents)
    s = np.linspace(0.0, 1.0, samples)
    right_goal = _sdre(right).goal
    right_path = min(_surface(left, x_left, right, _path(right, x_right, si)) for si in s)
    left_path = min(_surface(left, _path(left, x_left, si), right, right_goal) for si in s)
    return right_path, left_path


def worst_sampling_ratio_at_cap(built: BuiltScenario) -> float:
    """max over theta2 of ||K B|| dt for the right arm's weight at q = q_max (zero rates, where A does not depend on theta1)."""
    controller = _sdre(built.agents[1])
    weight = controller.weight
    law = weight.terms[0].law
    Q = weight.assemble(np.array([law.gain * law.q_max]))
    R = controller.R
    worst = 0.0
    for theta2 in np.linspace(0.0, math.pi, 37):
        x = np.array([0.0, theta2, 0.0, 0.0])
        A, B = controller.model.A(x), controller.model.B(x)
        K = np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))
        worst = max(worst, float(np.linalg.norm(K @ B)) * built.config.dt_s)
    return worst


def test_a_right_first_order_is_collision_free() -> None:
    built = build(load_scenario(NAME))
    assert [a.name for a in built.agents] == ["left", "right"] and list(built.scenario.avoidance.responsible) == ["right"]
    right_path, left_path = right_first_margins(built)
    assert right_path > 0 and left_path > 0


def test_the_control_period_resolves_the_loop_up_to_the_cap() -> None:
    built = build(load_scenario(NAME))
    assert worst_sampling_ratio_at_cap(built) < SAMPLING_RATIO_LIMIT


def test_the_paper_arms_2_weight_would_not_be_resolved() -> None:
    """The check above can fail: with every entry weighted (Q_r = q I4) the ratio at q_max = 1e8 is far above the limit."""
    built = build(load_scenario(NAME, ["agents.right.q=[0, 0, 0, 0]", "agents.right.avoidance_entries=[1, 1, 1, 1]"]))
    assert worst_sampling_ratio_at_cap(built) > 10 * SAMPLING_RATIO_LIMIT


def test_the_shipped_run_avoids_the_link_collision_that_happens_without_the_term() -> None:
    with_term = build(load_scenario(NAME))
    result = with_term.simulate()
    s = summarize(result, NAME)
    assert s.status == "completed" and result.riccati.failures == 0
    assert not s.collision and s.sampling["undersampled_samples"] == 0
    assert all(agent.arrived for agent in s.agents.values())
    # without the term, run until well past the first contact: the links overlap, the end-effectors do not
    off = build(load_scenario(NAME, [*OFF, "simulation.t_final_s=3"]))
    s_off = summarize(off.simulate(), NAME)
    assert s_off.status == "completed" and s_off.collision
    assert s_off.min_centre_distance_m is not None and s_off.min_centre_distance_m > 0.05 + 0.1  # tool spheres (2 x 0.025 m) more than 0.1 m apart
