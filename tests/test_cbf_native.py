"""The CBF-QP filter's native path (DAQP's C entry from compiled code, the nominals as one SDRE group) against the reference twin.

The native path (``_Team.path = "native"``, the default with numba and daqp 0.11.0) must give the
same bits as the compiled path of today (``"compiled"``: the compiled rows, every QP through
``daqp.solve``, the nominals stepped robot by robot), which tests/test_cbf_kernels.py holds to the
numpy reference (``"numpy"``): every recorded series (states, inputs, channels, distances, events)
and the reports (the qp_* tallies; clocks aside), decentralized and centralized, with relaxed QPs,
the braking fallback, actuator polytopes, nominals that cannot be grouped and a failing nominal.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.avoidance.weights import StateWeight
from sdreapf.config.scenario import build, load_scenario
from sdreapf.control import cbf, cbf_kernels, daqp_native
from sdreapf.control.base import ControllerReport, ControlOutput
from sdreapf.control.cbf import CBFParams, cbf_team
from sdreapf.control.limits import InputLimits, LimitedController
from sdreapf.control.sdre import SDREController
from sdreapf.errors import ControlFailure
from sdreapf.models.geometry import GroundObstacle, SphereAtPoint, SphereObstacle
from sdreapf.models.hexarotor import HexarotorHover, HexarotorKind
from sdreapf.riccati.select import make_solver
from sdreapf.sim.config import Agent, SimulationConfig, World
from sdreapf.sim.simulate import simulate

native = pytest.mark.skipif(not daqp_native.AVAILABLE, reason=f"no native DAQP path here: {daqp_native.WHY_NOT}")

MODEL = HexarotorHover()
KIND = HexarotorKind(MODEL.params)
ACTUATED = KIND.with_actuators(KIND.actuators())  # rotors in [0, 8] N: the polytope rows
RADIUS = MODEL.params.collision_radius_m
Q = np.diag([1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0])
R = np.array([0.01, 0.01, 0.01, 1, 1, 1])
DT = 1e-3
OBSTACLES = (SphereObstacle("rock", centre_m=(0.4, 1.6, 1.0), radius_m=0.3), GroundObstacle("ground", z_m=0.0))
_CLOCKS = ("wall_time_s", "wall_s")


def assert_same_bits(a: object, b: object, where: str = "result") -> None:
    """``a`` and ``b`` equal bit for bit (arrays: dtype, shape, bytes; floats: bits), clocks aside."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            if f.name not in _CLOCKS:
                assert_same_bits(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            if "time" not in str(key):  # max_qp_time_us: a clock
                assert_same_bits(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same_bits(x, y, f"{where}[{k}]")
    elif isinstance(a, float):
        assert isinstance(b, float) and (np.float64(a).tobytes() == np.float64(b).tobytes() or (math.isnan(a) and math.isnan(b))), where
    else:
        assert a == b, where


@pytest.fixture
def native_calls(monkeypatch):
    """How many times each native kernel of the filter was called (wrapped in place)."""
    counts = {"decentralized_answers": 0, "centralized_answers": 0}
    for name in counts:
        kernel = getattr(cbf_kernels, name)

        def counting(*args, _kernel=kernel, _name=name):
            counts[_name] += 1
            return _kernel(*args)

        monkeypatch.setattr(cbf_kernels, name, counting)
    return counts


# --- the binding -------------------------------------------------------------------------------


def random_qps(count: int, seed: int):
    """(H, f, A, upper, lower) of small dense QPs as the filter makes them: diagonal or full H, bounds within +-1e30, some infeasible."""
    rng = np.random.default_rng(seed)
    for trial in range(count):
        n, r = int(rng.integers(1, 8)), int(rng.integers(1, 20))
        M = rng.standard_normal((n, n))
        H = M @ M.T + 0.1 * np.eye(n)
        if trial % 2 == 0:
            H = np.diag(np.diag(H))
        f, A = rng.standard_normal(n), rng.standard_normal((r, n))
        upper = np.concatenate([rng.uniform(0.0, 2.0, n), rng.uniform(0.0, 3.0, r)])
        lower = np.concatenate([upper[:n] - rng.uniform(0.0, 3.0, n), np.full(r, -1e30)])
        if trial % 3 == 0:
            upper[:n], lower[:n] = 1e30, -1e30
        if trial % 4 == 0:  # two-sided rows: often infeasible
            lower[n:] = upper[n:] - rng.uniform(0.0, 1.0, r)
        yield H, f, A, upper, lower


@native
def test_the_c_entry_gives_daqp_solves_answers_bit_for_bit():
    import daqp

    solved = infeasible = 0
    for H, f, A, upper, lower in random_qps(600, 11):
        x, _, flag, info = daqp.solve(H, f, A, upper, lower)
        z, native_flag, lam, ok = daqp_native.solve(H, f, A, upper, lower)
        assert native_flag == flag
        assert ok == (flag in daqp_native.OPTIMAL and bool(np.isfinite(x).all()))
        if ok:  # daqp.solve's multipliers of an infeasible QP are whatever its np.empty held: compared when solved
            solved += 1
            assert z.tobytes() == np.asarray(x).tobytes() and lam.tobytes() == np.asarray(info["lam"]).tobytes()
        else:
            infeasible += 1
    assert solved > 100 and infeasible > 20  # both answers were exercised


_PROBE = """
import json, numpy as np
from sdreapf import accel
from sdreapf.control import daqp_native
H = np.array([[2.0, 0.5], [0.5, 1.0]]); f = np.array([1.0, -1.0]); A = np.array([[1.0, 1.0], [1.0, -2.0]])
upper = np.array([1e30, 0.3, -0.2, 1.0]); lower = np.array([-1e30, -1e30, -1e30, -1.0])
z, flag, lam, ok = daqp_native.solve(H, f, A, upper, lower)
stats = accel.dispatcher(daqp_native.quadprog).stats
hits, misses = sum(stats.cache_hits.values()), sum(stats.cache_misses.values())
print(json.dumps({"z": z.tobytes().hex(), "lam": lam.tobytes().hex(), "flag": flag, "hits": hits, "misses": misses}))
"""


@native
def test_a_new_process_loads_the_bound_kernel_from_the_disk_cache_with_the_same_bits():
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    f, A = np.array([1.0, -1.0]), np.array([[1.0, 1.0], [1.0, -2.0]])
    upper, lower = np.array([1e30, 0.3, -0.2, 1.0]), np.array([-1e30, -1e30, -1e30, -1.0])
    z, flag, lam, ok = daqp_native.solve(H, f, A, upper, lower)  # compiled here (or loaded) and cached
    assert ok
    runs = [json.loads(subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True).stdout) for _ in range(2)]
    for run in runs:
        assert run["z"] == z.tobytes().hex() and run["lam"] == lam.tobytes().hex() and run["flag"] == flag
    assert runs[1]["hits"] >= 1 and runs[1]["misses"] == 0  # the second process compiled nothing


def test_another_daqp_version_or_no_numba_keeps_the_python_path(monkeypatch):
    monkeypatch.setattr(daqp_native.importlib.metadata, "version", lambda name: "0.10.2")
    bound, external, why = daqp_native._bind()
    assert not bound and external is None and "0.10.2" in why and daqp_native.BOUND_VERSION in why
    monkeypatch.setattr(accel, "AVAILABLE", False)
    bound, external, why = daqp_native._bind()
    assert not bound and external is None and "numba" in why


def test_without_the_binding_the_filter_takes_the_compiled_path_with_the_same_bits(monkeypatch):
    overrides = ["generator.agents=4", "simulation.t_final_s=0.1", "controller.kind=cbf-qp"]
    expected = build(load_scenario("circle-swap", overrides)).simulate()
    monkeypatch.setattr(daqp_native, "AVAILABLE", False)
    built = build(load_scenario("circle-swap", overrides))
    assert built.agents[0].policy._team.path == ("compiled" if accel.AVAILABLE else "numpy")
    assert_same_bits(expected, built.simulate())


# --- whole runs: native against the reference twin ------------------------------------------------

SCENARIOS = [
    ("random-encounters", ["generator.agents=8", "simulation.t_final_s=0.3", "realism.profile=ideal"]),
    ("random-encounters", ["generator.agents=16", "simulation.t_final_s=0.15", "realism.profile=ideal"]),
    ("circle-swap", ["generator.agents=6", "simulation.t_final_s=0.4"]),
]


def scenario_run(name: str, overrides: list[str], path: str):
    """The run sample by sample (the filter's own step at every sample: tests/test_segment.py compares the fused samples to it)."""
    built = build(load_scenario(name, overrides))
    policy = built.agents[0].policy
    policy._team.path = path
    return built.simulate(fused=False), policy


@native
@pytest.mark.parametrize("mode", ["decentralized", "centralized"])
@pytest.mark.parametrize(("name", "overrides"), SCENARIOS, ids=["random-encounters-8", "random-encounters-16", "circle-swap-6"])
def test_a_scenario_run_is_the_reference_twins_bit_for_bit(name, overrides, mode, native_calls):
    overrides = [*overrides, "controller.kind=cbf-qp", f"controller.cbf.mode={mode}"]
    reference, _ = scenario_run(name, overrides, "compiled")
    assert native_calls == {"decentralized_answers": 0, "centralized_answers": 0}
    new, policy = scenario_run(name, overrides, "native")
    assert policy._group is not None  # the nominals were one SDRE group
    assert native_calls[f"{mode}_answers"] == new.agents[0].report.counts["qp_solves"] > 0  # one compiled call per control step for the team's QPs
    assert reference.status.value == "completed"
    assert_same_bits(reference, new)


@native
def test_the_native_run_is_the_numpy_references():
    overrides = ["generator.agents=5", "simulation.t_final_s=0.1", "realism.profile=ideal", "controller.kind=cbf-qp"]
    reference, _ = scenario_run("random-encounters", overrides, "numpy")
    new, _ = scenario_run("random-encounters", overrides, "native")
    assert_same_bits(reference, new)


def starts(n: int) -> list[np.ndarray]:
    """n hexarotor states, tilted and turning; robots 0 and 1 inside their safety distance and closing (the relaxed QP), the last at rest."""
    rng = np.random.default_rng(7)
    xs = []
    for i in range(n):
        x = np.zeros(12)
        x[:3] = [0.9 * i, 0.35 * (i % 2), 1.0 + 0.1 * i]
        x[3:6] = rng.uniform(-0.2, 0.2, 3)
        x[6:9] = rng.uniform(-1.5, 1.5, 3)
        x[9:12] = rng.uniform(-0.5, 0.5, 3)
        xs.append(x)
    xs[1][:3] = xs[0][:3] + [2 * RADIUS + 0.02, 0.0, 0.0]
    xs[1][6:9] = [-2.0, 0.0, 0.0]
    xs[-1][3:] = 0.0
    return xs


class FailingNominal:
    """An SDRE nominal that raises a ControlFailure from a given time on (not groupable: not an SDRE controller itself)."""

    def __init__(self, inner: SDREController, fail_at_s: float) -> None:
        self.inner, self.fail_at_s = inner, fail_at_s
        self.kind, self.goal, self.channel_names = inner.kind, inner.goal, inner.channel_names

    def reset(self) -> None:
        self.inner.reset()

    def step(self, i: int, x: np.ndarray, scene, channels: np.ndarray) -> ControlOutput:
        if scene.t >= self.fail_at_s:
            raise ControlFailure("control_failure", f"robot {i} gave up")
        return self.inner.step(i, x, scene, channels)

    def report(self) -> ControllerReport:
        return self.inner.report()


def hand_team(params: CBFParams, kinds, path: str, wrap=None, limits: InputLimits | None = None, xs=None, goals=None):
    xs = starts(len(kinds)) if xs is None else xs
    goal_points = [x[:3] * [-1.0, -1.0, 1.0] + [0.0, 0.0, 0.2] for x in xs] if goals is None else goals
    nominals = []
    for k, g in enumerate(goal_points):
        goal = np.zeros(12)
        goal[:3] = g
        nominal = SDREController(MODEL, goal, StateWeight(Q), R, solver=make_solver("auto"), dt_s=DT)
        nominals.append(nominal if wrap is None else wrap(k, nominal))
    kw = {"obstacles": OBSTACLES, "input_weights": [np.diag(R)] * len(kinds), "kinds": list(kinds)}
    kw["group"] = cbf.nominal_group(nominals) if wrap is None else None  # wrapped nominals are stepped one by one
    policy = cbf_team(nominals, [MODEL] * len(kinds), [RADIUS] * len(kinds), [limits] * len(kinds), params, **kw)
    policy._team.path = path
    agents = [
        Agent(f"uav{i + 1}", MODEL, policy.members[i], x0, geometry=SphereAtPoint(RADIUS), kind=kind, policy=policy)
        for i, (x0, kind) in enumerate(zip(xs, kinds, strict=True))
    ]
    return agents, policy


def hand_run(agents, t_final_s: float = 0.06):
    return simulate(agents, SimulationConfig(t_final_s=t_final_s, dt_s=DT), world=World(obstacles=OBSTACLES, distance="surface"))


@native
@pytest.mark.parametrize("mode", ["decentralized", "centralized"])
@pytest.mark.parametrize(
    ("kinds", "wrap"),
    [
        ((KIND,) * 4, None),
        ((ACTUATED, KIND, ACTUATED, KIND, KIND), None),
        ((KIND,) * 4, lambda k, nominal: LimitedController(nominal, InputLimits(np.full(6, -50.0), np.full(6, 50.0)))),
    ],
    ids=["idealized", "mixed-actuated", "ungrouped-nominals"],
)
def test_relaxed_qps_polytopes_and_ungrouped_nominals_are_the_reference_twins(mode, kinds, wrap, native_calls):
    params = CBFParams(mode=mode, range_m=3.0)
    ref_agents, _ = hand_team(params, kinds, "compiled", wrap)
    reference = hand_run(ref_agents)
    new_agents, policy = hand_team(params, kinds, "native", wrap)
    new = hand_run(new_agents)
    assert (policy._group is None) == (wrap is not None)
    assert native_calls[f"{mode}_answers"] == new.agents[0].report.counts["qp_solves"] > 0
    statuses = np.concatenate([a.channel("cbf.status") for a in reference.agents])
    assert (statuses == cbf.RELAXED).any() and (statuses == cbf.SOLVED).any()
    assert_same_bits(reference, new)


@native
@pytest.mark.parametrize("mode", ["decentralized", "centralized"])
def test_the_braking_fallback_is_the_reference_twins(mode):
    # F_z <= 5 N cannot hold the accelerations within 2 m/s^2 against gravity: even the relaxed QP is infeasible
    lim = InputLimits(np.array([-5.0, -5.0, 0.0, -1.0, -1.0, -1.0]), np.array([5.0, 5.0, 5.0, 1.0, 1.0, 1.0]))
    params = CBFParams(mode=mode, accel_limit_m_s2=2.0, alpha_sum_m_s2=4.0)
    xs = [np.zeros(12), np.zeros(12)]
    xs[0][:3], xs[0][6:9], xs[1][:3] = [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [3.0, 3.0, 1.0]
    goals = [np.array([3.0, 0.0, 1.0]), np.array([0.0, 3.0, 1.0])]
    reference = hand_run(hand_team(params, (KIND, KIND), "compiled", limits=lim, xs=xs, goals=goals)[0], 0.03)
    new = hand_run(hand_team(params, (KIND, KIND), "native", limits=lim, xs=xs, goals=goals)[0], 0.03)
    assert np.all(new.agents[0].channel("cbf.status") == cbf.FALLBACK)
    assert_same_bits(reference, new)


@native
@pytest.mark.parametrize("mode", ["decentralized", "centralized"])
def test_a_failing_nominal_leaves_what_the_per_robot_order_leaves(mode):
    # robot 2's nominal fails at 0.02 s: decentralized, robots 0 and 1 are filtered at that sample, centralized none is
    def wrap(k: int, nominal: SDREController):
        return FailingNominal(nominal, 0.02) if k == 2 else nominal

    reference = hand_run(hand_team(CBFParams(mode=mode, range_m=3.0), (KIND,) * 4, "compiled", wrap)[0])
    new = hand_run(hand_team(CBFParams(mode=mode, range_m=3.0), (KIND,) * 4, "native", wrap)[0])
    assert reference.status.value != "completed" and "gave up" in reference.message
    assert_same_bits(reference, new)
