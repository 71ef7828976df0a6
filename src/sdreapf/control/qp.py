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
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from ..errors import InputError
from ..models.base import Array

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


def solve_qp(H: Array, f: Array, A: Array, upper: Array, lower: Array) -> QPSolution:
    """Solve the QP of the module docstring with DAQP; never raises on infeasibility.

    ``upper``, ``lower`` (n + r,) are the variable bounds then the row bounds (DAQP's layout);
    infinite entries are allowed.
    """
    daqp = require_daqp()
    upper = np.clip(upper, -INFINITY, INFINITY)
    lower = np.clip(lower, -INFINITY, INFINITY)
    start = time.perf_counter()
    z, _, exitflag, info = daqp.solve(H, f, A, upper, lower)
    elapsed = time.perf_counter() - start
    flag = int(exitflag)
    ok = flag in OPTIMAL and bool(np.all(np.isfinite(z)))
    return QPSolution(np.asarray(z, dtype=np.float64) if ok else None, flag, np.asarray(info["lam"], dtype=np.float64), elapsed)
