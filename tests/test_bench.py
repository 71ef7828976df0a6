"""Smoke runs of the benchmark code paths (tiny sizes; no timing is asserted, only the report's shape)."""

import json

import numpy as np
import pytest

from sdreapf.cli.commands import main
from sdreapf.config.scenario import build, load_scenario
from sdreapf.experiments.bench import PARTS, format_tables, run_benchmark
from sdreapf.experiments.bench_agents import kernels_switched, with_solvers
from sdreapf.experiments.bench_memory import memory
from sdreapf.experiments.bench_scaling import circle_team, team_vs_paper
from sdreapf.experiments.bench_solve import densified, stacked, trajectory_problems
from sdreapf.experiments.bench_study import study_throughput


def test_problem_transforms_keep_the_solution():
    import scipy.linalg as sla

    problems = trajectory_problems("paper-uav", "uav2", 3)
    assert len(problems) == 3 and problems[0][0].shape == (12, 12)
    both = stacked(problems, problems)
    assert both[0][0].shape == (24, 24) and both[0][1].shape == (24, 12)
    A, B, Q, R = problems[-1]
    A2, B2, Q2, R2 = densified([problems[-1]], seed=1)[0]
    P, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(12, 12)))
    K, K2 = sla.solve_continuous_are(A, B, Q, R), sla.solve_continuous_are(A2, B2, Q2, R2)
    np.testing.assert_allclose(K2, P @ K @ P.T, rtol=1e-8, atol=1e-10)


def test_the_compared_teams_get_new_solvers_and_kernels_and_keep_their_reach():
    from sdreapf import accel
    from sdreapf.riccati.core import ScipyCareSolver
    from sdreapf.sim.simulate import simulate

    built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.01"]))
    agents = with_solvers(built, lambda design, checks: ScipyCareSolver(checks), compiled=False)
    for old, new in zip(built.agents, agents, strict=True):
        assert type(new.controller.solver) is ScipyCareSolver and new.controller is not old.controller
        assert not new.plant.uses_compiled_kernels and not new.controller.model.uses_compiled_kernels
        assert old.plant.uses_compiled_kernels == accel.AVAILABLE  # the built team is left as it was
        assert new.policy.controller is new.controller and new.policy.range_m == old.policy.range_m
    assert simulate(agents, built.config, world=built.world).status.value == "completed"
    plain = object()
    assert kernels_switched(plain, False) is plain


def test_circle_team_builds_n_agents():
    built = build(load_scenario("paper-uav", circle_team(5, 0.01)))
    assert [a.name for a in built.agents] == [f"uav{i}" for i in range(1, 6)]


def test_benchmark_smoke_run_and_cli(tmp_path, capsys):
    from sdreapf.experiments.bench_scaling import swarm_available

    report = run_benchmark(steps=3, repeats=1, t_final_s=0.005, team_counts=(2, 34), team_t_final_s=0.003, parts=("solve", "end-to-end", "scaling"))
    assert set(report) >= {"machine", "per_solve", "end_to_end", "scaling", "scaling_control"} and "team" not in report
    assert report["machine"]["cores"] >= 1 and report["machine"]["cpu"]
    for methods in report["per_solve"].values():
        assert methods["scipy"]["speedup_vs_scipy"] == 1.0
        assert all(r["max_residual"] < 1e-8 for r in methods.values())
    assert [r["scenario"] for r in report["end_to_end"]] == ["paper-uav", "paper-arms-2"]
    assert all(r["max_state_difference"] < 1e-6 and r["max_state_difference_plain_loop"] < 1e-6 for r in report["end_to_end"])
    for r in report["end_to_end"]:
        before, during = r["fast_runs_before_during"]
        during_plain, during_checked = r["fast_runs_during_plain_checked"]
        assert before == 1 and during_plain >= 1 and during_checked >= 1 and during == during_plain + during_checked
        assert len(r["fast_wall_s_runs"]) == before + during
        assert r["fast_wall_s"] == pytest.approx(np.mean(r["fast_wall_s_runs"][before:])) and r["speedup_vs_best_fast_run"] >= r["speedup"]
        # speedup is against the plain loop, with the fast runs made during it; the checked loop's ratio beside it
        assert r["speedup"] == pytest.approx(r["plain_loop_wall_s"] / r["fast_wall_s_during_plain_loop"])
        assert r["speedup_vs_checked_loop"] == pytest.approx(r["scipy_loop_wall_s"] / r["fast_wall_s_during_checked_loop"])
        assert r["checked_vs_plain_loop"] == pytest.approx(r["scipy_loop_wall_s"] / r["plain_loop_wall_s"]) and r["plain_loop_status"] == "completed"
    swept = [(r["agents"], r["culled"], r["default"]) for r in report["scaling"] if r["scenario"] == "circle-swap"]
    assert swept == [(2, True, "full"), (2, False, "full"), (34, True, "culled"), (34, False, "culled")]
    assert all(isinstance(r["culled"], bool) and r["us_per_agent_step"] > 0 for r in report["scaling"])
    for r in report["scaling"]:
        mode = "culled" if r["culled"] else "full"
        assert r["us_per_agent_step"] == r[f"us_per_agent_step_{mode}"] and r["scene_us_per_agent"] == r[f"scene_us_per_agent_{mode}"]
    references = {r["culled"]: r for r in report["scaling"] if r["agents"] == 2}  # no 8-robot row: the smallest is the reference
    assert all(r["x_vs_8"] == 1.0 for r in references.values())
    swarm = [r for r in report["scaling"] if r["scenario"] != "circle-swap"]
    if swarm_available():  # a short sweep's swarm row is of the sweep's largest size
        assert [(r["scenario"], r["agents"], r["culled"], r["us_per_agent_step_full"]) for r in swarm] == [("formation-grid", 34, True, None)]
        assert "scaling_note" not in report
    else:
        assert swarm == [] and "formation-grid" in report["scaling_note"]
    assert [(r["robots"], r["copies"]) for r in report["scaling_control"]] == [(2, 1), (34, 17)]
    assert all(r["status"] == "completed" and r["x_vs_paper_uav"] > 0 for r in report["scaling_control"])
    lines = format_tables(report)
    assert lines[0].startswith("machine: ")
    scaling_lines = 2 + 2 + len(swarm) + 1 + (0 if swarm else 2)
    assert len(lines) == 2 + (2 + sum(len(m) for m in report["per_solve"].values()) + 1) + (2 + 2 + 1) + scaling_lines + (2 + 2 + 1)
    json.dumps(report, default=float)
    out = tmp_path / "b" / "bench.json"
    with pytest.raises(SystemExit) as info:
        main(["bench", "--quick", "--parts", "scaling", "--out", str(out)])
    assert info.value.code == 0
    written = json.loads(out.read_text())
    assert [r["agents"] for r in written["scaling"] if r["scenario"] == "circle-swap"] == [2, 2, 4, 4, 40, 40] and written["parts"] == ["scaling"]
    assert [r["culled"] for r in written["scaling"]][:2] == [True, False]
    assert {"agents", "us_per_agent_step", "culled"} <= set(written["scaling"][0]) and written["scaling_control"]
    printed = capsys.readouterr().out
    assert "culling gain" in printed and "host-state control" in printed


def test_the_plain_scipy_solver_is_scipy_and_the_gain_without_checks():
    import scipy.linalg as sla

    from sdreapf.experiments.bench_end_to_end import PlainScipyCareSolver
    from sdreapf.riccati.core import ScipyCareSolver

    A, B, Q, R = trajectory_problems("paper-uav", "uav2", 2)[-1]
    plain = PlainScipyCareSolver().solve(A, B, Q, R)
    K = sla.solve_continuous_are(A, B, Q, R)
    np.testing.assert_array_equal(plain.K, K)
    np.testing.assert_array_equal(plain.gain, np.linalg.solve(R, B.T @ K))
    assert np.isnan(plain.residual) and np.isnan(plain.spectral_abscissa) and plain.method == "scipy-plain"
    checked = ScipyCareSolver().solve(A, B, Q, R)  # the checked solver refines the same K: the gains agree to its accuracy
    np.testing.assert_allclose(plain.gain, checked.gain, rtol=1e-8, atol=1e-10)


def test_the_methods_part_times_every_method_against_the_sdre():
    from sdreapf.experiments.bench_methods import METHODS, method_overrides, methods_cost, methods_table

    rows = methods_cost(agents=4, t_final_s=0.003, rounds=2)
    assert [r["method"] for r in rows] == ["sdre", "lqr", "apf-force", "cbf-qp", "cbf-qp centralized", "orca"] == [name for name, _ in METHODS]
    assert all({"method", "agents", "us_per_agent_step", "x_vs_sdre"} <= set(r) for r in rows)
    assert all(r["agents"] == 4 and r["status"] == "completed" and len(r["us_per_agent_step_runs"]) == 2 for r in rows)
    assert all(r["us_per_agent_step"] == min(r["us_per_agent_step_runs"]) <= r["us_per_agent_step_median"] for r in rows)
    assert rows[0]["x_vs_sdre"] == 1.0
    for r in rows[1:]:
        assert r["x_vs_sdre"] == pytest.approx(r["us_per_agent_step"] / rows[0]["us_per_agent_step"])
    # the centralized CBF-QP is the CBF-QP with one team QP: the override reaches the built controller
    centralized = build(load_scenario("random-encounters", method_overrides(dict(METHODS)["cbf-qp centralized"], 4, 0.003)))
    assert all(a.controller.kind == "cbf-qp" and a.policy.params.mode == "centralized" for a in centralized.agents)
    table = methods_table(rows)
    assert len(table) == 2 + len(rows) + 1 and table[2].startswith("| sdre | 4 |")
    with pytest.raises(ValueError, match="rounds"):
        methods_cost(rounds=0)


def test_the_host_state_control_copies_fly_the_paper_trajectory():
    from sdreapf.experiments.bench_copies import COPY_SPACING_M, host_control, host_control_table, paper_uav_copies
    from sdreapf.experiments.bench_scaling import control_robots

    short = ["simulation.t_final_s=0.05"]
    paper = build(load_scenario("paper-uav", short)).simulate()
    copies = build(paper_uav_copies(3, short))
    assert [a.name for a in copies.agents] == [f"uav{r}_{k}" for k in range(3) for r in (1, 2)]
    assert copies.scenario.avoidance.responsible == ["uav2_0", "uav2_1", "uav2_2"]
    result = copies.simulate()
    for k in range(3):
        for r in range(2):
            states = result.agents[2 * k + r].states.copy()
            states[:, 1] -= COPY_SPACING_M * k
            np.testing.assert_allclose(states, paper.agents[r].states, rtol=0, atol=1e-12)  # shifted coordinates: rounding only
    rows = host_control([2, 4], t_final_s=0.003)
    assert [(r["robots"], r["copies"], r["status"]) for r in rows] == [(2, 1, "completed"), (4, 2, "completed")]
    assert all(r["paper_uav_us_per_agent_step"] == pytest.approx(np.mean(r["paper_uav_us_per_agent_step_runs"])) for r in rows)
    assert len(host_control_table(rows)) == 2 + 2 + 1
    assert control_robots((2, 4, 8, 16, 32, 64, 128)) == [8, 128] and control_robots((2, 4, 40)) == [2, 40] and control_robots((3,)) == []
    with pytest.raises(ValueError, match="even"):
        host_control([3])
    with pytest.raises(ValueError, match="copies"):
        paper_uav_copies(0)


def test_the_swarm_memory_run_records_every_kth_sample_in_a_child_process():
    from sdreapf.experiments.bench_memory import memory_table, swarm_memory
    from sdreapf.experiments.bench_scaling import swarm_available

    peak = swarm_memory(t_final_s=0.05, agents=9, record_every=5, reports=0)
    assert peak["scenario"] == ("formation-grid" if swarm_available() else "circle-swap") and peak["agents"] == 9
    assert peak["record_every"] == 5 and peak["contacts_logged"] and peak["status"] == "interrupted" and peak["samples_run"] == 1
    assert peak["record_bytes_full_rate"] > peak["record_bytes_estimate"] > 0 and peak["peak_rss_bytes"] >= peak["peak_rss_before_run_bytes"] > 0
    stand_in = swarm_memory(t_final_s=0.05, agents=4, reports=0, scenario="no-such-scenario")
    assert stand_in["scenario"] == "circle-swap" and "no-such-scenario" in stand_in["note"]
    report = {"agents": 4, "simulated_s": 0.05, "samples_run": 1, "peak_rss_before_run_bytes": 1e8, "peak_rss_bytes": 2e8}
    report |= {"record_bytes_estimate": 1e6, "record_bytes_every_pair": 2e6, "peak_rss_every_pair_bytes": 3e8, "swarm": stand_in}
    table = memory_table(report)
    assert len([line for line in table if line.startswith("| ")]) == 2 + 2 and stand_in["note"] in table  # headers and rows: the 100 robots, the swarm


def test_the_swarm_memory_run_can_fly_to_its_end_and_says_so():
    from sdreapf.experiments.bench_memory import swarm_memory, swarm_memory_table

    whole = swarm_memory(t_final_s=0.05, agents=9, record_every=5, reports=None)
    assert whole["whole_run"] and whole["status"] == "completed" and whole["samples_run"] == 11  # samples 0, 5, ..., 50
    assert isinstance(whole["contact_rows"], int) and whole["contact_rows"] >= 0 and whole["loop_wall_s"] > 0
    assert "| whole (completed, loop " in swarm_memory_table(whole)[2]
    stopped = swarm_memory(t_final_s=0.05, agents=9, record_every=5, reports=0)
    assert not stopped["whole_run"] and "| stopped early (record allocated) |" in swarm_memory_table(stopped)[2]


def test_unknown_parts_are_refused(capsys):
    with pytest.raises(SystemExit) as info:
        main(["bench", "--parts", "scaling,nope"])
    assert info.value.code == 2
    assert "nope" in capsys.readouterr().err
    with pytest.raises(ValueError, match="nope"):
        run_benchmark(parts=("nope",))
    assert set(PARTS) >= {"scaling", "team", "methods", "study", "compile", "user", "memory"}


def test_team_parts_report_their_ratios():
    team = team_vs_paper(0.003, agents=34, paper_t_final_s=0.01)
    assert team["culled"] and not team["pair_series"] and team["x_vs_paper_uav"] > 0
    runs = team["paper_uav_us_per_agent_step_runs"]
    before, during, after = team["paper_uav_runs_before_during_after"]
    # 3 steps report progress at 1/3, 2/3, 1 and at the end: one interleaved run at each (marks 1/10 to 4/10)
    assert (before, during, after) == (2, 4, 2) and len(runs) == 8
    assert team["paper_uav_us_per_agent_step"] == pytest.approx(np.mean(runs[before : before + during]))
    assert team["paused_s"] > 0.0 and team["wall_s"] > 0.0
    assert team["x_vs_best_paper_uav"] >= team["x_vs_paper_uav"]
    study = study_throughput(runs=4, t_final_s=0.005, scipy_slice_s=0.005)
    assert set(study) >= {"processes_1", "processes_2", "x_most_vs_1_process", "scipy_loop_run_s_estimate", "x_throughput_vs_scipy_loop"}
    assert study["methods"] == ["sdre", "cbf-qp", "orca", "sdre"] and set(study["mean_run_wall_s_by_method"]) == {"sdre", "cbf-qp", "orca"}
    peak = memory(t_final_s=0.05, agents=34, reports=0)
    assert peak["status"] == "interrupted" and peak["samples_run"] == 1
    assert peak["record_bytes_every_pair"] > peak["record_bytes_estimate"] > 0 and peak["peak_rss_bytes"] > 0
    report = {
        "machine": {"cpu": "x", "cores": 2, "load_average": (1.0, 1.0, 1.0)},
        "team": team,
        "study": study,
        "memory": peak,
        "compile": {
            "aot_installed": True,
            "aot_build_s": 50.0,
            "ahead_of_time": {
                "first_process_s": 2.1,
                "cached_process_s": 2.0,
                "first_run_extra_s": 0.1,
                "paper_uav_loop_s": 0.5,
                "extra_in_paper_uav_runs": 0.2,
                "progress_notice_shown": False,
            },
            "just_in_time": {
                "first_process_s": 30.0,
                "cached_process_s": 2.0,
                "first_run_extra_s": 28.0,
                "paper_uav_loop_s": 0.5,
                "extra_in_paper_uav_runs": 56.0,
                "progress_notice_shown": True,
            },
        },
        "user": {
            "process_s": {"run paper-uav": 6.0, "sdreapf list": 0.3, "sdreapf --help": 0.4, "library import": 1.5, "python -c pass": 0.05},
            "loop_s": {"run paper-uav": 0.5},
            "sdreapf list: x library import": 0.2,
            "sdreapf --help: x library import": 0.27,
        },
    }
    lines = format_tables(report)
    tables = [line for line in lines if line.startswith("| ")]
    assert len(tables) == 2 + 3 + 2 + 3 + 6  # headers and rows: team, study (2 rows), memory, compile (2 rows), user (5 rows)
    assert any(line.startswith("| just in time | 30.0 |") for line in tables)
    assert any("12.0" in line and "its loop 0.50 s" in line for line in lines)


def test_interleaved_reference_runs_follow_the_marks_and_leave_the_long_run_unchanged():
    from sdreapf.experiments.interleave import Interleaved

    calls = Interleaved(lambda: "ran", marks=4)
    for fraction in (0.0, 0.1, 0.26, 0.3, 0.9, 1.0, 1.0):
        calls(fraction)
    # at 0.26, 0.9, 1.0, 1.0: one run per call, so the marks 2/4 and 3/4 are made late, never skipped
    assert calls.results == ["ran"] * 4 and calls.paused_s >= 0.0
    with pytest.raises(ValueError, match="marks"):
        Interleaved(lambda: None, marks=-1)

    long, reference = (build(load_scenario("paper-uav", ["simulation.t_final_s=0.05"])) for _ in range(2))
    plain = long.simulate()
    during = Interleaved(reference.simulate, marks=5)
    paused = long.simulate(progress=during)
    assert len(during.results) == 5 and all(r.status.value == "completed" for r in during.results)
    assert paused.wall_time_s > during.paused_s > 0.0
    for a, b in zip(plain.agents, paused.agents, strict=True):
        np.testing.assert_array_equal(a.states, b.states)


def test_the_multibody_part_times_the_urdf_kinds_beside_the_built_in_ones():
    from sdreapf.experiments.bench_multibody import VARIANTS, multibody_cost, multibody_table

    pytest.importorskip("pinocchio")
    report = multibody_cost(t_final_s=0.005, repeats=1)
    rows = report["rows"]
    assert [r["scenario"] for r in rows] == [scenario for _, scenario, _ in VARIANTS]
    assert all(r["status"] == "completed" and r["us_per_agent_step"] > 0 for r in rows)
    assert rows[0]["x_vs_first"] == 1.0
    assert [r["agents"] for r in rows] == [2, 2, 2, 2]
    table = multibody_table(report)
    assert table[0].endswith("x vs built-in arm |") and len(table) == 2 + len(rows) + 1


def test_the_multibody_part_says_how_to_install_pinocchio_when_it_is_absent(monkeypatch):
    import importlib.util

    from sdreapf.experiments import bench_multibody

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pinocchio" else real(name, *a))
    report = bench_multibody.multibody_cost(t_final_s=0.005, repeats=1)
    assert report == {"skipped": "needs Pinocchio: pip install 'sdreapf[multibody]'"}
    assert bench_multibody.multibody_table(report)[0] == "multibody part skipped: needs Pinocchio: pip install 'sdreapf[multibody]'"
