"""Integrators for the sampled-data loop: the input is held constant over each control period.

``rk4`` (classical fourth order, fixed step, optional substeps: :mod:`sdreapf.rk4`, which also
builds a model's compiled RK4 period) is the default;
``solve_ivp`` restarts :func:`scipy.integrate.solve_ivp` (DOP853) at every sample and serves as an
accuracy reference. The control never enters an adaptive integrator's right-hand side: with a
zero-order hold the input over a period is a constant.

A team is advanced by a :class:`TeamStepper`: the robots whose plants run their kind's compiled RK4
period (:class:`~sdreapf.models.compiled.ModelKernels`, the default ``compiled_rk4`` of
:class:`~sdreapf.models.base.ModelCapabilities`) are advanced together, one compiled call per kind
over their stacked states :math:`X` (N_k, n), inputs :math:`U` (N_k, m) and parameters (N_k, p)
(:func:`team_rk4_of`), which calls the very RK4 period of each robot in turn: the same operations
in the same order, the same bits as the per-robot :func:`period_stepper`, its reference twin. The
call also tells whether every new state is finite (the loop's divergence check, the same test as
:func:`sdreapf.sim.termination.states_not_finite`). Every other robot keeps its own stepper.
"""

from __future__ import annotations

import enum
import math
import operator
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from .. import accel
from ..models.base import Array, compiled_rk4_of, period_kernels_of
from ..models.compiled import BoundKernels, ModelKernels
from ..rk4 import Dynamics, rk4_period, rk4_step

__all__ = ["RK4_ORDER", "Dynamics", "Integrator", "PeriodStepper", "TeamPeriodKernel", "TeamStepper", "advance", "period_stepper", "rk4_step", "team_rk4_of"]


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


TeamPeriodKernel = Callable[[Array, Array, float, int, Array, Array], int]
"""``(X (N, n), U (N, m), dt, substeps, P (N, p), out (N, n)) -> count``: every robot's RK4 period into ``out``; the number of non-finite new states."""


def _model_rk4(x: Array, u: Array, dt: float, substeps: int, p: Array) -> Array:
    """Stands for a kind's compiled RK4 period in :func:`_team_period`; :func:`team_rk4_of` binds the real one."""
    raise NotImplementedError("a team RK4 period is made by team_rk4_of(kernels)")


def _team_period(X: Array, U: Array, dt: float, substeps: int, P: Array, out: Array) -> int:
    r"""``out[r] = rk4(X[r], U[r], dt, substeps, P[r])`` for every row r; the number of rows whose running sum is not finite.

    The running sum :math:`s = x_0 + x_1 + \dots` (left to right, as Python's ``sum``) is NaN or
    inf exactly when :func:`sdreapf.sim.termination.states_not_finite` finds the state diverged.
    """
    bad = 0
    for r in range(X.shape[0]):
        x = _model_rk4(X[r], U[r], dt, substeps, P[r])
        s = 0.0
        for i in range(x.shape[0]):
            out[r, i] = x[i]
            s += x[i]
        if not math.isfinite(s):
            bad += 1
    return bad


_TEAM_KERNELS: dict[ModelKernels, tuple[TeamPeriodKernel, TeamPeriodKernel]] = {}


def _team_kernels(kernels: ModelKernels) -> tuple[TeamPeriodKernel, TeamPeriodKernel]:
    """(the just-in-time ``<prefix>_team_rk4``, what Python calls), made once per kind."""
    made = _TEAM_KERNELS.get(kernels)
    if made is None:
        name = f"{kernels.prefix}_team_rk4"
        jitted = accel.njit_specialized(_team_period, kernels.module, name, _model_rk4=kernels.rk4)
        made = _TEAM_KERNELS[kernels] = (jitted, accel.dispatcher(kernels.ahead_of_time(name, jitted)))
    return made


def team_rk4_of(kernels: ModelKernels) -> TeamPeriodKernel:
    """The team RK4 period of a kind of model: :func:`_team_period` over its compiled period ``kernels.rk4`` (made once per kind).

    It is the function ``<prefix>_team_rk4`` of the kind's module (its ahead-of-time export when
    the extension has one, :meth:`~sdreapf.models.compiled.ModelKernels.ahead_of_time`).
    """
    return _team_kernels(kernels)[1]


def team_rk4_kernel_of(kernels: ModelKernels) -> TeamPeriodKernel:
    """The just-in-time kernel of :func:`team_rk4_of`, for calls from compiled code (an export is not one)."""
    return _team_kernels(kernels)[0]


def _kernels_period(plant: object, state_size: int) -> BoundKernels | None:
    """The kernels whose RK4 is the plant's control period (:attr:`~sdreapf.models.base.ModelCapabilities.period_kernels`) on states of its size, else None.

    A plant whose period is its own (a physics engine's step) declares None there and keeps its
    own stepper.
    """
    bound = period_kernels_of(plant)
    return bound if bound is not None and bound.kernels.state_size == state_size else None


class _Team:
    """The robots of one kind advanced by one compiled call: their rows, stacked parameters and the last states it made."""

    def __init__(self, kernels: ModelKernels, rows: list[int], params: list[Array]) -> None:
        self.kernels = kernels
        self.kernel = team_rk4_of(kernels)
        self.rows = rows
        self.P = np.ascontiguousarray(np.stack(params))
        self.U = np.empty((len(rows), kernels.input_size))
        self.shape = (len(rows), kernels.state_size)
        self.X: Array | None = None  # the states this team made last (their rows are the loop's state arrays)
        self.views: list[Array] = []


class TeamStepper:
    """Advances a team's states over one control period with inputs held (see the module docstring).

    ``steppers`` are the per-robot :func:`period_stepper` of every robot, the reference path; with
    ``team`` (and numba available, RK4 asked for) the robots of each compiled kind are advanced
    together instead. :meth:`advance` replaces the loop's state arrays by new ones, never writing
    into the old ones (a caller may hold sample k's arrays while sample k + 1 is computed).
    """

    def __init__(
        self,
        plants: Sequence[object],
        states: Sequence[Array],
        dt: float,
        *,
        integrator: Integrator,
        substeps: int = 1,
        rtol: float = 1e-10,
        atol: float = 1e-12,
        team: bool = True,
    ) -> None:
        self.dt, self.substeps = float(dt), int(substeps)
        self.steppers = [period_stepper(p, dt, integrator=integrator, substeps=substeps, rtol=rtol, atol=atol) for p in plants]
        kinds: dict[ModelKernels, tuple[list[int], list[Array]]] = {}
        if team and integrator is Integrator.RK4 and accel.AVAILABLE:
            for i, (plant, x) in enumerate(zip(plants, states, strict=True)):
                bound = _kernels_period(plant, len(x))
                if bound is not None:
                    rows, params = kinds.setdefault(bound.kernels, ([], []))
                    rows.append(i)
                    params.append(bound.params)
        self.teams = [_Team(kernels, rows, params) for kernels, (rows, params) in kinds.items()]
        grouped = {i for t in self.teams for i in t.rows}
        self.single = [i for i in range(len(plants)) if i not in grouped]
        """Rows advanced by their own stepper."""
        self._whole = self.teams[0] if len(self.teams) == 1 and self.teams[0].rows == list(range(len(plants))) else None

    @property
    def whole(self) -> tuple[ModelKernels, Array] | None:
        """``(kernels, P (N, p))`` when one compiled kind advances every robot, in order (its RK4 period and stacked parameters); else None."""
        team = self._whole
        return None if team is None else (team.kernels, team.P)

    def stacked_states(self, states: Sequence[Array]) -> Array:
        """The team's states as one (N, n) array: :meth:`stacked` when the last step made them, else a new stack of ``states``."""
        X = self.stacked(states)
        return X if X is not None else np.ascontiguousarray(np.stack(states), dtype=np.float64)

    def adopt(self, states: list[Array], X: Array) -> None:
        """Make the rows of ``X`` (N, n) the loop's states, as if the whole-team step had made them (``X`` is not written again)."""
        team = self._whole
        assert team is not None  # noqa: S101 - only for a whole team (see whole)
        team.X, team.views = X, list(X)
        states[:] = team.views

    def stacked(self, states: Sequence[Array]) -> Array | None:
        """The (N, n) array whose rows are ``states`` (all of them, in order), when the last step made them as one team; else None.

        Read it, never write it: its rows are the loop's state arrays.
        """
        team = self._whole
        if team is None or team.X is None or not all(map(operator.is_, states, team.views)):
            return None
        return team.X

    def advance(self, states: list[Array], inputs: Sequence[Array], errors: tuple[type[BaseException], ...]) -> tuple[bool, str]:
        """Replace every ``states[i]`` by its state one control period later with ``inputs[i]`` held; ``(known finite, why)``.

        ``known finite`` is True when every new state is known to be finite (the divergence check
        is then done), False when the caller must check. A stepper that raises one of ``errors``
        leaves its robot's state NaN and ``why`` says what it raised (else ``"not finite"``). A
        team call that raises is undone and the step redone robot by robot, in order: exactly the
        per-robot path.
        """
        whole = self._whole
        if whole is not None:
            return self._advance_whole(whole, states, inputs, errors)
        if not self.teams:
            return False, self._one_by_one(range(len(states)), states, inputs, errors)
        before = list(states)
        finite = True
        try:
            for team in self.teams:
                finite = self._advance_team(team, states, inputs) and finite
        except errors:
            states[:] = before
            return False, self._one_by_one(range(len(states)), states, inputs, errors)
        if not self.single:
            return finite, "not finite"
        return False, self._one_by_one(self.single, states, inputs, errors)

    def _advance_whole(self, team: _Team, states: list[Array], inputs: Sequence[Array], errors: tuple[type[BaseException], ...]) -> tuple[bool, str]:
        """:meth:`advance` when one team is every robot, in order: :meth:`_advance_team` without the row lists (the same call, the same bits)."""
        X = team.X
        try:
            if X is None or not all(map(operator.is_, states, team.views)):  # a state the team did not make: stack them again
                X = np.ascontiguousarray(np.stack(states), dtype=np.float64)
            team.U[:] = inputs  # one copy of the team's inputs (a ragged one raises, as a row's write does)
            out = np.empty(team.shape)
            bad = team.kernel(X, team.U, self.dt, self.substeps, team.P, out)
        except errors:  # nothing was replaced yet: the step redone robot by robot
            return False, self._one_by_one(range(len(states)), states, inputs, errors)
        team.X, team.views = out, list(out)
        states[:] = team.views
        return bad == 0, "not finite"

    def _advance_team(self, team: _Team, states: list[Array], inputs: Sequence[Array]) -> bool:
        """One compiled call over the team's robots; whether every new state is finite."""
        rows, U = team.rows, team.U
        X = team.X
        if X is None or not all(map(operator.is_, [states[i] for i in rows], team.views)):  # a state the team did not make: stack them again
            X = np.ascontiguousarray(np.stack([states[i] for i in rows]), dtype=np.float64)
        for k, i in enumerate(rows):
            U[k] = inputs[i]
        out = np.empty(team.shape)
        bad = team.kernel(X, U, self.dt, self.substeps, team.P, out)
        team.X, team.views = out, list(out)
        for i, x in zip(rows, team.views, strict=True):
            states[i] = x
        return bool(bad == 0)

    def _one_by_one(self, rows: Iterable[int], states: list[Array], inputs: Sequence[Array], errors: tuple[type[BaseException], ...]) -> str:
        """Advance ``rows`` each with its own stepper, in order; why a state is not finite (the last robot whose stepper raised)."""
        why = "not finite"
        for i in rows:
            try:
                states[i] = self.steppers[i](states[i], inputs[i])
            except errors as exc:  # e.g. math.cos(inf) inside f on the way to a blow-up
                states[i] = np.full_like(states[i], np.nan)
                why = f"not computable ({type(exc).__name__}: {exc})"
        return why
