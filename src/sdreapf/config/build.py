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

The ``[realism]`` section becomes the :class:`~sdreapf.sim.realism.Realism` of the run
(``BuiltScenario.realism``: the profile's defaults, each value given overriding its default,
the timing checked against ``simulation.dt_s``), and under a profile that simulates actuators
each robot's kind is wrapped with its actuators
(``kind.with_actuators(kind.actuators(ActuatorSettings(...)))``) before anything reads it; the
methods are made for the realism's control period (docs/realism.md).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from ..avoidance.potentials import AvoidanceLaw
from ..avoidance.responsibility import ResponsibilityRule, make_rule
from ..avoidance.weights import StateWeight, weight_matrix
from ..control import registry
from ..control.base import Controller
from ..control.group import Policy
from ..control.limits import InputLimits
from ..control.lqr import goal_linearization, undetected_states
from ..control.sdre import FailurePolicy
from ..errors import ConfigError, ConfigIssue, InputError, RiccatiError, SdreapfError
from ..models.actuators import ActuatorSettings, SensorNoise
from ..models.base import Array, ModelCapabilities, Plant, SDCModel, compiled_rk4_of, dimensions, sdc_blocks_of, sdc_function
from ..models.geometry import BoxObstacle, CylinderObstacle, GroundObstacle, Obstacle, SphereObstacle
from ..models.kind import RobotKind
from ..models.registry import build_kind
from ..riccati.core import CareSolver, RiccatiChecks, check_weights
from ..riccati.select import make_solver
from ..sim.config import Agent, SimulationConfig, World
from ..sim.integrators import Integrator
from ..sim.realism import Realism, WindSettings, low_altitude_length_scales
from ..sim.simulate import check_world
from ..sim.simulate import simulate as _simulate
from ..sim.trajectory import Recording, SimulationResult
from ..user_code import one_line
from .schema import (
    REALISTIC_CONTROL_PERIOD_S,
    REALISTIC_DELAY_S,
    AgentSection,
    ControllerSection,
    LawSection,
    ObstacleSection,
    RealismSection,
    Scenario,
    section_table,
)


@dataclass(frozen=True)
class BuiltScenario:
    """A validated scenario turned into objects.

    ``realism`` is what the run adds to the ideal loop (``[realism]``): pass it
    to :func:`~sdreapf.sim.simulate.simulate` (``realism=built.realism``), as :meth:`simulate`
    does. The robots' actuators are already in ``agents`` (each agent's kind is wrapped with its
    actuators under a profile that simulates them); wind, noise, delay and the control period
    travel in ``realism``. ``recording`` is the scenario's ``[recording]`` (what the loop keeps).
    """

    scenario: Scenario
    agents: tuple[Agent, ...]
    config: SimulationConfig
    world: World
    realism: Realism = Realism()
    recording: Recording = Recording()

    def simulate(self, **kwargs: Any) -> SimulationResult:
        """Run it: :func:`sdreapf.sim.simulate.simulate` with this team, config, world, realism and recording (keywords replace them)."""
        kwargs.setdefault("realism", self.realism)
        kwargs.setdefault("recording", self.recording)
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
        issues.append(ConfigIssue(f"{where}.{which}_point", f"{err}" if isinstance(err, SdreapfError) else one_line(err)))
        return None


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
            problems.append(f"{name} at the initial state raised {one_line(err)}")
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
        problems.append(f"A(x), B(x) at the initial state raised {one_line(err)}")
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
    regulator = registry.method(kind).regulator
    if regulator == "none":
        return None
    n = Q0.shape[0]
    av, rule = scenario.avoidance, scenario.responsibility.rule
    entries = np.asarray(spec.avoidance_entries if spec.avoidance_entries is not None else np.zeros(n), dtype=np.float64)
    obstacle_entries = np.asarray(spec.obstacle_entries if spec.obstacle_entries is not None else entries, dtype=np.float64)
    yields_always = rule == "static" and spec.name in av.responsible and len(scenario.agents) > 1 and av.gain > 0
    obstacles_always = bool(scenario.obstacles) and (av.obstacles.gain if av.obstacles is not None else av.gain) > 0
    carries = regulator == "sdre" or section.nominal_avoidance
    always = Q0.copy()
    if carries:
        always[np.diag_indices(n)] += (entries if yields_always else 0.0) + (obstacle_entries if obstacles_always else 0.0)
    unseen = undetected_states(A, always)
    if not unseen:
        return None
    who = "its SDRE" if regulator == "sdre" else f"the nominal SDRE of {kind}"
    if regulator == "goal-lqr":
        why = f"{kind} regulates on q alone (it has no APF term)"
    elif not carries:
        why = f"{who} regulates on q alone (nominal_avoidance = false)"
    elif av.gain <= 0:
        why = f"{who} has no APF term (avoidance.gain = 0)"
    elif rule != "static":
        why = f"under the {rule!r} rule {spec.name} carries the APF term only while it yields to another robot, and {who} runs on q alone otherwise"
    elif spec.name not in av.responsible:
        why = f"{spec.name} is not in avoidance.responsible, so {who} regulates on q alone"
    else:
        why = f"{spec.name} has no other robot to yield to, so {who} regulates on q alone"
    # would the APF term fix it, where the user can turn it on for good?
    with_term = Q0.copy()
    with_term[np.diag_indices(n)] += entries + (obstacle_entries if obstacles_always else 0.0)
    alternative = ""
    if spec.avoidance_entries is not None and av.gain > 0 and len(scenario.agents) > 1 and not undetected_states(A, with_term):
        if rule == "static" and regulator == "nominal-sdre" and not carries and spec.name in av.responsible:
            alternative = f" (the additive form), or set {section_where}.nominal_avoidance = true to keep the APF term in the nominal SDRE"
        elif rule == "static" and carries and spec.name not in av.responsible:
            alternative = f" (the additive form), or list {spec.name!r} in avoidance.responsible"
    zero, example = _weight_words(spec.q, unseen, state_names)
    names = ", ".join(state_names[j] for j in unseen)
    return (
        f"{spec.q!r}: {zero} and {why}, so nothing regulates {names} to the goal ((A, Q) is not detectable: the CARE has no stabilizing"
        f" solution); write a weight > 0 there{example}{alternative or ' (the additive form: an APF term, where there is one, adds to it)'}"
    )


@dataclass(frozen=True)
class _RealismPlan:
    """The ``[realism]`` section with its profile's defaults filled in; the sensor overrides are merged with the robots' kinds later (:func:`_realism`)."""

    section: RealismSection
    seed: int
    control_period_s: float | None
    delay_s: float
    actuators: ActuatorSettings | None
    """The overrides every robot's actuators are made with; None: the plants take the inputs as commanded."""
    wind: WindSettings | None
    noise: bool


_PARTS = {"actuators": "the actuators are", "wind": "the wind is", "noise": "the sensor noise is"}
_PART_FIELDS = {
    "actuators": ("lower", "upper", "time_constant_s", "time_constant_up_s", "time_constant_down_s"),
    "wind": ("mean_m_s", "sigma_m_s", "length_scale_m", "altitude_m", "airspeed_m_s"),
}


def _axes(value: float | list[float]) -> tuple[float, float, float]:
    """One number for the three world axes, or three."""
    x, y, z = (value, value, value) if isinstance(value, int | float) else value
    return (float(x), float(y), float(z))


def _realism_plan(scenario: Scenario, issues: list[ConfigIssue]) -> _RealismPlan:
    """The profile's defaults, each value the section gives overriding its default; a value given for a part that is off is an issue.

    A part (actuators, wind, noise) is on when its ``enabled`` says so, else when the profile is
    ``realistic``. The seed is the section's, else the generator's (``generated.seed``), else 0.
    """
    section = scenario.realism if scenario.realism is not None else RealismSection()
    realistic = section.profile == "realistic"
    generated = scenario.generated.get("seed")
    seed = section.seed if section.seed is not None else generated if isinstance(generated, int) and not isinstance(generated, bool) and generated >= 0 else 0
    on: dict[str, bool] = {}
    for part, sub in (("actuators", section.actuators), ("wind", section.wind), ("noise", section.noise)):
        enabled = None if sub is None else sub.enabled
        on[part] = realistic if enabled is None else enabled
        if sub is None or on[part]:
            continue
        given = [f for f in _PART_FIELDS.get(part, ()) if getattr(sub, f) is not None] or list(sub.model_extra or {})
        why = f"realism.{part}.enabled = false" if enabled is False else f"realism.profile = {section.profile!r}"
        fix = f"realism.{part}.enabled = true" + ("" if enabled is False else " or realism.profile = 'realistic'")
        issues.extend(ConfigIssue(f"realism.{part}.{key}", f"is set, but {_PARTS[part]} off ({why}): set {fix}, or remove it") for key in given)
    a = section.actuators
    actuators = None
    if on["actuators"]:
        actuators = ActuatorSettings()
        if a is not None:
            actuators = ActuatorSettings(
                lower=None if a.lower is None else a.lower if isinstance(a.lower, float | int) else tuple(a.lower),
                upper=None if a.upper is None else a.upper if isinstance(a.upper, float | int) else tuple(a.upper),
                time_constant_up_s=a.time_constant_up_s if a.time_constant_up_s is not None else a.time_constant_s,
                time_constant_down_s=a.time_constant_down_s if a.time_constant_down_s is not None else a.time_constant_s,
            )
    wind = None
    if on["wind"]:
        w = section.wind
        changes: dict[str, Any] = {}
        if w is not None:
            if w.mean_m_s is not None:
                changes["mean_m_s"] = _axes(w.mean_m_s)
            if w.sigma_m_s is not None:
                changes["sigma_m_s"] = _axes(w.sigma_m_s)
            if w.length_scale_m is not None:
                changes["length_scale_m"] = _axes(w.length_scale_m)
            elif w.altitude_m is not None:
                try:
                    changes["length_scale_m"] = low_altitude_length_scales(w.altitude_m)
                except InputError as err:
                    issues.append(ConfigIssue(err.field, f"{err.value!r}: {err.reason}"))
            if w.airspeed_m_s is not None:
                changes["airspeed_m_s"] = float(w.airspeed_m_s)
        try:
            wind = dataclasses.replace(WindSettings(), **changes)
        except InputError as err:
            issues.append(ConfigIssue(err.field if err.field.startswith("realism.") else f"realism.wind.{err.field}", f"{err.value!r}: {err.reason}"))
    # the profile's period and delay at the nearest multiple of the integration step (a value given must be one)
    dt = scenario.simulation.dt_s
    period = section.control_period_s if section.control_period_s is not None else max(1, round(REALISTIC_CONTROL_PERIOD_S / dt)) * dt if realistic else None
    delay = section.delay_s if section.delay_s is not None else round(REALISTIC_DELAY_S / dt) * dt if realistic else 0.0
    return _RealismPlan(section, seed, period, delay, actuators, wind, on["noise"])


def _with_actuators(kind: RobotKind, spec: AgentSection, where: str, plan: _RealismPlan, issues: list[ConfigIssue]) -> RobotKind | None:
    """``kind`` simulated through its actuators (the kind's sourced defaults, the plan's overrides), or None with the issue appended."""
    settings = plan.actuators
    if settings is None:
        return kind
    section = plan.section
    try:
        return kind.with_actuators(kind.actuators(settings))
    except InputError as err:
        if err.field == "realism":  # RobotKind.actuators of a kind that declares none: one issue per model, at the setting that asked
            explicit = section.actuators is not None and section.actuators.enabled is not None
            field, value = ("realism.actuators.enabled", True) if explicit else ("realism.profile", section.profile)
            why = f"{value!r} simulates every robot through its actuators, and {spec.model!r} declares none (limits, lag; RobotKind.actuators)"
            issues.append(ConfigIssue(field, f"{why}: use a model that declares them, or set realism.actuators.enabled = false"))
        elif err.field.startswith("realism."):
            written = section.actuators.model_dump().get(err.field.removeprefix("realism.actuators."), None) if section.actuators is not None else None
            shown = written if written is not None else err.value
            issues.append(ConfigIssue(err.field, f"{shown!r}: {err.reason} ({spec.model})"))
        else:
            issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: its actuators could not be made: {err}"))
    except SdreapfError as err:
        issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: its actuators could not be made: {err}"))
    except Exception as err:  # a user's kind's actuators
        issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: its actuators raised {one_line(err)}"))
    return None


_SENSOR_FIELDS = ("std", "density", "bias_walk")


def _realism(plan: _RealismPlan, robots: Sequence[_Robot], dt_s: float, issues: list[ConfigIssue]) -> Realism:
    """The :class:`Realism` of the plan: each ``[realism.noise.<group>]`` table over the sensor the robots' kinds declare for that group.

    A field a table leaves out is the kinds' (every robot with that group must then declare the
    same sensor); a group no robot has is an issue. The loop's timing is checked against the
    integration step ``dt_s`` (:meth:`Realism.check`).
    """
    section = plan.section
    overrides: dict[str, SensorNoise] = {}
    groups = section.noise.groups() if plan.noise and section.noise is not None else {}
    for group, given in groups.items():
        carriers = [r.kind for r in robots if group in r.kind.layout]
        if not carriers:
            known = sorted({g for r in robots for g in r.kind.layout})
            issues.append(ConfigIssue(f"realism.noise.{group}", f"no robot has a state group {group!r} (the robots' groups: {', '.join(known)})"))
            continue
        declared = {kind.sensors.get(group, SensorNoise()) for kind in carriers}
        missing = [f for f in _SENSOR_FIELDS if getattr(given, f) is None]
        if missing and len(declared) > 1:
            why = f"the robots' kinds declare different {group} sensors ({', '.join(sorted({k.label or '?' for k in carriers}))})"
            issues.append(ConfigIssue(f"realism.noise.{group}", f"{why}: give {', '.join(missing)} too"))
            continue
        kinds_sensor = next(iter(declared))
        values = {f: getattr(given, f) if getattr(given, f) is not None else getattr(kinds_sensor, f) for f in _SENSOR_FIELDS}
        try:
            overrides[group] = SensorNoise(**values)
        except InputError as err:
            issues.append(ConfigIssue(f"realism.noise.{group}.{err.field.rsplit('.', 1)[-1]}", f"{err.value!r}: {err.reason}"))
    try:
        realism = Realism(
            profile=section.profile,
            seed=plan.seed,
            control_period_s=plan.control_period_s,
            delay_s=plan.delay_s,
            wind=plan.wind,
            noise=plan.noise,
            noise_overrides=MappingProxyType(overrides),
            actuators=plan.actuators,
        )
        realism.check(dt_s)
    except InputError as err:
        written = {"realism.control_period_s": section.control_period_s, "realism.delay_s": section.delay_s}
        whence = f" (the {section.profile} profile's default; set {err.field})" if err.field in written and written[err.field] is None else ""
        issues.append(ConfigIssue(err.field, f"{err.value!r}: {err.reason}{whence}"))
        return Realism()
    return realism


SolverFactory = Callable[[SDCModel, RiccatiChecks], CareSolver]
"""``(design model, the scenario's checks) -> CareSolver``: the CARE solver of one SDRE controller."""


def build(scenario: Scenario, *, solvers: SolverFactory | None = None, compiled: bool | None = None) -> BuiltScenario:
    """Turn a validated scenario into robots, a world and a simulation config; raise ConfigError with every issue.

    ``solvers`` replaces the scenario's ``[solver]`` choice for every SDRE controller (the benchmark
    compares solvers this way); ``compiled`` switches the models' compiled kernels on or off
    (:meth:`~sdreapf.models.base.ModelCapabilities.with_compiled`; None: as the models come).
    """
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
    plan = _realism_plan(scenario, issues)
    robots: list[_Robot] = []
    for i, spec in enumerate(scenario.agents):
        carries = not static or spec.name in av.responsible
        robot = _robot(spec, f"agents.{i}", scenario, law if carries else None, obstacle_law, bool(obstacles), checks, policy, issues, compiled, plan)
        if robot is not None:
            robots.append(robot)
    realism = _realism(plan, robots, sim.dt_s, issues) if len(robots) == len(scenario.agents) else Realism()
    agents = _agents(robots, scenario, obstacles, checks, issues, solvers, realism.control_period_s) if not issues else []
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
    recording = scenario.recording.recording() if scenario.recording is not None else Recording()
    return BuiltScenario(scenario, tuple(agents), config, world, realism, recording)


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
    compiled: bool | None = None,
    plan: _RealismPlan | None = None,
) -> _Robot | None:
    """One robot's model, states, weights and controller section, or None with its issues appended.

    Under a realism ``plan`` that simulates actuators the kind is wrapped with them first
    (:meth:`~sdreapf.models.kind.RobotKind.with_actuators`), so that the method's factory and the
    agent see the actuated kind.
    """
    try:
        built = build_kind(spec.model, spec.params, spec.plant)  # any exception of a user's factory arrives as an InputError at model
    except InputError as err:
        issues.append(ConfigIssue(f"{where}.{err.field}", f"{err.value!r}: {err.reason}"))
        return None
    except SdreapfError as err:  # a user factory's own typed error
        issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r} could not build this agent: {err}"))
        return None
    kind = _with_actuators(built, spec, where, plan, issues) if plan is not None else built
    if kind is None:
        return None
    n, m = dimensions(kind.design)
    to_state = kind.state_at_point if kind.has_state_at_point else None
    x0 = _state(spec, "initial", to_state, n, where, issues)
    goal = _state(spec, "goal", to_state, n, where, issues)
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
        design = _switched(kind.design_regulating_to(goal), compiled)
    except SdreapfError as err:
        field = f"{where}.{err.field}" if isinstance(err, InputError) else where
        issues.append(ConfigIssue(field, str(err)))
        return None
    except Exception as err:  # the goal's design model comes from the model's code, possibly a user's
        issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: the design model for the goal could not be made: {one_line(err)}"))
        return None
    sim = scenario.simulation
    chosen = registry.METHODS.get(section.kind)
    if chosen is None:  # refused by check_controller_section, with the known kinds
        return None
    plant = _switched(kind.plant, compiled)
    problems, A0 = check_model_shapes(plant, design, x0, sim.dt_s, sim.substeps, design_f=chosen.evaluates_design_f)
    if problems or A0 is None:
        issues.extend(ConfigIssue(f"{where}.model", f"{spec.model!r}: {problem}") for problem in problems)
        return None
    if chosen.point_dynamics:
        try:
            kind.point_reader(design)(x0)
        except InputError as err:
            why = f"{section.kind} acts on the point's acceleration p'' = a0(x) + Bp(x) u; at the initial state, {err.field} {err.reason}"
            issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: {why}"))
            return None
        except Exception as err:  # the model's collision point or f, possibly a user's
            issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: the point dynamics at the initial state raised {one_line(err)}"))
            return None
    A_first = A0  # the matrix of the regulator's first solve: A(x0), or the goal linearization for lqr
    if chosen.regulator == "goal-lqr":
        try:
            A_first = goal_linearization(design, goal)[0]
        except Exception as err:  # the model's f near the goal, possibly a user's
            issues.append(ConfigIssue(f"{where}.model", f"{spec.model!r}: f(x, u_ff(x)) near the goal raised {one_line(err)}"))
            return None
    weights = check_regulated_weights(spec, scenario, section, section_where, Q0, A_first, design.state_names)  # type: ignore[arg-type]
    if weights is not None:
        issues.append(ConfigIssue(f"{where}.q", weights))
        return None
    return _Robot(spec, where, section, section_where, kind, plant, design, x0, goal, Q0, R, weight, limits, policy)  # type: ignore[arg-type]


@dataclass(frozen=True)
class _Robot:
    """What :func:`_robot` checked for one agent; :func:`_agents` turns it into a controlled Agent."""

    spec: AgentSection
    where: str
    section: ControllerSection
    section_where: str
    kind: RobotKind
    plant: Plant
    design: SDCModel
    x0: Array
    goal: Array
    Q0: Array
    R: Array
    weight: StateWeight
    limits: InputLimits | None
    policy: FailurePolicy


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
    """An unknown kind, sections for another kind and options the kind does not read are issues at their dotted path."""
    try:
        chosen = registry.method(section.kind)
    except InputError as err:
        issues.append(ConfigIssue(f"{where}.kind", f"{section.kind!r}: {err.reason}"))
        return
    for other, key in registry.parameter_sections().items():
        if key != chosen.section and section_table(section, key) is not None:
            issues.append(ConfigIssue(f"{where}.{key}", f"is for kind {other!r}; this controller is {section.kind!r}"))
    if section.nominal_avoidance and not chosen.nominal:
        nominal = ", ".join(m.name for m in registry.METHODS.values() if m.nominal)
        issues.append(ConfigIssue(f"{where}.nominal_avoidance", f"only {nominal} have a nominal SDRE; this controller is {section.kind!r}"))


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


def _method_params(chosen: registry.Method, robot: _Robot, issues: list[ConfigIssue]) -> tuple[bool, Any]:
    """(ok, the robot's parameters of its method: an instance of the method's class, or None when it has none)."""
    if chosen.params is None or chosen.section is None:
        return True, None
    try:
        cls = chosen.params()
    except ImportError as err:
        missing = err.name
        extra = f": pip install 'sdreapf[{chosen.extra}]'" if chosen.extra else ""
        issues.append(ConfigIssue(f"{robot.section_where}.kind", f"{chosen.name} needs the package {missing!r}{extra}"))
        return False, None
    table = section_table(robot.section, chosen.section)
    params = method_params(cls, table, f"{robot.section_where}.{chosen.section}", issues)
    return params is not None, params


def _switched(model: Any, compiled: bool | None) -> Any:
    """The model with its compiled kernels switched on or off (None: as it is; a model without kernels: itself)."""
    return model.with_compiled(compiled) if compiled is not None and isinstance(model, ModelCapabilities) else model


def _plan(robot: _Robot, scenario: Scenario, checks: RiccatiChecks, chosen: SolverFactory | None) -> registry.RobotPlan:
    """What the method's factory needs of one checked robot."""
    method = scenario.solver.method

    def solver(design: SDCModel) -> CareSolver:
        return chosen(design, checks) if chosen is not None else make_solver(method, checks, sdc_blocks_of(design))

    return registry.RobotPlan(
        robot.spec.name,
        robot.kind,
        robot.design,
        robot.goal,
        robot.Q0,
        robot.R,
        robot.weight,
        robot.limits,
        solver,
        robot.policy,
        robot.section.nominal_avoidance,
        robot.kind.geometry.sphere_radius(),
    )


def _made(
    chosen: registry.Method,
    robots: list[_Robot],
    params: Any,
    scenario: Scenario,
    context: registry.MethodContext,
    issues: list[ConfigIssue],
    solver: SolverFactory | None = None,
) -> registry.Made | None:
    """The method's factory over these robots, its errors as issues at the scenario's paths; None with issues."""
    first = robots[0]
    plans = [_plan(r, scenario, context.checks, solver) for r in robots]
    try:
        return chosen.factory(plans, params, context)
    except RiccatiError as err:
        if chosen.group:
            issues.append(ConfigIssue(f"{first.section_where}.kind", f"{chosen.name}: a design was rejected: {err}"))
        else:
            why = f"{chosen.name} for {first.spec.name}: the goal linearization has no accepted LQR gain: {err}"
            issues.append(ConfigIssue(f"{first.section_where}.kind", why))
    except InputError as err:
        # a factory names scenario paths (controller.kind), a robot (models[k]: robot k of the ones it was given),
        # a parameter of the method's section, or (per-robot methods) a field of the robot
        named = re.fullmatch(r"models\[(\d+)\]", err.field)
        if named is not None:
            who = robots[int(named.group(1))]
            issues.append(ConfigIssue(f"{who.where}.model", f"{who.spec.model!r}: {err.reason}"))
        elif err.field.startswith("controller"):
            issues.append(ConfigIssue(first.section_where + err.field[len("controller") :], f"{err.value!r}: {err.reason}"))
        elif chosen.group and chosen.section is not None:
            issues.append(ConfigIssue(f"{first.section_where}.{chosen.section}.{err.field}", f"{err.value!r}: {err.reason}"))
        else:
            issues.append(ConfigIssue(f"{first.where}.{err.field}", str(err)))
    except SdreapfError as err:
        issues.append(ConfigIssue(first.section_where if chosen.group else first.where, str(err)))
    return None


def _agents(
    robots: list[_Robot],
    scenario: Scenario,
    obstacles: Sequence[Obstacle],
    checks: RiccatiChecks,
    issues: list[ConfigIssue],
    solver: SolverFactory | None = None,
    control_period_s: float | None = None,
) -> list[Agent]:
    """Every robot with its controller and policy: per-robot methods one by one, a group method once over its robots.

    The methods are made for the control period ``control_period_s`` (the realism's; None: the
    integration step ``simulation.dt_s``), the period at which the loop steps them.
    """
    methods = [registry.method(r.section.kind) for r in robots]
    # a group method decides for every robot it owns from the whole scene: it is the whole scenario
    groups = [m for m in methods if m.group]
    if groups:
        for robot, chosen in zip(robots, methods, strict=True):
            if chosen is not groups[0]:
                why = f"{groups[0].name} decides for the whole team: every robot must be {groups[0].name} ({robot.spec.name} is {chosen.name})"
                issues.append(ConfigIssue(f"{robot.section_where}.kind", why))
                return []
    context = registry.MethodContext(scenario.simulation.dt_s if control_period_s is None else control_period_s, tuple(obstacles), checks)
    made: dict[int, tuple[Controller, Policy]] = {}
    for chosen in dict.fromkeys(methods):
        members = [k for k, m in enumerate(methods) if m is chosen]
        parts = [(k, *_method_params(chosen, robots[k], issues)) for k in members]
        if any(not ok for _, ok, _ in parts):
            continue
        if chosen.sphere:
            flat = [k for k in members if robots[k].kind.geometry.sphere_radius() is None]
            for k in flat:
                why = f"{chosen.name} needs robots that are one sphere at their reference point ({robots[k].spec.name} is not)"
                issues.append(ConfigIssue(f"{robots[k].section_where}.kind", why))
            if flat:
                continue
        if chosen.group:
            first = parts[0][2]
            differs = [k for k, _, params in parts if params != first]
            for k in differs[:1]:
                why = f"differs from {robots[members[0]].spec.name}'s: every {chosen.name} robot is in one team with one parameter set"
                issues.append(ConfigIssue(f"{robots[k].section_where}.{chosen.section}", why))
            if differs:
                continue
            team = _made(chosen, [robots[k] for k in members], first, scenario, context, issues, solver)
            if team is not None:
                made.update(zip(members, team, strict=True))
        else:
            singles: dict[int, tuple[Controller, Policy]] = {}
            for k, _, params in parts:
                one = _made(chosen, [robots[k]], params, scenario, context, issues, solver)
                if one is not None:
                    singles[k] = one[0]
            if chosen.together is not None and len(singles) == len(parts):  # robots the method steps together get one policy
                singles = dict(zip(singles, chosen.together(tuple(singles.values())), strict=True))
            made.update(singles)
    if issues:
        return []
    agents = []
    for k, robot in enumerate(robots):
        kind, (controller, policy) = robot.kind, made[k]
        try:
            agents.append(Agent(robot.spec.name, robot.plant, controller, robot.x0, kind.outputs, kind.geometry, robot.spec.model, kind=kind, policy=policy))
        except InputError as err:
            issues.append(ConfigIssue(robot.where, str(err)))
    return agents
