"""Integrators for the sampled-data loop: the input is held constant over each control period.

``rk4`` (classical fourth order, fixed step, optional substeps: :mod:`sdreapf.rk4`, which also
builds a model's compiled RK4 period) is the default;
``solve_ivp`` restarts :func:`scipy.integrate.solve_ivp` (DOP853) at every sample and serves as an
accuracy reference. The control never enters an adaptive integrator's right-hand side: with a
zero-order hold the input over a period is a constant.
"""

from __future__ import annotations

import enum
from collections.abc import Callable

import numpy as np

from ..models.base import Array, compiled_rk4_of
from ..rk4 import Dynamics, rk4_period, rk4_step

__all__ = ["RK4_ORDER", "Dynamics", "Integrator", "PeriodStepper", "advance", "period_stepper", "rk4_step"]


class Integrator(enum.Enum):
    """How the plant is advanced over one control period."""

    RK4 = "rk4"
    SOLVE_IVP = "solve_ivp"


RK4_ORDER = 4


def advance(f: Dynamics, x: Array, u: Array, dt: float, *, integrator: Integrator, substeps: int = 1, rtol: float = 1e-10, atol: float = 1e-12) -> Array:
    """Advance x over one control period dt (s) with u held constant."""
    if integrator is Integrator.RK4:
        return rk4_period(f, x, u, dt, substeps)
    from scipy.integrate import solve_ivp  # a third of a second to import, and RK4 runs need none of it

    sol = solve_ivp(lambda _t, y: f(y, u), (0.0, dt), x, method="DOP853", rtol=rtol, atol=atol)
    if not sol.success:
        return np.full_like(x, np.nan)
    return np.asarray(sol.y[:, -1], dtype=np.float64)


PeriodStepper = Callable[[Array, Array], Array]


def period_stepper(plant: object, dt: float, *, integrator: Integrator, substeps: int = 1, rtol: float = 1e-10, atol: float = 1e-12) -> PeriodStepper:
    """Return ``(x, u) -> x(t + dt)`` for one control period of ``plant`` with u held.

    Chosen once per run: a plant's compiled RK4 period (``plant.compiled_rk4``, same method
    without per-stage Python calls) when it has one and RK4 is asked for, else :func:`advance`.
    """
    compiled = compiled_rk4_of(plant) if integrator is Integrator.RK4 else None
    if compiled is not None:
        return lambda x, u: compiled(x, u, dt, substeps)
    f = plant.f  # type: ignore[attr-defined]
    return lambda x, u: advance(f, x, u, dt, integrator=integrator, substeps=substeps, rtol=rtol, atol=atol)
