"""The one place a validated scenario becomes objects: robots, controllers, the world, the config.

:func:`build` checks the document against the models it names (lengths, PSD weights, robots
named by the rules, starts outside obstacles) and returns a :class:`BuiltScenario` ready for
:func:`sdreapf.sim.simulate.simulate`; every problem is collected into one
:class:`~sdreapf.errors.ConfigError` with dotted paths. Before any controller is made, each robot's
models are evaluated once at its initial state (:func:`check_model_shapes`: the shapes of
``f``, ``A``, ``B`` and the feed-forward) and its weights are checked against the method
(:func:`check_regulated_weights`: a regulator that runs on ``q`` alone must see every state that
does not settle by itself), so that such a scenario is refused here, with the path and value to
change, instead of failing at t = 0 with an empty results folder. A user's model code that raises
is reported the same way, as ``TypeName: message`` at the agent's ``model``.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..avoidance.potentials import AvoidanceLaw
from ..avoidance.responsibility import ResponsibilityRule, make_rule
from ..avoidance.weights import StateWeight, weight_matrix
from ..control.apf_force import APFForceController, APFForceParams
from ..control.base import Controller
from ..control.limits import InputLimits, LimitedController
from ..control.lqr import LQRController, goal_linearization, undetected_states
from ..control.sdre import FailurePolicy, SDREController
from ..errors import ConfigError, ConfigIssue, InputError, RiccatiError, SdreapfError
from ..models.base import Array, Plant, SDCModel, compiled_rk4_of, dimensions, sdc_blocks_of, sdc_function
from ..models.geometry import BoxObstacle, CylinderObstacle, GroundObstacle, Obstacle, SphereObstacle
from ..models.kinematics import point_dynamics
from ..models.registry import ModelBundle, build_bundle
from ..riccati.core import RiccatiChecks, ScipyCareSolver, check_weights
from ..riccati.select import make_solver
from ..sim.config import Agent, SimulationConfig, World
from ..sim.integrators import Integrator
from ..sim.simulate import check_world
from ..sim.simulate import simulate as _simulate
from ..sim.trajectory import SimulationResult
from .schema import AgentSection, ControllerSection, LawSection, ObstacleSection, Scenario


@dataclass(frozen=True)
class BuiltScenario:
    """A validated scenario turned into objects."""

    scenario: Scenario
    agents: tuple[Agent, ...]
    config: SimulationConfig
    world: World

    def simulate(self, **kwargs: Any) -> SimulationResult:
        """Run it: :func:`sdreapf.sim.simulate.simulate` with this team, config and world."""
        return _simulate(self.agents, self.config, world=self.world, **kwargs)


def _law(section: LawSection, where: str, issues: list[ConfigIssue]) -> AvoidanceLaw | None:
    try:
        return AvoidanceLaw(
            power=section.power,
            gain=section.gain,
            d_ref_m=section.d_ref_m,
            switched=section.switched,
            d_floor_m=section.d_floor_m,
            q_max=section.q_max,
            velocity_gain_s_per_m=section.velocity_gain_s_per_m,
        )
    except InputError as err:
        issues.append(ConfigIssue(f"{where}.{err.field}", f"{err.value!r}: {err.reason}"))
        return None


def _obstacle(section: ObstacleSection) -> Obstacle:
    if section.kind == "sphere":
        return SphereObstacle(section.name, centre_m=tuple(section.centre_m), radius_m=section.radius_m)
    if section.kind == "cylinder":
        centre = (section.centre_m[0], section.centre_m[1])
        return CylinderObstacle(section.name, centre_m=centre, radius_m=section.radius_m, z_min_m=section.z_min_m, z_max_m=section.z_max_m)
    if section.kind == "box":
        return BoxObstacle(section.name, min_m=tuple(section.min_m), max_m=tuple(section.max_m))
    return GroundObstacle(section.name, z_m=section.z_m)


def _obstacles(scenario: Scenario, issues: list[ConfigIssue]) -> list[Obstacle]:
    out = []
    names = [o.name for o in scenario.obstacles]
    if len(set(names)) != len(names):
        issues.append(ConfigIssue("obstacles", f"obstacle names must be unique: {names}"))
    for k, section in enumerate(scenario.obstacles):
        try:
            out.append(_obstacle(section))
        except InputError as err:
            issues.append(ConfigIssue(f"obstacles.{k}.{err.field}", f"{err.value!r}: {err.reason}"))
    return out


def _rule(scenario: Scenario, names: list[str], issues: list[ConfigIssue]) -> ResponsibilityRule | None:
    r = scenario.responsibility
    try:
        range_m = math.inf if r.range_m is None else r.range_m
        return make_rule(r.rule, names, responsible=scenario.avoidance.responsible, order=r.order, range_m=range_m, hysteresis_m=r.hysteresis_m)
    except InputError as err:
        issues.append(ConfigIssue(err.field, f"{err.value!r}: {err.reason}"))
        return None


def _matrix(value: list[float] | list[list[float]]) -> np.ndarray | None:
    """Diagonal entries or rows as a matrix; None for rows of different lengths."""
    try:
        return weight_matrix(value)
    except ValueError:
        return None


def _state(agent: AgentSection, which: str, bundle_point: Any, n: int, where: str, issues: list[ConfigIssue]) -> np.ndarray | None:
    full = getattr(agent, "initial_state" if which == "initial" else "goal")
    point = getattr(agent, f"{which}_point")
    full_key = "initial_state" if which == "initial" else "goal"
    if (full is None) == (point is None):
        issues.append(ConfigIssue(f"{where}.{full_key}", f"give exactly one of {full_key} or {which}_point"))
        return None
    if full is not None:
        if len(full) != n:
            issues.append(ConfigIssue(f"{where}.{full_key}", f"has {len(full)} entries, the model has {n} states"))
            return None
        return np.asarray(full, dtype=np.float64)
    if bundle_point is None:
        issues.append(ConfigIssue(f"{where}.{which}_point", "this model has no point-to-state map; give a full state"))
        return None
    try:
        return np.asarray(bundle_point(np.asarray(point, dtype=np.float64)), dtype=np.float64)
    except Exception as err:  # the map is the model's, possibly a user's: whatever it raises is reported
        issues.append(ConfigIssue(f"{where}.{which}_point", f"{err}" if isinstance(err, SdreapfError) else _raised(err)))
        return None


def _raised(err: BaseException) -> str:
    """``TypeName: message`` of an exception, on one line."""
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _shape_of(value: object) -> tuple[int, ...] | str:
    """The shape of an array-like of numbers, or the type name of anything else."""
    try:
        return np.asarray(value, dtype=np.float64).shape
    except (TypeError, ValueError):
        return type(value).__name__


def check_model_shapes(plant: Plant, design: SDCModel, x0: Array, dt_s: float, substeps: int, *, design_f: bool = True) -> tuple[list[str], Array | None]:
    """Evaluate the models once at the initial state ``x0`` (n,): (one sentence per problem, A(x0) or None).

    Checked, with n states and m inputs of the design model: the plant has the same n and m;
    ``u_ff(x0)`` is (m,); ``A(x0)`` is (n, n) and ``B(x0)`` (n, m) (through the model's ``sdc``
    when it declares one, as the SDRE evaluates them); with ``design_f`` (the method evaluates the
    design model's ``f``: lqr, and the point dynamics of apf-force, cbf-qp, orca) the design
    model's ``f(x0, u_ff(x0))`` is (n,); the plant's ``f(x0, u_ff(x0))`` is (n,), or, when the
    plant declares a compiled RK4 control period (what the loop then integrates with), one period
    of it from ``x0`` is (n,); every value is finite. An exception raised by the model's code is
    reported as ``TypeName: message``. Each sentence names the function, the expected and the
    actual shape.
    """
    n, m = dimensions(design)
    if dimensions(plant) != (n, m):
        n_p, m_p = dimensions(plant)
        return [f"the plant has {n_p} states and {m_p} inputs, the design model {n} and {m}: they must have the same layout"], None
    problems: list[str] = []

    def checked(name: str, expected: tuple[int, ...], compute: Callable[[], object]) -> Array | None:
        try:
            got = compute()
        except Exception as err:  # the model's code, possibly a user's
            problems.append(f"{name} at the initial state raised {_raised(err)}")
            return None
        shape = _shape_of(got)
        if shape != expected:
            problems.append(f"{name} at the initial state has shape {shape}, expected {expected} (n = {n} states, m = {m} inputs)")
            return None
        array = np.asarray(got, dtype=np.float64)
        bad = np.argwhere(~np.isfinite(array))
        if bad.size:
            count = f"{bad.shape[0]} non-finite entr{'y' if bad.shape[0] == 1 else 'ies'}"
            problems.append(f"{name} at the initial state has {count}, the first at {tuple(int(i) for i in bad[0])}")
            return None
        return array

    u_ff = checked("feedforward(x)", (m,), lambda: design.feedforward(x0.copy()))
    A = B = None
    try:
        A, B = sdc_function(design)(x0.copy())
    except Exception as err:  # the model's code, possibly a user's
        problems.append(f"A(x), B(x) at the initial state raised {_raised(err)}")
    else:
        A = checked("A(x)", (n, n), lambda: A)
        checked("B(x)", (n, m), lambda: B)
    if u_ff is not None:
        rk4 = compiled_rk4_of(plant)
        if plant is not design and design_f:
            checked("f(x, u) of the design model", (n,), lambda: design.f(x0.copy(), u_ff.copy()))
        if rk4 is None:
            checked("f(x, u)" if plant is design else "f(x, u) of the plant", (n,), lambda: plant.f(x0.copy(), u_ff.copy()))
        else:
            checked("the plant's compiled RK4 period", (n,), lambda: rk4(x0.copy(), u_ff.copy(), dt_s, substeps))
    return problems, A


_POINT_KINDS = ("apf-force", "cbf-qp", "orca")
"""Methods that act on the reference point's acceleration p'' = a0(x) + Bp(x) u (models/kinematics.py)."""


def _weight_words(q: list[float] | list[list[float]], unseen: tuple[int, ...], state_names: Sequence[str]) -> tuple[str, str]:
    """(what is zero, an example q with weights there) for the message of :func:`check_regulated_weights`."""
    names = [state_names[j] for j in unseen]
    if q and all(isinstance(v, int | float) for v in q):
        zero = ", ".join(f"q[{j}] ({name})" for j, name in zip(unseen, names, strict=True))
        example = [1.0 if j in unseen else float(v) for j, v in enumerate(q)]  # type: ignore[arg-type]
        return f"{zero} {'is' if len(unseen) == 1 else 'are'} 0", f", e.g. q = {example}"
    return f"q gives no weight to a mode of {', '.join(names)}", ""


def check_regulated_weights(
    spec: AgentSection, scenario: Scenario, section: ControllerSection, section_where: str, Q0: Array, A: Array, state_names: Sequence[str]
) -> str | None:
    r"""The one weight rule of every method, or None: a regulator must see every state that does not settle by itself.

    The weight a robot's regulator runs on at *every* sample is ``q`` (Q_0), plus the APF terms
    that are never off for it: the term over other robots when the robot is in
    ``avoidance.responsible`` under the static rule (it yields to every other robot, always) and
    the obstacle term when the scenario has obstacles (both with gain > 0). Which regulator:
    ``lqr`` runs on Q_0 alone; ``apf-force`` and ``cbf-qp`` on their nominal SDRE's weight, Q_0
    alone unless ``nominal_avoidance = true``; ``sdre`` on its Q(x). ``orca`` does not read ``q``
    (its tracker has its own weights): nothing to check. Rule: :math:`(A, Q_{always})` must be
    detectable (:func:`~sdreapf.control.lqr.undetected_states`), with ``A`` the matrix of the
    regulator's first solve (the goal linearization for ``lqr``, A(x0) of the SDC form otherwise).
    Otherwise the CARE has no stabilizing solution the first time Q(x) falls back to those
    weights (at t = 0 for a regulator on Q_0 alone). Returns the message for ``agents.<i>.q``: the
    value, the zero weights, why the regulator runs without them, and what to write instead.
    """
    kind = section.kind
    if kind == "orca":
        return None
    n = Q0.shape[0]
    av, rule = scenario.avoidance, scenario.responsibility.rule
    entries = np.asarray(spec.avoidance_entries if spec.avoidance_entries is not None else np.zeros(n), dtype=np.float64)
    obstacle_entries = np.asarray(spec.obstacle_entries if spec.obstacle_entries is not None else entries, dtype=np.float64)
    yields_always = rule == "static" and spec.name in av.responsible and len(scenario.agents) > 1 and av.gain > 0
    obstacles_always = bool(scenario.obstacles) and (av.obstacles.gain if av.obstacles is not None else av.gain) > 0
    carries = kind == "sdre" or section.nominal_avoidance
    always = Q0.copy()
    if carries:
        always[np.diag_indices(n)] += (entries if yields_always else 0.0) + (obstacle_entries if obstacles_always else 0.0)
    unseen = undetected_states(A, always)
    if not unseen:
        return None
    regulator = "its SDRE" if kind == "sdre" else f"the nominal SDRE of {kind}"
    if kind == "lqr":
        why = "lqr regulates on q alone (it has no APF term)"
    elif not carries:
        why = f"{regulator} regulates on q alone (nominal_avoidance = false)"
    elif av.gain <= 0:
        why = f"{regulator} has no APF term (avoidance.gain = 0)"
    elif rule != "static":
        why = f"under the {rule!r} rule {spec.name} carries the APF term only while it yields to another robot, and {regulator} runs on q alone otherwise"
    elif spec.name not in av.responsible:
        why = f"{spec.name} is not in avoidance.responsible, so {regulator} regulates on q alone"
    else:
        why = f"{spec.name} has no other robot to yield to, so {regulator} regulates on q alone"
    # would the APF term fix it, where the user can turn it on for good?
    with_term = Q0.copy()
    with_term[np.diag_indices(n)] += entries + (obstacle_entries if obstacles_always else 0.0)
    alternative = ""
    if spec.avoidance_entries is not None and av.gain > 0 and len(scenario.agents) > 1 and not undetected_states(A, with_term):
        if rule == "static" and kind in ("apf-force", "cbf-qp") and not carries and spec.name in av.responsible:
            alternative = f" (the additive form), or set {section_where}.nominal_avoidance = true to keep the APF term in the nominal SDRE"
        elif rule == "static" and carries and spec.name not in av.responsible:
            alternative = f" (the additive form), or list {spec.name!r} in avoidance.responsible"
    zero, example = _weight_words(spec.q, unseen, state_names)
    names = ", ".join(state_names[j] for j in unseen)
    return (
        f"{spec.q!r}: {zero} and {why}, so nothing regulates {names} to the goal ((A, Q) is not detectable: the CARE has no stabilizing"
        f" solution); write a weight > 0 there{example}{alternative or ' (the additive form: an APF term, where there is one, adds to it)'}"
    )


def build(scenario: Scenario) -> BuiltScenario:
    """Turn a validated scenario into robots, a world and a simulation config; raise ConfigError with every issue."""
    issues: list[ConfigIssue] = []
    sim = scenario.simulation
    if sim.t_final_s < sim.dt_s:
        issues.append(ConfigIssue("simulation.t_final_s", f"{sim.t_final_s} is shorter than dt_s = {sim.dt_s}"))
    elif not math.isclose(sim.t_final_s / sim.dt_s, round(sim.t_final_s / sim.dt_s), rel_tol=0, abs_tol=1e-6):
        issues.append(ConfigIssue("simulation.t_final_s", f"{sim.t_final_s} is not a whole number of steps dt_s = {sim.dt_s}"))
    av = scenario.avoidance
    names = [a.name for a in scenario.agents]
    if len(set(names)) != len(names):
        issues.append(ConfigIssue("agents", f"agent names must be unique: {names}"))
    rule = _rule(scenario, names, issues)
    static = scenario.responsibility.rule == "static"
    law = _law(av, "avoidance", issues)
    obstacles = _obstacles(scenario, issues)
    obstacle_law = (_law(av.obstacles, "avoidance.obstacles", issues) if av.obstacles is not None else law) if obstacles else None
    solver = scenario.solver
    checks = RiccatiChecks(residual_tol=solver.residual_tol, stability_margin=solver.stability_margin, accuracy_tol=solver.accuracy_tol)
    policy = FailurePolicy(sim.failure_policy)
    check_controller_section(scenario.controller, "controller", issues)
    for i, spec in enumerate(scenario.agents):
        if spec.controller is not None:
            check_controller_section(spec.controller, f"agents.{i}.controller", issues)
    robots: list[_Robot] = []
    for i, spec in enumerate(scenario.agents):
        carries = not static or spec.name in av.responsible
        robot = _robot(spec, f"agents.{i}", scenario, law if carries else None, obstacle_law, bool(obstacles), checks, policy, issues)
        if robot is not None:
            robots.append(robot)
    agents = _agents(robots, scenario, obstacles, checks, issues) if not issues else []
    config = None
    try:
        config = SimulationConfig(
            t_final_s=sim.t_final_s,
            dt_s=sim.dt_s,
            substeps=sim.substeps,
            integrator=Integrator(sim.integrator),
            safety_margin_m=sim.safety_margin_m,
            stop_on_collision=sim.stop_on_collision,
        )
    except InputError as err:
        issues.append(ConfigIssue(f"simulation.{err.field}", f"{err.value!r}: {err.reason}"))
    world = World(tuple(obstacles), rule, av.distance) if not issues else World()
    if not issues:
        try:
            check_world(agents, world)
        except InputError as err:
            who = err.field.split(".")[0]
            where = f"agents.{names.index(who)}" if who in names else "agents"
            issues.append(ConfigIssue(f"{where}.initial_state", f"{err.value!r}: {err.reason}"))
    if issues or config is None:
        raise ConfigError(issues, scenario.name)
    return BuiltScenario(scenario, tuple(agents), config, world)


def _robot(
    spec: AgentSection,
    where: str,
    scenario: Scenario,
    law: AvoidanceLaw | None,
    obstacle_law: AvoidanceLaw | None,
    has_obstacles: bool,
    checks: RiccatiChecks,
    policy: FailurePolicy,
    issues: list[ConfigIssue],
) -> _Robot | None:
    """One robot's model, states, weights and controller section, or None with its issues appended."""
    try:
        bundle = build_bundle(spec.model, spec.params, spec.plant)  # any exception of a user's factory arrives as an InputError at model
    except InputError as err:
        issues.append(ConfigIssue(f"{where}.{err.field}", f"{err.value!r}: {err.reason}"))
        return None
    except SdreapfError as err:  # a user factory's own typed error
        issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r} could not build this agent: {err}"))
        return None
    n, m = dimensions(bundle.design)
    x0 = _state(spec, "initial", bundle.state_from_point, n, where, issues)
    goal = _state(spec, "goal", bundle.state_from_point, n, where, issues)
    Q0, R = _matrix(spec.q), _matrix(spec.r)
    ok = True
    for key, M, size in (("q", Q0, n), ("r", R, m)):
        if M is None:
            issues.append(ConfigIssue(f"{where}.{key}", "rows have different lengths"))
            ok = False
        elif M.shape != (size, size):
            issues.append(ConfigIssue(f"{where}.{key}", f"has shape {M.shape}, expected {size} diagonal entries or ({size}, {size})"))
            ok = False
    if ok:
        try:
            check_weights(Q0, R)
        except InputError as err:
            issues.append(ConfigIssue(f"{where}.{err.field.lower()}", err.reason))
            ok = False
    rule = scenario.responsibility.rule
    entries = spec.avoidance_entries
    if law is not None and entries is None:
        reason = "required for a responsible agent" if rule == "static" else f"required for every robot under the {rule!r} rule (any robot may have to yield)"
        issues.append(ConfigIssue(f"{where}.avoidance_entries", reason))
        ok = False
    obstacle_entries = spec.obstacle_entries if spec.obstacle_entries is not None else entries
    if has_obstacles and obstacle_entries is None:
        issues.append(ConfigIssue(f"{where}.obstacle_entries", "required when the scenario has obstacles (or give avoidance_entries)"))
        ok = False
    for key, w in (("avoidance_entries", entries), ("obstacle_entries", spec.obstacle_entries)):
        if w is not None and (len(w) != n or any(v < 0 for v in w)):
            issues.append(ConfigIssue(f"{where}.{key}", f"must be {n} numbers >= 0"))
            ok = False
    if not ok or x0 is None or goal is None:
        return None
    section, section_where = (spec.controller, f"{where}.controller") if spec.controller is not None else (scenario.controller, "controller")
    limits = _limits(section, section_where, m, issues)
    if limits is False:
        return None
    try:
        weight = StateWeight(
            Q0,  # type: ignore[arg-type]
            law,
            np.asarray(entries) if law is not None else None,
            obstacle_law=obstacle_law,
            obstacle_entries=np.asarray(obstacle_entries) if obstacle_law is not None else None,
        )
        design = bundle.design_regulating_to(goal)
    except SdreapfError as err:
        field = f"{where}.{err.field}" if isinstance(err, InputError) else where
        issues.append(ConfigIssue(field, str(err)))
        return None
    except Exception as err:  # the goal's design model comes from the model's code, possibly a user's
        issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: the design model for the goal could not be made: {_raised(err)}"))
        return None
    sim = scenario.simulation
    problems, A0 = check_model_shapes(bundle.plant, design, x0, sim.dt_s, sim.substeps, design_f=section.kind != "sdre")
    if problems or A0 is None:
        issues.extend(ConfigIssue(f"{where}.model", f"{spec.model!r}: {problem}") for problem in problems)
        return None
    if section.kind in _POINT_KINDS:
        try:
            point_dynamics(design, x0)
        except InputError as err:
            why = f"{section.kind} acts on the point's acceleration p'' = a0(x) + Bp(x) u; at the initial state, {err.field} {err.reason}"
            issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: {why}"))
            return None
        except Exception as err:  # the model's collision point or f, possibly a user's
            issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: the point dynamics at the initial state raised {_raised(err)}"))
            return None
    A_first = A0  # the matrix of the regulator's first solve: A(x0), or the goal linearization for lqr
    if section.kind == "lqr":
        try:
            A_first = goal_linearization(design, goal)[0]
        except Exception as err:  # the model's f near the goal, possibly a user's
            issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: f(x, u_ff(x)) near the goal raised {_raised(err)}"))
            return None
    weights = check_regulated_weights(spec, scenario, section, section_where, Q0, A_first, design.state_names)  # type: ignore[arg-type]
    if weights is not None:
        issues.append(ConfigIssue(f"{where}.q", weights))
        return None
    return _Robot(spec, where, section, section_where, bundle, design, x0, goal, Q0, R, weight, limits, policy)  # type: ignore[arg-type]


@dataclass(frozen=True)
class _Robot:
    """What :func:`_robot` checked for one agent; :func:`_agents` turns it into a controlled Agent."""

    spec: AgentSection
    where: str
    section: ControllerSection
    section_where: str
    bundle: ModelBundle
    design: SDCModel
    x0: Array
    goal: Array
    Q0: Array
    R: Array
    weight: StateWeight
    limits: InputLimits | None
    policy: FailurePolicy


_KIND_SECTIONS = {"apf-force": "apf_force", "cbf-qp": "cbf", "orca": "orca"}
"""The parameter section each kind reads; a section of another kind is an error."""
_TEAM_KINDS = ("cbf-qp", "orca")
"""Methods that decide for all their robots at once: one team object over every robot (robot i = scene robot i)."""


def _limits(section: ControllerSection, where: str, m: int, issues: list[ConfigIssue]) -> InputLimits | None | bool:
    """The section's limits for a model with m inputs, None without limits, False with its issues appended."""
    lim = section.limits
    if lim is None:
        return None
    if lim.lower is None and lim.upper is None:
        issues.append(ConfigIssue(f"{where}.limits", "give lower and/or upper (one number per input)"))
        return False
    ok = True
    for key, values in (("lower", lim.lower), ("upper", lim.upper)):
        if values is not None and len(values) != m:
            issues.append(ConfigIssue(f"{where}.limits.{key}", f"has {len(values)} entries, the model has {m} inputs"))
            ok = False
    if not ok:
        return False
    lower = np.full(m, -np.inf) if lim.lower is None else np.asarray(lim.lower, dtype=np.float64)
    upper = np.full(m, np.inf) if lim.upper is None else np.asarray(lim.upper, dtype=np.float64)
    try:
        return InputLimits(lower, upper)
    except InputError as err:
        issues.append(ConfigIssue(f"{where}.limits.{err.field}", f"{err.value!r}: {err.reason}"))
        return False


def check_controller_section(section: ControllerSection, where: str, issues: list[ConfigIssue]) -> None:
    """Sections for another kind and options the kind does not read are issues at their dotted path."""
    mine = _KIND_SECTIONS.get(section.kind)
    for kind, key in _KIND_SECTIONS.items():
        if key != mine and getattr(section, key) is not None:
            issues.append(ConfigIssue(f"{where}.{key}", f"is for kind {kind!r}; this controller is {section.kind!r}"))
    if section.nominal_avoidance and section.kind not in ("apf-force", "cbf-qp"):
        issues.append(ConfigIssue(f"{where}.nominal_avoidance", f"only apf-force and cbf-qp have a nominal SDRE; this controller is {section.kind!r}"))


def method_params(cls: type, table: Mapping[str, Any] | None, where: str, issues: list[ConfigIssue]) -> Any:
    """``cls(**table)`` for a params dataclass, every field left out at its default; None with issues appended.

    Unknown keys and the dataclass's own :class:`InputError` become issues at ``where.<field>``;
    lists become tuples (TOML has no tuples).
    """
    table = dict(table or {})
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - known)
    for key in unknown:
        issues.append(ConfigIssue(f"{where}.{key}", f"unknown parameter; known: {', '.join(sorted(known))}"))
    if unknown:
        return None
    try:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})
    except InputError as err:
        issues.append(ConfigIssue(f"{where}.{err.field}", f"{err.value!r}: {err.reason}"))
    except (TypeError, ValueError) as err:  # a dataclass that does not validate its own types
        issues.append(ConfigIssue(where, f"{type(err).__name__}: {err}"))
    return None


def _team_module(kind: str, where: str, issues: list[ConfigIssue]) -> Any:
    """The module of a team method (imported when used: its solver is an optional extra), or None."""
    name = {"cbf-qp": "cbf", "orca": "orca"}[kind]
    try:
        return importlib.import_module(f"sdreapf.control.{name}")
    except ImportError as err:
        missing = getattr(err, "name", None)
        if missing in (f"sdreapf.control.{name}", None):
            issues.append(ConfigIssue(f"{where}.kind", f"{kind} is not available yet in this version of sdreapf"))
        else:
            issues.append(ConfigIssue(f"{where}.kind", f"{kind} needs the package {missing!r}: pip install 'sdreapf[qp]'"))
        return None


def _sdre(robot: _Robot, scenario: Scenario, checks: RiccatiChecks, *, avoidance: bool) -> SDREController:
    """The robot's SDRE regulator: with the scenario's APF term in Q, or on Q = q alone."""
    weight = robot.weight if avoidance else StateWeight(robot.Q0)
    solver = make_solver(scenario.solver.method, checks, sdc_blocks_of(robot.design))
    return SDREController(robot.design, robot.goal, weight, robot.R, solver=solver, failure_policy=robot.policy, dt_s=scenario.simulation.dt_s)


def _single(robot: _Robot, scenario: Scenario, obstacles: Sequence[Obstacle], checks: RiccatiChecks, issues: list[ConfigIssue]) -> Controller | None:
    """The controller of an sdre / lqr / apf-force robot (limits applied by clipping), or None with issues."""
    section, kind = robot.section, robot.section.kind
    try:
        controller: Controller
        if kind == "sdre":
            controller = _sdre(robot, scenario, checks, avoidance=True)
        elif kind == "lqr":
            controller = LQRController(robot.design, robot.goal, robot.Q0, robot.R, solver=ScipyCareSolver(checks))
        else:
            params = method_params(APFForceParams, section.apf_force, f"{robot.section_where}.apf_force", issues)
            if params is None:
                return None
            nominal = _sdre(robot, scenario, checks, avoidance=section.nominal_avoidance)
            controller = APFForceController(nominal, robot.design, params, obstacles)
        return LimitedController(controller, robot.limits) if robot.limits is not None else controller
    except RiccatiError as err:
        issues.append(ConfigIssue(f"{robot.section_where}.kind", f"{kind} for {robot.spec.name}: the goal linearization has no accepted LQR gain: {err}"))
    except SdreapfError as err:
        field = f"{robot.where}.{err.field}" if isinstance(err, InputError) else robot.where
        issues.append(ConfigIssue(field, str(err)))
    return None


def _team(
    kind: str, team: list[_Robot], scenario: Scenario, obstacles: Sequence[Obstacle], checks: RiccatiChecks, issues: list[ConfigIssue]
) -> list[Controller] | None:
    """One team object (cbf_team / orca_team) over every robot of the kind, in scene order; None with issues."""
    first = team[0]
    module = _team_module(kind, first.section_where, issues)
    if module is None:
        return None
    key = _KIND_SECTIONS[kind]
    cls = module.CBFParams if kind == "cbf-qp" else module.ORCAParams
    all_params = [method_params(cls, getattr(r.section, key), f"{r.section_where}.{key}", issues) for r in team]
    if any(p is None for p in all_params):
        return None
    for robot, params in zip(team, all_params, strict=True):
        if params != all_params[0]:
            why = f"differs from {first.spec.name}'s: every {kind} robot is in one team with one parameter set"
            issues.append(ConfigIssue(f"{robot.section_where}.{key}", why))
            return None
    radii = []
    for robot in team:
        radius = robot.bundle.geometry.sphere_radius()
        if radius is None:
            why = f"{kind} needs robots that are one sphere at their reference point ({robot.spec.name} is not)"
            issues.append(ConfigIssue(f"{robot.section_where}.kind", why))
            return None
        radii.append(radius)
    limits = [r.limits for r in team]
    designs = [r.design for r in team]
    try:
        if kind == "cbf-qp":
            nominals = [_sdre(r, scenario, checks, avoidance=r.section.nominal_avoidance) for r in team]
            controllers = module.cbf_team(nominals, designs, radii, limits, all_params[0], obstacles=obstacles)
        else:
            goals, dt_s = [r.goal for r in team], scenario.simulation.dt_s
            trackers = [r.bundle.velocity_tracker for r in team]  # what each model's bundle declares (None: the point tracker)
            controllers = module.orca_team(designs, goals, radii, limits, all_params[0], dt_s, obstacles=obstacles, trackers=trackers)
    except RiccatiError as err:
        issues.append(ConfigIssue(f"{first.section_where}.kind", f"{kind}: a design was rejected: {err}"))
        return None
    except InputError as err:
        # the team functions name scenario paths (controller.kind), a robot (models[k]: robot k of the team is
        # robot k of the scene) or their own arguments (a params field)
        named = re.fullmatch(r"models\[(\d+)\]", err.field)
        if named is not None:
            who = team[int(named.group(1))]
            issues.append(ConfigIssue(f"{who.where}.model", f"{who.spec.model!r}: {err.reason}"))
            return None
        field = first.section_where + err.field[len("controller") :] if err.field.startswith("controller") else f"{first.section_where}.{key}.{err.field}"
        issues.append(ConfigIssue(field, f"{err.value!r}: {err.reason}"))
        return None
    except SdreapfError as err:
        issues.append(ConfigIssue(first.section_where, str(err)))
        return None
    return list(controllers)


def _agents(robots: list[_Robot], scenario: Scenario, obstacles: Sequence[Obstacle], checks: RiccatiChecks, issues: list[ConfigIssue]) -> list[Agent]:
    """Every robot with its controller: single-robot kinds one by one, team kinds one team object per kind."""
    # the team methods index their robots by the scene's index: a team is the whole scenario
    team_kinds = [r.section.kind for r in robots if r.section.kind in _TEAM_KINDS]
    if team_kinds:
        for robot in robots:
            if robot.section.kind != team_kinds[0]:
                why = f"{team_kinds[0]} decides for the whole team: every robot must be {team_kinds[0]} ({robot.spec.name} is {robot.section.kind})"
                issues.append(ConfigIssue(f"{robot.section_where}.kind", why))
                return []
    controllers: dict[int, Controller] = {}
    for k, robot in enumerate(robots):
        if robot.section.kind not in _TEAM_KINDS:
            controller = _single(robot, scenario, obstacles, checks, issues)
            if controller is not None:
                controllers[k] = controller
    for kind in _TEAM_KINDS:
        members = [k for k, r in enumerate(robots) if r.section.kind == kind]
        if members:
            team = _team(kind, [robots[k] for k in members], scenario, obstacles, checks, issues)
            if team is not None:
                controllers.update(zip(members, team, strict=True))
    if issues:
        return []
    agents = []
    for k, robot in enumerate(robots):
        b = robot.bundle
        try:
            agents.append(Agent(robot.spec.name, b.plant, controllers[k], robot.x0, b.outputs, b.geometry, robot.spec.model))
        except InputError as err:
            issues.append(ConfigIssue(robot.where, str(err)))
    return agents
