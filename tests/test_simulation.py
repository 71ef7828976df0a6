"""The team loop's contract: any controller, the scene it reads, failures with a status, obstacles."""

import math

import numpy as np
import pytest

from sdreapf import (
    Agent,
    AvoidanceLaw,
    ControllerReport,
    ControlOutput,
    SDREController,
    SimulationConfig,
    SphereObstacle,
    StateWeight,
    World,
    build,
    load_scenario,
    simulate,
)
from sdreapf.errors import ConfigError, InputError
from sdreapf.models.geometry import SphereAtPoint
from sdreapf.sim.trajectory import RunStatus


class PointMass:
    """x = [px, py, vx, vy], u = force / 1 kg; SDC: A = [[0, I], [0, 0]], B = [[0], [I]]."""

    state_names = ("px", "py", "vx", "vy")
    input_names = ("fx", "fy")
    state_groups = ()

    def f(self, x, u):
        return np.r_[x[2:], u]

    def A(self, x):
        A = np.zeros((4, 4))
        A[0, 2] = A[1, 3] = 1.0
        return A

    def B(self, x):
        return np.vstack([np.zeros((2, 2)), np.eye(2)])

    def feedforward(self, x):
        return np.zeros(2)

    def collision_point(self, x):
        return x[:2]


class Recording:
    """A minimal controller (a PD law): shows the loop needs nothing Riccati-specific."""

    kind = "pd"
    channel_names = ("pd.nearest", "pd.closing")

    def __init__(self, goal):
        self.goal = np.asarray(goal, dtype=float)
        self.calls = 0

    def reset(self):
        self.calls = 0

    def step(self, i, x, scene, channels):
        self.calls += 1
        channels[0] = scene.nearest[i]
        channels[1] = scene.nearest_closing[i]
        u = -4.0 * (x[:2] - self.goal[:2]) - 4.0 * x[2:]
        return ControlOutput(u, np.zeros(2))

    def report(self):
        return ControllerReport(self.kind, counts={"steps": self.calls})


M = PointMass()


def test_any_controller_runs_and_its_channels_are_recorded():
    a, b = Recording([1.0, 0, 0, 0]), Recording([-1.0, 0, 0, 0])
    agents = [Agent("a", M, a, np.array([-1.0, 0, 0, 0])), Agent("b", M, b, np.array([1.0, 0.1, 0, 0]))]
    result = simulate(agents, SimulationConfig(t_final_s=0.5, dt_s=0.01))
    assert result.status is RunStatus.COMPLETED and result.n_samples == 51
    trace = result.agents[0]
    np.testing.assert_allclose(trace.channel("pd.nearest"), result.distances[:, 0])  # point robots: surface = centre
    assert trace.channel("pd.closing")[0] == 0.0 and trace.channel("pd.closing")[10] > 0  # approaching
    assert trace.report.counts["steps"] == 51 and result.riccati.solves == 0
    with pytest.raises(KeyError, match="pd.nearest"):
        trace.channel("apf.q")


class Exploding(Recording):
    def step(self, i, x, scene, channels):
        if scene.t > 0.05:
            raise OverflowError("(34, 'Numerical result out of range')")
        return super().step(i, x, scene, channels)


def test_a_numerical_error_in_a_controller_ends_the_run_with_a_diagnosis():
    agents = [Agent("a", M, Recording([1.0, 0, 0, 0]), np.zeros(4)), Agent("b", M, Exploding([0, 1.0, 0, 0]), np.array([0, -1.0, 0, 0]))]
    result = simulate(agents, SimulationConfig(t_final_s=1.0, dt_s=0.01))
    assert result.status is RunStatus.NUMERICAL_FAILURE
    assert "controller of b" in result.message and "t = 0.06 s" in result.message and "OverflowError" in result.message
    assert result.n_samples == 6 and np.all(np.isfinite(result.agents[1].states))


class NaNGeometry(SphereAtPoint):
    def shapes(self, x, point):
        s = super().shapes(x, point)
        return type(s)(s.a * np.nan, s.b, s.radius_m)

    def sphere_radius(self):
        return None


def test_a_nan_distance_is_a_numerical_failure_not_a_weight():
    agents = [Agent("a", M, Recording([1.0, 0, 0, 0]), np.zeros(4), geometry=NaNGeometry()), Agent("b", M, Recording([0, 1.0, 0, 0]), np.ones(4))]
    result = simulate(agents, SimulationConfig(t_final_s=0.1, dt_s=0.01))
    assert result.status is RunStatus.NUMERICAL_FAILURE and "distance is not a number" in result.message and result.n_samples == 0


def test_obstacles_collision_and_start_inside():
    ball = SphereObstacle("ball", centre_m=(0.5, 0.0), radius_m=0.2)
    agents = [Agent("a", M, Recording([1.0, 0, 0, 0]), np.array([-1.0, 0, 0, 0]), geometry=SphereAtPoint(0.05))]
    result = simulate(agents, SimulationConfig(t_final_s=2.0, dt_s=0.01), world=World(obstacles=(ball,)))
    assert result.first_collision_s is not None and "obstacle ball" in result.events[0]
    assert result.obstacle_distances.shape == (result.n_samples, 1, 1) and result.obstacle_distances.min() < 0
    inside = [Agent("a", M, Recording([1.0, 0, 0, 0]), np.array([0.5, 0.1, 0, 0]))]
    with pytest.raises(InputError, match="inside obstacle ball"):
        simulate(inside, SimulationConfig(t_final_s=0.1), world=World(obstacles=(ball,)))


def _sdre_pair(law, world=None, t_final_s=6.0):
    Q0 = np.diag([1.0, 1.0, 0.1, 0.1])
    R = np.diag([0.1, 0.1])
    weight = StateWeight(Q0, law, np.array([1.0, 1.0, 0.0, 0.0]))
    agents = [
        Agent("a", M, SDREController(M, np.array([1.0, 0, 0, 0]), weight, R), np.array([-1.0, 0.0, 0, 0])),
        Agent("b", M, SDREController(M, np.array([-1.0, 0.05, 0, 0]), StateWeight(Q0), R), np.array([1.0, 0.05, 0, 0])),
    ]
    return simulate(agents, SimulationConfig(t_final_s=t_final_s, dt_s=0.01), world=world)


def test_the_velocity_term_raises_q_while_closing():
    plain = _sdre_pair(AvoidanceLaw(power=3, switched=False), t_final_s=1.0)
    fast = _sdre_pair(AvoidanceLaw(power=3, switched=False, velocity_gain_s_per_m=2.0), t_final_s=1.0)
    q_plain, q_fast = plain.agents[0].q, fast.agents[0].q
    assert q_fast[0] == q_plain[0]  # no closing speed at the first sample
    # while the pair closes, q_v = q(d) (1 + k_v s) > q(d) at the same d
    k = 20
    closing = -(fast.centre_distances[k, 0] - fast.centre_distances[k - 1, 0]) / 0.01
    assert closing > 0
    d = fast.centre_distances[k, 0]
    assert q_fast[k] == pytest.approx(d**-3 * (1 + 2.0 * closing), rel=1e-12)


def test_the_default_world_lets_every_robot_yield_to_every_other():
    # the library default reproduces the one-term-per-robot behaviour of a hand-built team
    result = _sdre_pair(AvoidanceLaw(power=7, switched=True), t_final_s=0.2)
    np.testing.assert_array_equal(result.yields[0], [3])  # both yield (bit code 1 + 2)
    assert result.rule == "static"


def test_scenario_bad_inputs_name_the_field():
    def issues(*overrides):
        with pytest.raises(ConfigError) as info:
            build(load_scenario("paper-uav", list(overrides)))
        return {i.path for i in info.value.issues}

    assert "responsibility.rule" in _schema_issues("responsibility.rule=coin")
    assert "responsibility.order.0" in issues("responsibility.rule=priority", 'responsibility.order=["uav9"]')
    obstacle = 'obstacles=[{name = "p", kind = "sphere", centre_m = [1.0, 0.0, 0.0], radius_m = 0.2}]'
    assert "agents.0.obstacle_entries" in issues(obstacle)  # uav1 carries no term yet
    w = "[1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]"
    assert issues(obstacle, f"agents.uav1.obstacle_entries={w}") == {"agents.0.initial_state"}  # uav1 starts inside
    assert any(p.startswith("obstacles.0") for p in _schema_issues('obstacles=[{name = "p", kind = "sphere", centre_m = [5.0, 0.0, 0.0], radius_m = -1.0}]'))


def _schema_issues(*overrides):
    with pytest.raises(ConfigError) as info:
        load_scenario("paper-uav", list(overrides))
    return {i.path for i in info.value.issues}


@pytest.mark.parametrize("d", [1e-300, 1e-30, 1e-3, 0.999, 1.0, 1e3, 1e30, 1e300, math.inf, 0.0, -1.0])
@pytest.mark.parametrize("power", [1e-3, 1.0, 7.0, 1100.0, 1e4])
def test_q_never_overflows(d, power):
    for switched in (True, False):
        law = AvoidanceLaw(power=power, switched=switched, velocity_gain_s_per_m=1e300)
        for closing in (0.0, 1.0, 1e300):
            q, _, cap = law.q(d, closing)
            assert math.isfinite(q) and 0.0 <= q <= law.q_max


# --- the team's RK4 and the record's blocks -------------------------------------------------------


def _same_run(a, b):
    """Every recorded series of two runs, bit for bit."""
    assert (a.status, a.message, a.events) == (b.status, b.message, b.events)
    np.testing.assert_array_equal(a.t, b.t)
    for p, q in zip(a.agents, b.agents, strict=True):
        for series in ("states", "inputs", "feedforward", "points", "channels"):
            np.testing.assert_array_equal(getattr(p, series), getattr(q, series))
    for series in ("distances", "centre_distances", "yields", "obstacle_distances"):
        np.testing.assert_array_equal(getattr(a, series), getattr(b, series))
    assert a.closest == b.closest


def _both_ways(agents, config, world, realism=None):
    """The run with every robot advanced by its own stepper, then with the team RK4 (and the loops, for what they did)."""
    from sdreapf.sim.simulate import TeamLoop, run_loop
    from sdreapf.sim.trajectory import Recording as Record

    runs, loops = [], []
    for per_robot in (True, False):  # a loop resets the controllers when it is made: each one just before its run
        loops.append(TeamLoop(agents, config, world, Record(), None, realism, per_robot_rk4=per_robot))
        runs.append(run_loop(loops[-1]))
    return runs, loops


@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("paper-uav", ["simulation.t_final_s=0.6"]),
        ("paper-arms-2", ["simulation.t_final_s=0.3"]),
        ("circle-swap", ["generator.agents=8", "simulation.t_final_s=0.3", "realism.profile=ideal"]),
        ("circle-swap", ["generator.agents=4", "simulation.t_final_s=0.05"]),  # realistic: actuators, wind, noise, delay
    ],
)
def test_the_team_rk4_flies_exactly_as_every_robot_alone(scenario, sets):
    from sdreapf import accel

    built = build(load_scenario(scenario, sets))
    (alone, team), (alone_loop, team_loop) = _both_ways(built.agents, built.config, built.world, built.realism)
    assert alone_loop.stepper.teams == []
    if accel.AVAILABLE and built.realism.profile == "ideal":
        assert [t.rows for t in team_loop.stepper.teams] == [list(range(len(built.agents)))] and team_loop.stepper.single == []
    _same_run(alone, team)


def test_a_robot_without_compiled_kernels_keeps_its_own_stepper():
    import dataclasses

    from sdreapf import accel

    built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.3"]))
    agents = (dataclasses.replace(built.agents[0], plant=built.agents[0].plant.with_compiled(False)), built.agents[1])
    (alone, team), (_, loop) = _both_ways(agents, built.config, built.world)
    if accel.AVAILABLE:
        assert [t.rows for t in loop.stepper.teams] == [[1]] and loop.stepper.single == [0]
    _same_run(alone, team)


def _hover_team():
    from sdreapf.sim.integrators import Integrator, TeamStepper

    built = build(load_scenario("paper-uav"))
    plants, x0 = [a.plant for a in built.agents], [a.x0.copy() for a in built.agents]
    u = [np.array([0.5, -0.2, 11.8, 0.01, 0.0, -0.02]), np.array([0.0, 0.3, 11.7, 0.0, 0.02, 0.0])]
    return [TeamStepper(plants, x0, 0.001, integrator=Integrator.RK4, team=team) for team in (False, True)], x0, u


def test_a_team_call_that_raises_is_redone_robot_by_robot():
    from sdreapf.sim.simulate import NUMERICAL_ERRORS

    (alone, team), x0, u = _hover_team()
    if not team.teams:
        pytest.skip("compiled kernels (numba) not available")

    def raising(*args):
        raise ZeroDivisionError("float division by zero")

    team.teams[0].kernel = raising
    mine, theirs = list(x0), list(x0)
    assert team.advance(mine, u, NUMERICAL_ERRORS) == (False, "not finite")  # redone alone: the caller checks the states
    alone.advance(theirs, u, NUMERICAL_ERRORS)
    for a, b in zip(mine, theirs, strict=True):
        np.testing.assert_array_equal(a, b)
    assert all(a is not b for a, b in zip(mine, x0, strict=True))  # new arrays, the old ones untouched
    np.testing.assert_array_equal(x0[0], build(load_scenario("paper-uav")).agents[0].x0)


def test_the_team_call_tells_a_diverged_state_as_the_check_does():
    from sdreapf.sim import termination as term
    from sdreapf.sim.simulate import NUMERICAL_ERRORS

    (alone, team), x0, u = _hover_team()
    if not team.teams:
        pytest.skip("compiled kernels (numba) not available")
    for x in (x0, [x0[0], np.full(12, 1e307)], [x0[0], np.r_[x0[1][:11], np.inf]]):  # finite; entries finite, their sum not; an inf
        mine, theirs = list(x), list(x)
        finite, _ = team.advance(mine, u, NUMERICAL_ERRORS)
        assert alone.advance(theirs, u, NUMERICAL_ERRORS)[0] is False  # the per-robot path leaves the check to the caller
        for a, b in zip(mine, theirs, strict=True):
            np.testing.assert_array_equal(a, b)
        assert finite == (term.states_not_finite(theirs, ["a", "b"], 0.0, "not finite") is None)
    assert finite is False


def test_the_team_is_stacked_only_while_its_states_are_the_ones_it_made():
    from sdreapf.sim.simulate import NUMERICAL_ERRORS

    (_, team), x0, u = _hover_team()
    if not team.teams:
        pytest.skip("compiled kernels (numba) not available")
    states = list(x0)
    assert team.stacked(states) is None  # the initial states were not made by the team
    team.advance(states, u, NUMERICAL_ERRORS)
    stacked = team.stacked(states)
    assert stacked is not None and stacked.shape == (2, 12)
    np.testing.assert_array_equal(stacked, np.stack(states))
    previous = list(states)
    team.advance(states, u, NUMERICAL_ERRORS)
    assert team.stacked(previous) is None and team.stacked(states) is not None
    assert not np.shares_memory(previous[0], states[0])  # sample k's arrays stay sample k's
    states[1] = states[1].copy()
    assert team.stacked(states) is None
    after = list(states)
    team.advance(states, u, NUMERICAL_ERRORS)  # a state it did not make is stacked again
    np.testing.assert_array_equal(states[1], _own_period(after[1], u[1]))


def _own_period(x, u):
    """The reference: the plant's own compiled period."""
    built = build(load_scenario("paper-uav"))
    return built.agents[1].plant.compiled_rk4(x, u, 0.001, 1)


class Wide(Recording):
    """The PD law with one channel more (a team of two shapes of record)."""

    channel_names = ("pd.nearest", "pd.closing", "pd.calls")

    def step(self, i, x, scene, channels):
        out = super().step(i, x, scene, channels)
        channels[2] = self.calls
        return out


@pytest.mark.parametrize("n", [2, 9])  # one write per robot; the stacked writes of larger teams
@pytest.mark.parametrize("wide", [False, True])  # one shape: the record's blocks; two shapes: per robot
def test_the_record_holds_what_each_robot_did(n, wide):
    goals = [np.array([2.0 * (i % 3), 2.0 * (i // 3), 0.0, 0.0]) for i in range(n)]
    agents = [
        Agent(f"r{i}", M, (Wide if wide and i == 1 else Recording)(g), g + np.array([0.5, -0.3, 0.1 * i, 0.0]), geometry=SphereAtPoint(0.1))
        for i, g in enumerate(goals)
    ]
    result = simulate(agents, SimulationConfig(t_final_s=0.2, dt_s=0.01))
    assert result.status is RunStatus.COMPLETED and result.n_samples == 21
    for i, (trace, goal) in enumerate(zip(result.agents, goals, strict=True)):
        x = trace.states
        np.testing.assert_array_equal(trace.inputs, -4.0 * (x[:, :2] - goal[:2]) - 4.0 * x[:, 2:])
        np.testing.assert_array_equal(trace.feedforward, np.zeros((21, 2)))
        mine = [p for p, pair in enumerate(result.pairs) if i in pair]
        np.testing.assert_array_equal(trace.channel("pd.nearest"), result.centre_distances[:, mine].min(axis=1))  # the default world: centre distances
        assert trace.states.flags.c_contiguous and trace.inputs.flags.c_contiguous and trace.channels.flags.c_contiguous
        if wide and i == 1:
            np.testing.assert_array_equal(trace.channel("pd.calls"), np.arange(1, 22))
    np.testing.assert_array_equal(result.agents[0].states[0], agents[0].x0)
