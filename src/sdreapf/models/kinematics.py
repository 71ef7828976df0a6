r"""Second-order dynamics of a robot's reference point: :math:`\ddot p = a_0(x) + B_p(x)\,u`.

The baselines that act on positions (the repulsive-force field, the CBF-QP's second-order
barriers, ORCA's velocity tracker) need the collision point :math:`p = h(x)` (shape (dim,), m), its
exact velocity and how the input moves its acceleration. For a plant :math:`\dot x = f(x, u)`
that is affine in :math:`u` and whose point has relative degree 2 (:math:`J_h(x)\,\partial f/\partial u
= 0`, the input does not move the point's velocity directly):

.. math::

    v = J_h(x) f(x, u) = J_h(x) f(x, 0), \qquad
    \ddot p = J_v(x) f(x, u) = \underbrace{J_v(x) f(x, 0)}_{a_0}
            + \underbrace{J_v(x) G(x)}_{B_p}\,u, \quad G = \partial f/\partial u ,

with :math:`v(x) = J_h(x) f(x, 0)` and :math:`u` held (zero-order hold, as in the loop).

* A robot kind that knows its point's dynamics declares them (:class:`~.kind.ReferencePoint`;
  the hexarotor's are analytic, :func:`~.hexarotor.hover_point_dynamics`); this module is the default.
* Any :class:`~.base.Plant` (numerical): directional central differences of :math:`h` along
  :math:`f` (step :math:`\epsilon^{1/3}` for :math:`v`, nested steps :math:`\epsilon^{1/4}` for
  :math:`J_v`, both scaled by the direction's size), with :math:`G e_j = f(x, e_j) - f(x, 0)`
  (exact for control-affine :math:`f`; a non-affine plant gets the linearization at :math:`u = 0`).
  The relative-degree-2 assumption is checked: :math:`|J_h G e_j| \le 10^{-6}(1 + |G e_j|)` for
  every input, else :class:`~sdreapf.errors.InputError`. Accuracy about 1e-7 relative (tests:
  the planar arm's end effector against the simulated flow).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .base import Array, Plant, dimensions

_EPS = float(np.finfo(np.float64).eps)
_STEP_V = _EPS ** (1.0 / 3.0)  # central first derivative: truncation t^2 against rounding eps/t
_STEP_A = _EPS**0.25  # nested central differences: truncation t^2 against rounding eps/t^2
RELATIVE_DEGREE_TOL = 1e-6
"""Largest ``|J_h G e_j| / (1 + |G e_j|)`` accepted as "the input does not move the point's velocity"."""
RELATIVE_DEGREE_RULE = (
    "the reference point must have relative degree 2: no input may move its velocity directly "
    f"(|J_h(x) df/du e_j| <= {RELATIVE_DEGREE_TOL:g} (1 + |df/du e_j|) for every input j)"
)
"""The rule of every method that acts on the point's acceleration (apf-force, cbf-qp, orca): the reason of the refusal ends with it."""


@dataclass(frozen=True, slots=True)
class PointDynamics:
    """The reference point's position, velocity and input-affine acceleration at one state.

    Attributes
    ----------
    p
        (dim,) the point h(x), m.
    v
        (dim,) its exact velocity, m/s.
    a0
        (dim,) drift of its acceleration (the acceleration at u = 0), m/s^2.
    Bp
        (dim, m) so that p'' = a0 + Bp u (relative degree 2), m/s^2 per input unit.
    """

    p: Array
    v: Array
    a0: Array
    Bp: Array

    def acceleration(self, u: Array) -> Array:
        """The acceleration p'' = a0 + Bp u, (dim,), m/s^2."""
        return self.a0 + self.Bp @ u


def point_dynamics(model: Plant, x: Array) -> PointDynamics:
    """Return the :class:`PointDynamics` of ``model``'s collision point at state ``x`` (n,).

    Numerical and checked (see the module docstring): the default of every robot kind; a kind
    that knows the analytic form declares it (:meth:`sdreapf.models.kind.RobotKind.point_reader`).

    Raises
    ------
    InputError
        ``x`` of the wrong shape or not finite, or the point does not have relative degree 2.
    """
    n, m = dimensions(model)
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        raise InputError("x", x.tolist(), f"must be {n} finite numbers")
    return _numerical(model, x, n, m)


def _directional(fun: Callable[[Array], Array], x: Array, direction: Array, step: float) -> Array:
    """Central difference of ``fun`` at ``x`` along ``direction``, step relative to the sizes."""
    size = float(np.max(np.abs(direction)))
    if size == 0.0:
        return np.zeros_like(fun(x))
    t = step * max(1.0, float(np.max(np.abs(x)))) / size
    return (fun(x + t * direction) - fun(x - t * direction)) / (2.0 * t)


def _numerical(model: Plant, x: Array, n: int, m: int) -> PointDynamics:
    zero = np.zeros(m)

    def velocity(y: Array, step: float) -> Array:
        return _directional(model.collision_point, y, model.f(y, zero), step)

    f0 = model.f(x, zero)
    columns = []
    for j in range(m):
        e_j = np.zeros(m)
        e_j[j] = 1.0
        g_j = model.f(x, e_j) - f0
        moved = _directional(model.collision_point, x, g_j, _STEP_V)
        size = float(np.max(np.abs(moved))) if moved.size else 0.0
        if not math.isfinite(size) or size > RELATIVE_DEGREE_TOL * (1.0 + float(np.max(np.abs(g_j)))):
            raise InputError(
                f"input {model.input_names[j]}",
                size,
                f"moves the collision point's velocity directly (|J_h df/du e_j| = {size:.3g}): {RELATIVE_DEGREE_RULE}",
            )
        columns.append(g_j)
    p = np.asarray(model.collision_point(x), dtype=np.float64).copy()
    v = velocity(x, _STEP_V)
    a0 = _directional(lambda y: velocity(y, _STEP_A), x, f0, _STEP_A)
    Bp = np.empty((p.shape[0], m))
    for j, g_j in enumerate(columns):
        Bp[:, j] = _directional(lambda y: velocity(y, _STEP_A), x, g_j, _STEP_A)
    return PointDynamics(p=p, v=v, a0=a0, Bp=Bp)
