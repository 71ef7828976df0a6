"""Bad-input catalogue: every bad input gives a typed error naming the field and value (library)
or one readable line on stderr with exit code 2 and no traceback (CLI); never a wrong result.

The tables are the catalogue counted in docs/reliability.md. The property test feeds random
scenario documents (mutations of the shipped ones and documents from scratch) to the loader.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import subprocess
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sdreapf.avoidance.weights import AvoidanceLaw, StateWeight
from sdreapf.cli.commands import main
from sdreapf.config.scenario import build, load_scenario, validate_document
from sdreapf.control.sdre import SDREController
from sdreapf.errors import ConfigError, InputError, RiccatiError, RiccatiFailure, SdreapfError
from sdreapf.models.geometry import SphereAtPoint
from sdreapf.models.hexarotor import HexarotorHover, HexarotorParams
from sdreapf.models.planar_arm import PlanarArmParams
from sdreapf.riccati.core import check_weights, solve_care
from sdreapf.sim.config import Agent, SimulationConfig
from sdreapf.sim.simulate import simulate

HEX = HexarotorHover()
R6 = np.diag([0.01, 0.01, 0.01, 1, 1, 1])
Q12 = np.diag([1.0] * 6 + [0.5] * 3 + [0.0] * 3)


def _controller(goal=None, R=R6):
    return SDREController(HEX, np.zeros(12) if goal is None else goal, StateWeight(Q12), R)


def _arm_ik_unreachable():
    from sdreapf.models.planar_arm import inverse_kinematics

    return inverse_kinematics(PlanarArmParams(), np.array([5.0, 0.0]), 1)


@dataclass(frozen=True)
class LibraryCase:
    label: str
    call: Callable[[], object]
    error: type[SdreapfError]
    fragments: tuple[str, ...]  # what the message must name: the field and the value
    reason: RiccatiFailure | None = None


LIBRARY_CASES = [
    LibraryCase(
        "NaN in A",
        lambda: solve_care([[0.0, np.nan], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), [[1.0]]),
        RiccatiError,
        ("A[0, 1]", "nan"),
        RiccatiFailure.NON_FINITE_INPUT,
    ),
    LibraryCase("inf in B", lambda: solve_care([[0.0]], [[np.inf]], [[1.0]], [[1.0]]), RiccatiError, ("B[0, 0]", "inf"), RiccatiFailure.NON_FINITE_INPUT),
    LibraryCase("-inf in R", lambda: solve_care([[0.0]], [[1.0]], [[1.0]], [[-np.inf]]), RiccatiError, ("R[0, 0]", "-inf"), RiccatiFailure.NON_FINITE_INPUT),
    LibraryCase(
        "B rows != A rows", lambda: solve_care(np.zeros((2, 2)), np.ones((3, 1)), np.eye(2), np.eye(1)), RiccatiError, ("B", "(3, 1)"), RiccatiFailure.BAD_SHAPE
    ),
    LibraryCase(
        "A not square", lambda: solve_care(np.zeros((2, 3)), np.ones((2, 1)), np.eye(2), np.eye(1)), RiccatiError, ("A", "(2, 3)"), RiccatiFailure.BAD_SHAPE
    ),
    LibraryCase(
        "Q wrong size", lambda: solve_care(np.zeros((2, 2)), np.ones((2, 1)), np.eye(3), np.eye(1)), RiccatiError, ("Q", "(3, 3)"), RiccatiFailure.BAD_SHAPE
    ),
    LibraryCase("text matrix", lambda: solve_care([["a"]], [[1.0]], [[1.0]], [[1.0]]), RiccatiError, ("A", "not numeric"), RiccatiFailure.BAD_SHAPE),
    LibraryCase("3-D matrix", lambda: solve_care(np.zeros((1, 1, 1)), [[1.0]], [[1.0]], [[1.0]]), RiccatiError, ("A", "(1, 1, 1)"), RiccatiFailure.BAD_SHAPE),
    LibraryCase("R negative", lambda: solve_care([[0.0]], [[1.0]], [[1.0]], [[-1.0]]), RiccatiError, ("R", "Cholesky"), RiccatiFailure.R_NOT_POSITIVE_DEFINITE),
    LibraryCase(
        "R not symmetric",
        lambda: solve_care(np.eye(2), np.eye(2), np.eye(2), [[1.0, 0.5], [0.0, 1.0]]),
        RiccatiError,
        ("R", "symmetric"),
        RiccatiFailure.R_NOT_POSITIVE_DEFINITE,
    ),
    LibraryCase("weights: Q indefinite", lambda: check_weights(np.diag([1.0, -1.0]), np.eye(1)), InputError, ("Q", "-1.0", "semidefinite")),
    LibraryCase(
        "weights: Q not symmetric", lambda: check_weights([[1.0, 1.0], [0.0, 1.0]], np.eye(1)), InputError, ("Q", "[[1.0, 1.0], [0.0, 1.0]]", "symmetric")
    ),
    LibraryCase(
        "weights: R singular", lambda: check_weights(np.eye(2), np.diag([1.0, 0.0])), InputError, ("R", "[[1.0, 0.0], [0.0, 0.0]]", "positive definite")
    ),
    LibraryCase("weights: R negative", lambda: check_weights(np.eye(2), [[-2.0]]), InputError, ("R", "-2.0", "positive definite")),
    LibraryCase("weights: R ill-conditioned", lambda: check_weights(np.eye(2), np.diag([1.0, 1e-13])), InputError, ("R", "1e-13", "condition number")),
    LibraryCase("weights: NaN in Q", lambda: check_weights([[np.nan]], [[1.0]]), InputError, ("Q", "nan", "finite")),
    LibraryCase("law: power NaN", lambda: AvoidanceLaw(power=float("nan")), InputError, ("power", "nan")),
    LibraryCase("law: negative gain", lambda: AvoidanceLaw(gain=-1.0), InputError, ("gain", "-1.0")),
    LibraryCase("law: floor above switch", lambda: AvoidanceLaw(d_floor_m=2.0, d_ref_m=1.0), InputError, ("d_floor_m", "2.0")),
    LibraryCase("weight: negative entry", lambda: StateWeight(Q12, AvoidanceLaw(), -np.ones(12)), InputError, ("entry_weights", "-1.0")),
    LibraryCase("config: dt = 0", lambda: SimulationConfig(t_final_s=1.0, dt_s=0.0), InputError, ("dt_s", "0.0")),
    LibraryCase("config: dt < 0", lambda: SimulationConfig(t_final_s=1.0, dt_s=-1e-3), InputError, ("dt_s", "-0.001")),
    LibraryCase("config: t_final inf", lambda: SimulationConfig(t_final_s=math.inf), InputError, ("t_final_s", "inf")),
    LibraryCase("config: t_final NaN", lambda: SimulationConfig(t_final_s=math.nan), InputError, ("t_final_s", "nan")),
    LibraryCase("config: 1e15 steps", lambda: SimulationConfig(t_final_s=1e12, dt_s=1e-3), InputError, ("t_final_s", "1000000000000.0", "more than")),
    LibraryCase("config: substeps 0", lambda: SimulationConfig(t_final_s=1.0, substeps=0), InputError, ("substeps", "0")),
    LibraryCase("config: substeps float", lambda: SimulationConfig(t_final_s=1.0, substeps=1.5), InputError, ("substeps", "1.5")),  # type: ignore[arg-type]
    LibraryCase("controller: goal too short", lambda: _controller(goal=np.zeros(3)), InputError, ("goal", "[0.0, 0.0, 0.0]")),
    LibraryCase("controller: goal NaN", lambda: _controller(goal=np.full(12, np.nan)), InputError, ("goal", "nan")),
    LibraryCase("controller: R wrong size", lambda: _controller(R=np.eye(2)), InputError, ("R", "[[1.0, 0.0], [0.0, 1.0]]")),
    LibraryCase("controller: R singular", lambda: _controller(R=np.zeros(6)), InputError, ("weights.R", "positive definite")),
    LibraryCase("agent: x0 with inf", lambda: Agent("a", HEX, _controller(), np.full(12, np.inf)), InputError, ("a.x0", "inf")),
    LibraryCase("agent: x0 wrong length", lambda: Agent("a", HEX, _controller(), np.zeros(5)), InputError, ("a.x0", "must be 12")),
    LibraryCase("simulate: no agents", lambda: simulate([], SimulationConfig(t_final_s=0.01)), InputError, ("agents", "0")),
    LibraryCase("hexarotor: negative mass", lambda: HexarotorParams(mass_kg=-1.2), InputError, ("mass_kg", "-1.2")),
    LibraryCase("hexarotor: tilt 90 deg", lambda: HexarotorParams(tilt_deg=90.0), InputError, ("tilt_deg", "90.0")),
    LibraryCase("arm: unreachable goal point", _arm_ik_unreachable, InputError, ("point", "[5.0, 0.0]", "unreachable")),
]


@pytest.mark.parametrize("case", LIBRARY_CASES, ids=lambda c: c.label)
def test_library_bad_input_raises_typed_error_naming_field_and_value(case):
    with pytest.raises(case.error) as info:
        case.call()
    text = str(info.value)
    assert "\n" not in text
    for fragment in case.fragments:
        assert fragment in text, text
    if case.reason is not None:
        assert info.value.reason is case.reason


def test_integer_matrices_are_solved_exactly_not_wrapped():
    # uint8 weights (as in SciPy's CAREX 19 data): negating them would wrap around.
    u8 = np.uint8
    res = solve_care(np.array([[0, 1], [0, 0]], dtype=u8), np.array([[0], [1]], dtype=u8), np.diag([1, 2]).astype(u8), np.ones((1, 1), dtype=u8))
    np.testing.assert_allclose(res.K, [[2.0, 1.0], [1.0, 2.0]], rtol=1e-12)


def test_zero_distance_gives_finite_weight_and_a_collision_event():
    law = AvoidanceLaw(power=7.0)
    weight = StateWeight(np.zeros(12), law, np.ones(12))
    sample = weight(0.0)
    assert np.all(np.isfinite(sample.Q)) and sample.floor_active and sample.q == pytest.approx(1e14 if 1e14 <= law.q_max else law.q_max)
    # two agents starting at the same point: a recorded collision, never inf/NaN
    goal = np.zeros(12)
    goal[0] = 1.0
    responsible = StateWeight(Q12, law, np.r_[np.ones(6), np.zeros(6)])
    sphere = SphereAtPoint(0.325)
    agents = [
        Agent("a", HEX, SDREController(HEX, goal, responsible, R6), np.zeros(12), geometry=sphere),
        Agent("b", HEX, SDREController(HEX, -goal, StateWeight(Q12), R6), np.zeros(12), geometry=sphere),
    ]
    result = simulate(agents, SimulationConfig(t_final_s=0.01, dt_s=1e-3))
    assert result.status.value == "completed" and result.first_collision_s == 0.0
    assert result.centre_distances[0, 0] == 0.0 and result.distances[0, 0] == pytest.approx(-0.65)
    assert any("collision" in e for e in result.events)
    assert np.all(np.isfinite(result.agents[0].states)) and np.all(np.isfinite(result.agents[0].residual))


@pytest.mark.parametrize("switched", [True, False])
def test_distance_exactly_at_the_switch_radius_is_defined(switched):
    law = AvoidanceLaw(power=7.0, d_ref_m=0.8, switched=switched)
    below, at, above = (law.q(d)[0] for d in (np.nextafter(0.8, 0.0), 0.8, np.nextafter(0.8, 1.0)))
    assert at == 1.0
    assert below == pytest.approx(1.0, abs=1e-14) and above == pytest.approx(1.0, abs=1e-14)


# ---- CLI --------------------------------------------------------------------------------------


RUN = ["run", "paper-uav", "--no-plot", "--out", "{tmp}/out"]
W_POS = "[1,1,1,0,0,0,0,0,0,0,0,0]"
CLI_CASES = [
    ("dt = 0", [*RUN, "--set", "simulation.dt_s=0"], "simulation.dt_s"),
    ("dt < 0", [*RUN, "--set", "simulation.dt_s=-1e-3"], "simulation.dt_s"),
    ("t_final inf", [*RUN, "--set", "simulation.t_final_s=inf"], "simulation.t_final_s"),
    ("t_final nan", [*RUN, "--set", "simulation.t_final_s=nan"], "simulation.t_final_s"),
    ("t_final 1e12 (1e15 steps)", [*RUN, "--set", "simulation.t_final_s=1e12"], "simulation.t_final_s"),
    ("t_final not whole steps", [*RUN, "--set", "simulation.t_final_s=0.0105"], "simulation.t_final_s"),
    ("unknown key", [*RUN, "--set", "simulation.bogus=1"], "simulation.bogus"),
    ("unknown section", [*RUN, "--set", "extras.x=1"], "extras"),
    ("wrong type", [*RUN, "--set", "avoidance.power=seven"], "avoidance.power"),
    ("bool for float", [*RUN, "--set", "avoidance.power=true"], "avoidance.power"),
    ("substeps float", [*RUN, "--set", "simulation.substeps=1.5"], "simulation.substeps"),
    ("unknown integrator", [*RUN, "--set", "simulation.integrator=euler"], "simulation.integrator"),
    ("q indefinite", [*RUN, "--set", "agents.uav1.q=[[1,2],[2,1]]"], "agents.0.q"),
    ("q ragged", [*RUN, "--set", "agents.uav1.q=[[1,2],[3]]"], "agents.0.q"),
    ("q wrong length", [*RUN, "--set", "agents.uav1.q=[1,1,1]"], "agents.0.q"),
    ("r singular", [*RUN, "--set", "agents.uav1.r=[0,0.01,0.01,1,1,1]"], "agents.0.r"),
    ("r negative", [*RUN, "--set", "agents.uav1.r=[-1,0.01,0.01,1,1,1]"], "agents.0.r"),
    ("NaN in initial state", [*RUN, "--set", "agents.uav1.initial_state=[nan,0,0,0,0,0,0,0,0,0,0,0]"], "agents.0.initial_state"),
    ("avoidance entries short", [*RUN, "--set", "agents.uav2.avoidance_entries=[1]"], "agents.1.avoidance_entries"),
    ("responsible unknown", [*RUN, "--set", 'avoidance.responsible=["uav9"]'], "avoidance.responsible"),
    ("floor above switch", [*RUN, "--set", "avoidance.d_floor_m=2"], "avoidance.d_floor_m"),
    ("duplicate agent names", [*RUN, "--set", "agents.1.name=uav1"], "agent names must be unique"),
    ("unknown model", [*RUN, "--set", "agents.uav1.model=blimp"], "agents.0.model"),
    ("factory that fails", [*RUN, "--set", "agents.uav1.model=sdreapf.config.scenario:build"], "agents.0.model"),
    ("unknown plant", [*RUN, "--set", "agents.uav1.plant=rigid"], "agents.0.plant"),
    ("negative mass", [*RUN, "--set", "agents.uav1.params.mass_kg=-1"], "agents.0.params.mass_kg"),
    ("unknown parameter", [*RUN, "--set", "agents.uav1.params.mass=1"], "agents.0.params.mass"),
    ("unreachable arm goal", ["run", "paper-arms-1", "--no-plot", "--out", "{tmp}/arm", "--set", "agents.left.goal_point=[3.0,0.0]"], "unreachable"),
    ("unknown responsibility rule", [*RUN, "--set", "responsibility.rule=coin"], "responsibility.rule"),
    ("negative obstacle radius", [*RUN, "--set", 'obstacles=[{name="p", kind="sphere", centre_m=[5.0, 0, 0], radius_m=-0.3}]'], "obstacles.0.radius_m"),
    (
        "obstacle over a start",
        [*RUN, "--set", 'obstacles=[{name="p", kind="sphere", centre_m=[1.0, 0, 0], radius_m=0.3}]', "--set", f"agents.uav1.avoidance_entries={W_POS}"],
        "starts inside obstacle p",
    ),
    ("priority names an unknown robot", [*RUN, "--set", "responsibility.rule=priority", "--set", 'responsibility.order=["uav7"]'], "order.0"),
    ("negative arm link radius", ["run", "paper-arms-links", "--no-plot", "--out", "{tmp}/a", "--set", "agents.left.params.link_radius_m=-1"], "link_radius_m"),
    ("generator with one robot", ["run", "circle-swap", "--no-plot", "--out", "{tmp}/g", "--set", "generator.agents=1"], "generator.agents"),
    ("box too small for N robots", ["run", "random-encounters", "--no-plot", "--out", "{tmp}/g", "--set", "generator.agents=200"], "generator."),
    ("--set without =", [*RUN, "--set", "simulation.dt_s"], "--set"),
    ("--set unknown agent", [*RUN, "--set", "agents.uav9.q=1"], "uav9"),
    ("--set into a number", [*RUN, "--set", "simulation.dt_s.x=1"], "simulation.dt_s"),
    ("unknown scenario", ["run", "no-such-scenario", "--out", "{tmp}/o"], "no scenario named"),
    ("missing file", ["run", "{tmp}/missing.toml", "--out", "{tmp}/o"], "cannot read"),
    ("not TOML", ["run", "{tmp}/bad.toml", "--out", "{tmp}/o"], "not valid TOML"),
    ("output under a file", ["run", "paper-uav", "--out", "{tmp}/a-file/sub"], "--out"),
    ("output is a file", ["run", "paper-uav", "--out", "{tmp}/a-file"], "--out"),
    ("plot: missing folder", ["plot", "{tmp}/nothing"], "not a results folder"),
    ("unknown option", ["run", "paper-uav", "--frobnicate"], "--frobnicate"),
    ("unknown command", ["fly"], "fly"),
    ("sweep: grid without values", ["sweep", "paper-uav", "--grid", "avoidance.power", "--out", "{tmp}/sweep"], "--grid"),
    ("sweep: invalid value in grid", ["sweep", "paper-uav", "--grid", "simulation.dt_s=[0.001, -1]", "--out", "{tmp}/sweep"], "simulation.dt_s"),
    ("animate: not a results folder", ["animate", "{tmp}/nothing"], "not a results folder"),
]


@pytest.fixture(scope="module")
def cli_tmp(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "a-file").write_text("not a folder")
    (tmp / "bad.toml").write_text("this is = = not toml\n")
    return tmp


def test_catalogue_is_large_enough():
    assert len(CLI_CASES) >= 25 and len(LIBRARY_CASES) >= 25


@pytest.mark.parametrize("label, args, fragment", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input_one_line_exit_2(label, args, fragment, cli_tmp, capsys):
    with pytest.raises(SystemExit) as info:
        main([a.replace("{tmp}", str(cli_tmp)) for a in args])
    _, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert info.value.code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error:") and fragment in lines[0], lines[0]


def test_real_process_prints_no_traceback(tmp_path):
    # The installed entry point, not only main(): a config error and an unwritable folder.
    for args in (["--set", "agents.uav1.q=[[1,2],[3]]"], ["--out", "/proc/no/such/folder"]):
        cmd = [sys.executable, "-m", "sdreapf", "run", "paper-uav", "--no-plot", "--out", str(tmp_path / "o"), *args]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


# ---- random documents to the loader -----------------------------------------------------------

SHIPPED = {
    e.name.removesuffix(".toml"): tomllib.loads(e.read_text(encoding="utf-8"))
    for e in resources.files("sdreapf.scenarios").iterdir()
    if e.name.endswith(".toml")
}
# No ':' in generated text: a 'module:callable' model name imports a module, and random imports
# are not a test. The import path is covered by the fixed names below.
TEXT = st.text(alphabet=st.characters(blacklist_characters=":", blacklist_categories=("Cs",)), max_size=12)
MODEL_NAMES = st.sampled_from(
    ["hexarotor", "planar-arm", "blimp", "no_such_module_xyz:make", "sdreapf.config.scenario:build", "sdreapf.riccati.core:RiccatiChecks"]
)
SCALARS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 0.0, -0.0, 1e-300, 1e300, -1, 1, 0.5, 12, 6]),
    TEXT,
    MODEL_NAMES,
)
# Keys the loader knows, so that "add" mutations reach parameters the shipped files leave at defaults.
KNOWN_KEYS = sorted(
    {f.name for cls in (HexarotorParams, PlanarArmParams) for f in dataclasses.fields(cls)}
    | {
        "elbow_sign",
        "gravity_treatment",
        "rotor_allocation",
        "sdc_guard_rad",
        "initial_point",
        "goal_point",
        "initial_state",
        "goal",
        "plant",
        "avoidance_entries",
    }
)
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=13), st.dictionaries(TEXT, inner, max_size=4)), max_leaves=30)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


@st.composite
def mutated_documents(draw):
    doc = copy.deepcopy(SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))])
    for _ in range(draw(st.integers(1, 4))):
        paths = [p for p in _paths(doc) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for part in path[:-1]:
            parent = parent[part]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "delete":
            del parent[path[-1]]
        elif action == "add" and isinstance(parent, dict):
            parent[draw(TEXT | st.sampled_from(KNOWN_KEYS))] = draw(VALUES)
        else:
            parent[path[-1]] = draw(VALUES)
    return doc


def _load_and_build(doc):
    try:
        build(validate_document(doc, "random"))
    except ConfigError as err:
        assert err.issues and all(str(i) for i in err.issues)


@settings(max_examples=150, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_documents())
def test_loader_raises_only_config_error_on_mutated_documents(doc):
    _load_and_build(doc)


@settings(max_examples=60, derandomize=True, deadline=None)
@given(st.dictionaries(TEXT | st.sampled_from(["name", "simulation", "agents", "avoidance", "solver"]), VALUES, max_size=6))
def test_loader_raises_only_config_error_on_random_documents(doc):
    _load_and_build(doc)


def test_every_shipped_scenario_builds():
    for name in SHIPPED:
        assert build(load_scenario(name)).agents


def test_a_shared_controller_table_reports_its_bad_field_once():
    # the scenario's [controller] table is read by each of the 8 robots: one issue, not 8
    with pytest.raises(ConfigError) as err:
        build(load_scenario("circle-swap", ["controller.kind=orca", "controller.orca.time_horizon_s=-1"]))
    assert [str(i) for i in err.value.issues] == ["controller.orca.time_horizon_s: -1: must be > 0"]


def test_an_uncreatable_out_folder_is_refused_before_any_kernel_is_compiled(tmp_path, monkeypatch, capsys):
    # On a fresh machine the warm-up compiles for a minute: the folder must be refused first (and nothing left behind)
    from sdreapf.experiments import runner

    def no_warm_up(*args, **kwargs):
        raise AssertionError("warm-up reached")

    monkeypatch.setattr(runner, "warm_up_kernels", no_warm_up)
    with pytest.raises(SystemExit) as info:
        main(["run", "paper-uav", "--no-plot", "--out", "/proc/no/such/folder"])
    _, err = capsys.readouterr()
    assert info.value.code == 2 and err.strip().splitlines() == ["error: --out = '/proc/no/such/folder': cannot create the folder: No such file or directory"]
    target = tmp_path / "new" / "deeper"
    with pytest.raises(AssertionError, match="warm-up reached"):  # a creatable folder passes the check
        main(["run", "paper-uav", "--no-plot", "--out", str(target)])
    assert not (tmp_path / "new").exists() and not list(tmp_path.glob(".sdreapf-probe-*"))


def test_dt_longer_than_t_final_is_reported_once_as_written():
    with pytest.raises(ConfigError) as err:
        load_scenario("paper-uav", ["simulation.dt_s=5"])
    assert [str(i) for i in err.value.issues] == ["simulation.t_final_s: 4.0 is shorter than dt_s = 5"]


@pytest.mark.parametrize(
    "scenario, overrides, issue",
    [
        ("paper-arms-1", ["agents.left.goal_point=[1]"], "agents.0.goal_point: [1] has 1 number(s); a planar-arm point has 2 (m)"),
        ("paper-arms-1", ["agents.right.initial_point=[1, 2, 3]"], "agents.1.initial_point: [1, 2, 3] has 3 number(s); a planar-arm point has 2 (m)"),
    ],
)
def test_a_point_of_the_wrong_length_is_refused_with_the_value_as_written(scenario, overrides, issue):
    with pytest.raises(ConfigError) as err:
        load_scenario(scenario, overrides)
    assert [str(i) for i in err.value.issues] == [issue]


def test_a_short_hexarotor_point_is_refused_not_padded(tmp_path, capsys):
    text = (resources.files("sdreapf.scenarios") / "paper-uav.toml").read_text(encoding="utf-8")
    lines = [("goal_point = [1]" if line.startswith("goal = [-1.0") else line) for line in text.splitlines()]
    path = tmp_path / "short.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as err:
        load_scenario(str(path))  # numpy would broadcast [1] to the goal (1, 1, 1)
    assert [str(i) for i in err.value.issues] == ["agents.0.goal_point: [1] has 1 number(s); a hexarotor point has 3 (m)"]
    with pytest.raises(SystemExit) as info:
        main(["run", str(path), "--out", str(tmp_path / "o")])
    _, stderr = capsys.readouterr()
    assert info.value.code == 2 and stderr.strip().splitlines() == [
        f"error: {path}: 1 error: agents.0.goal_point: [1] has 1 number(s); a hexarotor point has 3 (m)"
    ]
    assert not (tmp_path / "o").exists()
