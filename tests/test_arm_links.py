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


def test_the_arms_are_drawn_from_their_recorded_drawings_with_the_models_kinematics(tmp_path) -> None:
    """Figures, video and viewer draw each arm from the "planar-chain" drawing recorded in geometry.json, never from the scenario text.

    The chain's points are the model's forward kinematics operation for operation (bit for bit), so the drawn
    tool is the recorded collision point (to the rounding of timeseries.csv) and the drawn links are the link shapes.
    """
    from sdreapf.models.planar_arm import PlanarArmParams, link_points
    from sdreapf.results.files import load_results
    from sdreapf.viz.arm import is_arm_run
    from sdreapf.viz.drawings import PlanarChain, drawing
    from sdreapf.viz.viewer import decode, page_data

    from .test_viewer import make_run

    chain = PlanarChain((0.5, 0.0), (0.5, 0.5), ("theta1", "theta2"), 0.02, 0.025)
    params = PlanarArmParams(base_m=(0.5, 0.0))
    for q in np.random.default_rng(7).uniform(-math.pi, math.pi, (200, 2)):
        assert np.array_equal(chain.points(q), link_points(params, q))
    run = load_results(make_run(tmp_path / "links", NAME, "simulation.t_final_s=0.2"))
    assert is_arm_run(run)
    doc = page_data(run)
    frames = np.array(doc["sample_index"])
    for name, entry in zip(run.agent_names(), doc["agents"], strict=True):
        arm = drawing(run, name)
        assert isinstance(arm, PlanarChain)
        q = arm.joint_angles(run.states(name))
        assert q is not None
        tips = np.array([arm.points(x)[-1] for x in q])
        assert np.max(np.abs(tips - run.points(name))) < 1e-8
        assert entry["kind"] == "planar-chain" and entry["link_collision"] and entry["link_radius_m"] == arm.link_radius_m
        np.testing.assert_allclose(decode(entry["links"])[:, :, :2], np.array([arm.points(x) for x in q[frames]]), atol=0.5e-3 + 1e-6)
