"""The one place a validated scenario becomes objects: robots, controllers, the world, the config.

:func:`build` checks the document against the models it names (lengths, PSD weights, robots
named by the rules, starts outside obstacles) and returns a :class:`BuiltScenario` ready for
:func:`sdreapf.sim.simulate.simulate`; every problem is collected into one
:class:`~sdreapf.errors.ConfigError` with dotted paths.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..avoidance.potentials import AvoidanceLaw
from ..avoidance.responsibility import ResponsibilityRule, make_rule
from ..avoidance.weights import StateWeight, weight_matrix
from ..control.apf_force import APFForceController, APFForceParams
from ..control.base import Controller
from ..control.limits import InputLimits, LimitedController
from ..control.lqr import LQRController
from ..control.sdre import FailurePolicy, SDREController
from ..errors import ConfigError, ConfigIssue, InputError, RiccatiError, SdreapfError
from ..models.base import Array, SDCModel, dimensions, sdc_blocks_of
from ..models.geometry import BoxObstacle, CylinderObstacle, GroundObstacle, Obstacle, SphereObstacle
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
    except (SdreapfError, ArithmeticError, ValueError) as err:  # the map is the model's, possibly a user's
        issues.append(ConfigIssue(f"{where}.{which}_point", f"{err}" if isinstance(err, SdreapfError) else f"{type(err).__name__}: {err}"))
        return None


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
        bundle = build_bundle(spec.model, spec.params, spec.plant)
    except InputError as err:
        issues.append(ConfigIssue(f"{where}.{err.field}", f"{err.value!r}: {err.reason}"))
        return None
    except (SdreapfError, TypeError, ValueError, KeyError, AttributeError, ArithmeticError) as err:  # a user factory's own failure
        issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r} could not build this agent: {type(err).__name__}: {err}"))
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
            controllers = module.orca_team(designs, [r.goal for r in team], radii, limits, all_params[0], scenario.simulation.dt_s, obstacles=obstacles)
    except RiccatiError as err:
        issues.append(ConfigIssue(f"{first.section_where}.kind", f"{kind}: a design was rejected: {err}"))
        return None
    except InputError as err:
        # the team functions name scenario paths (controller.kind) or their own arguments (a params field)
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
