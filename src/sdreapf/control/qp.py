r"""A small dense QP interface on DAQP (MIT), the solver of the CBF-QP safety filter.

.. math::

    \min_z \tfrac12 z^\top H z + f^\top z \quad\text{s.t.}\quad
    l_z \le z \le u_z, \qquad l_A \le A z \le u_A ,

with ``H`` (n, n) symmetric positive definite, ``f`` (n,), bounds on every variable (``l_z``,
``u_z``, (n,)) and two-sided rows (``A`` (r, n), ``l_A``, ``u_A`` (r,)); an infinite bound is
passed to DAQP as :data:`INFINITY` (its own convention). DAQP is a dual active-set method: on
small dense problems (6 variables, 15 rows) it took 14-39 us on these 2-core machines, the fastest
of the maintained solvers measured (the filter's own solves: docs/baselines.md, section cbf-qp). It is imported on first
use, so that the package works without the optional extra ``qp``; :func:`require_daqp` says how
to install it.

**Actuator polytope** (:class:`ActuatorPolytope`, used by CBF-QP and ORCA when a robot's kind
declares finite actuator limits). The kind's :class:`~sdreapf.models.actuators.Actuation` maps actuator
commands :math:`a` (k,) (rotor thrusts, N; joint torques, N m) to the generalized inputs
:math:`u = M a` (m,); with a square invertible mixer (k = m; :math:`M = I` when the kind gives none)
the inputs the actuators can give are the polytope

.. math::

    \mathcal U = \{u : a_{lo} \le T u \le a_{hi}\}, \qquad T = M^{-1} \ (m \times m),

m two-sided linear rows of a QP over u. A mixer that is not square (more actuators than inputs)
has no such row form without enumerating the facets of a zonotope; it is refused with a message.
"""

from __future__ import annotations

import importlib
import math
import time
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from ..errors import InputError
from ..models.actuators import Actuation
from ..models.base import Array
from ..models.kinematics import PointDynamics

INFINITY = 1e30
"""DAQP's infinity: bounds at or beyond it are absent (``DAQP_INF``)."""

OPTIMAL = (1, 2)
"""DAQP exit flags of a solution: 1 optimal, 2 optimal with soft constraints."""

_daqp: ModuleType | None = None


def require_daqp() -> ModuleType:
    """The ``daqp`` module; an :class:`~sdreapf.errors.InputError` that says how to get it if absent."""
    global _daqp
    if _daqp is None:
        try:  # by name: the module is optional and ships no type information
            daqp = importlib.import_module("daqp")
        except ImportError:
            raise InputError("controller.kind", "cbf-qp", "needs the QP solver daqp (MIT): pip install 'sdreapf[qp]'") from None
        _daqp = daqp
    return _daqp


@dataclass(frozen=True, slots=True)
class QPSolution:
    """DAQP's answer: ``z`` (n,) (None unless solved), its exit flag, multipliers and time.

    ``multipliers`` (n + r,) are those of the variable bounds then of the rows; a nonzero one marks
    an active bound or row.
    """

    z: Array | None
    exitflag: int
    multipliers: Array
    solve_time_s: float

    @property
    def solved(self) -> bool:
        """Whether ``z`` is an optimal solution."""
        return self.z is not None


def solve_qp(H: Array, f: Array, A: Array, upper: Array, lower: Array, clipped: bool = False) -> QPSolution:
    """Solve the QP of the module docstring with DAQP; never raises on infeasibility.

    ``upper``, ``lower`` (n + r,) are the variable bounds then the row bounds (DAQP's layout);
    infinite entries are allowed (clipped to :data:`INFINITY` here), unless ``clipped`` says that
    the caller has already clipped them (then they are passed as they are).
    """
    daqp = _daqp if _daqp is not None else require_daqp()
    if not clipped:  # np.clip's values (nan kept) by its two ufuncs, without np.clip's Python-level checks (a few us per call)
        upper = np.minimum(np.maximum(upper, -INFINITY), INFINITY)
        lower = np.minimum(np.maximum(lower, -INFINITY), INFINITY)
    start = time.perf_counter()
    z, _, exitflag, info = daqp.solve(H, f, A, upper, lower)
    elapsed = time.perf_counter() - start
    flag = int(exitflag)
    ok = flag in OPTIMAL and bool(np.isfinite(z).all())
    return QPSolution(np.asarray(z, dtype=np.float64) if ok else None, flag, np.asarray(info["lam"], dtype=np.float64), elapsed)


MIXER_CONDITION_LIMIT = 1e10
"""Largest condition number of a mixer M accepted for the rows T = M^-1 (beyond it T u is mostly rounding)."""


@dataclass(frozen=True)
class ActuatorPolytope:
    r"""The generalized inputs the actuators can give: :math:`a_{lo} \le T u \le a_{hi}` (module docstring).

    Attributes
    ----------
    rows
        :math:`T = M^{-1}`, (m, m): the actuator commands of an input, ``a = T u``.
    lower, upper
        :math:`a_{lo}, a_{hi}`, (m,), in the actuators' units; -inf / inf where an actuator has no such bound.
    mixer
        :math:`M` (m, m), or None when the actuators are the inputs (:math:`T = M = I`).
    """

    rows: Array
    lower: Array
    upper: Array
    mixer: Array | None

    @staticmethod
    def of(actuation: Actuation, inputs: int, field: str) -> ActuatorPolytope | None:
        """The polytope of a kind's actuation for a model of ``inputs`` generalized inputs; None when it is idealized (no finite limit).

        Raises
        ------
        InputError
            (at ``field``) The mixer is not square and invertible, or the actuators are not the inputs one for one.
        """
        if actuation.idealized:
            return None
        k = len(actuation.names)
        lower, upper = np.asarray(actuation.lower, dtype=np.float64), np.asarray(actuation.upper, dtype=np.float64)
        if actuation.mixer is None:
            if k != inputs:
                raise InputError(field, list(actuation.names), f"declares {k} actuators and no mixer for a model of {inputs} inputs")
            return ActuatorPolytope(np.eye(inputs), lower, upper, None)
        M = np.asarray(actuation.mixer, dtype=np.float64)
        if M.shape != (inputs, inputs):
            why = f"has a mixer of shape {M.shape}: the actuator limits become rows T u of the QP only for a square invertible mixer ({inputs}, {inputs})"
            raise InputError(field, list(actuation.names), why)
        condition = float(np.linalg.cond(M))
        if not condition < MIXER_CONDITION_LIMIT:
            raise InputError(field, list(actuation.names), f"has a singular mixer (condition number {condition:.3g})")
        return ActuatorPolytope(np.asarray(np.linalg.inv(M), dtype=np.float64), lower, upper, M)

    def actuators(self, u: Array) -> Array:
        """The actuator commands a = T u (m,) of an input u (m,)."""
        return self.rows @ u

    def excess(self, u: Array) -> float:
        """How far u (m,) is outside the polytope: the largest actuator command beyond its bound (actuator units; 0 inside)."""
        a = self.rows @ u
        return float(max(0.0, np.max(self.lower - a), np.max(a - self.upper)))

    def project(self, u: Array) -> Array:
        r"""An input inside the polytope: :math:`M\,\mathrm{clip}(T u, a_{lo}, a_{hi})` (u itself, up to rounding, when it is inside)."""
        a = np.clip(self.rows @ u, self.lower, self.upper)
        return a if self.mixer is None else self.mixer @ a

    def braking(self, point: PointDynamics, held: Array) -> float:
        r"""The acceleration the actuators give the point in every direction at a state: the largest :math:`\beta` (m/s^2), conservative.

        At a state (the robot's goal, at rest: hover) with point dynamics :math:`\ddot p = a_0 + B_p u`,
        the inputs whose column of :math:`B_p` is zero (the hexarotor's torques: attitude) are held
        at ``held`` (the design's feed-forward there; zero body torque for the hexarotor) and the
        others, :math:`u_c`, move the point: :math:`u_c = u_{c,h} + B_c^{+}(\ddot p - \ddot p_h)`
        with :math:`\ddot p_h = a_0 + B_p u_h`. The actuator commands are then affine in the point's
        acceleration, :math:`a = a_0' + G \ddot p` with :math:`G = T_{:,c} B_c^{+}` (k, dim) and
        :math:`a_0' = T u_h - G \ddot p_h`, and every :math:`\ddot p` of the ball
        :math:`\|\ddot p\| \le \beta` is feasible iff for every actuator r

        .. math::

            \beta\,\|G_r\| \le \min(a_{hi,r} - a'_{0,r},\ a'_{0,r} - a_{lo,r}) ,

        so :math:`\beta = \min_r \min(a_{hi,r} - a'_{0,r}, a'_{0,r} - a_{lo,r}) / \|G_r\|`: the
        largest ball about zero inside the polytope of reachable accelerations (exact when
        :math:`B_c` is square; with more free inputs than coordinates the minimum-norm map gives a
        subset of what is reachable, so :math:`\beta` can only be too small). Braking along any line
        (a pair's line of centres) at :math:`\beta` is possible while the attitude inputs hold. 0 when
        the actuators cannot hold the state (some :math:`a'_0` outside the limits) or the free inputs
        do not reach every direction (rank :math:`B_c` below dim).

        For the paper's hexarotor (1.2 kg, 20 deg cant, rotors in [0, 8] N, level hover: 2.09 N per
        rotor) :math:`\beta` = 1.756 m/s^2; along a horizontal arm direction 2.06 m/s^2, about 2.5 N of
        sideways force at zero moment.
        """
        Bp = np.asarray(point.Bp, dtype=np.float64)
        dim = Bp.shape[0]
        free = np.any(Bp != 0.0, axis=0)
        B_free = Bp[:, free]
        if B_free.shape[1] < dim or int(np.linalg.matrix_rank(B_free)) < dim:
            return 0.0
        G = self.rows[:, free] @ np.linalg.pinv(B_free)
        a_zero = self.rows @ held - G @ point.acceleration(held)  # actuator commands at zero point acceleration
        room = np.minimum(self.upper - a_zero, a_zero - self.lower)  # inf for an unbounded actuator
        if np.any(room < 0.0):
            return 0.0
        size = np.sqrt(np.einsum("rd,rd->r", G, G))
        moving = size > 1e-12 * max(float(size.max()), 1e-300)
        return float(np.min(room[moving] / size[moving], initial=math.inf))
