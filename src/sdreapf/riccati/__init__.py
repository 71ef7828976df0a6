"""Continuous-time algebraic Riccati equations: the checked reference solver and the fast path.

* :mod:`.core`: problem checks, acceptance, :class:`ScipyCareSolver` (the reference), BLAS scope;
* :mod:`.fast`: :class:`FastCareSolver` (warm Newton-Kleinman, Hamiltonian Schur, SciPy last);
* :mod:`.select`: :func:`make_solver` by the scenario's ``[solver] method``.
"""

from __future__ import annotations

from .core import (
    Array,
    CareSolver,
    RiccatiChecks,
    RiccatiResult,
    ScipyCareSolver,
    accept,
    check_weights,
    checked_problem,
    diagnose,
    normalized_residual,
    solve_care,
)
from .fast import FastCareSolver
from .select import METHODS, make_solver

__all__ = [
    "METHODS",
    "Array",
    "CareSolver",
    "FastCareSolver",
    "RiccatiChecks",
    "RiccatiResult",
    "ScipyCareSolver",
    "accept",
    "check_weights",
    "checked_problem",
    "diagnose",
    "make_solver",
    "normalized_residual",
    "solve_care",
]
