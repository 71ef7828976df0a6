r"""LQR about the goal: the constant-gain floor every avoidance method must beat (no avoidance).

With the design model :math:`\dot x = f(x, u)`, its feed-forward :math:`u_{ff}(x)` and the goal
:math:`x_g` (n,), the law is

.. math::

    u = u_{ff}(x) - G\,(x - x_g), \qquad G = R^{-1} B_g^\top K, \qquad
    A_g^\top K + K A_g - K B_g R^{-1} B_g^\top K + Q_0 = 0 ,

with :math:`A_g = \partial F/\partial x\,(x_g)` for :math:`F(x) = f(x, u_{ff}(x))` and
:math:`B_g = \partial f/\partial u\,(x_g, u_{ff}(x_g))`, both by central differences (step
:math:`10^{-6}\max(1, |x_j|)`, error about 1e-10). Linearizing :math:`F`, not :math:`f` at a fixed
:math:`u_{ff}(x_g)`, is what makes this the linearization of the closed loop the law applies (the
feed-forward is re-evaluated at every state, as in the SDRE). For the hexarotor hover model at a
goal at rest this is the SDC pair :math:`(A(x_g), B(x_g))` (the SDC columns of position and
attitude vanish there; tests check the agreement to 1e-7), so the LQR is the SDRE with its gain
frozen at the goal and without the APF term. The CARE is solved once, at construction, with the
project's checked solver (:class:`~sdreapf.riccati.core.ScipyCareSolver` unless another is given);
a rejected solve raises :class:`~sdreapf.errors.RiccatiError` then, never during a run.

No diagnostic channels; report: ``solves`` = 1, ``max_residual`` (normalized CARE residual) and
``spectral_abscissa`` (1/s, of :math:`A_g - B_g G`).

**Weights that leave a state to nobody.** The CARE has a stabilizing solution only if
:math:`(A_g, Q_0)` is detectable: every mode of :math:`A_g` that does not decay by itself
(:math:`\mathrm{Re}\,\lambda \ge 0`) must be seen by :math:`Q_0`. A position weight of 0 (the
"replacement form" of the APF term, where q(d) stands in for the position weights) leaves the
position's integrator unseen: :func:`undetected_states` finds such states (PBH, on the largest
:math:`A_g`-invariant subspace inside :math:`\ker Q_0`), and the LQR refuses them with an
:class:`~sdreapf.errors.InputError` naming them, before any solve. The scenario builder applies the
same rule to every regulator that runs on ``q`` alone (``sdreapf.config.build``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from .. import accel
from ..avoidance.weights import weight_matrix
from ..errors import InputError
from ..models.base import Array, ModelCapabilities, SDCModel, dimensions
from ..riccati.core import CareSolver, RiccatiResult, ScipyCareSolver, check_weights
from .base import ControllerReport, ControlOutput
from .lqr_kernels import LQRStep, lqr_step_of

if TYPE_CHECKING:
    from ..avoidance.scene import Scene

JACOBIAN_STEP = 1e-6
"""Relative central-difference step of the goal linearization."""
DETECTABILITY_TOL = 1e-7
"""Relative size, to 1 + ||A||_2, below which a direction counts as kept inside ker Q and a mode as not decaying."""


def goal_linearization(model: SDCModel, goal: Array) -> tuple[Array, Array]:
    """Return (A_g, B_g), (n, n) and (n, m): the Jacobians of f(x, u_ff(x)) and of f in u at the goal."""
    n, m = dimensions(model)
    goal = np.asarray(goal, dtype=np.float64)
    u_g = model.feedforward(goal)
    A = np.empty((n, n))
    for j in range(n):
        h = JACOBIAN_STEP * max(1.0, abs(float(goal[j])))
        plus, minus = goal.copy(), goal.copy()
        plus[j] += h
        minus[j] -= h
        A[:, j] = (model.f(plus, model.feedforward(plus)) - model.f(minus, model.feedforward(minus))) / (2 * h)
    B = np.empty((n, m))
    for j in range(m):
        h = JACOBIAN_STEP * max(1.0, abs(float(u_g[j])))
        plus, minus = u_g.copy(), u_g.copy()
        plus[j] += h
        minus[j] -= h
        B[:, j] = (model.f(goal, plus) - model.f(goal, minus)) / (2 * h)
    return A, B


def undetected_states(A: Array, Q: Array, tol: float = DETECTABILITY_TOL) -> tuple[int, ...]:
    r"""The states of the modes of ``A`` (n, n) that ``Q`` (n, n, PSD) does not see and that do not decay by themselves.

    :math:`(A, Q)` is detectable iff no mode with :math:`\mathrm{Re}\,\lambda \ge 0` lies in the
    unobservable subspace of :math:`(A, Q^{1/2})`, the largest :math:`A`-invariant subspace inside
    :math:`\ker Q`. It is computed from :math:`V_0 = \ker Q` by
    :math:`V_{k+1} = \{v \in V_k : A v \in V_k\}` until it stops shrinking (orthonormal bases,
    singular values below ``tol`` (1 + ||A||_2) count as zero); the modes of :math:`A` restricted
    to it with :math:`\mathrm{Re}\,\lambda \ge -\text{tol}\,(1 + \|A\|_2)` are the undetected
    ones. Returns the indices of the states those modes involve (entries above 1e-6 of the largest),
    ascending; ``()`` when :math:`(A, Q)` is detectable.
    """
    A = np.asarray(A, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    weights, vectors = np.linalg.eigh(0.5 * (Q + Q.T))
    largest = float(np.max(np.abs(weights))) if weights.size else 0.0
    V = vectors[:, weights <= 1e-12 * largest]  # ker Q (every direction when Q = 0)
    scale = 1.0 + float(np.linalg.norm(A, 2))
    while V.shape[1]:
        AV = A @ V
        outside = AV - V @ (V.T @ AV)  # the part of A V that leaves span V
        _, singular, vh = np.linalg.svd(outside)
        size = np.zeros(V.shape[1])
        size[: singular.size] = singular
        kept = size <= tol * scale
        if kept.all():
            break
        V = V @ vh[kept].T
    if not V.shape[1]:
        return ()
    eigenvalues, modes = np.linalg.eig(V.T @ A @ V)
    stuck = eigenvalues.real >= -tol * scale
    if not stuck.any():
        return ()
    involved = np.max(np.abs(V @ modes[:, stuck]), axis=1)
    return tuple(int(j) for j in np.flatnonzero(involved > 1e-6 * float(np.max(involved))))


class LQRController:
    """Constant-gain LQR toward a fixed goal (implements :class:`~sdreapf.control.base.Controller`).

    Parameters
    ----------
    model
        The design model (its ``f`` and ``feedforward``; A(x), B(x) are not used).
    goal
        Goal state x_g, (n,).
    Q
        State weight Q_0, (n, n) symmetric PSD or (n,) diagonal (the scenario's ``q``).
    R
        Input weight, (m, m) symmetric PD or (m,) diagonal.
    solver
        CARE solver for the one solve (default: the SciPy reference with the default checks).
    compiled
        Step on the compiled kernel of :mod:`.lqr_kernels` (from the kernels the model declares,
        :attr:`~sdreapf.models.base.ModelCapabilities.compiled_kernels`; the same arithmetic as the
        numpy step, which ``False`` runs); None: whenever the model declares kernels and numba is available.

    Raises
    ------
    InputError
        Bad goal or weights, or Q_0 leaves a state of the goal linearization that does not decay
        by itself unweighted (:func:`undetected_states`; field ``Q``).
    RiccatiError
        The goal linearization's CARE is rejected (e.g. not stabilizable).
    """

    kind = "lqr"
    channel_names: tuple[str, ...] = ()

    def __init__(self, model: SDCModel, goal: Array, Q: Array, R: Array, *, solver: CareSolver | None = None, compiled: bool | None = None) -> None:
        n, m = dimensions(model)
        goal = np.asarray(goal, dtype=np.float64)
        if goal.shape != (n,) or not np.all(np.isfinite(goal)):
            raise InputError("goal", goal.tolist(), f"must be {n} finite numbers")
        Qm, Rm = weight_matrix(Q), weight_matrix(R)
        if Qm.shape != (n, n):
            raise InputError("Q", Qm.tolist(), f"must be ({n}, {n}) or {n} diagonal entries")
        if Rm.shape != (m, m):
            raise InputError("R", Rm.tolist(), f"must be ({m}, {m}) or {m} diagonal entries")
        check_weights(Qm, Rm, field="weights")
        self.model = model
        self.goal = goal
        self.Q = Qm
        self.R = Rm
        self.A_goal, self.B_goal = goal_linearization(model, goal)
        unseen = undetected_states(self.A_goal, Qm)
        if unseen:
            names = ", ".join(model.state_names[j] for j in unseen)
            why = f"leaves {names} unweighted, and they do not settle by themselves: give them a weight > 0 ((A_g, Q) must be detectable)"
            raise InputError("Q", np.diag(Qm).tolist(), why)
        self.result: RiccatiResult = (solver if solver is not None else ScipyCareSolver()).solve(self.A_goal, self.B_goal, Qm, Rm)
        self.gain: Array = self.result.gain
        declared = model.compiled_kernels if isinstance(model, ModelCapabilities) else None
        self._step: LQRStep | None = None
        if declared is not None and accel.AVAILABLE:
            self._step = accel.dispatcher(lqr_step_of(declared.kernels).entry)
            self._params = declared.params
            self._gain_c = np.ascontiguousarray(self.gain, dtype=np.float64)
            self._goal_c = np.ascontiguousarray(goal, dtype=np.float64)
        self.compiled = self._step is not None if compiled is None else bool(compiled) and self._step is not None

    def reset(self) -> None:
        """Nothing to forget: the gain is constant."""

    def step(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """The input u = u_ff(x) - G (x - x_g): compiled (:mod:`.lqr_kernels`, the same arithmetic) when ``compiled``, else numpy (the reference twin)."""
        if self.compiled:
            m = self._gain_c.shape[0]
            u, u_ff = np.empty(m), np.empty(m)
            cast("LQRStep", self._step)(accel.float64_c(x), self._params, self._goal_c, self._gain_c, u, u_ff)
            return ControlOutput(u, u_ff)
        u_ff = self.model.feedforward(x)
        return ControlOutput(u_ff - self.gain @ (x - self.goal), u_ff)

    def report(self) -> ControllerReport:
        """The one solve's residual and closed-loop spectral abscissa."""
        return ControllerReport(
            kind=self.kind,
            counts={"solves": 1},
            maxima={"max_residual": self.result.residual, "spectral_abscissa": self.result.spectral_abscissa},
        )
