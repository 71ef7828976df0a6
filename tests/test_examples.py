"""The user-model example runs through the same team loop, from Python and from a TOML file."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.slow  # the whole example script (two runs); the scenario-file test below flies the same robots by default
def test_double_integrator_script_avoids_with_apf_and_collides_without():
    proc = subprocess.run([sys.executable, str(EXAMPLES / "double_integrators.py")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "avoided with APF; collided without" in proc.stdout


def test_user_model_from_a_scenario_file(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(EXAMPLES))
    cmd = [sys.executable, "-m", "sdreapf", "run", str(EXAMPLES / "double_integrators.toml"), "--out", str(tmp_path), "--no-plot"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["min_distance_m"] > summary["safety_margin_m"] == 0.2
    assert all(a["final_position_error_m"] < 1e-2 for a in summary["agents"].values())


def test_non_finite_collision_point_ends_the_run_as_diverged():
    import numpy as np

    from sdreapf import Agent, SDREController, SimulationConfig, StateWeight, simulate

    sys.path.insert(0, str(EXAMPLES))
    try:
        from double_integrators import PointMass
    finally:
        sys.path.remove(str(EXAMPLES))

    class BadPoint(PointMass):
        def collision_point(self, x):
            return np.array([np.nan, 0.0]) if x[0] > -0.5 else x[0:2]

    model, bad = PointMass(), BadPoint()
    R, Q0 = np.diag([0.1, 0.1]), np.diag([1.0, 1.0, 0.1, 0.1])
    agents = [
        Agent("a", bad, SDREController(model, np.array([1.0, 0, 0, 0]), StateWeight(Q0), R), np.array([-1.0, 0, 0, 0])),
        Agent("b", model, SDREController(model, np.array([0, 1.0, 0, 0]), StateWeight(Q0), R), np.array([0, -1.0, 0, 0])),
    ]
    result = simulate(agents, SimulationConfig(t_final_s=4.0, dt_s=0.01))
    assert result.status.value == "diverged" and "collision point of a" in result.message
    assert 1 < result.n_samples < 401 and np.all(np.isfinite(result.distances))
