r"""A new method in one file: the SDRE regulator plus emergency braking.

A scenario or a study uses it with this folder on the import path::

    [controller]
    kind = "emergency_braking:method"

Robot i flies its nominal SDRE regulator (:math:`u_{nom}`, on Q = q, or with the scenario's APF
terms when ``controller.nominal_avoidance = true``) until the nearest robot j it yields to (the
scenario's responsibility rule: the scene's ``nearest`` and ``nearest_partner``) is near and the
two approach each other:

.. math::

    d_{ij} < d_b \quad\text{and}\quad (p_j - p_i)\cdot(\dot p_i - \dot p_j) > 0

(:math:`d_{ij}` the avoidance distance of the scenario, centre or surface, m; reference points p and
their backward-difference velocities, m/s). It then brakes: its point's acceleration becomes
:math:`a^* = -\dot p_i/\tau`, so the point's velocity decays as :math:`e^{-t/\tau}` (it stops within
about :math:`|\dot p_i|\,\tau`). With the point dynamics :math:`\ddot p = a_0(x) + B_p(x)\,u` of the
robot's kind,

.. math::

    u = u_{nom} + B_p^{+}\big(a^* - a_0 - B_p u_{nom}\big),

the least-squares change of the nominal input that gives the point :math:`a^*` and leaves the
inputs that do not move the point (a hexarotor's torques) to the regulator. Parameters (the
scenario's ``[controller.braking]``): ``distance_m`` :math:`d_b` (default 1 m) and
``time_constant_s`` :math:`\tau` (default 0.1 s). Channel ``braking.active`` (1 while braking);
report count ``braking_samples``.

An honest baseline, not a planner: the robot that yields stops and waits while the other one
approaches, and goes on once the two separate; the robot it yields to does nothing, so a robot
stopped in another's path is hit, and two robots that yield to each other stop short of each
other and creep on, as their regulators pull them, a little at a time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from sdreapf.control.base import Controller, ControllerReport, ControlOutput
from sdreapf.control.group import PerRobot
from sdreapf.control.registry import Made, Method, MethodContext, RobotPlan, limited, sdre_of
from sdreapf.errors import InputError
from sdreapf.models.base import Array
from sdreapf.models.kind import PointReader

if TYPE_CHECKING:
    from sdreapf.avoidance.scene import Scene


@dataclass(frozen=True)
class BrakingParams:
    """``[controller.braking]``: when to brake (``distance_m``, m of avoidance distance) and how hard (``time_constant_s``, s)."""

    distance_m: float = 1.0
    time_constant_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("distance_m", "time_constant_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InputError(name, value, "must be a finite number > 0")


class BrakingController:
    """The nominal controller, with the point braked while a robot is near and approaching (module docstring)."""

    kind = "braking"

    def __init__(self, nominal: Controller, point: PointReader, params: BrakingParams) -> None:
        self.nominal = nominal
        self.point = point
        self.params = params
        self.goal = nominal.goal
        self.channel_names = (*nominal.channel_names, "braking.active")
        self._slot = len(nominal.channel_names)
        self._braking_samples = 0

    def reset(self) -> None:
        """Reset the nominal controller and the count."""
        self.nominal.reset()
        self._braking_samples = 0

    def must_brake(self, i: int, scene: Scene) -> bool:
        """Whether the nearest robot i yields to is within ``distance_m`` and the two reference points approach each other."""
        if not scene.nearest[i] < self.params.distance_m:  # inf: robot i yields to nobody
            return False
        j = int(scene.nearest_partner[i])
        towards = scene.points[j] - scene.points[i]
        return float(towards @ (scene.velocities[i] - scene.velocities[j])) > 0.0

    def step(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """The nominal input, or its least-squares change that gives the point a* = -v / tau."""
        out = self.nominal.step(i, x, scene, channels[: self._slot])
        braking = self.must_brake(i, scene)
        channels[self._slot] = float(braking)
        if not braking:
            return out
        self._braking_samples += 1
        point = self.point(x)
        wanted = -point.v / self.params.time_constant_s
        change = np.linalg.lstsq(point.Bp, wanted - point.acceleration(out.u), rcond=None)[0]
        return ControlOutput(out.u + change, out.u_ff)

    def report(self) -> ControllerReport:
        """The nominal report under this kind, with ``braking_samples``."""
        inner = self.nominal.report()
        return replace(inner, kind=self.kind, counts={**inner.counts, "braking_samples": self._braking_samples})


def make(robots: Sequence[RobotPlan], params: BrakingParams, context: MethodContext) -> Made:
    """One braking controller per robot, each stepped on its own; it reads no pair beyond the responsibility rule's (reach 0)."""
    made = []
    for robot in robots:
        nominal = sdre_of(robot, context, avoidance=robot.nominal_avoidance)
        controller = limited(BrakingController(nominal, robot.kind.point_reader(robot.design), params), robot.limits)
        made.append((controller, PerRobot(controller, range_m=0.0)))
    return tuple(made)


def _params() -> type:
    return BrakingParams


method = Method("braking", make, section="braking", params=_params, point_dynamics=True, regulator="nominal-sdre")
"""What ``controller.kind = "emergency_braking:method"`` names: the registry imports this module and registers it."""
