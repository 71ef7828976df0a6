"""Typed exceptions of sdreapf.

Every error a user can cause names the offending field and value, so that the CLI can print it
as one line (``SdreapfError.__str__``) and exit with code 2.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass


class SdreapfError(Exception):
    """Base class of every error raised on purpose by sdreapf."""


class InputError(SdreapfError, ValueError):
    """A library argument is invalid.

    Parameters
    ----------
    field
        Name of the argument or attribute (dotted for nested ones, e.g. ``"params.mass_kg"``).
    value
        The rejected value (its ``repr`` is shown, shortened).
    reason
        Why it is rejected, as a sentence fragment (``"must be > 0"``).
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        text = repr(value)
        if len(text) > 80:
            text = text[:77] + "..."
        super().__init__(f"{field} = {text}: {reason}")


@dataclass(frozen=True)
class ConfigIssue:
    """One problem found in a scenario document, at a dotted path."""

    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class ConfigError(SdreapfError, ValueError):
    """A scenario document is invalid; carries every issue found, not only the first.

    An issue found more than once (a shared ``[controller]`` table checked for every robot that
    reads it) is kept once, in the order first found.
    """

    def __init__(self, issues: Sequence[ConfigIssue], source: str = "scenario") -> None:
        self.issues = tuple(dict.fromkeys(issues))
        self.source = source
        joined = "; ".join(str(i) for i in self.issues)
        plural = "s" if len(self.issues) != 1 else ""
        super().__init__(f"{source}: {len(self.issues)} error{plural}: {joined}")


class RiccatiFailure(enum.Enum):
    """Why a Riccati solve was rejected."""

    NON_FINITE_INPUT = "non-finite input"
    BAD_SHAPE = "inconsistent shapes"
    R_NOT_POSITIVE_DEFINITE = "R not symmetric positive definite"
    NOT_STABILIZABLE = "(A, B) not stabilizable"
    HAMILTONIAN_AXIS_EIGENVALUES = "Hamiltonian has eigenvalues on the imaginary axis"
    SOLVER_FAILED = "solver failed"
    RESIDUAL_TOO_LARGE = "normalized residual too large"
    SOLUTION_NOT_PSD = "solution not symmetric positive semidefinite"
    CLOSED_LOOP_UNSTABLE = "closed loop not stable"
    INACCURATE = "solution not accurate enough (estimated forward error above the tolerance)"


class RiccatiError(SdreapfError, ArithmeticError):
    """A Riccati solve failed or its result did not pass the checks.

    Attributes
    ----------
    reason
        The :class:`RiccatiFailure` that applies.
    detail
        Numbers behind the verdict (residual, spectral abscissa, PBH margin, ...).
    context
        Where it happened, filled in by the controller (agent, time, state), else empty.
    """

    def __init__(self, reason: RiccatiFailure, detail: str = "", context: str = "") -> None:
        self.reason = reason
        self.detail = detail
        self.context = context
        parts = [reason.value]
        if detail:
            parts.append(detail)
        if context:
            parts.append(context)
        super().__init__(": ".join(parts))

    def with_context(self, context: str) -> RiccatiError:
        """Return a copy of this error that also says where it happened."""
        return RiccatiError(self.reason, self.detail, context)


class ModelError(SdreapfError, ValueError):
    """A model was asked for something it cannot give (e.g. an unreachable arm goal)."""


class ControlFailure(SdreapfError):
    """A controller could not produce an input at a sample; the loop ends the run with ``status``.

    Attributes
    ----------
    status
        The run status it stands for (a :class:`sdreapf.sim.simulate.RunStatus` value, e.g.
        ``"riccati_failure"``).
    cause
        The underlying error (e.g. a :class:`RiccatiError`), or None.
    """

    def __init__(self, status: str, message: str, cause: Exception | None = None) -> None:
        self.status = status
        self.cause = cause
        super().__init__(message)
