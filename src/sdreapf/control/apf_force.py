r"""The classical repulsive-force potential field (Khatib 1986) added to a nominal input.

For robot i with reference point :math:`p_i` (m), at every sample, over every other robot j and
(if ``obstacles``) every static obstacle o whose surface distance :math:`d` (m, the scene's
``surface`` / ``obstacle_surface``) is below the influence distance :math:`d_0`:

.. math::

    \tilde d = \max(d, d_{floor}), \qquad
    a_{rep} = \sum_{d < d_0} k_{rep}\Big(\frac{1}{\tilde d} - \frac{1}{d_0}\Big)\frac{1}{\tilde d^{2}}\, n ,
    \qquad a_{rep} \leftarrow a_{rep}\,\min\Big(1, \frac{a_{max}}{\|a_{rep}\|}\Big),

with :math:`n` the unit vector away from the other one: :math:`(p_i - p_j)/\|p_i - p_j\|` for a robot
(between reference points, exact for spheres), the normalized gradient of the obstacle's signed
distance at :math:`p_i` (central differences) for an obstacle. :math:`a_{rep}` (dim,) is an
acceleration demand on the point (m/s^2), the negative gradient of Khatib's
:math:`U = \tfrac12 k_{rep}(1/d - 1/d_0)^2`. It is mapped into the input through the design
model's point dynamics :math:`\ddot p = a_0 + B_p u` (:mod:`sdreapf.models.kinematics`) by least
squares,

.. math::

    \delta u = B_p^{+} a_{rep}, \qquad u = u_{nom} + \delta u ,

where :math:`u_{nom}` is the nominal controller's input (the SDRE regulator toward the goal). For
the hexarotor :math:`B_p = [R R/m, 0]`, so :math:`\delta u` is a body force only. Unlike the SDRE's
APF term in Q, which only rescales the regulator's gains (the robot slows down along its path),
this force has a component along :math:`n`: it pushes sideways as soon as the encounter is not
exactly head-on. Every robot reacts to every other one (no responsibility rule).

Defaults (:class:`APFForceParams`): :math:`k_{rep}` = 1 m^4/s^2 (``gain_m4_s2``: 4 m/s^2 at 0.5 m,
26 m/s^2 at 0.3 m before the cap), :math:`d_0` = 1 m (``d0_m``, the SDRE law's ``d_ref_m`` in the
circle swap), :math:`d_{floor}` = 0.02 m (``d_floor_m``: contact and overlap give the force of
2 cm instead of infinity), :math:`a_{max}` = 50 m/s^2 (``max_accel_m_s2``, the cap near contact:
above the nominal SDRE's own peak demand in the circle swap, about 35 m/s^2 (42 N on 1.2 kg,
measured), so that the push can win against the regulator before contact; a cap at g lets the
regulator fly through it). Channel ``apf_force.magnitude`` = :math:`\|a_{rep}\|` after the cap (m/s^2); report counts
``active_samples`` (:math:`a_{rep} \ne 0`) and ``capped_samples``; maximum ``max_magnitude_m_s2``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from .. import accel
from ..errors import InputError
from ..models.base import Array, Plant
from ..models.geometry import Obstacle
from ..models.kind import PointReader
from ..models.kinematics import point_dynamics
from . import apf_force_kernels as _kernels
from .base import Controller, ControllerReport, ControlOutput

if TYPE_CHECKING:
    from ..avoidance.scene import Scene

_GRADIENT_STEP = 1e-6  # m, central differences of an obstacle's signed distance


def _check_positive(name: str, value: object) -> None:
    if isinstance(value, bool) or not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise InputError(name, value, "must be a finite number > 0")


@dataclass(frozen=True)
class APFForceParams:
    """Parameters of the repulsive force (symbols of the module docstring; units in the names).

    Raises :class:`~sdreapf.errors.InputError` for a non-positive or non-finite number, or
    ``d_floor_m >= d0_m``.
    """

    gain_m4_s2: float = 1.0
    """k_rep (m^4/s^2): the demand is k_rep (1/d - 1/d0) / d^2 (m/s^2)."""
    d0_m: float = 1.0
    """d_0 (m): surface distance beyond which nothing pushes."""
    d_floor_m: float = 0.02
    """d_floor (m): distances below it (contact, overlap) count as d_floor."""
    max_accel_m_s2: float = 50.0
    """a_max (m/s^2): cap on the norm of the summed demand."""
    obstacles: bool = True
    """Push away from static obstacles too."""

    def __post_init__(self) -> None:
        for name in ("gain_m4_s2", "d0_m", "d_floor_m", "max_accel_m_s2"):
            _check_positive(name, getattr(self, name))
        if not isinstance(self.obstacles, bool):
            raise InputError("obstacles", self.obstacles, "must be true or false")
        if self.d_floor_m >= self.d0_m:
            raise InputError("d_floor_m", self.d_floor_m, f"must be below d0_m = {self.d0_m}")

    def magnitude(self, d: float) -> float:
        """k_rep (1/d~ - 1/d0) / d~^2 for d < d0 (else 0), m/s^2, before the cap."""
        if not d < self.d0_m:
            return 0.0
        dt = max(d, self.d_floor_m)
        return self.gain_m4_s2 * (1.0 / dt - 1.0 / self.d0_m) / (dt * dt)


def obstacle_normal(obstacle: Obstacle, point: Array) -> Array:
    """Unit vector (dim,) along the gradient of the obstacle's signed distance at ``point`` (zero if flat)."""
    dim = point.shape[0]
    probes = np.repeat(point[None, :], 2 * dim, axis=0)
    for k in range(dim):
        probes[2 * k, k] += _GRADIENT_STEP
        probes[2 * k + 1, k] -= _GRADIENT_STEP
    sd = obstacle.signed_distance(probes)
    grad = (sd[0::2] - sd[1::2]) / (2 * _GRADIENT_STEP)
    norm = float(np.linalg.norm(grad))
    return grad / norm if norm > 0 and math.isfinite(norm) else np.zeros(dim)


class APFForceController:
    """A nominal controller plus the repulsive force of the module docstring (a :class:`~sdreapf.control.base.Controller`).

    Parameters
    ----------
    nominal
        The controller whose input the force is added to (e.g. an SDRE regulator without its APF term).
    model
        The design model whose point dynamics map the demand into the input (same inputs as ``nominal``).
    params
        Gain, influence distance, floor, cap.
    obstacles
        The world's static obstacles, in the scene's order (their names are checked at the first step).
    point
        ``x -> PointDynamics`` of the robot's reference point (its kind's
        :meth:`~sdreapf.models.kind.RobotKind.point_reader`); None: the numerical default of ``model``.
    compiled
        Step on the compiled kernels of :mod:`.apf_force_kernels` (the same arithmetic as the numpy
        reference, which ``False`` runs); None: when numba is available (:data:`sdreapf.accel.AVAILABLE`).
    """

    kind = "apf-force"

    def __init__(
        self,
        nominal: Controller,
        model: Plant,
        params: APFForceParams | None = None,
        obstacles: Sequence[Obstacle] = (),
        point: PointReader | None = None,
        *,
        compiled: bool | None = None,
    ) -> None:
        self.nominal = nominal
        self.compiled = accel.AVAILABLE if compiled is None else bool(compiled)
        self.model = model
        self.point: PointReader = point if point is not None else partial(point_dynamics, model)
        self.params = params if params is not None else APFForceParams()
        self.obstacles = tuple(obstacles)
        self.goal = nominal.goal
        self.channel_names = (*nominal.channel_names, "apf_force.magnitude")
        self._slot = len(nominal.channel_names)
        self._total = np.zeros(0)  # the compiled path's demand, (dim,): sized at the first step
        self._checked = False
        self._active = self._capped = 0
        self._max = 0.0

    def reset(self) -> None:
        """Reset the nominal controller and the counters."""
        self.nominal.reset()
        self._active = self._capped = 0
        self._max = 0.0

    def demand(self, i: int, scene: Scene) -> tuple[Array, bool]:
        """Return (a_rep (dim,) after the cap, whether the cap applied) for robot i in the scene (the numpy reference)."""
        p = self.params
        points = scene.points
        here = points[i]
        total = np.zeros(here.shape[0])
        surface = scene.surface[i]
        for j in np.flatnonzero(surface < p.d0_m):
            if j == i:
                continue
            away = here - points[j]
            norm = float(np.linalg.norm(away))
            if norm > 0:  # coincident points give no direction: nothing to push along
                total += (p.magnitude(float(surface[j])) / norm) * away
        self._add_obstacles(i, scene, total)
        size = float(np.linalg.norm(total))
        if size > p.max_accel_m_s2:
            return total * (p.max_accel_m_s2 / size), True
        return total, False

    def _add_obstacles(self, i: int, scene: Scene, total: Array) -> None:
        """Add robot i's obstacle demands to ``total`` (dim,) in place, the scene's order (nothing without ``params.obstacles``)."""
        p = self.params
        if not (p.obstacles and self.obstacles):
            return
        if not self._checked:
            if tuple(o.name for o in self.obstacles) != scene.obstacle_names:
                raise InputError("obstacles", [o.name for o in self.obstacles], f"must be the scene's obstacles {list(scene.obstacle_names)}")
            self._checked = True
        here = scene.points[i]
        row = scene.obstacle_surface[i]
        for o in np.flatnonzero(row < p.d0_m):
            total += p.magnitude(float(row[o])) * obstacle_normal(self.obstacles[o], here)

    def step(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """The input u = u_nom + pinv(B_p) a_rep; channel ``apf_force.magnitude`` = |a_rep| (m/s^2).

        With ``compiled`` the demand and the input come from :mod:`.apf_force_kernels` (the same
        arithmetic); else from :meth:`demand` and ``np.linalg.lstsq`` (the reference twin).
        """
        out = self.nominal.step(i, x, scene, channels[: self._slot])
        if self.compiled:
            return self._compiled_step(i, x, scene, channels, out)
        a_rep, capped = self.demand(i, scene)
        size = float(np.linalg.norm(a_rep))
        channels[self._slot] = size
        if size == 0.0:
            return out
        self._count(size, capped)
        Bp = self.point(x).Bp
        delta_u = np.linalg.lstsq(Bp, a_rep, rcond=None)[0]
        return ControlOutput(out.u + delta_u, out.u_ff)

    def _compiled_step(self, i: int, x: Array, scene: Scene, channels: Array, out: ControlOutput) -> ControlOutput:
        """:meth:`step` after the nominal input, on the compiled kernels."""
        p = self.params
        points = accel.float64_c(scene.points)
        surface = accel.float64_c(scene.surface[i])
        total = self._total
        if total.shape[0] != points.shape[1]:
            self._total = total = np.zeros(points.shape[1])
        if p.obstacles and self.obstacles:  # the obstacles' demands come between the pairs' and the cap, as in demand()
            _kernels.pairs_only(i, points, surface, p.gain_m4_s2, p.d0_m, p.d_floor_m, total)
            self._add_obstacles(i, scene, total)
            size, capped = _kernels.cap(total, p.max_accel_m_s2)
        else:
            size, capped = _kernels.demand(i, points, surface, p.gain_m4_s2, p.d0_m, p.d_floor_m, p.max_accel_m_s2, total)
        channels[self._slot] = size
        if size == 0.0:
            return out
        self._count(size, capped)
        Bp = accel.float64_c(self.point(x).Bp)
        u = np.empty(Bp.shape[1])
        _kernels.add_input(Bp, total, _kernels.lstsq_rcond(Bp), accel.float64_c(out.u), u)
        return ControlOutput(u, out.u_ff)

    def _count(self, size: float, capped: bool) -> None:
        self._active += 1
        self._capped += int(capped)
        self._max = max(self._max, size)

    def report(self) -> ControllerReport:
        """The nominal report with the force's counts and maximum added, under this kind."""
        inner = self.nominal.report()
        return replace(
            inner,
            kind=self.kind,
            counts={**inner.counts, "active_samples": self._active, "capped_samples": self._capped},
            maxima={**inner.maxima, "max_magnitude_m_s2": self._max},
        )
