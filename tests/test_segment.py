"""Fused segments (sdreapf.sim.segment): many samples of an SDRE team in one compiled call.

The reference twin is the sample-by-sample loop (``TeamLoop(..., fused=False)``): every recorded
series, report, event, contact and closest approach of a fused run must equal it bit for bit,
including the samples a segment hands back to Python (a contact, a collision, a declined warm
solve, an undersampled step, a state that is not finite) and progress and interrupts at the
segments' ends. Each case also checks that the segments did run (and stopped as the case says).
"""

from __future__ import annotations

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.config.scenario import build, load_scenario
from sdreapf.control import cbf, daqp_native, qp
from sdreapf.models.hexarotor import HexarotorHover
from sdreapf.models.hexarotor_kernels import HOVER
from sdreapf.sim.segment import ADVANCE, CONTROL, END, MEASURE
from sdreapf.sim.simulate import TeamLoop, run_loop
from sdreapf.sim.trajectory import Recording

from .helpers import assert_same_run
from .test_cbf_native import assert_same_bits

needs_numba = pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")


def _loop(name, overrides, *, fused, recording=None, cull=None):
    built = build(load_scenario(name, overrides))
    rec = recording if recording is not None else built.recording
    return TeamLoop(built.agents, built.config, built.world, rec if rec is not None else Recording(), cull, built.realism, fused=fused)


def _both(name, overrides, **options):
    """(fused run, its loop, sample-by-sample run) of the scenario."""
    fused = _loop(name, overrides, fused=True, **options)
    assert fused.fused is not None, "the fused segments should run for this team"
    ours = run_loop(fused)
    theirs = run_loop(_loop(name, overrides, fused=False, **options))
    return ours, fused.fused, theirs


@needs_numba
@pytest.mark.parametrize(
    ("name", "overrides", "options"),
    [
        ("paper-uav", ["simulation.t_final_s=1.0"], {}),
        ("paper-uav", ["simulation.t_final_s=0.6"], {"recording": Recording(every=7)}),
        ("paper-uav-both-responsible", ["simulation.t_final_s=1.0"], {}),
        ("paper-uav", ["simulation.t_final_s=1.0", "avoidance.velocity_gain_s_per_m=1.0"], {}),  # the closing speed, from the previous sample
        ("paper-uav", ["simulation.t_final_s=0.6", "avoidance.distance=surface"], {}),
        ("paper-uav", ["simulation.t_final_s=0.6", "simulation.substeps=3"], {}),
        # rules that change who yields: farther-yields with its hysteresis, priority
        ("random-encounters", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=2.0"], {}),
        ("random-encounters", ["generator.agents=16", "realism.profile=ideal", "simulation.t_final_s=1.0", "avoidance.velocity_gain_s_per_m=1.0"], {}),
        ("circle-swap", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=4.5"], {}),  # warm solves decline in the encounter
        ("circle-swap", ["generator.agents=6", "realism.profile=ideal", "simulation.t_final_s=3.0", "responsibility.rule=priority"], {}),
    ],
)
def test_a_fused_run_is_the_sample_by_sample_run_bit_for_bit(name, overrides, options):
    ours, segments, theirs = _both(name, overrides, **options)
    assert ours.status.value == "completed", ours.message
    assert_same_run(ours, theirs)
    steps = ours.n_samples - 1
    assert segments.samples >= 0.8 * steps  # most samples in segments: the first ones (cold solves), the last and those a segment hands back in Python
    assert segments.stops[END] >= 1


@needs_numba
def test_contacts_and_the_collision_are_left_to_the_loop():
    """Robots without avoidance fly through each other: every sample in contact runs in Python (logged), the collision is reported once."""
    recording = Recording(contacts=True, contact_distance_m=0.05)
    ours, segments, theirs = _both("paper-uav-no-avoidance", ["simulation.t_final_s=2.5"], recording=recording)
    assert_same_run(ours, theirs)
    assert ours.first_collision_s is not None and ours.contacts is not None and len(ours.contacts.t) > 0
    assert np.array_equal(ours.contacts.t, theirs.contacts.t) and np.array_equal(ours.contacts.surface, theirs.contacts.surface)
    assert segments.stops[MEASURE] >= 1 and segments.samples > 0.5 * (ours.n_samples - 1)


@needs_numba
def test_declined_warm_solves_are_settled_by_the_group():
    """A forward-error tolerance the warm solves often miss: the segment stops in the control, the group continues as in its own step."""
    ours, segments, theirs = _both("paper-uav", ["simulation.t_final_s=1.0", "solver.accuracy_tol=1e-12"])
    assert_same_run(ours, theirs)
    assert segments.stops[CONTROL] >= 1
    methods = [a.report.breakdown["methods"] for a in ours.agents]
    assert sum(m.get("hamiltonian-sign", 0) for m in methods) > len(ours.agents), methods


@needs_numba
def test_undersampled_steps_are_reported_as_sample_by_sample():
    ours, segments, theirs = _both("paper-uav", ["simulation.t_final_s=1.0", "simulation.dt_s=0.02"])
    assert_same_run(ours, theirs)
    assert any("sampling" in e or "period" in e for e in ours.events), ours.events
    assert segments.stops[CONTROL] >= 1


@needs_numba
def test_a_diverging_run_ends_as_sample_by_sample():
    """A large control period: the states grow until a solve fails, as sample by sample."""
    ours, segments, theirs = _both("paper-uav", ["simulation.t_final_s=4.0", "simulation.dt_s=0.2"])
    assert_same_run(ours, theirs)
    assert ours.status.value == "riccati_failure", ours.message
    assert sum(segments.stops) >= 1


@needs_numba
def test_a_state_that_is_not_finite_is_found_by_the_loops_own_check():
    """The plants' parameters turn NaN mid-run (the controllers' design models keep theirs): the segment stops at the advance, the loop reports it."""

    def run(fused):
        loop = _loop("paper-uav", ["simulation.t_final_s=1.0"], fused=fused)

        def progress(fraction):
            if fraction >= 0.3:
                loop.stepper.teams[0].P[:] = np.nan

        return run_loop(loop, progress), loop.fused

    (ours, segments), (theirs, _) = run(True), run(False)
    assert ours.status.value == "diverged" and "not finite" in ours.message, ours.message
    assert_same_run(ours, theirs)
    assert segments.stops[ADVANCE] == 1


@needs_numba
def test_a_large_team_records_each_robots_nearest():
    """40 robots (no pair series) with a fixed rule and every pair measured: the nearest distances, robots and partners of the record."""
    overrides = ["generator.agents=40", "realism.profile=ideal", "simulation.t_final_s=0.3", "responsibility.rule=static"]
    ours, segments, theirs = _both("circle-swap", overrides, cull=False)
    assert not ours.pair_series and ours.nearest_distances is not None
    assert_same_run(ours, theirs)
    assert segments.samples >= 0.9 * (ours.n_samples - 1)


@needs_numba
def test_progress_and_an_interrupt_fall_on_the_same_samples():
    def run(fused):
        seen = []

        def progress(fraction):
            seen.append(fraction)
            if fraction >= 0.5:
                raise KeyboardInterrupt

        loop = _loop("paper-uav", ["simulation.t_final_s=1.0"], fused=fused)
        return run_loop(loop, progress), seen

    (ours, seen), (theirs, expected) = run(True), run(False)
    assert ours.status.value == "interrupted" and seen == expected
    assert_same_run(ours, theirs)


@needs_numba
@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("paper-uav-realistic", ["simulation.t_final_s=0.1"]),  # actuators, sensing, a control period
        ("obstacle-field", ["simulation.t_final_s=0.1"]),  # obstacles
        ("circle-swap", ["generator.agents=40", "realism.profile=ideal", "simulation.t_final_s=0.1"]),  # culled: only near pairs measured
        ("paper-uav-no-avoidance", ["simulation.t_final_s=0.1", "controller.kind=lqr"]),  # no SDRE group
    ],
)
def test_teams_the_segments_do_not_cover_run_sample_by_sample(name, overrides):
    assert _loop(name, overrides, fused=True).fused is None


def test_the_hover_collision_point_kernel_is_the_models():
    rng = np.random.default_rng(7)
    model = HexarotorHover()
    for _ in range(20):
        x = rng.normal(size=12)
        out = np.empty(3)
        HOVER.point(x, np.zeros(len(HOVER.parameters)), out)
        assert np.array_equal(out, model.collision_point(x))


@needs_numba
@pytest.mark.parametrize("rule_name", ["farther-yields", "priority"])
def test_the_compiled_rule_assigns_as_the_rule(rule_name):
    """_assign_rule against the rule's own assign over a random walk of 12 robots (close pairs, hysteresis, ties at equal goal distance)."""
    from sdreapf.avoidance.responsibility import make_rule
    from sdreapf.avoidance.scene import Scene, pairwise_centre
    from sdreapf.sim.segment import _assign_rule_kernel

    rng = np.random.default_rng(11)
    n = 12
    names = [f"r{i}" for i in range(n)]
    goals = rng.uniform(-2, 2, size=(n, 3))
    goals[1] = goals[0]  # robots 0 and 1 share a goal: equal goal distances when they meet there
    reference = make_rule(rule_name, names, order=names[::-1], range_m=1.5, hysteresis_m=0.1)
    ours = make_rule(rule_name, names, order=names[::-1], range_m=1.5, hysteresis_m=0.1)
    reference.reset(n)
    ours.reset(n)
    scene = Scene(names, [], 0.01, goals, "centre")
    yields = np.zeros((n, n), dtype=bool)
    mask = np.full((n, n), np.inf)
    points = rng.uniform(-2, 2, size=(n, 3))
    for step in range(60):
        points = points + rng.normal(scale=0.08, size=(n, 3))
        if step == 30:
            points[1] = points[0]
        scene.points[:] = points
        pairwise_centre(scene.points, scene.centre)
        reference.assign(scene)
        close, lower, r, h = ours.fused_state()
        _assign_rule_kernel(ours.fused_kind, scene.centre, scene.points, scene.goal_points, close, lower, r, h, yields, np.empty(n), mask)
        assert np.array_equal(yields, scene.yields), step
        assert np.array_equal(close, reference.fused_state()[0]), step
        assert np.array_equal(mask, np.where(scene.yields, 0.0, np.inf)), step
    assert scene.yields.any()  # the walk brought robots close


# --- the CBF-QP filter around an SDRE group: its compiled sample inside the segment ----------------

CBF_CASES = [
    # every QP solved hard: whole segments
    ("random-encounters", ["generator.agents=16", "realism.profile=ideal", "simulation.t_final_s=1.0", "controller.kind=cbf-qp"]),
    (
        "random-encounters",
        ["generator.agents=16", "realism.profile=ideal", "simulation.t_final_s=1.0", "controller.kind=cbf-qp", "controller.cbf.mode=centralized"],
    ),
    # the swap's QPs become infeasible (relaxed, counted with their event in Python); the team's pair rows outgrow their buffers
    ("circle-swap", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=4.5", "controller.kind=cbf-qp"]),
    ("circle-swap", ["generator.agents=12", "realism.profile=ideal", "simulation.t_final_s=4.5", "controller.kind=cbf-qp", "controller.cbf.mode=centralized"]),
]


@needs_numba
@pytest.mark.skipif(not daqp_native.AVAILABLE, reason=f"DAQP's C entry is not bound: {daqp_native.WHY_NOT}")
@pytest.mark.parametrize(("name", "overrides"), CBF_CASES, ids=["decentralized", "centralized", "relaxed", "grown-rows"])
def test_a_fused_cbf_run_is_the_sample_by_sample_run_bit_for_bit(name, overrides, monkeypatch):
    """The filter's sample (cbf_kernels._fused_filter) in the segment: the same run as its own Python step at every sample, clocks aside."""
    grown = []
    team_rows = cbf._Team._team_rows
    monkeypatch.setattr(cbf._Team, "_team_rows", lambda team, pairs: (grown.append((pairs, segments.samples)), team_rows(team, pairs))[1])
    loop = _loop(name, overrides, fused=True)
    segments = loop.fused
    assert segments is not None
    ours = run_loop(loop)
    theirs = run_loop(_loop(name, overrides, fused=False))
    assert ours.status.value == "completed", ours.message
    assert_same_bits(ours, theirs)
    assert segments.stops[END] >= 1 and segments.samples >= 0.3 * (ours.n_samples - 1)
    counts = [agent.report.counts for agent in ours.agents]
    assert all(c["qp_solves"] == ours.n_samples for c in counts)
    if name == "circle-swap":  # samples the filter left to Python: a relaxed QP, rows that outgrew their buffers
        assert segments.stops[CONTROL] >= 1 and sum(c["qp_relaxed"] for c in counts) > 0
    if "generator.agents=12" in overrides:
        assert any(samples > 0 for _, samples in grown), grown  # the team's rows grew after fused samples


@needs_numba
@pytest.mark.skipif(not daqp_native.AVAILABLE, reason=f"DAQP's C entry is not bound: {daqp_native.WHY_NOT}")
def test_declined_warm_solves_of_the_cbf_nominals_are_settled_by_the_group_then_filtered():
    """Nominals that carry the APF weight and a forward-error tolerance their warm solves often miss: the segment stops in the control."""
    overrides = ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=0.5", "controller.kind=cbf-qp"]
    overrides += ["controller.nominal_avoidance=true", "solver.accuracy_tol=1e-12"]
    loop = _loop("random-encounters", overrides, fused=True)
    ours = run_loop(loop)
    assert_same_bits(ours, run_loop(_loop("random-encounters", overrides, fused=False)))
    assert loop.fused is not None and loop.fused.stops[CONTROL] >= 1 and loop.fused.samples > 0
    assert sum(a.report.breakdown["methods"].get("hamiltonian-sign", 0) for a in ours.agents) > len(ours.agents)


@needs_numba
def test_a_cbf_filter_whose_qps_are_not_daqps_own_runs_sample_by_sample(monkeypatch):
    """A replaced solve_qp (a spy, another solver) takes every QP: the policy declines the segments."""
    calls = []

    def spy(*args, **kwargs):
        calls.append(1)
        return qp.solve_qp(*args, **kwargs)

    monkeypatch.setattr(cbf, "solve_qp", spy)
    loop = _loop("random-encounters", ["generator.agents=4", "realism.profile=ideal", "simulation.t_final_s=0.2", "controller.kind=cbf-qp"], fused=True)
    result = run_loop(loop)
    assert result.status.value == "completed" and loop.fused is not None and loop.fused.samples == 0
    assert len(calls) >= 4 * (result.n_samples - 1)


# --- APF-force around an SDRE group: its demands and inputs in the segment's two filter stages ----------------


@needs_numba
@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("random-encounters", ["generator.agents=16", "realism.profile=ideal", "simulation.t_final_s=1.0", "controller.kind=apf-force"]),
        ("circle-swap", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=4.5", "controller.kind=apf-force"]),
        # nominals that carry the APF weight, with warm solves that often miss a tight tolerance: the segment stops in the control
        ("random-encounters", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=0.5", "controller.kind=apf-force"]
         + ["controller.nominal_avoidance=true", "solver.accuracy_tol=1e-12"]),
    ],
    ids=["random-encounters", "circle-swap", "declined"],
)  # fmt: skip
def test_a_fused_apf_force_run_is_the_sample_by_sample_run_bit_for_bit(name, overrides):
    loop = _loop(name, overrides, fused=True)
    segments = loop.fused
    assert segments is not None
    ours = run_loop(loop)
    assert ours.status.value == "completed", ours.message
    assert_same_bits(ours, run_loop(_loop(name, overrides, fused=False)))
    assert segments.stops[END] >= 1 and segments.samples > 0
    assert sum(a.report.counts["active_samples"] for a in ours.agents) > 0  # the forces pushed
    if "solver.accuracy_tol=1e-12" in overrides:
        assert segments.stops[CONTROL] >= 1
    else:
        assert segments.samples >= 0.8 * (ours.n_samples - 1)


@needs_numba
def test_a_pushed_robot_whose_team_reading_is_not_finite_sends_the_sample_to_python():
    """The team reader's parameters turn NaN mid-run (each robot's own reader stays finite): the segment's first stage stops, the group steps robot by robot."""
    overrides = ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=0.5", "controller.kind=apf-force"]

    def run(fused):
        loop = _loop("random-encounters", overrides, fused=fused)
        group = loop.policies[0][0]

        def progress(done):
            if done >= 0.5:
                group._stacked.params[:] = np.nan

        return run_loop(loop, progress), loop.fused

    ours, segments = run(True)
    theirs, _ = run(False)
    assert_same_bits(ours, theirs)
    assert ours.status.value == "completed" and segments.samples > 0 and segments.stops[MEASURE] >= 1
