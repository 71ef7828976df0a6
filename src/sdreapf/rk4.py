r"""Classical fourth-order Runge-Kutta over one control period, written once: the Python reference and the compiled period.

With the input :math:`u` held and step :math:`h` (s),

.. math::

    k_1 = f(x, u),\quad k_2 = f(x + \tfrac h2 k_1, u),\quad k_3 = f(x + \tfrac h2 k_2, u),\quad
    k_4 = f(x + h k_3, u),\qquad x^+ = x + \tfrac h6 (k_1 + 2 k_2 + 2 k_3 + k_4);

a control period of length :math:`dt` is ``substeps`` such steps of :math:`h = dt / \text{substeps}`.
:func:`rk4_step` and :func:`rk4_period` are the reference (any Python ``f(x, u)``, arrays of shape
(n,)); :func:`compiled_rk4` builds the same period, compiled, over a model's compiled dynamics
kernel ``f(x, u, p)``. Both do the same floating-point operations in the same order, so with the
same ``f`` they give the same bits.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .accel import njit_specialized

Array = NDArray[np.float64]

Dynamics = Callable[[Array, Array], Array]
"""``f(x, u) -> dx/dt``, shape (n,)."""

PeriodKernel = Callable[[Array, Array, float, int, Array], Array]
"""A compiled control period ``(x (n,), u (m,), dt (s), substeps, p) -> x(t + dt)`` (C-contiguous float64 arrays)."""


def rk4_step(f: Dynamics, x: Array, u: Array, h: float) -> Array:
    """One classical Runge-Kutta step of length h (s) with u held constant, shape (n,)."""
    k1 = f(x, u)
    k2 = f(x + 0.5 * h * k1, u)
    k3 = f(x + 0.5 * h * k2, u)
    k4 = f(x + h * k3, u)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_period(f: Dynamics, x: Array, u: Array, dt: float, substeps: int) -> Array:
    """One control period dt (s) with u held: ``substeps`` steps of :func:`rk4_step`, shape (n,)."""
    h = dt / substeps
    for _ in range(substeps):
        x = rk4_step(f, x, u, h)
    return x


def _model_f(x: Array, u: Array, p: Array) -> Array:
    """Stands for the model's compiled dynamics in :func:`_period`; :func:`compiled_rk4` binds the real one."""
    raise NotImplementedError("a compiled RK4 period is made by compiled_rk4(f, ...)")


_STATE_SIZE = 0
"""Stands for the model's state dimension n in :func:`_period`: a constant of each compiled copy (loops of known length)."""


def _period(x: Array, u: Array, dt: float, substeps: int, p: Array) -> Array:
    """:func:`rk4_period` as loops over the n entries, for numba, with ``f = _model_f(., ., p)``; x has shape (n,)."""
    n = _STATE_SIZE
    h = dt / substeps
    stage = np.empty(n)
    x = x.copy()
    for _ in range(substeps):
        k1 = _model_f(x, u, p)
        for i in range(n):
            stage[i] = x[i] + 0.5 * h * k1[i]
        k2 = _model_f(stage, u, p)
        for i in range(n):
            stage[i] = x[i] + 0.5 * h * k2[i]
        k3 = _model_f(stage, u, p)
        for i in range(n):
            stage[i] = x[i] + h * k3[i]
        k4 = _model_f(stage, u, p)
        for i in range(n):
            x[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return x


def compiled_rk4(f: Callable[..., Any], state_size: int, module: str, name: str) -> PeriodKernel:
    """The compiled control period over the compiled dynamics kernel ``f(x, u, p)`` of states of shape (state_size,), named ``module.name``.

    One compiled copy of :func:`_period` per call (:func:`sdreapf.accel.njit_specialized`): ``f``
    is linked in, so a period costs no Python call per stage, and the loops have the constant
    length ``state_size`` (as written out by hand, they unroll). Like every compiled kernel it does
    not check x: a state of another shape is the caller's error.
    """
    return njit_specialized(_period, module, name, _model_f=f, _STATE_SIZE=int(state_size))
