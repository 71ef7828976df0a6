"""What a method's factory is given: the checked robots (:class:`RobotPlan`) and what they share (:class:`MethodContext`).

These are the types of the method registry (:mod:`.registry`); the methods' own modules (CBF-QP,
ORCA, a user's) import them from here, so that no method module imports the registry that
imports it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..avoidance.weights import StateWeight
from ..models.base import Array, SDCModel
from ..models.geometry import Obstacle
from ..models.kind import RobotKind
from ..riccati.core import CareSolver, RiccatiChecks
from .base import Controller
from .group import Policy
from .limits import InputLimits
from .sdre import FailurePolicy


@dataclass(frozen=True)
class RobotPlan:
    """One robot as :func:`sdreapf.config.build.build` checked it, ready for a method's factory.

    Attributes
    ----------
    name
        The robot's name.
    kind
        Its :class:`~sdreapf.models.kind.RobotKind`.
    design
        The design model that regulates to ``goal`` (:meth:`~sdreapf.models.kind.RobotKind.design_regulating_to`).
    goal
        The goal state, (n,).
    Q0, R
        The state weight's constant part (n, n) and the input weight (m, m).
    weight
        Q(x) with the scenario's APF terms for this robot (the SDRE's weight).
    limits
        Input limits, or None.
    solver
        Makes the scenario's CARE solver for a design model (each controller owns its own).
    failure_policy
        What an SDRE does with a rejected solve.
    nominal_avoidance
        A nominal SDRE keeps the APF terms (apf-force, cbf-qp).
    radius_m
        The radius of the robot's one protective sphere, or None when its geometry is not one sphere.
    """

    name: str
    kind: RobotKind
    design: SDCModel
    goal: Array
    Q0: Array
    R: Array
    weight: StateWeight
    limits: InputLimits | None
    solver: Callable[[SDCModel], CareSolver]
    failure_policy: FailurePolicy
    nominal_avoidance: bool
    radius_m: float | None


@dataclass(frozen=True)
class MethodContext:
    """What every robot of a method shares: the control period (s), the world's obstacles, the Riccati checks."""

    dt_s: float
    obstacles: tuple[Obstacle, ...]
    checks: RiccatiChecks


Made = tuple[tuple[Controller, Policy], ...]
"""Each robot's ``Agent.controller`` and ``Agent.policy``, in the robots' order."""

Factory = Callable[[Sequence[RobotPlan], Any, MethodContext], Made]
"""``(robots, params, context) -> Made``: a per-robot method gets one robot at a time, a group all of its robots.

It raises :class:`~sdreapf.errors.InputError` (field ``models[k]`` for robot k, ``controller...``
for the section, or a parameter's name), or :class:`~sdreapf.errors.RiccatiError` for a rejected design."""
