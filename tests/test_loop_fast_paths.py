"""The team loop's fast paths give the bits of their reference twins.

Fast paths: the whole team advanced by one compiled call (:meth:`TeamStepper._advance_whole`, twin:
every robot by its own stepper), the states recorded from the team's stacked array (twin: robot
by robot), the pair series taken without a buffered copy, and the closest pairs of the compiled
scene (twin: the NumPy scene). Each run below is made both ways and every recorded series, event
and report compared bit for bit; a run driven sample by sample checks each recorded row against
what the loop held at that sample.
"""

import types

import numpy as np
import pytest

from sdreapf import accel, build, load_scenario
from sdreapf.avoidance import measure as measure_module
from sdreapf.sim.simulate import NUMERICAL_ERRORS, TeamLoop, run_loop
from sdreapf.sim.trajectory import Recording

CASES = [
    ("paper-uav", ["simulation.t_final_s=0.3"]),  # 2 robots: per-robot input writes, pair series, a fixed rule
    ("circle-swap", ["generator.agents=8", "simulation.t_final_s=0.1", "realism.profile=ideal"]),  # stacked rows, a rule that changes
    ("circle-swap", ["generator.agents=40", "simulation.t_final_s=0.05", "realism.profile=ideal"]),  # nearest series, culled, closest tracked
]


def _run(built, *, reference, monkeypatch, recording=None):
    """One run: the fast paths, or (``reference``) every robot by its own stepper and the NumPy scene."""
    with monkeypatch.context() as patch:
        if reference:
            patch.setattr(measure_module, "accel", types.SimpleNamespace(AVAILABLE=False))
        loop = TeamLoop(built.agents, built.config, built.world, recording or Recording(), None, built.realism, per_robot_rk4=reference)
        return run_loop(loop), loop


def _same(a, b):
    assert (a.status, a.message, a.events, a.first_collision_s, a.closest) == (b.status, b.message, b.events, b.first_collision_s, b.closest)
    for name in ("t", "distances", "centre_distances", "yields", "obstacle_distances"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("nearest_distances", "nearest_centre_distances", "nearest_robot", "yielded_to"):
        p, q = getattr(a, name), getattr(b, name)
        assert (p is None and q is None) or np.array_equal(p, q), name
    assert (a.contacts is None) == (b.contacts is None)
    if a.contacts is not None:
        for name in ("t", "i", "j", "surface", "centre"):
            assert np.array_equal(getattr(a.contacts, name), getattr(b.contacts, name)), name
    for p, q in zip(a.agents, b.agents, strict=True):
        for name in ("states", "inputs", "feedforward", "points", "channels"):
            assert np.array_equal(getattr(p, name), getattr(q, name)), (p.name, name)
        assert p.report == q.report


@pytest.mark.parametrize(("scenario", "sets"), CASES)
def test_the_fast_paths_record_the_bits_of_the_reference_paths(scenario, sets, monkeypatch):
    recording = Recording(contacts=True, contact_distance_m=1.0)  # a contact log with rows, at every sample
    fast, fast_loop = _run(build(load_scenario(scenario, sets)), reference=False, monkeypatch=monkeypatch, recording=recording)
    slow, slow_loop = _run(build(load_scenario(scenario, sets)), reference=True, monkeypatch=monkeypatch, recording=recording)
    assert slow_loop.stepper.teams == [] and slow_loop.stepper.stacked(slow_loop.states) is None
    if accel.AVAILABLE:
        assert fast_loop.stepper._whole is not None and fast_loop.stepper.stacked(fast_loop.states) is not None
    _same(fast, slow)


def test_every_recorded_row_is_what_the_loop_held_at_its_sample():
    built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.05"]))
    loop = TeamLoop(built.agents, built.config, built.world, Recording(), None)
    n_steps, dt = built.config.n_steps, built.config.dt_s
    for k in range(n_steps + 1):
        t_k = k * dt
        assert loop.measure(k, t_k) is None and loop.control(t_k, k) is None
        states = list(loop.states)
        held_states = [x.copy() for x in states]
        loop.record(t_k, loop.states)
        rec, scene, r = loop.rec, loop.scene, loop.rec.filled - 1
        for i, (x, control) in enumerate(zip(held_states, loop.controls, strict=True)):
            assert np.array_equal(rec.x[i][r], x) and np.array_equal(rec.u[i][r], control.u) and np.array_equal(rec.uff[i][r], control.u_ff)
            assert np.array_equal(rec.channels[i][r], loop.rows[i])
        assert np.array_equal(rec.surface[r], scene.surface[loop.pair_i, loop.pair_j])
        assert np.array_equal(rec.centre[r], scene.centre[loop.pair_i, loop.pair_j])
        assert rec.t[r] == t_k and np.array_equal(rec.all_points[r], scene.points)
        assert loop.terminate(t_k) is None
        if k < n_steps:
            assert loop.advance(t_k) is None
            assert all(new is not old for new, old in zip(loop.states, states, strict=True))  # new arrays: sample k's stay as recorded
            assert all(np.array_equal(x, held) for x, held in zip(states, held_states, strict=True))


def test_the_compiled_scene_has_the_closest_pairs_of_the_numpy_scene():
    built = build(load_scenario("circle-swap", ["generator.agents=8", "simulation.t_final_s=0.02", "realism.profile=ideal"]))
    loop = TeamLoop(built.agents, built.config, built.world, Recording(), None)
    scene = loop.builder.measure(0, 0.0, loop.states)
    if not accel.AVAILABLE:
        pytest.skip("compiled kernels (numba) not available")
    for compiled, by_numpy in (
        (scene.closest_pair(), scene._closest_of(scene.surface, scene.pair_surface)),
        (scene.closest_centre_pair(), scene._closest_of(scene.centre, scene.pair_centre)),
    ):
        assert compiled == by_numpy and [type(v) for v in compiled] == [float, int, int]


def test_a_whole_team_call_that_raises_leaves_the_states_and_is_redone_robot_by_robot():
    built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.01"]))
    fast = TeamLoop(built.agents, built.config, built.world, Recording(), None)
    if fast.stepper._whole is None:
        pytest.skip("compiled kernels (numba) not available")
    alone = TeamLoop(built.agents, built.config, built.world, Recording(), None, per_robot_rk4=True)
    u = [np.array([0.5, -0.2, 11.8, 0.01, 0.0, -0.02]), np.array([0.0, 0.3, 11.7, 0.0, 0.02, 0.0])]
    before = list(fast.states)

    def raising(*args):
        raise FloatingPointError("overflow")

    fast.stepper._whole.kernel = raising
    assert fast.stepper.advance(fast.states, u, NUMERICAL_ERRORS) == (False, "not finite")  # the caller checks the states
    alone.stepper.advance(alone.states, u, NUMERICAL_ERRORS)
    assert all(np.array_equal(a, b) for a, b in zip(fast.states, alone.states, strict=True))
    assert all(a is not b for a, b in zip(fast.states, before, strict=True))
    assert fast.stepper.stacked(fast.states) is None  # made robot by robot: not the team's stacked array
