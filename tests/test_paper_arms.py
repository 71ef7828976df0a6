"""The paper's two arm simulations (Section IV-A) as shipped, and the arm figures and animation.

Reference numbers come from real runs (docs/reproduction.md, Case A). Tolerances: halving the
control period moves the minimum distances below 0.05 mm in simulation 1 and 0.4 mm in
simulation 2 and the both-responsible contact time by 0.13 ms, so 0.5 mm, 1 mm and 2 ms leave room
for solver round-off without hiding a change of outcome (every margin to the 0.05 m collision
radius is at least 0.026 m).
"""

from __future__ import annotations

import numpy as np
import pytest

from sdreapf.config.scenario import build, load_scenario
from sdreapf.errors import InputError
from sdreapf.experiments.runner import run_scenario
from sdreapf.results.files import load_results
from sdreapf.results.metrics import settling_time
from sdreapf.sim.trajectory import RunStatus, SimulationResult
from sdreapf.viz.arm import animate, is_arm_run
from sdreapf.viz.figures import save_figures

THRESHOLD_M = 0.05  # end-effector centres: two tool spheres of 2.5 cm


def run(name: str, *overrides: str) -> SimulationResult:
    built = build(load_scenario(name, list(overrides)))
    assert built.config.safety_margin_m == 0.0
    assert all(a.geometry.sphere_radius() == THRESHOLD_M / 2 for a in built.agents)  # the paper's model: end-effectors only
    result = built.simulate()
    if not overrides or all("dt_s" not in o for o in overrides):
        # every shipped arm scenario resolves its closed loop at its own control period
        assert result.undersampled_samples == 0 and result.max_sampling_ratio < 1.0
    return result


def arrival_s(result: SimulationResult, agent: int, tol_m: float) -> float | None:
    trace = result.agents[agent]
    err = np.linalg.norm(trace.points - trace.goal_point, axis=1)
    return settling_time(result.t, err, tol_m / err[0])


@pytest.mark.slow
def test_simulation_1_with_default_parameters_collides_with_the_term_and_not_without():
    # The opposite of the paper's claim (see docs/reproduction.md): the term speeds both arms up
    # and brings the left end-effector across the right one's goal while it is still there.
    on, off = run("paper-arms-1"), run("paper-arms-1-off")
    assert on.status is RunStatus.COMPLETED and off.status is RunStatus.COMPLETED
    assert on.riccati.failures == 0 and off.riccati.failures == 0
    assert on.centre_distances.min() == pytest.approx(0.01629, abs=5e-4)
    assert on.first_collision_s == pytest.approx(0.502, abs=2e-3)
    # Without the term neither arm reaches its goal in the paper's 1 s: the left is 0.18 m short,
    # and the distance is still falling at t = 1 s.
    assert off.first_collision_s is None
    assert off.centre_distances.min() == pytest.approx(0.0766, abs=5e-4)
    assert np.argmin(off.centre_distances[:, 0]) == off.n_samples - 1
    assert np.linalg.norm(off.agents[0].points[-1] - off.agents[0].goal_point) > 0.15


@pytest.mark.slow
def test_simulation_2_right_responsible_avoids_and_the_right_arm_arrives_first():
    result = run("paper-arms-2")
    assert result.status is RunStatus.COMPLETED and result.riccati.failures == 0
    d = result.centre_distances[:, 0]
    # d falls monotonically to the goals' own separation (0.1 m): no approach below it.
    assert d.min() == pytest.approx(0.1023, abs=1e-3) and d.min() > THRESHOLD_M
    assert result.first_collision_s is None
    for tol in (0.05, 0.02):
        left, right = arrival_s(result, 0, tol), arrival_s(result, 1, tol)
        assert right is not None and left is not None and right < left - 0.1
    assert np.nanmax(result.agents[1].q) > 1e4 and np.nanmax(result.agents[0].q) == 1.0


@pytest.mark.slow
def test_simulation_2_without_the_term_is_exactly_mirror_symmetric_and_collides():
    result = run("paper-arms-2-off", "simulation.t_final_s=3.0")
    left, right = result.agents[0].states, result.agents[1].states
    # the mirror image of (th1, th2) is (pi - th1, -th2); round-off keeps it to ~1e-15 rad
    assert np.max(np.abs(right[:, 0] - (np.pi - left[:, 0])) + np.abs(right[:, 1] + left[:, 1])) < 1e-12
    assert result.centre_distances.min() < 1e-3
    assert result.first_collision_s == pytest.approx(2.476, abs=2e-3)


@pytest.mark.slow
def test_simulation_2_with_the_term_on_both_arms_collides():
    result = run("paper-arms-2-both")
    assert result.status is RunStatus.COLLIDED and result.riccati.failures == 0
    assert result.first_collision_s == pytest.approx(1.9736, abs=2e-3)
    left, right = result.agents[0].points[-1], result.agents[1].points[-1]
    assert left[0] == pytest.approx(-right[0], abs=1e-9) and left[1] == pytest.approx(right[1], abs=1e-9)


def test_a_control_period_too_long_for_the_stiff_approach_is_reported():
    # At 1 ms the both-responsible approach (q = 1/d^5 -> 3e6) outruns the sampled loop.
    result = run("paper-arms-2-both", "simulation.dt_s=0.001")
    assert result.undersampled_samples > 0 and result.max_sampling_ratio > 2
    assert any("control period too long" in e for e in result.events)


@pytest.mark.slow
def test_simulation_1_minimum_distance_is_converged_in_the_control_period():
    coarse, fine = run("paper-arms-1"), run("paper-arms-1", "simulation.dt_s=0.0005")
    assert abs(coarse.centre_distances.min() - fine.centre_distances.min()) < 5e-5


def test_arm_runs_get_workspace_and_joint_figures_and_an_animation(tmp_path):
    outcome = run_scenario(load_scenario("paper-arms-1", ["simulation.t_final_s=0.05"]), tmp_path)
    loaded = load_results(outcome.out_dir)
    assert is_arm_run(loaded)
    written = {p.name for p in save_figures(loaded, tmp_path, formats=("png",))}
    assert {"fig_workspace.png", "fig_joints.png", "fig_distance.png"} <= written
    gif = animate(loaded, tmp_path / "arms.gif", fps=40)
    assert gif.stat().st_size > 1000
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 3  # 0.05 s at 40 fps: frames at 0, 0.025, 0.05 s
    with pytest.raises(InputError, match=r"\.gif or \.mp4"):
        animate(loaded, tmp_path / "arms.avi")
    try:
        import imageio_ffmpeg  # noqa: F401 - the optional 'video' extra
    except ImportError:
        with pytest.raises(InputError, match=r"sdreapf\[video\]"):
            animate(loaded, tmp_path / "arms.mp4")
    else:
        assert animate(loaded, tmp_path / "arms.mp4", fps=40).stat().st_size > 1000


def test_animation_refuses_runs_that_are_not_arms(tmp_path):
    outcome = run_scenario(load_scenario("paper-uav", ["simulation.t_final_s=0.002"]), tmp_path)
    loaded = load_results(outcome.out_dir)
    assert not is_arm_run(loaded)
    assert "fig_workspace.png" not in {p.name for p in save_figures(loaded, tmp_path, formats=("png",))}
    with pytest.raises(InputError, match="planar arms"):
        animate(loaded, tmp_path / "x.gif")
