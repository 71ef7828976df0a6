"""The compiled CBF-QP rows (sdreapf.control.cbf_kernels) against their numpy reference (cbf._Team, ``compiled = False``).

Two identical teams are run, one on each path: every QP handed to DAQP (H, f, A and the bounds as
DAQP gets them, i.e. clipped to +-1e30) must be the same bit for bit, and so must every recorded
series (states, inputs, channels) and the last sample's barriers and rows. Bit for bit: the kernels
reproduce numpy's summation order (module docstring of cbf_kernels), so there is no tolerance.
Without numba the kernels run as plain Python and the comparison still holds.

The teams are chosen to exercise every row: robots close together in tilted attitudes with body
rates (dense B_p, a_0 not zero), one pair starting inside the safety distance (the relaxed QP), a
robot at rest (no speed row), a sphere and the ground, and robots with and without actuator limits
in the same team (padded actuator rows, every input a QP column).
"""

from __future__ import annotations

import numpy as np
import pytest

from sdreapf.avoidance.weights import StateWeight
from sdreapf.control import cbf, cbf_kernels
from sdreapf.control.cbf import CBFParams, cbf_team
from sdreapf.control.sdre import SDREController
from sdreapf.models.geometry import GroundObstacle, SphereAtPoint, SphereObstacle
from sdreapf.models.hexarotor import HexarotorHover, HexarotorKind
from sdreapf.riccati.select import make_solver
from sdreapf.sim.config import Agent, SimulationConfig, World
from sdreapf.sim.simulate import simulate

MODEL = HexarotorHover()
KIND = HexarotorKind(MODEL.params)
ACTUATED = KIND.with_actuators(KIND.actuators())  # the realistic rotors: thrusts in [0, 8] N, polytope rows
RADIUS = MODEL.params.collision_radius_m
Q = np.diag([1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0])
R = np.array([0.01, 0.01, 0.01, 1, 1, 1])
DT = 1e-3
SOLVE_QP = cbf.solve_qp  # the real one, whatever a test has put in its place
OBSTACLES = (SphereObstacle("rock", centre_m=(0.4, 1.6, 1.0), radius_m=0.3), GroundObstacle("ground", z_m=0.0))


def starts(n: int) -> list[np.ndarray]:
    """n hexarotor states around (0, 0, 1) m, tilted and turning; robots 0 and 1 inside their safety distance, the last at rest."""
    rng = np.random.default_rng(7)
    xs = []
    for i in range(n):
        x = np.zeros(12)
        x[:3] = [0.9 * i, 0.35 * (i % 2), 1.0 + 0.1 * i]
        x[3:6] = rng.uniform(-0.2, 0.2, 3)
        x[6:9] = rng.uniform(-1.5, 1.5, 3)
        x[9:12] = rng.uniform(-0.5, 0.5, 3)
        xs.append(x)
    xs[1][:3] = xs[0][:3] + [2 * RADIUS + 0.02, 0.0, 0.0]  # surface gap 0.02 m < margin 0.05 m: infeasible, relaxed
    xs[1][6:9] = [-2.0, 0.0, 0.0]
    xs[-1][3:] = 0.0
    return xs


def team(params: CBFParams, kinds, compiled: bool) -> list[Agent]:
    xs = starts(len(kinds))
    goals = [x[:3] * [-1.0, -1.0, 1.0] + [0.0, 0.0, 0.2] for x in xs]
    nominals = []
    for g in goals:
        goal = np.zeros(12)
        goal[:3] = g
        nominals.append(SDREController(MODEL, goal, StateWeight(Q), R, solver=make_solver("auto"), dt_s=DT))
    kw = {"obstacles": OBSTACLES, "input_weights": [nom.R for nom in nominals], "kinds": list(kinds)}
    policy = cbf_team(nominals, [MODEL] * len(kinds), [RADIUS] * len(kinds), [None] * len(kinds), params, **kw)
    policy._team.compiled = compiled
    return [
        Agent(f"uav{i + 1}", MODEL, policy.members[i], x0, geometry=SphereAtPoint(RADIUS), kind=kind, policy=policy)
        for i, (x0, kind) in enumerate(zip(xs, kinds, strict=True))
    ]


def run_recorded(params: CBFParams, kinds, compiled: bool, monkeypatch: pytest.MonkeyPatch):
    """(result, the QPs handed to DAQP as (H, f, A, upper, lower) with the bounds clipped as DAQP gets them, the team after the run)."""
    calls = []

    def recording(H, f, A, upper, lower, clipped=False):
        upper_daqp = np.asarray(upper) if clipped else np.clip(upper, -cbf_kernels.INFINITY, cbf_kernels.INFINITY)
        lower_daqp = np.asarray(lower) if clipped else np.clip(lower, -cbf_kernels.INFINITY, cbf_kernels.INFINITY)
        calls.append(tuple(np.array(a, dtype=np.float64) for a in (H, f, A, upper_daqp, lower_daqp)))
        return SOLVE_QP(H, f, A, upper, lower, clipped)

    monkeypatch.setattr(cbf, "solve_qp", recording)
    agents = team(params, kinds, compiled)
    result = simulate(agents, SimulationConfig(t_final_s=0.06, dt_s=DT), world=World(obstacles=OBSTACLES, distance="surface"))
    assert result.status.value == "completed", result.message
    return result, calls, agents[0].policy._team


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("mode", ["decentralized", "centralized"])
@pytest.mark.parametrize("kinds", [(KIND,) * 4, (ACTUATED, KIND, ACTUATED, KIND, KIND)], ids=["idealized", "mixed-actuated"])
def test_compiled_rows_and_answers_are_the_numpy_reference_bit_for_bit(mode, kinds, monkeypatch):
    params = CBFParams(mode=mode, range_m=3.0)
    reference, ref_calls, ref_team = run_recorded(params, kinds, False, monkeypatch)
    compiled, new_calls, new_team = run_recorded(params, kinds, True, monkeypatch)
    assert new_team.compiled and not ref_team.compiled
    # every QP: the same H, f, A and bounds (the relaxed re-solves included)
    assert len(ref_calls) == len(new_calls) > reference.n_samples * (1 if mode == "centralized" else len(kinds))
    for k, (ref, new) in enumerate(zip(ref_calls, new_calls, strict=True)):
        for name, a, b in zip(("H", "f", "A", "upper", "lower"), ref, new, strict=True):
            assert same_bits(a, b), f"QP {k}: {name} differs"
    # every recorded series: states, inputs (the filtered ones), channels (status, h_min, active and the nominal's)
    for a, b in zip(reference.agents, compiled.agents, strict=True):
        assert same_bits(a.states, b.states) and same_bits(a.inputs, b.inputs)
        for name in a.channel_names:
            assert same_bits(a.channel(name), b.channel(name)), name
        assert a.report.counts == b.report.counts
    statuses = np.concatenate([a.channel("cbf.status") for a in reference.agents])
    assert (statuses == cbf.RELAXED).any() and (statuses == cbf.SOLVED).any()  # both QPs were exercised
    # the last sample's barriers and rows
    names = ["P", "V", "A0", "G", "normal", "h", "c", "near", "own_A", "own_lower", "own_upper", "h_min"]
    if mode == "decentralized":
        names += ["dec_A"]
        assert same_bits(np.clip(ref_team.dec_upper, -1e30, 1e30), new_team.dec_upper)
        assert same_bits(np.clip(ref_team.dec_lower, -1e30, 1e30), new_team.dec_lower)
    for name in names:
        assert same_bits(getattr(ref_team, name), getattr(new_team, name)), name


def test_sums_follow_numpys_order():
    # the two einsum orders the kernels reproduce, on random vectors of the lengths the filter uses
    rng = np.random.default_rng(3)
    for n in range(1, cbf_kernels.MAX_TERMS + 1):
        x, y = rng.standard_normal((500, n)), rng.standard_normal((500, n))
        G = rng.standard_normal((500, n, 4))
        dots = np.einsum("id,id->i", x, y)
        rows = np.einsum("id,idk->ik", x, G)
        for i in range(500):
            assert same_bits(np.float64(cbf_kernels._dot(x[i], y[i])), dots[i])
            out = np.empty(4)
            cbf_kernels._row_times(x[i], G[i], out, False)
            assert same_bits(out, rows[i])


def test_team_problem_grows_its_pair_rows():
    # more pairs in range than the first buffers hold (4 per robot): the centralized QP is made again in bigger ones
    n = 12
    kinds = (KIND,) * n
    params = CBFParams(mode="centralized", range_m=50.0)
    agents = team(params, kinds, True)
    result = simulate(agents, SimulationConfig(t_final_s=0.003, dt_s=DT), world=World(obstacles=OBSTACLES, distance="surface"))
    assert result.status.value == "completed", result.message
    team_ = agents[0].policy._team
    assert team_._A_team.shape[0] >= n * team_.own_A.shape[1] + n * (n - 1) // 2
    reference = simulate(team(params, kinds, False), SimulationConfig(t_final_s=0.003, dt_s=DT), world=World(obstacles=OBSTACLES, distance="surface"))
    for a, b in zip(reference.agents, result.agents, strict=True):
        assert same_bits(a.inputs, b.inputs)
