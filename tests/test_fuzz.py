"""Fuzzing the scenario values a user can set: never a traceback, always a status.

Powers up to 1e4, gains up to 1e12, switch and floor distances and start positions from 1e-300
to 1e300, control periods from 1e-9 s to 1e3 s. Each run is short (a few control periods). The
command line must end with exit code 0 (completed), 1 (a run that failed: diverged, collided,
Riccati or numerical failure), 2 (a rejected input) or 130 (interrupted), print no traceback, and
leave ``summary.json`` whenever it exits 0 or 1.

The search is derandomized (the same examples on every run, until Hypothesis, Python or the test
changes) and starts with the inputs it has found to fail, so the outcome never depends on chance.
"""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from sdreapf.cli.commands import main


def _log_uniform(lo: float, hi: float):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


VALUES = st.fixed_dictionaries(
    {
        "power": _log_uniform(1e-3, 1e4),
        "gain": st.one_of(st.just(0.0), _log_uniform(1e-6, 1e12)),
        "d_ref_m": _log_uniform(1e-300, 1e300),
        "floor_fraction": st.floats(1e-6, 0.999),
        "x0": st.one_of(_log_uniform(1e-300, 1e300), st.just(0.0), _log_uniform(1e-300, 1e300).map(lambda v: -v)),
        "dt_s": _log_uniform(1e-9, 1e3),
        "switched": st.booleans(),
        "velocity_gain": st.one_of(st.just(0.0), _log_uniform(1e-6, 1e6)),
    }
)


OVERFLOW_CASE = {
    "power": 1.0,
    "gain": 1.0,
    "d_ref_m": 1e141,
    "floor_fraction": 0.1,
    "x0": 1e153,
    "dt_s": 0.01,
    "switched": False,
    "velocity_gain": 0.0,
}
"""Found by this search: uav1's feedback reaches 1e153 N, the sum of its squares overflowed with a RuntimeWarning."""


def _args(out, v) -> list[str]:
    return [
        "run",
        "paper-uav",
        "--no-plot",
        "--out",
        str(out / "run"),
        "--set",
        f"avoidance.power={v['power']!r}",
        "--set",
        f"avoidance.gain={v['gain']!r}",
        "--set",
        f"avoidance.d_ref_m={v['d_ref_m']!r}",
        "--set",
        f"avoidance.d_floor_m={v['d_ref_m'] * v['floor_fraction']!r}",
        "--set",
        f"avoidance.switched={'true' if v['switched'] else 'false'}",
        "--set",
        f"avoidance.velocity_gain_s_per_m={v['velocity_gain']!r}",
        "--set",
        f"agents.uav1.initial_state=[{v['x0']!r}, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]",
        "--set",
        f"simulation.dt_s={v['dt_s']!r}",
        "--set",
        f"simulation.t_final_s={5 * v['dt_s']!r}",
    ]


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,  # the same 40 examples on every run (and none replayed from a database): a pass or a failure is reproducible
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(values=VALUES)
@example(values=OVERFLOW_CASE)
def test_scenario_values_never_give_a_traceback(values, tmp_path_factory, capsys):
    out = tmp_path_factory.mktemp("fuzz")
    args = _args(out, values)
    with pytest.raises(SystemExit) as info:
        main(args)
    code = info.value.code
    _, err = capsys.readouterr()
    assert code in (0, 1, 2, 130), (code, err)
    assert "Traceback" not in err
    if code in (0, 1):
        summary = json.loads((out / "run" / "summary.json").read_text())
        assert summary["status"] in ("completed", "collided", "diverged", "riccati_failure", "numerical_failure", "control_failure")
        assert (code == 0) == (summary["status"] == "completed")
    else:
        assert len(err.strip().splitlines()) == 1, err


def test_the_reported_overflow_case_ends_with_a_status(tmp_path, capsys):
    # `--set avoidance.power=1100` used to end in a 45-line OverflowError traceback, exit 1, no files.
    with pytest.raises(SystemExit) as info:
        main(["run", "paper-uav", "--no-plot", "--out", str(tmp_path / "r"), "--set", "avoidance.power=1100", "--set", "simulation.t_final_s=0.05"])
    assert info.value.code in (0, 1)
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["avoidance_guards"]["q_max_activations"] > 0  # q saturated at q_max, counted
    assert "Traceback" not in capsys.readouterr().err


def test_the_found_effort_overflow_case_reports_the_effort(tmp_path, capsys):
    # The found case (OVERFLOW_CASE): uav1's feedback squared summed beyond 1e308 on the way to an
    # effort of about 4e306; the sum warned (an error here) and the run ended in a traceback.
    out = tmp_path / "o"
    with pytest.raises(SystemExit) as info:
        main(_args(out, OVERFLOW_CASE))
    _, err = capsys.readouterr()
    assert info.value.code in (0, 1), err
    assert "Traceback" not in err
    agents = json.loads((out / "run" / "summary.json").read_text())["agents"]
    for name, a in agents.items():
        # representable (about 4e306 for uav1, 47 times below the float range): reported, not inf (null)
        assert isinstance(a["control_effort"], float) and math.isfinite(a["control_effort"]), (name, a["control_effort"])
        assert a["control_effort"] == pytest.approx(sum(a["control_effort_by_input"].values()), rel=1e-12)
    assert agents["uav1"]["control_effort"] > 1e300


def test_norms_and_efforts_beyond_the_squares_range_are_finite_or_inf():
    from sdreapf.results.metrics import row_norms, square_integrals

    # no floating-point warning in any of these (warnings are errors here)
    assert row_norms(np.array([[3e200, 4e200]]))[0] == pytest.approx(5e200, rel=1e-15)
    assert row_norms(np.array([[1e308, 1e308]]))[0] == pytest.approx(math.sqrt(2) * 1e308, rel=1e-15)  # squares far beyond the range
    assert row_norms(np.array([[1.5e308, 1.5e308]]))[0] == math.inf  # 2.1e308: the norm itself is beyond the range
    assert row_norms(np.array([[math.inf, 1.0], [0.0, 0.0]])).tolist() == [math.inf, 0.0]
    assert math.isnan(row_norms(np.array([[math.nan, 1e300]]))[0])
    # 100 samples of 1e154 held for 1 ms: 1e307 (the squares' sum, 1e310, is beyond the range)
    assert square_integrals(np.full((100, 1), 1e154), 1e-3)[0] == pytest.approx(1e307, rel=1e-12)
    assert square_integrals(np.full((2, 1), 1e200), 1.0)[0] == math.inf
    assert square_integrals(np.zeros((0, 2)), 0.1).tolist() == [0.0, 0.0]
