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

* the team kernels of :class:`~sdreapf.control.apf_force.APFForceGroup`, one call per sample for
  all its robots, each robot's row by the functions above in the same order:
  :func:`team_demand` (or :func:`team_pairs` and :func:`team_cap`, with obstacle demands between
  them) and :func:`team_add_inputs`; per-robot parameters in ``params`` (N, 4) (:data:`TEAM_PARAMETERS`).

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


TEAM_PARAMETERS = 4
"""Columns of the team kernels' ``params`` (N, 4): k_rep (m^4/s^2), d_0 (m), d_floor (m), a_max (m/s^2) of each robot."""


@accel.njit
def team_pairs(rows: NDArray[np.int64], points: Array, surface: Array, params: Array, totals: Array) -> None:
    """:func:`pair_demand` of every robot k at scene row ``rows[k]`` into ``totals[k]`` (N, dim), on its own ``params[k]`` (before the cap).

    ``surface`` (N_scene, N_scene) m is the scene's whole surface-distance matrix (robot i reads its row i).
    """
    for k in range(rows.shape[0]):
        i = rows[k]
        pair_demand(i, points, surface[i], params[k, 0], params[k, 1], params[k, 2], totals[k])


@accel.njit
def team_cap(totals: Array, params: Array, sizes: Array, capped: NDArray[np.bool_]) -> None:
    """:func:`cap_demand` of every row of ``totals`` (N, dim) at its ``params[k, 3]``: ``sizes[k]`` its norm after, ``capped[k]`` whether it was scaled."""
    for k in range(totals.shape[0]):
        sizes[k], capped[k] = cap_demand(totals[k], params[k, 3])


@accel.njit
def team_demand(rows: NDArray[np.int64], points: Array, surface: Array, params: Array, totals: Array, sizes: Array, capped: NDArray[np.bool_]) -> None:
    """:func:`demand` of every robot (:func:`team_pairs` then :func:`team_cap`, robot by robot): the same arithmetic as one call per robot."""
    for k in range(rows.shape[0]):
        i = rows[k]
        pair_demand(i, points, surface[i], params[k, 0], params[k, 1], params[k, 2], totals[k])
        sizes[k], capped[k] = cap_demand(totals[k], params[k, 3])


@accel.njit
def all_finite(Bp: Array, members: NDArray[np.int64]) -> bool:
    """Whether every entry of ``Bp[k]`` (N, dim, m) is finite for every k in ``members``."""
    for k in members:
        for r in range(Bp.shape[1]):
            for c in range(Bp.shape[2]):
                if not math.isfinite(Bp[k, r, c]):
                    return False
    return True


@accel.njit
def team_add_inputs(members: NDArray[np.int64], Bp: Array, totals: Array, rcond: float, u_nom: Array, u_out: Array) -> None:
    """:func:`add_input` of every robot k in ``members``: ``u_out[k]`` = ``u_nom[k]`` + lstsq(``Bp[k]``, ``totals[k]``, rcond).

    ``Bp`` (N, dim, m), ``totals`` (N, dim), ``u_nom`` and ``u_out`` (N, m); the other rows are not read or written.
    numba's ``lstsq`` copies ``Bp[k]`` to Fortran order as it does a (dim, m) array of its own: the same LAPACK call, the same bits.
    """
    for k in members:
        delta = np.linalg.lstsq(Bp[k], totals[k], rcond)[0]
        for c in range(u_out.shape[1]):
            u_out[k, c] = u_nom[k, c] + delta[c]


# --- one sample of the group inside a fused segment of the team loop (sdreapf.sim.segment) ---------------------


def _team_point(which: NDArray[np.int64], X: Array, params: Array, P: Array, V: Array, A0: Array, Bp: Array) -> None:
    """Stands for the robots' compiled team point reader in :func:`_fused_force` (``TeamPointReader.callee``); :func:`fused_force_of` binds it."""
    raise NotImplementedError("a fused force is made by fused_force_of(kernel)")


def _fused_force(stage: int, X: Array, u: Array, points: Array, surface: Array, channel_rows: Array, args: tuple[Any, ...]) -> int:
    r""":class:`~sdreapf.control.apf_force.APFForceGroup`'s step around its nominal SDRE group, in the two stages of a fused segment; 0: done.

    ``args``: ``APFForceGroup.fused_arguments``, the group's own arrays. Stage 0 (the scene's
    ``points`` (N, dim) and ``surface`` (N, N) of this sample, before the nominals): every robot's
    capped demand (:func:`team_demand`), the pushed robots (:math:`a_{rep,k} \ne 0`, ascending)
    and their :math:`B_{p,k}` at ``X`` (N, n) by the team reader; 1 when a :math:`B_p` is not
    finite (the loop's Python then does the whole sample: the group steps robot by robot).
    Stage 1 (``u`` (N, m): the nominal inputs): :math:`u_k = u_{nom,k} + B_{p,k}^{+} a_{rep,k}` of
    the pushed robots (:func:`team_add_inputs`), each robot's channel :math:`\|a_{rep,k}\|` at
    ``slots[k]`` and its counts (active and capped samples, the largest demand).
    """
    rows, params, totals, sizes, capped, pushed, count, point_params, P, V, A0, Bp, rcond, u_nom, slots, active, capped_count, largest = args
    n = X.shape[0]
    if stage == 0:
        team_demand(rows, points, surface, params, totals, sizes, capped)
        c = 0
        for k in range(n):  # np.flatnonzero(sizes)
            if sizes[k] != 0.0:
                pushed[c] = k
                c += 1
        count[0] = c
        if c == 0:
            return 0
        _team_point(pushed[:c], X, point_params, P, V, A0, Bp)
        return 0 if all_finite(Bp, pushed[:c]) else 1
    c = count[0]
    if c:
        members = pushed[:c]
        for k in members:
            for a in range(u.shape[1]):
                u_nom[k, a] = u[k, a]
        team_add_inputs(members, Bp, totals, rcond, u_nom, u)
    for k in range(n):
        size = sizes[k]
        channel_rows[k, slots[k]] = size
        if size != 0.0:  # APFForceController._count
            active[k] += 1
            capped_count[k] += 1 if capped[k] else 0
            if size > largest[k]:
                largest[k] = size
    return 0


def fused_force_of(point_kernel: Any) -> object:
    """The compiled :func:`_fused_force` of robots read by the numba kernel ``point_kernel``, named ``apf_force_<its name>`` (made once per kernel, kept)."""
    return accel.njit_specialized_once(_fused_force, __name__, f"apf_force_{point_kernel.py_func.__name__}", _team_point=point_kernel)
