r"""Compiled kernels of :class:`~sdreapf.control.apf_force.APFForceController`'s step: the pair demand, its cap, the input.

The same arithmetic as the controller's numpy code (its reference twin, :meth:`~sdreapf.control.apf_force.APFForceController.demand`
and the ``np.linalg.lstsq`` of its step), in the same order:

* :func:`pair_demand`: robot i's summed pair demand
  :math:`a = \sum_{j \ne i,\ d_j < d_0,\ \|p_i - p_j\| > 0} (m(d_j)/\|p_i - p_j\|)\,(p_i - p_j)`, j ascending,
  with :math:`m(d) = k_{rep}(1/\tilde d - 1/d_0)/\tilde d^2`, :math:`\tilde d = \max(d, d_{floor})`
  (:meth:`~sdreapf.control.apf_force.APFForceParams.magnitude`); the norms are sums of squares
  over the coordinates in order (what NumPy's ``norm`` computes for such a short vector);
* :func:`cap_demand`: :math:`a \leftarrow a\,\min(1, a_{max}/\|a\|)` in place; returns
  (:math:`\|a\|` after the cap, whether it applied);
* :func:`add_input`: :math:`u = u_{nom} + B_p^{+} a`, the minimum-norm least-squares solution by
  LAPACK's ``gelsd`` (numba's ``np.linalg.lstsq``, the routine NumPy's ``lstsq`` calls) with
  NumPy's default cut-off ``rcond`` = eps max(dim, m) (given by the caller).

Shapes: ``points`` (N, dim) m, ``surface`` (N,) m (robot i's row of the scene's surface
distances), ``total`` (dim,) m/s^2 (written), ``Bp`` (dim, m), ``u_nom`` and ``u_out`` (m,).
Without numba these are the plain Python functions (the controller then runs its numpy twin).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import accel

Array = NDArray[np.float64]

_EPS = float(np.finfo(np.float64).eps)


@accel.njit_inline
def pair_demand(i: int, points: Array, surface: Array, gain: float, d0: float, d_floor: float, total: Array) -> None:
    """Robot i's summed pair demand into ``total`` (dim,), m/s^2 (module docstring; before the cap)."""
    dim = points.shape[1]
    for c in range(dim):
        total[c] = 0.0
    for j in range(points.shape[0]):
        d = surface[j]
        if not d < d0 or j == i:
            continue
        squares = 0.0
        for c in range(dim):
            away = points[i, c] - points[j, c]
            squares += away * away
        norm = math.sqrt(squares)
        if norm > 0:  # coincident points give no direction: nothing to push along
            floored = d_floor if d_floor > d else d  # Python's max(d, d_floor)
            scale = (gain * (1.0 / floored - 1.0 / d0) / (floored * floored)) / norm
            for c in range(dim):
                total[c] += scale * (points[i, c] - points[j, c])


@accel.njit_inline
def cap_demand(total: Array, a_max: float) -> tuple[float, bool]:
    """Scale ``total`` (dim,) in place to the norm ``a_max`` if it is longer; (its norm after, whether it was scaled)."""
    squares = 0.0
    for c in range(total.shape[0]):
        squares += total[c] * total[c]
    size = math.sqrt(squares)
    if not size > a_max:
        return size, False
    factor = a_max / size
    squares = 0.0
    for c in range(total.shape[0]):
        total[c] = total[c] * factor
        squares += total[c] * total[c]
    return math.sqrt(squares), True


@accel.njit
def demand(i: int, points: Array, surface: Array, gain: float, d0: float, d_floor: float, a_max: float, total: Array) -> tuple[float, bool]:
    """:func:`pair_demand` then :func:`cap_demand`: robot i's capped demand in ``total``; (its norm, whether the cap applied)."""
    pair_demand(i, points, surface, gain, d0, d_floor, total)
    return cap_demand(total, a_max)


@accel.njit
def pairs_only(i: int, points: Array, surface: Array, gain: float, d0: float, d_floor: float, total: Array) -> None:
    """:func:`pair_demand` alone (a robot that also pushes away from obstacles adds them before the cap)."""
    pair_demand(i, points, surface, gain, d0, d_floor, total)


@accel.njit
def cap(total: Array, a_max: float) -> tuple[float, bool]:
    """:func:`cap_demand` called from Python."""
    return cap_demand(total, a_max)


@accel.njit
def add_input(Bp: Array, a: Array, rcond: float, u_nom: Array, u_out: Array) -> None:
    """``u_out`` = ``u_nom`` + lstsq(Bp, a, rcond) (the minimum-norm least-squares solution, LAPACK ``gelsd``)."""
    delta = np.linalg.lstsq(Bp, a, rcond)[0]
    for k in range(u_out.shape[0]):
        u_out[k] = u_nom[k] + delta[k]


def lstsq_rcond(Bp: Any) -> float:
    """NumPy's default cut-off of ``np.linalg.lstsq(Bp, a, rcond=None)``: eps max(rows, columns)."""
    return _EPS * max(Bp.shape)
