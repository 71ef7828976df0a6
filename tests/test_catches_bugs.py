"""Study rows and Riccati acceptance: cases built so that a plausible slip in the code changes the outcome.

* every seed of a study draws its own team (a generator stream that ignored its seed would make a
  study of 200 seeds one run 200 times);
* ``makespan_s`` is the last robot's arrival, None when one never arrives;
* a robot that flies through an obstacle is not safe, and its run is not a success;
* the normalized residual check of :func:`sdreapf.riccati.accept` rejects a K that every other
  check would pass.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from sdreapf.blas import single_blas_thread
from sdreapf.config.build import build
from sdreapf.config.loading import validate_document
from sdreapf.errors import RiccatiError, RiccatiFailure
from sdreapf.experiments import study as st
from sdreapf.experiments import study_metrics as sm
from sdreapf.results.summary import summarize
from sdreapf.riccati import FastCareSolver, RiccatiChecks, accept, normalized_residual
from sdreapf.riccati import core as riccati_core

from .helpers import write_dedented

RESIDUAL_TOL = 1e-8
"""The documented default of ``RiccatiChecks.residual_tol`` (docs/reliability.md)."""


def write(folder: Path, name: str, body: str) -> Path:
    return write_dedented(folder, body, name)


# --- seeds: every seed its own team --------------------------------------------------------------

SEEDED_STUDY = """
    name = "seeded"
    [seeds]
    count = 3
    root = 11
    [overrides]
    "simulation.t_final_s" = 0.2
    [[scenarios]]
    base = "random-encounters"
    agents = [3]
    [[scenarios]]
    base = "obstacle-field"
    agents = [2]
    [methods.sdre]
"""


def team(spec: st.RunSpec) -> tuple[list[list[float]], list[list[float]], list[list[float]]]:
    """Starts, goals and obstacle centres of a planned run (what the generator drew)."""
    doc = spec.document
    obstacles = [list(o["centre_m"]) for o in doc.get("obstacles", [])]
    return [a["initial_point"] for a in doc["agents"]], [a["goal_point"] for a in doc["agents"]], obstacles


def test_every_seed_of_a_study_draws_its_own_team_and_the_same_seed_the_same_team(tmp_path):
    path = write(tmp_path, "study.toml", SEEDED_STUDY)
    specs = st.plan_study(st.load_study(path), tmp_path)
    again = st.plan_study(st.load_study(path), tmp_path)
    assert [s.run_id for s in specs] == [s.run_id for s in again]  # the same seed, the same run
    assert [s.document for s in specs] == [s.document for s in again]
    for generator in ("random-encounters", "obstacle-field"):
        runs = [s for s in specs if s.labels["generator"] == generator]
        assert [s.labels["seed"] for s in runs] == [0, 1, 2]
        assert len({s.labels["generator_seed"] for s in runs}) == 3
        assert len({s.run_id for s in runs}) == 3
        for a, b in itertools.combinations(runs, 2):
            starts_a, goals_a, pillars_a = team(a)
            starts_b, goals_b, pillars_b = team(b)
            which = f"{generator}, seeds {a.labels['seed']} and {b.labels['seed']}"
            if generator == "random-encounters":  # every start and goal is drawn
                assert all(x != y for x, y in zip(starts_a + goals_a, starts_b + goals_b, strict=True)), f"{which}: a start or goal repeats"
            else:  # fixed lanes, every pillar jittered
                assert starts_a == starts_b and goals_a == goals_b
                assert all(x != y for x, y in zip(pillars_a, pillars_b, strict=True)), f"{which}: a pillar repeats"
    # and the rows measure different runs: no two seeds give the same closest approach or path
    rows = [st.run_one(s) for s in specs if s.labels["generator"] == "random-encounters"]
    assert [r["status"] for r in rows] == ["completed"] * 3
    for column in ("min_centre_distance_m", "path_length_ratio", "control_effort"):
        assert len({r[column] for r in rows}) == 3, f"{column}: {[r[column] for r in rows]}"


# --- a run where robot 1 flies through a pillar and the robots arrive at different times ---------

PILLAR_SCENARIO = """
    name = "pillar-hit"
    description = "uav1 (1.5 m move) flies through a pillar with avoidance off; uav2 (3 m move, 3 m away) has a clear lane."
    [simulation]
    t_final_s = 4.0
    safety_margin_m = 0.0
    stop_on_collision = false
    [avoidance]
    gain = 0.0
    [[obstacles]]
    name = "post"
    kind = "cylinder"
    centre_m = [0.0, 0.1]
    radius_m = 0.15
    [[agents]]
    name = "uav1"
    model = "hexarotor"
    plant = "hover"
    initial_state = [-0.75, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    goal = [0.75, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    q = [1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0]
    avoidance_entries = [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
    r = [0.01, 0.01, 0.01, 1, 1, 1]
    [[agents]]
    name = "uav2"
    model = "hexarotor"
    plant = "hover"
    initial_state = [-1.5, 3, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    goal = [1.5, 3, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    q = [1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0]
    avoidance_entries = [1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
    r = [0.01, 0.01, 0.01, 1, 1, 1]
"""

PILLAR_STUDY = """
    name = "pillar"
    [seeds]
    count = 1
    [[scenarios]]
    base = "pillar.toml"
    [methods.no-avoidance]
"""


@pytest.fixture(scope="module")
def pillar_run(tmp_path_factory):
    """(spec, row) of the study run of :data:`PILLAR_SCENARIO`, and its SimulationResult."""
    folder = tmp_path_factory.mktemp("pillar")
    write(folder, "pillar.toml", PILLAR_SCENARIO)
    (spec,) = st.plan_study(st.load_study(write(folder, "study.toml", PILLAR_STUDY)), folder)
    row = st.run_one(spec)
    with single_blas_thread():  # as run_one
        result = build(validate_document(spec.document, spec.run_id)).simulate()
    return spec, row, result


def test_a_robot_through_an_obstacle_is_not_safe_and_the_run_is_no_success(pillar_run):
    _, row, result = pillar_run
    s = summarize(result, "study")
    hits = {(o.agent, o.obstacle) for o in s.obstacles if o.contacts}
    assert hits == {("uav1", "post")}  # uav1 through the post, uav2 clear
    assert all(p.contacts == 0 for p in s.pairs) and row["min_separation_m"] > 0  # no robot-robot contact
    # everything else would make it a success: completed, both arrived, no deadlock
    assert row["status"] == "completed" and row["finish_rate"] == 1.0 and row["deadlock"] is False
    assert row["collision"] is True and row["contacts"] == 1
    assert row["safe_rate"] == 0.5 and row["success_rate"] == 0.5
    assert row["success"] is False


def test_makespan_is_the_last_arrival_and_none_when_a_robot_never_arrives(pillar_run):
    _, row, result = pillar_run
    s = summarize(result, "study")
    first, last = s.agents["uav1"].arrival_time_s, s.agents["uav2"].arrival_time_s
    assert first is not None and last is not None and first < last - 0.1  # uav1 (1.5 m) arrives well before uav2 (3 m)
    assert sm.measured_row(result)["makespan_s"] == last
    assert row["makespan_s"] == pytest.approx(last, abs=1e-9)  # the study's own run of the same spec
    # constructed arrivals: the last one is the first robot's, then the second robot's; then a robot that never arrives
    names = list(s.agents)
    assert names == ["uav1", "uav2"]

    def with_arrivals(times):
        agents = {n: dataclasses.replace(s.agents[n], arrived=t is not None, arrival_time_s=t) for n, t in zip(names, times, strict=True)}
        return sm.measured_row(result, summary=dataclasses.replace(s, agents=agents))

    assert with_arrivals([2.5, 1.25])["makespan_s"] == 2.5
    assert with_arrivals([1.25, 2.5])["makespan_s"] == 2.5
    never = with_arrivals([1.25, None])  # documented: the latest arrival when every robot arrived, else None
    assert never["makespan_s"] is None and never["finish_rate"] == 0.5 and never["success"] is False


# --- Riccati: what only the residual check rejects ----------------------------------------------


def _problem() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A 2-axis double integrator with coupled weights (n = 4, m = 2)."""
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    B = np.zeros((4, 2))
    B[2, 0] = B[3, 1] = 1.0
    Q = np.diag([4.0, 1.0, 0.5, 0.25])
    Q[0, 1] = Q[1, 0] = 0.5
    R = np.diag([0.1, 0.2])
    return A, B, Q, R


def _off_solution() -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """The problem and a K = K* + 1e-4 ||K*|| I: PSD, stabilizing, normalized residual ~1e-5."""
    A, B, Q, R = _problem()
    K_true = sla.solve_continuous_are(A, B, Q, R)
    K = K_true + 1e-4 * np.linalg.norm(K_true, 2) * np.eye(4)
    assert 1e3 * RESIDUAL_TOL < normalized_residual(A, B, Q, R, K) < 1e-3  # between the tolerance and a loose one
    assert np.linalg.eigvalsh(K)[0] > 0  # PSD
    assert np.max(np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ K)).real) < -0.1  # stabilizing
    return (A, B, Q, R), K


def test_the_residual_check_rejects_a_k_whose_newton_correction_went_wrong(monkeypatch):
    """The forward-error estimate trusts the Lyapunov solve of the Newton correction; the residual does not.

    A Lyapunov solve that returned a zero correction makes the estimate 0 and leaves K as it was:
    PSD and stabilizing, so only the residual, recomputed from K, rejects it.
    """
    (A, B, Q, R), K = _off_solution()
    refined = accept(A, B, Q, R, K, RiccatiChecks(), "test")  # with the real correction: refined and accepted
    assert refined.residual <= RESIDUAL_TOL
    monkeypatch.setattr(riccati_core, "_lyapunov", lambda A_cl, M: np.zeros_like(M))
    with pytest.raises(RiccatiError) as info:
        accept(A, B, Q, R, K, RiccatiChecks(), "test")
    assert info.value.reason is RiccatiFailure.RESIDUAL_TOO_LARGE


def test_residual_only_fast_solver_does_not_return_a_warm_start_above_the_residual_tolerance():
    """``FastCareSolver(accuracy_check=False)`` returns a warm start on its residual alone: the tolerance is the only gate."""
    A, B, Q, R = _problem()
    solver = FastCareSolver(accuracy_check=False)
    first = solver.solve(A, B, Q, R)
    Q2 = Q * (1.0 + 1e-3)  # the previous K now has a normalized residual ~3e-5
    assert 1e3 * RESIDUAL_TOL < normalized_residual(A, B, Q2, R, first.K) < 1e-3
    second = solver.solve(A, B, Q2, R)
    assert second.residual <= RESIDUAL_TOL
    assert normalized_residual(A, B, Q2, R, second.K) <= RESIDUAL_TOL
