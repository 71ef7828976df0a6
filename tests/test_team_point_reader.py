"""The team point reader: every robot's point dynamics of a sample in one compiled call.

Its per-robot twin is the kind's point reader (the hexarotor's compiled ``hover_point``): row k of
the team reader's outputs must be robot k's reader at its state, bit for bit (the same inlined
arithmetic, the same BLAS products). CBF-QP and APF-force read their teams through it; their runs
must equal the runs that read robot by robot, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.config.scenario import build, load_scenario
from sdreapf.control.apf_force import APFForceController, APFForceGroup
from sdreapf.control.registry import METHODS
from sdreapf.models import hexarotor_kernels
from sdreapf.models.actuators import ActuatorSettings
from sdreapf.models.hexarotor import HexarotorHover, HexarotorKind, HexarotorParams, hover_point_dynamics
from sdreapf.models.kind import PlantKind, StackedPointReader, TeamPointReader
from tests.test_cbf_native import assert_same_bits

from .helpers import without_team_readers

needs_numba = pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")

SCALE = np.array([5, 5, 5, 0.5, 0.5, 3, 3, 3, 3, 2, 2, 2], dtype=float)


def _heavy() -> HexarotorParams:
    return HexarotorParams(mass_kg=2.3, drag_kg_per_s=(0.4, 0.5, 0.9), inertia_kg_m2=(0.03, 0.035, 0.06))


def _old_hover_point(x, p):
    """``hexarotor_kernels.hover_point`` as it was before the team reader shared its arithmetic (verbatim)."""
    R = np.empty((3, 3))
    hexarotor_kernels.rotation_zyx_into(math.cos(x[3]), math.sin(x[3]), math.cos(x[4]), math.sin(x[4]), math.cos(x[5]), math.sin(x[5]), R)
    mass, g = p[0], p[1]
    v1 = x[6:9].copy()
    w = x[9:12]
    inner = np.empty(3)
    inner[0] = (w[1] * v1[2] - w[2] * v1[1]) - (p[2] * v1[0]) / mass
    inner[1] = (w[2] * v1[0] - w[0] * v1[2]) - (p[3] * v1[1]) / mass
    inner[2] = (w[0] * v1[1] - w[1] * v1[0]) - (p[4] * v1[2]) / mass
    a0 = np.dot(R, inner)
    for i in range(3):
        a0[i] -= g * R[i, 2]
    Bp = np.zeros((3, 6))
    RR = np.dot(R, R)
    for i in range(3):
        for j in range(3):
            Bp[i, j] = RR[i, j] / mass
    return x[0:3].copy(), np.dot(R, v1), a0, Bp


def _jitted_old():
    import numba  # not through sdreapf.accel: a test's kernel is no kernel of the package

    return numba.njit(_old_hover_point)


def _team(kinds, rng, n_states=None):
    readers = [kind.team_point_reader(kind.design) for kind in kinds]
    stacked = StackedPointReader.of(readers)
    assert stacked is not None
    N = len(kinds)
    X = rng.normal(size=(N if n_states is None else n_states, 12)) * SCALE
    return stacked, X


@needs_numba
def test_the_team_reader_is_each_robots_compiled_reader_bit_for_bit():
    kinds = [
        HexarotorKind(HexarotorParams()),
        HexarotorKind(_heavy()),
        HexarotorKind(HexarotorParams()).with_actuators(HexarotorKind(HexarotorParams()).actuators()),
    ]
    kinds = [kinds[k % 3] for k in range(11)]
    rng = np.random.default_rng(3)
    old = _jitted_old()
    for _ in range(40):
        stacked, X = _team(kinds, rng)
        stacked.X[:] = X
        N = len(kinds)
        P, V, A0 = np.full((N, 3), np.nan), np.full((N, 3), np.nan), np.full((N, 3), np.nan)
        Bp = np.full((N, 3, 7), -7.0)  # a wider Bp: the columns past the sixth are not written
        stacked.read(stacked.everyone, P, V, A0, Bp)
        assert np.all(Bp[:, :, 6] == -7.0)
        for k, kind in enumerate(kinds):
            own = kind.point_reader(kind.design)(X[k])
            p = kind.design.compiled_kernels.params
            before = old(X[k], p)
            for got, want, was in ((P[k], own.p, before[0]), (V[k], own.v, before[1]), (A0[k], own.a0, before[2]), (Bp[k, :, :6], own.Bp, before[3])):
                assert np.array_equal(got, want)
                assert np.array_equal(got, was)  # the shared arithmetic is the kernel's old arithmetic
            # the numpy twin: BLAS products on both sides, another build may round the last bit differently
            twin = hover_point_dynamics(kind.design.params, X[k])
            for got, want in ((P[k], twin.p), (V[k], twin.v), (A0[k], twin.a0), (Bp[k, :, :6], twin.Bp)):
                np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13 * (1.0 + np.abs(want).max()))


@needs_numba
def test_the_team_reader_writes_only_the_rows_asked_for():
    kinds = [HexarotorKind(HexarotorParams())] * 6
    stacked, X = _team(kinds, np.random.default_rng(5))
    stacked.X[:] = X
    which = np.array([4, 1], dtype=np.int64)
    P, V, A0, Bp = np.full((6, 3), 9.0), np.full((6, 3), 9.0), np.full((6, 3), 9.0), np.full((6, 3, 6), 9.0)
    stacked.read(which, P, V, A0, Bp)
    untouched = [0, 2, 3, 5]
    assert np.all(P[untouched] == 9.0) and np.all(V[untouched] == 9.0) and np.all(A0[untouched] == 9.0) and np.all(Bp[untouched] == 9.0)
    for k in which:
        assert np.array_equal(Bp[k], kinds[k].point_reader(kinds[k].design)(X[k]).Bp)


@needs_numba
def test_the_kinds_declare_the_team_reader():
    kind = HexarotorKind(HexarotorParams())
    reader = kind.team_point_reader(kind.design)
    assert isinstance(reader, TeamPointReader) and (reader.state_size, reader.dim, reader.inputs) == (12, 3, 6)
    assert np.array_equal(reader.params, kind.design.compiled_kernels.params)
    actuated = kind.with_actuators(kind.actuators(ActuatorSettings()))
    assert actuated.team_point_reader(actuated.design).kernel is reader.kernel
    # a design without compiled kernels reads numpy robot by robot: no team reader
    assert kind.team_point_reader(HexarotorHover(HexarotorParams(), compiled=False)) is None
    # a kind that declares none
    plain = PlantKind(HexarotorHover(HexarotorParams()))
    assert plain.team_point_reader(plain.design) is None


@needs_numba
def test_a_stacked_reader_needs_every_robot_with_one_kernel():
    kind = HexarotorKind(HexarotorParams())
    reader = kind.team_point_reader(kind.design)
    assert StackedPointReader.of([reader, None]) is None
    assert StackedPointReader.of([]) is None
    other = dataclasses.replace(reader, kernel=_jitted_old())
    assert StackedPointReader.of([reader, other]) is None
    assert StackedPointReader.of([reader, dataclasses.replace(reader, inputs=5)]) is None
    with pytest.raises(ValueError, match="differ"):
        StackedPointReader([reader, other])
    heavy = HexarotorKind(_heavy())
    stacked = StackedPointReader.of([reader, heavy.team_point_reader(heavy.design)])
    assert stacked is not None and stacked.X.shape == (2, 12)
    assert np.array_equal(stacked.params, np.stack([reader.params, heavy.design.compiled_kernels.params]))


def _assert_identical(a, b):
    """Every recorded series, event and report of two runs bit for bit, clocks aside (the CBF native tests' comparison)."""
    assert_same_bits(a, b)


# --- CBF-QP: the team's measurement --------------------------------------------------------


def _cbf_run(name, overrides, *, stacked, path=None, spy=None):
    built = build(load_scenario(name, ["controller.kind=cbf-qp", *overrides]))
    team = built.agents[0].policy._team
    if path is not None:
        team.path = path
    assert team.stacked is not None  # every robot a hexarotor: the scenario's team reads in one call
    if not stacked:
        team.stacked = None  # the reference: each robot's own reader
    elif spy is not None:
        team.stacked.kernel = spy(team.stacked.kernel)
    return built.simulate()


CBF_SCENARIOS = [
    ("random-encounters", ["generator.agents=16", "simulation.t_final_s=0.15", "realism.profile=ideal"]),
    ("circle-swap", ["generator.agents=6", "simulation.t_final_s=0.3"]),  # the realistic profile: actuators, sensed states
    ("obstacle-field", ["simulation.t_final_s=0.2"]),
]


@needs_numba
@pytest.mark.parametrize("mode", ["decentralized", "centralized"])
@pytest.mark.parametrize(("name", "overrides"), CBF_SCENARIOS, ids=["random-encounters-16", "circle-swap-6", "obstacle-field"])
def test_a_cbf_run_reading_the_team_in_one_call_is_the_per_robot_readers_run(name, overrides, mode):
    overrides = [*overrides, f"controller.cbf.mode={mode}"]
    calls = []

    def spy(kernel):
        def counted(*args):
            calls.append(args[0].shape[0])
            return kernel(*args)

        return counted

    new = _cbf_run(name, overrides, stacked=True, spy=spy)
    assert new.status.value == "completed"
    assert calls and set(calls) == {len(new.agents)}  # one call per control step, for the whole team
    _assert_identical(_cbf_run(name, overrides, stacked=False), new)


@needs_numba
def test_the_numpy_reference_path_keeps_each_robots_reader():
    overrides = ["controller.kind=cbf-qp", "generator.agents=4", "simulation.t_final_s=0.05", "realism.profile=ideal"]
    built = build(load_scenario("random-encounters", overrides))
    team = built.agents[0].policy._team
    team.path = "numpy"
    team.stacked.kernel = None  # never called on the reference path
    reference = built.simulate()
    _assert_identical(reference, _cbf_run("random-encounters", overrides[1:], stacked=True))


# --- APF-force: the pushed robots' B_p ------------------------------------------------------


def _apf_run(monkeypatch, name, overrides, *, team):
    """The scenario flown by apf-force in its groups; ``team``: as the method makes it (each force with its kind's team reader), else without them."""
    method = METHODS["apf-force"]  # as registered, each force has its kind's team reader

    chosen = method if team else dataclasses.replace(method, factory=without_team_readers(method.factory))
    with monkeypatch.context() as m:
        m.setitem(METHODS, "apf-force", chosen)
        built = build(load_scenario(name, ["controller.kind=apf-force", *overrides]))
    groups = list({id(a.policy): a.policy for a in built.agents if isinstance(a.policy, APFForceGroup)}.values())
    assert groups and all((g._stacked is not None) is team for g in groups)
    return built.simulate()


APF_SCENARIOS = [
    ("random-encounters", ["generator.agents=16", "realism.profile=ideal", "simulation.t_final_s=0.5"]),
    ("circle-swap", ["generator.agents=8", "realism.profile=ideal", "simulation.t_final_s=3.0"]),
    ("obstacle-field", ["simulation.t_final_s=0.5"]),
]


@needs_numba
@pytest.mark.parametrize(("name", "overrides"), APF_SCENARIOS, ids=["random-encounters-16", "circle-swap-8", "obstacle-field"])
def test_an_apf_force_group_reading_b_p_in_one_call_is_the_per_robot_readers_run(monkeypatch, name, overrides):
    calls = []
    real = StackedPointReader.read

    def counted(self, which, *outputs):
        calls.append(which.shape[0])
        return real(self, which, *outputs)

    monkeypatch.setattr(StackedPointReader, "read", counted)
    new = _apf_run(monkeypatch, name, overrides, team=True)
    assert calls and max(calls) > 0  # robots were pushed, their B_p read in one call
    reference = _apf_run(monkeypatch, name, overrides, team=False)
    assert new.agents[0].report.counts["active_samples"] > 0
    _assert_identical(reference, new)


@needs_numba
def test_a_non_finite_b_p_of_the_team_reader_takes_the_per_robot_path(monkeypatch):
    # a state of NaN attitude gives the team reader a NaN B_p: the sample is then each robot's own step, as with the per-robot readers
    overrides = ["generator.agents=16", "realism.profile=ideal", "simulation.t_final_s=0.3"]
    steps = []
    real = APFForceGroup._one_by_one

    def spied(self, *args):
        steps.append(1)
        return real(self, *args)

    monkeypatch.setattr(APFForceGroup, "_one_by_one", spied)
    real_read = StackedPointReader.read

    def poisoned(self, which, P, V, A0, Bp):
        real_read(self, which, P, V, A0, Bp)
        Bp[which[0], 0, 0] = math.nan

    monkeypatch.setattr(StackedPointReader, "read", poisoned)
    run = _apf_run(monkeypatch, "random-encounters", overrides, team=True)
    assert steps  # the per-robot path took those samples
    monkeypatch.setattr(StackedPointReader, "read", real_read)
    _assert_identical(_apf_run(monkeypatch, "random-encounters", overrides, team=False), run)


def test_a_force_without_a_point_reader_gets_no_team_reader():
    kind = HexarotorKind(HexarotorParams())
    force = APFForceController(_Nominal(), kind.design, team_point=kind.team_point_reader(kind.design))
    assert force.team_point is None  # the numerical default's numbers are not the team reader's


class _Nominal:
    kind, goal, channel_names = "sdre", np.zeros(12), ()

    def reset(self) -> None:
        pass
