"""The user-model example runs through the same team loop, from Python and from a TOML file."""

import json
import os
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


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
    assert summary["min_distance_m"] > summary["collision_threshold_m"]
    assert all(a["final_position_error_m"] < 1e-2 for a in summary["agents"].values())
