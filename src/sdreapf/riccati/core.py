r"""Continuous algebraic Riccati equation: solvers and the checks every solution must pass.

The SDRE law needs, at every control step, the stabilizing solution :math:`K` of

.. math::

    A^\top K + K A - K B R^{-1} B^\top K + Q = 0,

with :math:`A` (n, n), :math:`B` (n, m), :math:`Q = Q^\top \succeq 0` (n, n) and
:math:`R = R^\top \succ 0` (m, m). The symbol :math:`K` follows the paper (elsewhere it is often
called :math:`P` or :math:`X`); the state-feedback gain is :math:`G_K = R^{-1} B^\top K` (m, n)
and the control is :math:`u = -G_K e`.

A solution is accepted only if

* its estimated relative forward error is at most ``accuracy_tol``: the Newton correction
  :math:`\Delta`, solution of the Lyapunov equation with the closed loop
  :math:`A_{cl}^\top \Delta + \Delta A_{cl} = -\mathcal{R}(K)`, :math:`A_{cl} = A - S K`,
  :math:`S = B R^{-1} B^\top`, is minus the error of K to first order, so
  :math:`\|\Delta\|_F / \max(\|K\|_F, \epsilon \|A\|_F / \|S\|_F)` estimates it (the floor,
  explained in :func:`~sdreapf.riccati.kernels.error_denominator`, matters only for K = 0). The
  correction is applied (the accepted K is the refined one), repeated while the estimate
  shrinks (``SHRINK``), at most ``MAX_CORRECTIONS`` times; a K that does not get below
  ``accuracy_tol`` is rejected as ``INACCURATE`` with its estimate. The residual does not bound the error: CAREX #13
  has residual 9e-18 with K off by 4e-4 (unbalanced Schur start), #20 (SciPy) 4e-15 with 7e-6;
* the normalized residual
  :math:`\|\mathcal{R}(K)\|_F / (\|Q\|_F + 2\|A\|_F\|K\|_F + \|K\|_F^2\|BR^{-1}B^\top\|_F)`
  is at most ``residual_tol``;
* :math:`K` is symmetric positive semidefinite;
* the closed loop :math:`A - B G_K` has spectral abscissa below ``-stability_margin``.

One validation sequence serves every solver path: :func:`checked_problem` (float64 cast,
finiteness, shapes, R symmetric positive definite and not numerically singular) before the solve,
:func:`accept` after it, and :func:`diagnose` when either the solver or :func:`accept` fails.
User weights (Q PSD, R well conditioned) are checked once, when a scenario or controller is
built, by :func:`check_weights`; benchmark data with an indefinite Q can still be solved. The
fast solvers of :mod:`sdreapf.riccati` certify with the same :class:`RiccatiChecks` and defer to
:func:`accept` when their cheap tests are inconclusive; ``tests/test_carex.py`` runs the CAREX
benchmark on every path.

The stabilizability (PBH) test is a diagnosis, not a gate: a solution that passes the residual
and closed-loop checks proves that :math:`(A, B)` is stabilizable (:math:`A - B G_K` is
Hurwitz), so running :func:`pbh_margin` on every control step would only cost time. It runs in
:func:`diagnose`, which turns a failed or rejected solve into the reason ``NOT_STABILIZABLE``
(or ``HAMILTONIAN_AXIS_EIGENVALUES``) when that is what is behind it.

This module is pure numerics: it imports nothing else from sdreapf but its errors.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ..errors import InputError, RiccatiError, RiccatiFailure

Array = NDArray[np.float64]

R_CONDITION_LIMIT = 1e12
"""Largest accepted condition number of R: beyond it R^-1 B^T loses most significant digits."""

MAX_CORRECTIONS = 4
"""Newton corrections :func:`accept` applies at most (each one a Lyapunov solve with the closed loop)."""

SHRINK = 0.9
"""Refinement goes on only while each forward-error estimate is at most this times the previous one.

Far from the solution Newton-Kleinman shrinks the error by a factor of about 2 to 3 per step;
at the rounding floor the estimate stays put or grows. Used by every path.
"""

_EPS = float(np.finfo(np.float64).eps)


@dataclass(frozen=True, slots=True)
class RiccatiChecks:
    """Acceptance thresholds applied to every Riccati solution.

    Attributes
    ----------
    residual_tol
        Largest accepted normalized residual (dimensionless).
    stability_margin
        Closed-loop eigenvalues must have real part below ``-stability_margin`` (1/s). Absolute,
        not scaled by ``||A||``: a scaled margin wrongly rejects valid large problems. The
        default 1e-6 rejects CAREX 2.5 at eps = 0 (Hamiltonian eigenvalues on the axis, where
        round-off leaves a closed-loop pole at -4e-8) and keeps every valid CAREX case (the
        slowest, CAREX 1.6, has -3.6e-3).
    psd_tol
        ``K`` may have eigenvalues down to ``-psd_tol * ||K||_2`` and still count as PSD.
    axis_tol
        Hamiltonian eigenvalues with ``|Re| <= axis_tol * ||H||_2`` count as on the axis. Used
        only to name the reason of a rejected solve. Round-off moves a 2x2 Jordan block on the
        axis by about ``sqrt(eps) ||H||`` (1.5e-8), hence 1e-7, not eps.
    pbh_tol
        Scale-aware PBH margin below which (A, B) counts as not stabilizable.
    accuracy_tol
        Largest accepted estimate of the relative forward error of K (Frobenius, dimensionless):
        the relative size of one Newton correction. On the CAREX cases, the exact-solution
        families and random problems the true error of an accepted K, against a high-precision
        reference, was at most 6.1 times its estimate (``tests/test_accuracy.py``; the accepted K
        has the correction applied, so its error is usually far smaller): 1e-8 keeps it below
        1e-7, a factor 10 under 1e-6, and is reached on every valid CAREX case and along the
        paper's trajectories.
    """

    residual_tol: float = 1e-8
    stability_margin: float = 1e-6
    psd_tol: float = 1e-9
    axis_tol: float = 1e-7
    pbh_tol: float = 1e-10
    accuracy_tol: float = 1e-8

    def __post_init__(self) -> None:
        for name in ("residual_tol", "psd_tol", "axis_tol", "pbh_tol", "accuracy_tol"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(name, value, "must be a finite number > 0")
        if not (np.isfinite(self.stability_margin) and self.stability_margin >= 0):
            raise InputError("stability_margin", self.stability_margin, "must be finite and >= 0")


@dataclass(frozen=True, slots=True)
class RiccatiResult:
    r"""An accepted solution of the CARE.

    Attributes
    ----------
    K
        Stabilizing solution, (n, n), symmetric PSD.
    gain
        State-feedback gain :math:`G_K = R^{-1} B^\top K`, (m, n).
    residual
        Normalized residual (dimensionless).
    spectral_abscissa
        Largest real part of the eigenvalues of :math:`A - B G_K` (1/s), negative; a path that
        proves stability with a Lyapunov certificate reports the certified bound instead
        (``-sigma`` with every eigenvalue below it), never a value below the true abscissa.
    method
        Name of the algorithm that produced it.
    iterations
        Iterations used by an iterative method (0 for direct ones; Newton corrections applied by
        :func:`accept` are not counted).
    forward_error
        Estimated relative forward error (Frobenius) of the K that the last Newton correction was
        applied to, at most ``accuracy_tol``; K itself, refined by that correction, is usually far
        more accurate.
    """

    K: Array
    gain: Array
    residual: float
    spectral_abscissa: float
    method: str
    iterations: int = 0
    forward_error: float = 0.0


def as_float_matrix(name: str, value: object, shape: tuple[int, int] | None = None) -> Array:
    """Cast ``value`` to a finite float64 2-D array, or raise :class:`RiccatiError`.

    Casting first matters: SciPy's own CAREX data stores some weights as ``uint8``, whose negation
    wraps around.
    """
    try:
        M = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise RiccatiError(RiccatiFailure.BAD_SHAPE, f"{name} is not numeric: {exc}") from None
    if M.ndim == 0:
        M = M.reshape(1, 1)
    if M.ndim != 2 or (shape is not None and M.shape != shape):
        want = f"{shape}" if shape is not None else "2-D"
        raise RiccatiError(RiccatiFailure.BAD_SHAPE, f"{name} has shape {M.shape}, expected {want}")
    if not np.all(np.isfinite(M)):
        where = tuple(int(i) for i in np.argwhere(~np.isfinite(M))[0])
        raise RiccatiError(RiccatiFailure.NON_FINITE_INPUT, f"{name}[{where[0]}, {where[1]}] = {M[where]}")
    return M


def checked_problem(A: object, B: object, Q: object, R: object) -> tuple[Array, Array, Array, Array]:
    """Cast and shape-check a CARE problem; R must be symmetric positive definite."""
    A_ = as_float_matrix("A", A)
    n = A_.shape[0]
    if A_.shape != (n, n):
        raise RiccatiError(RiccatiFailure.BAD_SHAPE, f"A has shape {A_.shape}, expected square")
    B_ = as_float_matrix("B", B)
    if B_.shape[0] != n:
        raise RiccatiError(RiccatiFailure.BAD_SHAPE, f"B has shape {B_.shape}, expected ({n}, m)")
    m = B_.shape[1]
    Q_ = as_float_matrix("Q", Q, (n, n))
    R_ = as_float_matrix("R", R, (m, m))
    if not np.allclose(R_, R_.T, rtol=1e-12, atol=0.0):
        raise RiccatiError(RiccatiFailure.R_NOT_POSITIVE_DEFINITE, "R is not symmetric")
    try:
        L = sla.cholesky(R_, lower=True)
    except np.linalg.LinAlgError:
        raise RiccatiError(RiccatiFailure.R_NOT_POSITIVE_DEFINITE, "Cholesky of R failed") from None
    # (max L_ii / min L_ii)^2 is a lower bound on cond(R), enough to catch a numerically singular R.
    pivots = np.abs(np.diag(L))
    if pivots.min() == 0.0 or (pivots.max() / pivots.min()) ** 2 > R_CONDITION_LIMIT:
        raise RiccatiError(RiccatiFailure.R_NOT_POSITIVE_DEFINITE, f"R is numerically singular (Cholesky pivots {pivots.min():.3g} to {pivots.max():.3g})")
    return A_, B_, Q_, R_


def check_weights(Q: object, R: object, *, field: str = "", max_r_condition: float = R_CONDITION_LIMIT) -> None:
    """Validate user weights: Q symmetric PSD, R symmetric PD and well conditioned.

    Raises :class:`InputError` naming ``field + "Q"`` or ``field + "R"``. Meant for weights a user
    writes down (scenario files, model construction), not for benchmark matrices, whose published
    Q is sometimes indefinite.
    """
    prefix = f"{field}." if field else ""
    Qm = np.asarray(Q, dtype=np.float64)
    Rm = np.asarray(R, dtype=np.float64)
    for name, M in (("Q", Qm), ("R", Rm)):
        if M.ndim != 2 or M.shape[0] != M.shape[1]:
            raise InputError(prefix + name, M.shape, "must be a square matrix")
        if not np.all(np.isfinite(M)):
            raise InputError(prefix + name, M.tolist(), "must be finite")
        if not np.allclose(M, M.T, rtol=1e-12, atol=1e-14):
            raise InputError(prefix + name, M.tolist(), "must be symmetric")
    q_eigs = np.linalg.eigvalsh(Qm) if Qm.size else np.zeros(0)
    q_scale = max(float(np.max(np.abs(q_eigs), initial=0.0)), 1e-300)
    if q_eigs.size and q_eigs.min() < -1e-10 * q_scale:
        raise InputError(prefix + "Q", Qm.tolist(), f"must be positive semidefinite (eigenvalue {q_eigs.min():.3g})")
    r_eigs = np.linalg.eigvalsh(Rm)
    if r_eigs.min() <= 0:
        raise InputError(prefix + "R", Rm.tolist(), f"must be positive definite (eigenvalue {r_eigs.min():.3g})")
    if r_eigs.max() / r_eigs.min() > max_r_condition:
        raise InputError(prefix + "R", Rm.tolist(), f"condition number {r_eigs.max() / r_eigs.min():.3g} exceeds {max_r_condition:.3g}")


def normalized_residual(A: Array, B: Array, Q: Array, R: Array, K: Array) -> float:
    """Return ``||A'K + KA - K G K + Q||_F / (||Q|| + 2||A|| ||K|| + ||K||^2 ||G||)``, G = B R^-1 B'."""
    G = B @ np.linalg.solve(R, B.T)
    KA = K @ A
    res = KA.T + KA - K @ G @ K + Q
    nA, nK, nG, nQ = (float(np.linalg.norm(M)) for M in (A, K, G, Q))
    scale = nQ + 2.0 * nA * nK + nK * nK * nG
    return float(np.linalg.norm(res) / scale) if scale > 0 else float(np.linalg.norm(res))


def pbh_margin(A: Array, B: Array, delta: float = 0.0) -> float:
    """Scale-aware PBH stabilizability margin.

    ``min over eigenvalues lambda of A with Re(lambda) >= -delta`` of
    ``sigma_min([A - lambda I, B]) / max(||A||_2, ||B||_2, 1)``; ``inf`` if A has no such
    eigenvalue. Zero (to round-off) means an uncontrollable mode that is not stable.
    """
    n = A.shape[0]
    scale = max(float(np.linalg.norm(A, 2)), float(np.linalg.norm(B, 2)), 1.0)
    margin = np.inf
    for lam in np.linalg.eigvals(A):
        if lam.real >= -delta:
            pencil = np.hstack([A - lam * np.eye(n), B.astype(complex)])
            sigma = np.linalg.svd(pencil, compute_uv=False)[-1]
            margin = min(margin, float(sigma) / scale)
    return margin


def hamiltonian_axis_distance(A: Array, B: Array, Q: Array, R: Array) -> float:
    """Return ``min |Re(lambda)| / ||H||_2`` over the eigenvalues of the Hamiltonian matrix."""
    G = B @ np.linalg.solve(R, B.T)
    H = np.block([[A, -G], [-Q, -A.T]])
    eigs = np.linalg.eigvals(H)
    return float(np.min(np.abs(eigs.real)) / max(float(np.linalg.norm(H, 2)), 1e-300))


def diagnose(
    A: Array, B: Array, Q: Array, R: Array, checks: RiccatiChecks, detail: str, fallback: RiccatiFailure = RiccatiFailure.SOLVER_FAILED
) -> RiccatiError:
    """Explain why a solve failed or was rejected (called only after a failure, never on success).

    The structural causes are tested first, because they explain the symptom: (A, B) not
    stabilizable (scale-aware PBH margin at most ``pbh_tol``), then Hamiltonian eigenvalues on
    the imaginary axis (no stabilizing solution exists). Otherwise the symptom itself,
    ``fallback`` with ``detail``, is the reason. Cost: one eigendecomposition of A, one SVD per
    non-stable eigenvalue and one eigendecomposition of the 2n x 2n Hamiltonian.
    """
    with np.errstate(all="ignore"):
        margin = pbh_margin(A, B, checks.stability_margin)
        if margin <= checks.pbh_tol:
            return RiccatiError(RiccatiFailure.NOT_STABILIZABLE, f"PBH margin {margin:.3g} <= {checks.pbh_tol:.3g}; {detail}")
        axis = hamiltonian_axis_distance(A, B, Q, R)
    if axis <= checks.axis_tol:
        return RiccatiError(RiccatiFailure.HAMILTONIAN_AXIS_EIGENVALUES, f"min |Re|/||H|| = {axis:.3g} <= {checks.axis_tol:.3g}; {detail}")
    return RiccatiError(fallback, detail)


def _no_select(wr: float, wi: float) -> int:  # dgees needs a callback even when it does not sort
    return 0


def _lyapunov(A_cl: Array, M: Array) -> Array | None:
    r"""Solve :math:`A_{cl}^\top X + X A_{cl} = -M` (Bartels-Stewart: real Schur form, ``dtrsyl``).

    The closed loop is balanced first (``dgebal`` scaling, no permutation, powers of two):
    with :math:`A_{cl} = D A_b D^{-1}` the equation becomes
    :math:`A_b^\top X_b + X_b A_b = -D M D`, :math:`X = D^{-1} X_b D^{-1}`. CAREX #20 needs it:
    its closed loop has norm 6e11 and eigenvalue sums down to 0.03, and the unbalanced solve is
    accurate to only about 1e-6 relative; balanced (norm 2e6) to about 1e-11.
    None if LAPACK fails, has to perturb the equation (two eigenvalues of :math:`A_{cl}` sum to
    about 0: the operator is numerically singular) or the solution is not finite.
    """
    balanced, _, _, d, info = sla.lapack.dgebal(A_cl, scale=1, permute=0)
    if info != 0:
        return None
    # raw LAPACK: scipy.linalg.schur costs 40 us more in argument checks on a 12 x 12 matrix
    T, _, _, _, U, _, info = sla.lapack.dgees(_no_select, balanced, compute_v=1, overwrite_a=1)
    if info != 0:
        return None
    dd = np.outer(d, d)
    C = U.T @ (M * dd) @ U
    Y, scale, info = sla.lapack.dtrsyl(T, T, C, trana="T", tranb="N", isgn=1)
    if info != 0 or not scale > 0:
        return None
    X = U @ Y @ U.T
    X *= -1.0 / scale
    X /= dd
    X = 0.5 * (X + X.T)
    return X if np.all(np.isfinite(X)) else None


def newton_correction(A: Array, S: Array, Q: Array, K: Array) -> tuple[Array, float]:
    r"""The Newton correction of a symmetric K and its relative size (the forward-error estimate).

    Solves :math:`A_{cl}^\top \Delta + \Delta A_{cl} = -\mathcal{R}(K)`, :math:`A_{cl} = A - SK`
    (Bartels-Stewart on the real Schur form of the closed loop) and returns :math:`(\Delta, \|\Delta\|_F / \max(\|K\|_F, \epsilon\|A\|_F/\|S\|_F))`
    (``inf`` if the solve fails or is not finite; 0 for :math:`\Delta = 0`).
    """
    KA = K @ A
    res = KA.T + KA - K @ S @ K + Q
    delta = _lyapunov(A - S @ K, res)
    if delta is None:
        return np.zeros_like(K), float("inf")
    norm_delta = float(np.linalg.norm(delta))
    if norm_delta == 0.0:
        return delta, 0.0
    norm_S = float(np.linalg.norm(S))
    floor = _EPS * float(np.linalg.norm(A)) / norm_S if norm_S > 0 else 0.0
    denominator = max(float(np.linalg.norm(K)), floor)
    return delta, (norm_delta / denominator if denominator > 0 else float("inf"))


def refine(A: Array, B: Array, Q: Array, R: Array, K: Array, checks: RiccatiChecks, method: str) -> tuple[Array, float]:
    """Apply Newton corrections to a symmetric K until its forward-error estimate is at most ``accuracy_tol``.

    Returns the refined K (the last correction applied) and the estimate of the K it corrected.
    Stops when the estimate does not shrink (by :data:`SHRINK`) or after :data:`MAX_CORRECTIONS` corrections and then
    raises the ``INACCURATE`` :class:`RiccatiError` (through :func:`diagnose`, so that a
    structural cause is named first).
    """
    S = B @ np.linalg.solve(R, B.T)
    S = 0.5 * (S + S.T)
    previous = np.inf
    estimate = np.inf
    corrections = 0
    while corrections < MAX_CORRECTIONS:
        delta, estimate = newton_correction(A, S, Q, K)
        corrections += 1
        if not estimate < np.inf:
            break
        if estimate <= checks.accuracy_tol:
            return K + delta, estimate
        if not estimate <= SHRINK * previous:
            break
        K = K + delta
        previous = estimate
    plural = "s" if corrections > 1 else ""
    detail = f"forward-error estimate {estimate:.3g} > {checks.accuracy_tol:.3g} after {corrections} Newton correction{plural} ({method})"
    raise diagnose(A, B, Q, R, checks, detail, RiccatiFailure.INACCURATE)


def accept(A: Array, B: Array, Q: Array, R: Array, K: Array, checks: RiccatiChecks, method: str, iterations: int = 0) -> RiccatiResult:
    """Run the post-solve checks on a candidate ``K``; return the result or raise RiccatiError.

    First :func:`refine` (forward error at most ``accuracy_tol``, the refined K is the one
    checked and returned), then the residual, PSD and closed-loop checks. A rejection goes
    through :func:`diagnose`, so its reason names the cause when it is structural (not
    stabilizable, Hamiltonian axis eigenvalues) rather than only the symptom.
    """
    if not np.all(np.isfinite(K)):
        raise diagnose(A, B, Q, R, checks, f"{method} returned non-finite K")
    K = 0.5 * (K + K.T)
    K, estimate = refine(A, B, Q, R, K, checks, method)
    K = 0.5 * (K + K.T)
    residual = normalized_residual(A, B, Q, R, K)
    if not residual <= checks.residual_tol:
        raise diagnose(A, B, Q, R, checks, f"normalized residual {residual:.3g} > {checks.residual_tol:.3g} ({method})", RiccatiFailure.RESIDUAL_TOO_LARGE)
    k_eigs = np.linalg.eigvalsh(K)
    if k_eigs[0] < -checks.psd_tol * max(abs(k_eigs[-1]), 1e-300):
        raise diagnose(A, B, Q, R, checks, f"smallest eigenvalue of K {k_eigs[0]:.3g} ({method})", RiccatiFailure.SOLUTION_NOT_PSD)
    gain: Array = np.asarray(np.linalg.solve(R, B.T @ K), dtype=np.float64)
    abscissa = float(np.max(np.linalg.eigvals(A - B @ gain).real))
    if not abscissa < -checks.stability_margin:
        detail = f"spectral abscissa {abscissa:.3g} >= -{checks.stability_margin:.3g} ({method})"
        raise diagnose(A, B, Q, R, checks, detail, RiccatiFailure.CLOSED_LOOP_UNSTABLE)
    return RiccatiResult(K=K, gain=gain, residual=residual, spectral_abscissa=abscissa, method=method, iterations=iterations, forward_error=estimate)


class CompiledWarmState(Protocol):
    """The warm-start arrays a solver lends to a caller's compiled solve (:func:`sdreapf.riccati.compiled.control_step`)."""

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """``(ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out)``, in the order of the compiled kernels' arguments.

        A new tuple whenever the solver allocates new arrays (a caller may keep the tuple while it is the same object).
        """
        ...

    @property
    def gain_out(self) -> Array:
        """The gain :math:`G_K` (m, n) of the last accepted compiled solve, rewritten only by the next one."""
        ...

    def adopt(self, arrays: tuple[np.ndarray, ...]) -> None:
        """Keep the warm state in ``arrays`` (same order, shapes and dtypes as :attr:`arrays`) from now on, their contents first copied in."""
        ...


class CareSolver(abc.ABC):
    """A CARE solver that may keep state (e.g. a warm start) between calls.

    One instance serves one agent: consecutive calls come from consecutive control steps. Every
    returned :class:`RiccatiResult` has passed :func:`accept`; a failure raises
    :class:`RiccatiError` and leaves the solver usable.

    A solver with a compiled warm solve may lend it to a caller that runs it inside a larger compiled
    step (the SDRE controller's, :mod:`sdreapf.control.compiled_step`): it then declares
    :attr:`supports_compiled_step` and implements the handshake :meth:`compiled_warm_state`,
    :meth:`compiled_step_done`, :meth:`continue_after_compiled_failure`. The defaults here are those
    of a solver without one (no warm state, nothing to record, a plain :meth:`solve`).
    """

    name: str = "abstract"

    def __init__(self, checks: RiccatiChecks | None = None) -> None:
        self.checks = checks if checks is not None else RiccatiChecks()

    @abc.abstractmethod
    def solve(self, A: Array, B: Array, Q: Array, R: Array) -> RiccatiResult:
        """Solve the CARE for (A, B, Q, R) and return the checked result."""

    def reset(self) -> None:  # noqa: B027 - a stateless solver has nothing to forget
        """Forget any state kept between calls."""

    @property
    def supports_compiled_step(self) -> bool:
        """Whether :meth:`compiled_warm_state` can ever offer a warm state (False: never, the caller need not ask)."""
        return False

    @property
    def stacks_compiled_warm_state(self) -> bool:
        """Whether a caller may keep this solver's warm state in rows of its own stacked arrays (:meth:`CompiledWarmState.adopt`; False here).

        What a group of controllers stepped by one compiled call needs (:class:`~sdreapf.control.sdre_group.SDREGroup`).
        """
        return False

    def compiled_warm_state(self) -> CompiledWarmState | None:
        """The warm-start arrays when a caller's compiled warm solve can run now, else None (always None here).

        After that solve returns OK the caller calls :meth:`compiled_step_done`; after any other
        code, :meth:`continue_after_compiled_failure` with the same problem.
        """
        return None

    def compiled_step_done(self) -> None:  # noqa: B027 - a solver without a compiled path has nothing to record
        """Record that a caller's compiled warm solve succeeded (its ``K_out`` is the last accepted K)."""

    def continue_after_compiled_failure(self, A: Array, B: Array, Q: Array, R: Array) -> RiccatiResult:
        """Solve (A, B, Q, R) after a caller's compiled warm solve declined it (here: :meth:`solve`)."""
        return self.solve(A, B, Q, R)


class ScipyCareSolver(CareSolver):
    """``scipy.linalg.solve_continuous_are`` followed by the acceptance checks."""

    name = "scipy"

    def solve(self, A: Array, B: Array, Q: Array, R: Array) -> RiccatiResult:
        """Solve with SciPy's generalized-Schur method and check the result."""
        A, B, Q, R = checked_problem(A, B, Q, R)
        try:
            K = sla.solve_continuous_are(A, B, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise diagnose(A, B, Q, R, self.checks, str(exc).splitlines()[0]) from None
        return accept(A, B, Q, R, K, self.checks, self.name)


def solve_care(A: object, B: object, Q: object, R: object, *, checks: RiccatiChecks | None = None) -> RiccatiResult:
    """Solve the CARE once and return the checked :class:`RiccatiResult`.

    Examples
    --------
    Scalar integrator x' = u with Q = 4, R = 1: K = sqrt(Q R) = 2, gain sqrt(Q / R) = 2.

    >>> result = solve_care([[0.0]], [[1.0]], [[4.0]], [[1.0]])
    >>> round(float(result.K[0, 0]), 12), round(float(result.gain[0, 0]), 12)
    (2.0, 2.0)
    """
    return ScipyCareSolver(checks).solve(A, B, Q, R)  # type: ignore[arg-type]
