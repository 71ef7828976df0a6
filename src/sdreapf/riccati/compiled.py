r"""Compiled warm solve of all blocks of a CARE in one call (numba; see :mod:`sdreapf.accel`).

The same method as the pure path (:func:`sdreapf.riccati.kernels.newton_kleinman`: chord and
exact Newton steps, stopping on the forward-error estimate, then the Lyapunov certificate of
stability), with one difference in how the Lyapunov equation of a Newton step,
:math:`A_{cl}^\top \Delta + \Delta A_{cl} = -\mathcal{R}(K)`, is solved: through the
eigendecomposition :math:`A_{ref} = V \Lambda V^{-1}` (LAPACK ``zgeev``, which numba binds without
Python), :math:`\Delta = V^{-\top} Y V^{-1}`,
:math:`Y_{ij} = -(V^\top \mathcal{R} V)_{ij} / (\lambda_i + \lambda_j)`. A V with
:math:`\kappa_F(V)^2 \epsilon > 10^{-3}` (:math:`\kappa_F = \|V\|_F \|V^{-1}\|_F \ge \kappa_2`)
is refused: the solve would lose the accuracy the estimate relies on, and the pure Schur-based
path takes over. The factorization is reused across control steps (chord steps) with the rule
of the pure path (:func:`~sdreapf.riccati.kernels.newton_kleinman`): a chord correction's error
estimate is :math:`\|\Delta_k\| / (1 - c)`, ``c`` the contraction of the chord iteration,
observed as the ratio of two consecutive chord corrections or, for a first chord step, predicted
from the last observation with the same factorization
(:func:`~sdreapf.riccati.kernels.predicted_contraction`). (A bound on ``c`` from the factorization,
:math:`2 \kappa_2(V)^2 \|A_{cl} - A_{ref}\|_F / \min_{ij}|\lambda_i + \lambda_j|`, would need no
observation, but it overestimates by three orders of magnitude on the hexarotor, whose fast
attitude modes barely affect the slow ones that set the minimum.)

Blocks are contiguous after the caller's permutation: block b spans ``offsets[b]:offsets[b+1]``
of the states and ``input_offsets[b]:input_offsets[b+1]`` of the inputs.
"""

from __future__ import annotations

import math

import numpy as np

from ..accel import ahead_of_time, njit, njit_inline
from .core import SHRINK, Array
from .kernels import (
    CHORD_CONTRACTION,
    ROUNDING_FLOOR,
    SINGLE_CHORD_MARGIN,
    balanced_problem,
    error_denominator,
    symplectic_balance,
    unbalanced_solution,
)

OK, UNCERTIFIED, FAILED = 0, 1, 2
"""Per-block status: converged and certified; converged, certificate inconclusive; failed."""


@njit
def _is_positive_definite(M: Array) -> bool:
    """Cholesky factorization succeeds (every pivot positive); no exception, no factor kept."""
    n = M.shape[0]
    return _is_positive_definite_in(M, np.empty((n, n)))


@njit
def _is_positive_definite_in(M: Array, L: Array) -> bool:
    """:func:`_is_positive_definite` with the factor written into the workspace ``L`` (n, n); each entry is written before it is read."""
    n = M.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@njit
def _copy(dst: Array, src: Array) -> None:
    """``dst[:, :] = src`` for arrays of the same shape, as loops.

    Slice assignment of an array pulls numba's broadcasting into the kernel, with its error
    message formatted from the shapes (string code): several seconds of compile time in every
    library that links it, for a copy.
    """
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@njit
def _hamiltonian(A: Array, S: Array, Q: Array) -> Array:
    r""":func:`sdreapf.riccati.kernels.hamiltonian` as loops (no slice assignment: see :func:`_copy`), same entries."""
    n = A.shape[0]
    H = np.empty((2 * n, 2 * n))
    for i in range(n):
        for j in range(n):
            H[i, j] = A[i, j]
            H[i, n + j] = -S[i, j]
            H[n + i, j] = -Q[i, j]
            H[n + i, n + j] = -A[j, i]
    return H


@njit
def _hamiltonian_sign(A: Array, S: Array, Q: Array) -> Array:
    r"""Cold start from the matrix sign function of the Hamiltonian; NaN if the iteration does not converge.

    Newton's iteration with determinant scaling on :math:`H = [[A, -S], [-Q, -A^\top]]`,
    :math:`Z \leftarrow \tfrac12 (c Z + (c Z)^{-1})`, :math:`c = |\det Z|^{-1/2n}`, converges to
    :math:`W = \mathrm{sign}(H)` (real arithmetic, two LU per step). The stable invariant subspace
    :math:`[I; K]` is the null space of :math:`W + I`, so :math:`(W_{22} + I) K = -W_{21}`. The
    problem is balanced first (:func:`~sdreapf.riccati.kernels.symplectic_balance`). The
    Newton-Kleinman refinement and the certificate of :func:`_block` follow, so an inaccurate start
    costs iterations or a rejection, never an inaccurate K.
    """
    n = A.shape[0]
    d, scale = symplectic_balance(A, S, Q)
    Ab, Sb, Qb = balanced_problem(A, S, Q, d, scale)
    Z = _hamiltonian(Ab, Sb, Qb)
    converged = False
    for _ in range(60):
        sign, logdet = np.linalg.slogdet(Z)
        if sign == 0.0 or not math.isfinite(logdet):
            break
        c = math.exp(-logdet / (2 * n))
        Z_next = 0.5 * (c * Z + np.linalg.inv(Z) / c)
        change = np.sum(np.abs(Z_next - Z))
        Z = Z_next
        # Quadratic convergence: once a step changes Z by 1e-7, Z is accurate to about 1e-14.
        if change <= 1e-7 * np.sum(np.abs(Z)):
            converged = True
            break
    if not converged:
        return np.full((n, n), np.nan)
    # (W + I) [I; K] = 0, second block row: (W22 + I) K = -W21.
    W22 = np.ascontiguousarray(Z[n:, n:]) + np.eye(n)
    if np.linalg.slogdet(W22)[0] == 0.0:  # exactly singular: numba's solve would raise
        return np.full((n, n), np.nan)
    K = -(np.linalg.inv(W22) @ np.ascontiguousarray(Z[n:, :n]))  # inv, not solve: it is already compiled for the iteration
    return unbalanced_solution(np.ascontiguousarray(0.5 * (K + K.T)), d, scale)


SMALL = 16
"""Up to this size the products are explicit loops: a BLAS call costs more than the arithmetic."""


@njit
def _mm(A: Array, B: Array, C: Array) -> None:
    """C = A @ B for C-contiguous real matrices."""
    n, k = A.shape
    m = B.shape[1]
    if n > SMALL or m > SMALL or k > SMALL:
        _copy(C, A @ B)
        return
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += A[i, r] * B[r, j]
            C[i, j] = acc


@njit
def _fro(M: Array) -> float:
    r""":math:`\|M\|_F` of a 2-d array, the squares added row by row (as over ``M.ravel()``, without the reshape that a ravel calls)."""
    acc = 0.0
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            acc += M[i, j] * M[i, j]
    return math.sqrt(acc)


@njit
def _cfro(M: Array) -> float:
    return math.sqrt(np.sum(M.real * M.real + M.imag * M.imag))


@njit
def _normalized(res: Array, norm_X: float, norm_A: float, norm_S: float, norm_Q: float) -> float:
    scale = norm_Q + 2.0 * norm_A * norm_X + norm_X * norm_X * norm_S
    return _fro(res) / scale if scale > 0.0 else _fro(res)


@njit
def _residual(A: Array, S: Array, Q: Array, X: Array, res: Array, SK: Array, KSK: Array) -> None:
    r"""``res`` = :math:`X A + A^\top X - X S X + Q`, ``SK`` = S X, ``KSK`` = X S X (in place)."""
    n = A.shape[0]
    _mm(S, X, SK)
    _mm(X, SK, KSK)
    _mm(X, A, res)  # X A, then symmetrized in place: (XA + (XA)^T - XSX) + Q entry by entry
    for i in range(n):
        for j in range(i, n):
            s = res[i, j] + res[j, i]
            res[i, j] = (s - KSK[i, j]) + Q[i, j]
            if j != i:
                res[j, i] = (s - KSK[j, i]) + Q[j, i]


@njit
def _pattern(A: Array, S: Array) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where A and S are exactly non-zero (:func:`_pattern_into` into new arrays): ``(a_ptr, a_row, s_ptr, s_col, support)``."""
    n = A.shape[0]
    a_ptr = np.empty(n + 1, dtype=np.int64)
    a_row = np.empty(n * n, dtype=np.int64)
    s_ptr = np.empty(n + 1, dtype=np.int64)
    s_col = np.empty(n * n, dtype=np.int64)
    support = np.empty(n, dtype=np.int64)
    nsup = _pattern_into(A, S, a_ptr, a_row, s_ptr, s_col, support)
    return a_ptr, a_row, s_ptr, s_col, support[:nsup]


@njit
def _pattern_into(A: Array, S: Array, a_ptr: np.ndarray, a_row: np.ndarray, s_ptr: np.ndarray, s_col: np.ndarray, support: np.ndarray) -> int:
    """Where A and S are exactly non-zero, for :func:`_residual_sparse` (constant along a solve), written into the given arrays.

    Writes ``a_ptr`` (n + 1), ``a_row`` (n^2), ``s_ptr`` (n + 1), ``s_col`` (n^2), ``support`` (n):
    the rows of A's non-zero entries column by column (``a_row[a_ptr[j]:a_ptr[j + 1]]``), the
    columns of S's row by row, and the rows of S with any non-zero entry, whose count it returns
    (``support[:count]``). Second-order SDC forms have half of A's columns and most of S zero.
    """
    n = A.shape[0]
    a_ptr[0] = 0
    s_ptr[0] = 0
    na = ns = nsup = 0
    for j in range(n):
        for i in range(n):
            if A[i, j] != 0.0:
                a_row[na] = i
                na += 1
        a_ptr[j + 1] = na
    for i in range(n):
        for j in range(n):
            if S[i, j] != 0.0:
                s_col[ns] = j
                ns += 1
        s_ptr[i + 1] = ns
        if s_ptr[i + 1] > s_ptr[i]:
            support[nsup] = i
            nsup += 1
    return nsup


@njit
def _residual_sparse(
    A: Array,
    S: Array,
    Q: Array,
    X: Array,
    res: Array,
    SK: Array,
    KSK: Array,
    a_ptr: np.ndarray,
    a_row: np.ndarray,
    s_ptr: np.ndarray,
    s_col: np.ndarray,
    support: np.ndarray,
) -> None:
    r"""As :func:`_residual`, skipping the exact zeros of A and S (same sums without the zero terms); KSK symmetric."""
    n = A.shape[0]
    if n > SMALL:
        _residual(A, S, Q, X, res, SK, KSK)
        return
    for i in range(n):
        for j in range(n):
            SK[i, j] = 0.0
    # Each sum accumulates in its output entry, from 0.0 and term by term in the order of the
    # plain triple loop (the same roundings), with the independent entries innermost: the additions
    # of different entries overlap instead of waiting for each other.
    for i in support:  # S X: rows of S outside the support are zero
        for p in range(s_ptr[i], s_ptr[i + 1]):
            c = s_col[p]
            s_ic = S[i, c]
            for j in range(n):
                SK[i, j] += s_ic * X[c, j]
    for i in range(n):  # X (S X): only the support rows of S X are non-zero; symmetric
        for j in range(i, n):
            KSK[i, j] = 0.0
        for r in support:
            x_ir = X[i, r]
            for j in range(i, n):
                KSK[i, j] += x_ir * SK[r, j]
        for j in range(i + 1, n):
            KSK[j, i] = KSK[i, j]
    for j in range(n):  # X A over A's non-zero entries, column by column
        for i in range(n):
            res[i, j] = 0.0
        for p in range(a_ptr[j], a_ptr[j + 1]):
            r = a_row[p]
            a_rj = A[r, j]
            for i in range(n):
                res[i, j] += X[i, r] * a_rj
    for i in range(n):
        for j in range(i, n):
            s = res[i, j] + res[j, i]
            res[i, j] = (s - KSK[i, j]) + Q[i, j]
            if j != i:
                res[j, i] = (s - KSK[j, i]) + Q[j, i]


@njit
def _lyapunov_eigen(res: Array, V: Array, Vinv: Array, D: Array, delta: Array) -> None:
    """:func:`_lyapunov_eigen_in` with new complex workspaces."""
    n = res.shape[0]
    _lyapunov_eigen_in(res, V, Vinv, D, delta, np.empty((n, n), dtype=np.complex128), np.empty((n, n), dtype=np.complex128))


@njit
def _lyapunov_eigen_in(res: Array, V: Array, Vinv: Array, D: Array, delta: Array, P: np.ndarray, M: np.ndarray) -> None:
    r"""Solve :math:`A_{ref}^\top \Delta + \Delta A_{ref} = -\mathcal{R}` from :math:`A_{ref} = V \Lambda V^{-1}`.

    :math:`\Delta = \mathrm{Re}(V^{-\top} (D \circ V^\top \mathcal{R} V) V^{-1})`, symmetrized, with
    :math:`D_{ij} = -1/(\lambda_i + \lambda_j)` stored at the factorization. About :math:`24 n^3`
    real flops (four complex products of size n). ``P`` and ``M`` (n, n) complex are workspaces
    (every entry written before it is read).
    """
    n = res.shape[0]
    if n > SMALL:
        M = (V.T @ res.astype(np.complex128) @ V) * D
        full = (Vinv.T @ M @ Vinv).real
        for i in range(n):
            for j in range(n):
                delta[i, j] = 0.5 * (full[i, j] + full[j, i])
        return
    # P = R V. R is real: numba's product would promote it to complex and add the terms 0 * Im(V)
    # and 0 * Re(V), exact zeros (V finite: a refused eigenbasis is never stored) that change no sum
    # starting from +0; the two real sums below are the same roundings with half the flops.
    for k in range(n):
        for j in range(n):
            acc_re = 0.0
            acc_im = 0.0
            for r in range(n):
                x = res[k, r]
                v = V[r, j]
                acc_re += x * v.real
                acc_im += x * v.imag
            P[k, j] = complex(acc_re, acc_im)
    # M = D o (V^T R V); V^T R V is symmetric
    for i in range(n):
        for j in range(i, n):
            acc = 0j
            for k in range(n):
                acc += V[k, i] * P[k, j]
            M[i, j] = acc * D[i, j]
            M[j, i] = acc * D[j, i]
    for k in range(n):  # P = M Vinv
        for j in range(n):
            acc = 0j
            for r in range(n):
                acc += M[k, r] * Vinv[r, j]
            P[k, j] = acc
    for i in range(n):  # delta = Re(Vinv^T P), symmetrized
        for j in range(n):
            acc = 0.0
            for k in range(n):
                v, p = Vinv[k, i], P[k, j]
                acc += v.real * p.real - v.imag * p.imag
            delta[i, j] = acc
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (delta[i, j] + delta[j, i])
            delta[i, j] = s
            delta[j, i] = s


@njit
def _block(
    A: Array,
    S: Array,
    Q: Array,
    K: Array,
    K1: Array,
    K2: Array,
    K3: Array,
    A_ref: Array,
    V: Array,
    Vinv: Array,
    D: Array,
    state: Array,
    settings: Array,
    out: Array,
    work: Array,
) -> None:
    """Warm Newton-Kleinman on one block; K, K1..K3, A_ref, V, Vinv, D, state updated in place.

    ``K1, K2, K3`` are the three previous solutions (newest first); ``A_ref`` the closed loop that
    V, Vinv factorize (``A_ref = V diag(lam) Vinv``, ``D_ij = -1/(lam_i + lam_j)``); ``state``:
    [has factorization, how many of K1..K3 are valid, last exact lambda_min(W) of the
    certificate, observed chord contraction, drift ||A_cl - A_ref||_F when it was observed] (the
    calibration of :func:`~sdreapf.riccati.kernels.predicted_contraction`). ``settings`` as in
    :func:`warm_core`. ``out`` receives [status, iterations, factorizations, ||R||^2, ||A||^2,
    ||S||^2, ||Q||^2, ||K||^2, abscissa bound, ||last correction||^2, forward-error estimate].
    ``work`` (at least :func:`_block_work_size` entries) holds every matrix of the solve: no
    allocation on the way of a warm solve (a factorization and the eigenvalue certificates allocate).
    """
    n = A.shape[0]
    nn = n * n
    # work: complex P, M of the Lyapunov solve (first: aligned as the buffer), the sparsity pattern, the real matrices
    # a few reshapes into stacks rather than one per matrix: a reshape is a call into numba's helper library
    complex_stack = work[0 : 4 * nn].view(np.complex128).reshape((2, n, n))
    P, M = complex_stack[0], complex_stack[1]
    pattern = work[4 * nn : 6 * nn + 3 * n + 2].view(np.int64)
    a_ptr, s_ptr, support_all = pattern[0 : n + 1], pattern[n + 1 : 2 * n + 2], pattern[2 * n + 2 : 3 * n + 2]
    a_row, s_col = pattern[3 * n + 2 : 3 * n + 2 + nn], pattern[3 * n + 2 + nn : 3 * n + 2 + 2 * nn]
    o = 6 * nn + 3 * n + 2
    real_stack = work[o : o + 9 * nn].reshape((9, n, n))
    X, res, SK, KSK, A_cl = real_stack[0], real_stack[1], real_stack[2], real_stack[3], real_stack[4]
    delta, W, shifted, L = real_stack[5], real_stack[6], real_stack[7], real_stack[8]
    tol, max_iter, contraction, margin = settings[0], int(settings[1]), settings[2], settings[3]
    accuracy_tol, psd_tol, residual_only = settings[5], settings[6], settings[7] > 0.0
    norm_A, norm_S, norm_Q = _fro(A), _fro(S), _fro(Q)
    # K(t) is smooth along a trajectory: extrapolate from the previous solutions (third order once
    # three are known: on paper-uav the starting residual drops from 1e-7 to about 4e-13).
    known = state[1]
    for i in range(n):
        for j in range(n):
            if known >= 3.0:
                X[i, j] = 4.0 * K[i, j] - 6.0 * K1[i, j] + 4.0 * K2[i, j] - K3[i, j]
            elif known >= 2.0:
                X[i, j] = 3.0 * K[i, j] - 3.0 * K1[i, j] + K2[i, j]
            elif known >= 1.0:
                X[i, j] = 2.0 * K[i, j] - K1[i, j]
            else:
                X[i, j] = K[i, j]
    support = support_all[: _pattern_into(A, S, a_ptr, a_row, s_ptr, s_col, support_all)]
    _residual_sparse(A, S, Q, X, res, SK, KSK, a_ptr, a_row, s_ptr, s_col, support)
    previous = np.inf
    previous_estimate = np.inf
    previous_chord = np.nan  # norm of this call's previous correction if it was a chord step
    first_drift = np.nan
    ratio = 0.0
    estimate = np.inf
    norm_delta = np.inf
    status = FAILED
    iterations = 0
    factorizations = 0
    norm_X = _fro(X)
    normalized = _normalized(res, norm_X, norm_A, norm_S, norm_Q)
    for _ in range(max_iter + 1):
        if residual_only and normalized <= tol:  # benchmark only: the acceptance before the forward-error check
            status = UNCERTIFIED
            estimate = norm_delta = 0.0
            break
        if iterations == max_iter or not normalized < 4.0 * previous:  # capped, diverging or nan
            break
        stalled = normalized > contraction * previous and (normalized > ROUNDING_FLOOR or residual_only)
        exact = state[0] == 0.0 or stalled or (ratio > CHORD_CONTRACTION and not residual_only)
        first_chord = not exact and previous_chord != previous_chord
        if exact or first_chord:  # the closed loop is read by a factorization and a first chord step's drift only
            for i in range(n):
                for j in range(n):
                    A_cl[i, j] = A[i, j] - SK[i, j]
        if exact:
            values, vectors = np.linalg.eig(A_cl.astype(np.complex128))
            inverse = np.linalg.inv(vectors)
            # kappa_F(V)^2 eps bounds the relative error of the eigenbasis solve: refuse a nearly defective closed loop
            kappa = _cfro(vectors) * _cfro(inverse)
            singular = False
            for i in range(n):
                for j in range(n):
                    if values[i] + values[j] == 0.0:
                        singular = True
            if singular or not kappa * kappa * 2.220446049250313e-16 <= 1e-3:
                state[0] = 0.0
                break  # the pure (Schur-based) path decides
            for i in range(n):
                for j in range(n):
                    D[i, j] = -1.0 / (values[i] + values[j])
            _copy(V, vectors)
            _copy(Vinv, inverse)
            _copy(A_ref, A_cl)
            state[0] = 1.0
            state[3] = np.nan
            state[4] = np.nan
            factorizations += 1
        _lyapunov_eigen_in(res, V, Vinv, D, delta, P, M)
        norm_delta = _fro(delta)
        single = 1.0
        if exact:
            ratio = 0.0
        elif previous_chord == previous_chord:  # a second chord step: the contraction is observed
            ratio = norm_delta / previous_chord if previous_chord > 0.0 else 0.0
            state[3] = ratio
            state[4] = first_drift
        else:  # a first chord step: the contraction predicted from the last observation (nan: unknown)
            acc = 0.0
            for i in range(n):
                for j in range(n):
                    dd = A_cl[i, j] - A_ref[i, j]
                    acc += dd * dd
            first_drift = math.sqrt(acc)
            if first_drift == 0.0:
                ratio = 0.0
            else:
                ratio = 2.0 * state[3] * first_drift / state[4] if state[4] > 0.0 else np.nan
                if not ratio <= CHORD_CONTRACTION:
                    ratio = np.nan
            single = SINGLE_CHORD_MARGIN
        # ||E_k|| ~ ||Delta_k|| / (1 - c); unknown (inf) when c is, or c >= 1; 0 / 0 = 0 (K = 0)
        if norm_delta == 0.0:
            estimate = 0.0
        elif ratio < 1.0:
            estimate = norm_delta / (1.0 - ratio) / error_denominator(norm_X, norm_A, norm_S)
        else:
            estimate = np.inf
        for i in range(n):
            for j in range(n):
                X[i, j] += delta[i, j]
        previous = normalized
        iterations += 1
        _residual_sparse(A, S, Q, X, res, SK, KSK, a_ptr, a_row, s_ptr, s_col, support)
        norm_X = _fro(X)
        normalized = _normalized(res, norm_X, norm_A, norm_S, norm_Q)
        if estimate <= single * accuracy_tol and normalized <= tol and not residual_only:
            status = UNCERTIFIED
            break
        if exact and not estimate <= SHRINK * previous_estimate and not residual_only:
            break  # an exact step that did not shrink the estimate: the rounding floor is above accuracy_tol
        previous_chord = np.nan if exact else norm_delta
        if exact or estimate < np.inf:
            previous_estimate = estimate
    bound = np.nan
    if status == UNCERTIFIED:
        # Lyapunov bound (kernels.lyapunov_bound): with K > 0, Re(lambda) <= -lambda_min(W) / (2 lambda_max(K)).
        # Cheap form first: Cholesky proves K > 0 and lambda_min(W) > tau for tau = half the last exact
        # lambda_min(W); with lambda_max(K) <= ||K||_F that bounds the abscissa by -tau / (2 ||K||_F).
        for i in range(n):  # W = Q + KSK - res
            for j in range(n):
                W[i, j] = (Q[i, j] + KSK[i, j]) - res[i, j]
        tau = 0.5 * state[2]
        if tau > 0.0 and _is_positive_definite_in(X, L):
            for i in range(n):
                for j in range(n):
                    shifted[i, j] = W[i, j] - tau if i == j else W[i, j]
            if _is_positive_definite_in(shifted, L):
                bound = -tau / (2.0 * norm_X)
                if bound < -margin:
                    status = OK
        if status != OK:
            k_eigs = np.linalg.eigvalsh(X)
            if k_eigs[0] > 0.0:
                w_min = np.linalg.eigvalsh(W)[0]
                state[2] = w_min
                bound = -w_min / (2.0 * k_eigs[-1])
                if bound < -margin:
                    status = OK
            if status != OK and k_eigs[0] >= -psd_tol * abs(k_eigs[-1]):
                # K PSD but not PD (a zero block, K = 0): the closed-loop eigenvalues decide, as in the pure path.
                bound = np.max(np.linalg.eigvals((A - SK).astype(np.complex128)).real)
                if bound < -margin:
                    status = OK
    if status != FAILED:
        _copy(K3, K2)
        _copy(K2, K1)
        _copy(K1, K)
        _copy(K, X)
        state[1] = min(state[1] + 1.0, 3.0)
    out[0], out[1], out[2] = status, iterations, factorizations
    squares = 0.0  # np.sum(res * res): the same additions in the same (row-major) order
    for i in range(n):
        for j in range(n):
            squares += res[i, j] * res[i, j]
    out[3], out[4], out[5], out[6] = squares, norm_A * norm_A, norm_S * norm_S, norm_Q * norm_Q
    out[7], out[8], out[9], out[10] = norm_X * norm_X, bound, norm_delta * norm_delta, estimate


PARTITION_BROKEN, INPUT_CHANGED = 3, 4
"""Returned by :func:`warm_core` when an off-block entry of A, B or Q is not zero, or when an entry
is not finite (and by :func:`warm_solve` when R differs from the validated one): the caller's full
checks take over."""

N_SETTINGS = 9
"""``settings`` = [tol, max_iter, contraction, margin, cold, accuracy_tol, psd_tol, residual only, residual_tol]."""


def layout_index(perm: np.ndarray, perm_u: np.ndarray, offsets: np.ndarray, input_offsets: np.ndarray) -> np.ndarray:
    """The int64 index array of :func:`warm_core` for blocks listed by ``perm`` / ``perm_u`` with these offsets.

    Layout: ``[nb, perm (n), perm_u (m), block of each state (n), block of each input (m),
    offsets (nb + 1), input offsets (nb + 1), offsets of each block's n_b^2 entries in the
    state rows (nb + 1), offsets of each block's m_b^2 entries of R^-1 (nb + 1)]``.
    """
    n, m, nb = perm.shape[0], perm_u.shape[0], offsets.shape[0] - 1
    block_of_state = np.empty(n, dtype=np.int64)
    block_of_input = np.full(m, -1, dtype=np.int64)
    for b in range(nb):
        block_of_state[perm[offsets[b] : offsets[b + 1]]] = b
        block_of_input[perm_u[input_offsets[b] : input_offsets[b + 1]]] = b
    sizes = np.diff(offsets)
    input_sizes = np.diff(input_offsets)
    square = np.concatenate([[0], np.cumsum(sizes * sizes)])
    input_square = np.concatenate([[0], np.cumsum(input_sizes * input_sizes)])
    parts = [[nb], perm, perm_u, block_of_state, block_of_input, offsets, input_offsets, square, input_square]
    return np.concatenate([np.asarray(p, dtype=np.int64) for p in parts])


@njit
def _gather(A: Array, B: Array, Q: Array, ix: np.ndarray, s0: int, s1: int, u0: int, u1: int) -> tuple[Array, Array, Array]:
    """Block (s0:s1 states, u0:u1 inputs in block order) of A, B, Q as new contiguous arrays (:func:`_gather_into`)."""
    ns, nu = s1 - s0, u1 - u0
    A_b = np.empty((ns, ns))
    Q_b = np.empty((ns, ns))
    B_b = np.empty((ns, nu))
    _gather_into(A, B, Q, ix, s0, s1, u0, u1, A_b, B_b, Q_b)
    return A_b, B_b, Q_b


@njit
def _gather_into(A: Array, B: Array, Q: Array, ix: np.ndarray, s0: int, s1: int, u0: int, u1: int, A_b: Array, B_b: Array, Q_b: Array) -> None:
    """Block (s0:s1 states, u0:u1 inputs in block order) of A, B, Q written into ``A_b``, ``B_b``, ``Q_b``."""
    n = A.shape[0]
    ns, nu = s1 - s0, u1 - u0
    for i in range(ns):
        pi = ix[1 + s0 + i]
        for j in range(ns):
            pj = ix[1 + s0 + j]
            A_b[i, j] = A[pi, pj]
            Q_b[i, j] = Q[pi, pj]
        for j in range(nu):
            B_b[i, j] = B[pi, ix[1 + n + u0 + j]]


@njit
def _block_work_size(n: int) -> int:
    """Entries of :func:`_block`'s ``work`` for a block of n states: complex P, M (4 n^2), the pattern (2 n^2 + 3 n + 2), nine real n x n."""
    return 15 * n * n + 3 * n + 2


@njit
def _largest_block(ix: np.ndarray, n: int, m: int) -> tuple[int, int]:
    """The most states and the most inputs of a block of the layout ``ix`` (:func:`layout_index`)."""
    nb = ix[0]
    base = 1 + 2 * n + 2 * m
    largest_s = largest_u = 0
    for b in range(nb):
        largest_s = max(largest_s, ix[base + b + 1] - ix[base + b])
        largest_u = max(largest_u, ix[base + nb + 2 + b] - ix[base + nb + 1 + b])
    return largest_s, largest_u


@njit
def _core_work_size(ix: np.ndarray, n: int, m: int, n_out: int) -> int:
    """Entries of :func:`_warm_core_in`'s ``work``: :func:`_block`'s, the block's A, Q, S, B, R^-1 B^T, gain, and K, the gain, the column sums of ``out``."""
    ns, nu = _largest_block(ix, n, m)
    return _block_work_size(ns) + 3 * ns * ns + 3 * ns * nu + n * n + m * n + n_out


@njit_inline  # into warm_solve and control_step: one library fewer over the whole tree for each
def warm_core(
    A: Array,
    B: Array,
    Q: Array,
    ix: np.ndarray,
    Rinv: Array,
    Kst: Array,
    Cst: np.ndarray,
    states: Array,
    settings: Array,
    out: Array,
    K_out: Array,
    gain_out: Array,
) -> tuple[int, float, float, int, float]:
    """Verify the partition, solve every block warm; on success write K (n, n) and the gain (m, n) in the original order.

    ``ix`` from :func:`layout_index`. Per block b, with ``o = ix`` offsets of its n_b^2 entries:
    ``Kst`` (5, L) rows K, K_{k-1}, K_{k-2}, K_{k-3}, A_ref; ``Cst`` (3, L) complex rows V, V^-1,
    D (see :func:`_block`); ``Rinv`` the blocks' R_b^-1 flattened one after the other. ``states``
    (nb, 5), ``out`` (nb, 11) as in :func:`_block`. ``settings`` (:data:`N_SETTINGS`); cold > 0
    ignores the warm start and starts every block from :func:`_hamiltonian_sign`. Returns
    ``(code, normalized residual of the whole problem, abscissa bound, iterations, forward-error
    estimate of the whole problem)`` with code OK, FAILED (some block needs the pure path, or the
    whole problem's normalized residual exceeds ``residual_tol``), PARTITION_BROKEN or
    INPUT_CHANGED. ``K_out`` and ``gain_out`` are written only with OK: they always hold the last
    accepted solution.
    """
    n, m = B.shape
    work = np.empty(_core_work_size(ix, n, m, out.shape[1]))  # one allocation for every workspace of the call
    return _warm_core_in(A, B, Q, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, work)


@njit_inline  # into warm_core and control_step
def _warm_core_in(
    A: Array,
    B: Array,
    Q: Array,
    ix: np.ndarray,
    Rinv: Array,
    Kst: Array,
    Cst: np.ndarray,
    states: Array,
    settings: Array,
    out: Array,
    K_out: Array,
    gain_out: Array,
    work: Array,
) -> tuple[int, float, float, int, float]:
    """:func:`warm_core` with its workspaces in ``work`` (at least :func:`_core_work_size` entries; their values do not matter)."""
    n, m = B.shape
    nb = ix[0]
    bos, boi = 1 + n + m, 1 + 2 * n + m
    base = 1 + 2 * n + 2 * m
    for i in range(n):
        for j in range(n):
            if not (math.isfinite(A[i, j]) and math.isfinite(Q[i, j])):
                return INPUT_CHANGED, np.inf, np.nan, 0, np.inf
        for j in range(m):
            if not math.isfinite(B[i, j]):
                return INPUT_CHANGED, np.inf, np.nan, 0, np.inf
    for i in range(n):
        bi = ix[bos + i]
        for j in range(n):
            if bi != ix[bos + j] and (A[i, j] != 0.0 or Q[i, j] != 0.0):
                return PARTITION_BROKEN, np.inf, np.nan, 0, np.inf
        for j in range(m):
            if bi != ix[boi + j] and B[i, j] != 0.0:
                return PARTITION_BROKEN, np.inf, np.nan, 0, np.inf
    cold = settings[4] > 0.0
    iterations = 0
    largest_s, largest_u = _largest_block(ix, n, m)
    block_work = work[0 : _block_work_size(largest_s)]
    o = _block_work_size(largest_s)
    ss, su = largest_s * largest_s, largest_s * largest_u
    a_o, b_o, r_o = o, o + 3 * ss, o + 3 * ss + su  # A, Q, S of a block; its B; R^-1 B^T and the gain
    o += 3 * ss + 3 * su
    K_full = work[o : o + n * n].reshape((n, n))
    G_full = work[o + n * n : o + n * n + m * n].reshape((m, n))
    sums = work[o + n * n + m * n : o + n * n + m * n + out.shape[1]]
    for i in range(n):
        for j in range(n):
            K_full[i, j] = 0.0
        for j in range(m):
            G_full[j, i] = 0.0
    for b in range(nb):
        s0, s1 = ix[base + b], ix[base + b + 1]
        u0, u1 = ix[base + nb + 1 + b], ix[base + nb + 2 + b]
        k0, k1 = ix[base + 2 * nb + 2 + b], ix[base + 2 * nb + 3 + b]
        r0, r1 = ix[base + 3 * nb + 3 + b], ix[base + 3 * nb + 4 + b]
        ns, nu = s1 - s0, u1 - u0
        square_stack = work[a_o : a_o + 3 * ns * ns].reshape((3, ns, ns))
        A_b, Q_b, S_b = square_stack[0], square_stack[1], square_stack[2]
        B_b = work[b_o : b_o + ns * nu].reshape((ns, nu))
        wide_stack = work[r_o : r_o + 2 * nu * ns].reshape((2, nu, ns))
        RBt, G_b = wide_stack[0], wide_stack[1]
        _gather_into(A, B, Q, ix, s0, s1, u0, u1, A_b, B_b, Q_b)
        Rinv_b = Rinv[r0:r1].reshape((nu, nu))
        for i in range(nu):
            for j in range(ns):
                acc = 0.0
                for r in range(nu):
                    acc += Rinv_b[i, r] * B_b[j, r]
                RBt[i, j] = acc
        _mm(B_b, RBt, S_b)
        K_b = Kst[0, k0:k1].reshape((ns, ns))
        if cold:
            _copy(K_b, _hamiltonian_sign(A_b, S_b, Q_b))
            states[b, 0] = 0.0
            states[b, 1] = 0.0
            if not np.all(np.isfinite(K_b)):
                out[b, 0] = FAILED
                return FAILED, np.inf, np.nan, iterations, np.inf
        _block(
            A_b,
            S_b,
            Q_b,
            K_b,
            Kst[1, k0:k1].reshape((ns, ns)),
            Kst[2, k0:k1].reshape((ns, ns)),
            Kst[3, k0:k1].reshape((ns, ns)),
            Kst[4, k0:k1].reshape((ns, ns)),
            Cst[0, k0:k1].reshape((ns, ns)),
            Cst[1, k0:k1].reshape((ns, ns)),
            Cst[2, k0:k1].reshape((ns, ns)),
            states[b],
            settings,
            out[b],
            block_work,
        )
        if out[b, 0] != OK:
            return FAILED, np.inf, np.nan, iterations, out[b, 10]
        iterations += int(out[b, 1])
        _mm(RBt, K_b, G_b)
        for i in range(ns):
            pi = ix[1 + s0 + i]
            for j in range(ns):
                K_full[pi, ix[1 + s0 + j]] = K_b[i, j]
            for j in range(nu):
                G_full[ix[1 + n + u0 + j], pi] = G_b[j, i]
    # Frobenius norms of a block-diagonal matrix are root sums of the blocks' squares.
    for k in range(out.shape[1]):  # out.sum(axis=0), same order of additions (row by row) without its axis check's string code
        sums[k] = 0.0
    for b in range(out.shape[0]):
        for k in range(out.shape[1]):
            sums[k] += out[b, k]
    norm_K = math.sqrt(sums[7])
    scale = math.sqrt(sums[6]) + 2.0 * math.sqrt(sums[4]) * norm_K + norm_K * norm_K * math.sqrt(sums[5])
    residual = math.sqrt(sums[3]) / scale if scale > 0.0 else math.sqrt(sums[3])
    norm_delta = math.sqrt(sums[9])
    estimate = 0.0 if norm_delta == 0.0 else norm_delta / error_denominator(norm_K, math.sqrt(sums[4]), math.sqrt(sums[5]))
    if not residual <= settings[8]:  # the whole problem's residual decides too (the caller's accept() takes over)
        return FAILED, residual, np.nan, iterations, estimate
    _copy(K_out, K_full)
    _copy(gain_out, G_full)
    return OK, residual, np.max(out[:, 8]), iterations, estimate


@njit
def warm_solve(
    A: Array,
    B: Array,
    Q: Array,
    R: Array,
    R_seen: Array,
    ix: np.ndarray,
    Rinv: Array,
    Kst: Array,
    Cst: np.ndarray,
    states: Array,
    settings: Array,
    out: Array,
    K_out: Array,
    gain_out: Array,
) -> tuple[int, float, float, int, float]:
    """:func:`warm_core` after checking that R is the validated ``R_seen`` (INPUT_CHANGED otherwise)."""
    m = R.shape[0]
    for i in range(m):
        for j in range(m):
            if R[i, j] != R_seen[i, j]:
                return INPUT_CHANGED, np.inf, np.nan, 0, np.inf
    return warm_core(A, B, Q, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out)


STEP_INFO = 5
"""Length of ``info`` of :func:`control_step`: [normalized residual, abscissa bound, iterations,
forward-error estimate, sampling ratio ||G_K B||_F dt]."""


@njit_inline  # into each model's generated SDRE step (sdreapf.control.compiled_step)
def control_step(
    A: Array,
    B: Array,
    x: Array,
    goal: Array,
    Q0: Array,
    weights: Array,
    coefs: Array,
    dt: float,
    ix: np.ndarray,
    Rinv: Array,
    Kst: Array,
    Cst: np.ndarray,
    states: Array,
    settings: Array,
    out: Array,
    K_out: Array,
    gain_out: Array,
    u: Array,
    u_ff: Array,
    info: Array,
) -> int:
    r"""One SDRE control step after the model's kernel has formed A(x), B(x) and ``u_ff``: Q(x), the warm solve, the feedback.

    :math:`Q = Q_0 + \sum_t c_t \mathrm{diag}(w_t)` over the rows ``weights[t]`` (entries with
    :math:`w_{t,i} = 0` untouched) with ``coefs[t]`` :math:`= L_t q_t` (0 for an inactive term);
    :func:`warm_core`; then :math:`u = u_{ff} - G_K (x - x_g)` and ``info`` (:data:`STEP_INFO`),
    the sampling ratio only for ``dt > 0``. Returns the code of :func:`warm_core`; ``u`` and
    ``info`` are meaningful only with OK.
    """
    n, m = B.shape
    core = _core_work_size(ix, n, m, out.shape[1])
    work = np.empty(core + n * n)  # the warm solve's workspaces, then Q: one allocation per step
    Q = work[core : core + n * n].reshape((n, n))
    _copy(Q, Q0)
    for t in range(weights.shape[0]):
        c = coefs[t]
        for i in range(n):
            w = weights[t, i]
            if w != 0.0:
                Q[i, i] += c * w
    code, residual, abscissa, iterations, estimate = _warm_core_in(A, B, Q, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, work)
    if code != OK:
        return code
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += gain_out[i, j] * (x[j] - goal[j])  # e = x - goal, entry by entry
        u[i] = u_ff[i] - acc
    ratio = 0.0
    if dt > 0.0:
        acc = 0.0
        for i in range(m):
            for j in range(m):
                g = 0.0
                for k in range(n):
                    g += gain_out[i, k] * B[k, j]
                acc += g * g
        ratio = math.sqrt(acc) * dt
    info[0], info[1], info[2], info[3], info[4] = residual, abscissa, iterations, estimate, ratio
    return OK


warm_solve_entry = ahead_of_time("riccati.compiled", "warm_solve", warm_solve)
""":func:`warm_solve` for calls from Python: the ahead-of-time export when installed (sdreapf.aot_build)."""
