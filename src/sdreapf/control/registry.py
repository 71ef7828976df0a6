"""The methods a robot can be controlled by: one entry per ``controller.kind``.

A :class:`Method` declares what the configuration layer needs to know about a method: its name,
the parameter section it reads (and the class those parameters are checked against), whether it
decides for all its robots at once (a group), whether it acts on the reference point's
acceleration (so the kind's point dynamics must exist), what weight its regulator runs on (the
build-time weight rule), and a **factory** that turns checked robots (:class:`RobotPlan`) into
controllers and the policies that step them. :data:`METHODS` holds the shipped ones; the scenario
schema's allowed kinds are its keys, and ``config/build.py`` makes every robot's controller by one
lookup.

Adding a method is one module with its controller (or group policy) and one :func:`register` call
(see docs/architecture.md, "A new method in one file"). A method registered after the schema was
imported is accepted by scenario files as well: the schema checks names against :data:`METHODS`
at validation time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

from ..avoidance.weights import StateWeight
from ..errors import InputError
from ..riccati.core import ScipyCareSolver
from ..user_code import import_attribute
from .base import Controller
from .group import PerRobot
from .limits import InputLimits, LimitedController
from .plan import Factory, Made, MethodContext, RobotPlan
from .sdre import SDREController
from .sdre_group import grouped

Regulator = Literal["sdre", "goal-lqr", "nominal-sdre", "none"]
"""What a method's regulator runs on, for the build-time weight rule: the SDRE with its APF terms
(``sdre``), an LQR of the goal linearization on Q_0 (``goal-lqr``), a nominal SDRE on Q_0 unless
``nominal_avoidance`` (``nominal-sdre``), or nothing that reads Q_0 (``none``)."""


@dataclass(frozen=True)
class Method:
    """One ``controller.kind``.

    Attributes
    ----------
    name
        The kind (``"sdre"``).
    factory
        Makes the controllers and policies (:data:`Factory`).
    section
        The key of the controller section that holds the method's parameters (``"orca"``), or None.
    params
        ``() -> the parameters' dataclass`` (imported when used: it may need an optional extra), or None.
    group
        The method decides for all its robots at once: every robot of a scenario must then use it, with one parameter set.
    point_dynamics
        It acts on the reference point's acceleration p'' = a0(x) + Bp(x) u (checked at the initial state).
    regulator
        What its regulator runs on (:data:`Regulator`).
    sphere
        Its robots must each be one sphere at their reference point.
    extra
        The pip extra that provides what the method imports, named when the import fails.
    together
        For a per-robot method: ``(pairs) -> pairs`` over the (controller, policy) pairs its factory
        made one robot at a time for a scenario, giving robots that can be stepped together one
        policy (the SDRE's :func:`~sdreapf.control.sdre_group.grouped`); None: each keeps its own.
    """

    name: str
    factory: Factory
    section: str | None = None
    params: Callable[[], type] | None = None
    group: bool = False
    point_dynamics: bool = False
    regulator: Regulator = "sdre"
    sphere: bool = False
    extra: str | None = None
    together: Callable[[Made], Made] | None = None

    @property
    def nominal(self) -> bool:
        """Whether the method has a nominal SDRE (``nominal_avoidance`` applies)."""
        return self.regulator == "nominal-sdre"

    @property
    def evaluates_design_f(self) -> bool:
        """Whether the method evaluates the design model's ``f`` (the goal linearization, the point dynamics)."""
        return self.regulator == "goal-lqr" or self.point_dynamics


def sdre_of(robot: RobotPlan, context: MethodContext, *, avoidance: bool) -> SDREController:
    """The robot's SDRE regulator: with its APF terms in Q (``avoidance``), or on Q = Q_0 alone."""
    weight = robot.weight if avoidance else StateWeight(robot.Q0)
    return SDREController(robot.design, robot.goal, weight, robot.R, solver=robot.solver(robot.design), failure_policy=robot.failure_policy, dt_s=context.dt_s)


def limited(controller: Controller, limits: InputLimits | None) -> Controller:
    """The controller with its input clipped to ``limits`` (unchanged without limits)."""
    return LimitedController(controller, limits) if limits is not None else controller


def per_robot(make: Callable[[RobotPlan, Any, MethodContext], Controller], range_m: Callable[[Any], float]) -> Factory:
    """The factory of a per-robot method from ``make(robot, params, context) -> Controller``.

    Each controller is clipped to its robot's limits and stepped by :class:`PerRobot` with the
    reach ``range_m(params)`` (m).
    """

    def factory(robots: Sequence[RobotPlan], params: Any, context: MethodContext) -> Made:
        out = []
        for robot in robots:
            controller = limited(make(robot, params, context), robot.limits)
            out.append((controller, PerRobot(controller, range_m(params))))
        return tuple(out)

    return factory


def _sdre(robots: Sequence[RobotPlan], params: Any, context: MethodContext) -> Made:
    """Each robot's SDRE regulator (clipped to its limits) on a :class:`PerRobot` that declares the regulator's group key when it is not wrapped."""
    out = []
    for robot in robots:
        regulator = sdre_of(robot, context, avoidance=True)
        controller = limited(regulator, robot.limits)
        key = regulator.group_key if controller is regulator else None
        out.append((controller, PerRobot(controller, _reads_nothing_beyond_the_rule(params), group_key=key)))
    return tuple(out)


def _lqr(robot: RobotPlan, params: Any, context: MethodContext) -> Controller:
    from .lqr import LQRController

    return LQRController(robot.design, robot.goal, robot.Q0, robot.R, solver=ScipyCareSolver(context.checks))


def _apf_force(robots: Sequence[RobotPlan], params: Any, context: MethodContext) -> Made:
    """Each robot's APF-force controller (clipped to its limits) on a :class:`PerRobot` that declares its group key when it is not wrapped."""
    from . import apf_force

    out = []
    for robot in robots:
        nominal = sdre_of(robot, context, avoidance=robot.nominal_avoidance)
        point, team_point = robot.kind.point_reader(robot.design), robot.kind.team_point_reader(robot.design)
        force = apf_force.APFForceController(nominal, robot.design, params, context.obstacles, point=point, team_point=team_point)
        controller = limited(force, robot.limits)
        key = apf_force.group_key(force, nominal) if controller is force else None
        out.append((controller, PerRobot(controller, _reads_every_pair(params), group_key=key)))
    return tuple(out)


def _apf_force_together(made: Made) -> Made:
    """The APF-force robots of one group key stepped together (:class:`~sdreapf.control.apf_force.APFForceGroup`)."""
    from .apf_force import grouped as apf_force_grouped

    return apf_force_grouped(made)


def _cbf_qp(robots: Sequence[RobotPlan], params: Any, context: MethodContext) -> Made:
    from . import cbf

    nominals = [sdre_of(r, context, avoidance=r.nominal_avoidance) for r in robots]
    return cbf.cbf_group(nominals, robots, params, context)


def _orca(robots: Sequence[RobotPlan], params: Any, context: MethodContext) -> Made:
    from . import orca

    return orca.orca_group(robots, params, context)


def _apf_force_params() -> type:
    from .apf_force import APFForceParams

    return APFForceParams


def _cbf_params() -> type:
    from .cbf import CBFParams  # needs the extra "qp" (daqp)

    return CBFParams


def _orca_params() -> type:
    from .orca import ORCAParams

    return ORCAParams


def _reads_nothing_beyond_the_rule(params: Any) -> float:
    return 0.0


def _reads_every_pair(params: Any) -> float:
    return math.inf


METHODS: dict[str, Method] = {}
"""Every registered method by name, in registration order (the shipped ones first)."""


def register(method: Method) -> Method:
    """Add a method (its name must be new); return it.

    Raises
    ------
    InputError
        The name is taken or not a plain lowercase word with dashes.
    """
    if method.name in METHODS:
        raise InputError("controller.kind", method.name, "is already registered")
    plain = method.name if ":" not in method.name else "user-method"  # a "module:attribute" name is the user's spelling
    if not plain or not all(c.islower() or c.isdigit() or c == "-" for c in plain):
        raise InputError("controller.kind", method.name, "must be lowercase letters, digits and dashes (or 'module:attribute')")
    METHODS[method.name] = method
    return method


def method(name: str) -> Method:
    """The registered method ``name``, or a user's method named ``"module:attribute"``; InputError listing the known ones.

    ``"module:attribute"`` imports the module as Python does (working directory, PYTHONPATH, installed
    packages) and takes its :class:`Method` ``attribute``; it is then registered under that name,
    so a scenario or a study can use a method of its own without touching sdreapf.
    """
    if name in METHODS:
        return METHODS[name]
    if ":" not in name:
        raise InputError("controller.kind", name, f"unknown method; known: {', '.join(METHODS)}, or 'module:attribute'")
    found = import_attribute("controller.kind", name)
    if not isinstance(found, Method):
        raise InputError("controller.kind", name, f"is {type(found).__name__}, not a Method (sdreapf.control.registry.Method)")
    return register(replace(found, name=name))


def parameter_sections() -> Mapping[str, str]:
    """Each method that reads a parameter section: method name -> section key."""
    return {m.name: m.section for m in METHODS.values() if m.section is not None}


register(Method("sdre", _sdre, together=grouped))
register(Method("lqr", per_robot(_lqr, _reads_nothing_beyond_the_rule), regulator="goal-lqr"))
register(
    Method(
        "apf-force",
        _apf_force,
        together=_apf_force_together,
        section="apf_force",
        params=_apf_force_params,
        point_dynamics=True,
        regulator="nominal-sdre",
    )
)
register(
    Method(
        "cbf-qp",
        _cbf_qp,
        section="cbf",
        params=_cbf_params,
        group=True,
        point_dynamics=True,
        regulator="nominal-sdre",
        sphere=True,
        extra="qp",
    )
)
register(Method("orca", _orca, section="orca", params=_orca_params, group=True, point_dynamics=True, regulator="none", sphere=True))
