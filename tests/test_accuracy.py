"""Accuracy of every accepted CARE solution against an independent high-precision reference.

A small normalized residual does not make an accurate K: CAREX #13 had residual 9e-18 with K off
by 3.9e-4 (unbalanced Hamiltonian Schur start), a warm start on CAREX #6 was returned after zero
iterations 3e-5 off, SciPy's own answer to CAREX #20 is 3.3e-6 to 7.3e-6 off (depending on the
CPU's BLAS kernels). So the tests judge K by its forward error, never by the residual:

    error = ||K - K_ref||_F / max(||K_ref||_F, eps ||A||_F / ||S||_F),   S = B R^-1 B^T,

and every accepted K must have error <= ``TARGET`` (1e-6), on every solver path (the SciPy
reference, the fast solver with and without compiled kernels, the fast solver without warm
start), on cold calls (a new solver) and warm ones (a solver that has just solved a nearby
problem); otherwise it must be rejected with a reason (a :class:`RiccatiError`). The floor
``eps ||A|| / ||S||`` (eps = 2.2e-16) only matters when K_ref is zero or nearly so (Q = 0 with A
stable): an error below it changes the closed loop A - S K by less than the rounding of A.

The reference K_ref is computed here, independently of sdreapf, by Newton's method started from
SciPy's answer (or from a supplied start):

* n <= ``MP_MAX_N``: Newton-Kleinman entirely in mpmath at 50 digits, each Lyapunov equation
  solved as a linear system of its n^2 unknowns (Kronecker form);
* larger n: the residual is computed in double-double arithmetic (error-free splitting of the
  float64 products, about 1e-27 of its scale), S = B R^-1 B^T to double-double accuracy by
  iterative refinement, and each correction is a float64 Lyapunov solve of the balanced closed
  loop (CAREX #20's closed loop has norm 6e11; balanced, the solve is accurate to about 1e-11,
  so each Newton step gains ten digits).

Either way the iteration stops when the correction is below ``REF_TOL`` relative, which is then
the accuracy of the reference (checked; the tests fail rather than judge against an unconverged
reference). The reference engines are checked against the formulas of the exact-solution
families and against each other.

``python -m tests.test_accuracy`` prints the table of docs/reliability.md (accurate / rejected /
inaccurate-accepted per path, cold and warm); with ``PYTHONPATH`` pointing at another checkout it
measures that code.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import mpmath
import numpy as np
import pytest
import scipy.linalg as sla

from sdreapf.blas import single_blas_thread
from sdreapf.errors import RiccatiError
from sdreapf.riccati.core import ScipyCareSolver
from sdreapf.riccati.fast import FastCareSolver
from sdreapf.riccati.select import METHODS, make_solver

from . import test_carex as carex
from .test_riccati import random_stabilizable

TARGET = 1e-6
"""Largest forward error (see the module docstring) of an accepted K."""
REF_TOL = 1e-18
"""Relative size of the last Newton correction at which the reference counts as converged."""
ESTIMATE_FACTOR = 20.0
"""An accepted K's error is at most this times its reported ``forward_error`` (or 1e-12); measured at most 6.1."""
MP_MAX_N = 5
"""Largest n solved entirely in mpmath (the Kronecker system has n^2 unknowns)."""
EPS = float(np.finfo(np.float64).eps)

Problem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    with single_blas_thread():
        yield


# ---- double-double arithmetic -------------------------------------------------------------------
# A double-double number is a pair (hi, lo) of float64 arrays with |lo| <= ulp(hi) / 2.

DD = tuple[np.ndarray, np.ndarray]


def _two_sum(a: np.ndarray, b: np.ndarray) -> DD:
    """a + b = s + e exactly (Knuth)."""
    s = a + b
    v = s - a
    return s, (a - (s - v)) + (b - v)


def _slices(X: np.ndarray, bits: int, pieces: int, axis: int) -> list[np.ndarray]:
    """X = sum of the slices + a remainder below 2^-(pieces * bits) of each row's (axis=1) or column's maximum.

    Each slice holds, per row (column), integers of at most ``bits`` bits times one power of two,
    so that products of slices summed over a dimension of q terms are exact when
    2 bits + log2(q) <= 53 (the error-free matrix product of Ozaki, Ogita, Oishi and Rump).
    """
    out = []
    rest = X.copy()
    for _ in range(pieces):
        mu = np.max(np.abs(rest), axis=axis, keepdims=True)
        exponent = np.ceil(np.log2(np.where(mu > 0, mu, 1.0)))
        sigma = np.where(mu > 0, np.ldexp(0.75, (exponent + 54 - bits).astype(int)), 0.0)
        top = (rest + sigma) - sigma
        out.append(top)
        rest = rest - top
    return out


def exact_dot(X: np.ndarray, Y: np.ndarray, pieces: int = 4) -> DD:
    """X @ Y in double-double, accurate to about 2^-(pieces * bits) |X| |Y| (bits = (53 - log2 q) // 2)."""
    q = X.shape[1]
    bits = (53 - max(1, math.ceil(math.log2(max(q, 2))))) // 2
    xs = _slices(X, bits, pieces, axis=1)
    ys = _slices(Y, bits, pieces, axis=0)
    hi = np.zeros((X.shape[0], Y.shape[1]))
    lo = np.zeros_like(hi)
    for total in range(pieces):
        for i in range(total + 1):
            hi, e = _two_sum(hi, xs[i] @ ys[total - i])
            lo += e
    return _two_sum(hi, lo)


def dd_dot(X: DD | np.ndarray, Y: DD | np.ndarray) -> DD:
    """Product of double-double (or float64) matrices; the lo x lo term is below the precision."""
    Xh, Xl = X if isinstance(X, tuple) else (X, None)
    Yh, Yl = Y if isinstance(Y, tuple) else (Y, None)
    hi, lo = exact_dot(Xh, Yh)
    if Xl is not None:
        lo = lo + Xl @ Yh
    if Yl is not None:
        lo = lo + Xh @ Yl
    return _two_sum(hi, lo)


def dd_add(X: DD, Y: DD) -> DD:
    hi, e = _two_sum(X[0], Y[0])
    return _two_sum(hi, e + X[1] + Y[1])


def _dd(X: np.ndarray) -> DD:
    return np.asarray(X, dtype=np.float64), np.zeros(np.shape(X))


def _neg(X: DD) -> DD:
    return -X[0], -X[1]


def _sym(X: DD) -> DD:
    return 0.5 * (X[0] + X[0].T), 0.5 * (X[1] + X[1].T)


def dd_S(B: np.ndarray, R: np.ndarray) -> DD:
    """S = B R^-1 B^T in double-double: R^-1 B^T by iterative refinement with exact residuals."""
    X = _dd(np.linalg.solve(R, B.T))
    for _ in range(8):
        r = dd_add(_dd(B.T), _neg(dd_dot(R, X)))
        step = np.linalg.solve(R, r[0] + r[1])
        X = dd_add(X, _dd(step))
        if not np.any(step) or np.abs(step).max() <= 1e-33 * max(np.abs(X[0]).max(), 1e-300):
            break
    return _sym(dd_dot(B, X))


def dd_residual(A: np.ndarray, S: DD, Q: np.ndarray, K: DD) -> DD:
    """A^T K + K A - K S K + Q in double-double."""
    KA = dd_dot(K, A)
    KSK = dd_dot(K, dd_dot(S, K))
    return dd_add(dd_add(KA, (KA[0].T, KA[1].T)), dd_add(_neg(KSK), _dd(Q)))


def balanced_lyapunov(A_cl: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Solve A_cl^T X + X A_cl = -M in float64 on the balanced closed loop (Schur + dtrsyl)."""
    _, (d, _) = sla.matrix_balance(A_cl, permute=False, separate=True)
    dd = np.outer(d, d)
    T, U = sla.schur(A_cl * (d[None, :] / d[:, None]), output="real")
    Y, scale, _ = sla.lapack.dtrsyl(T, T, U.T @ (M * dd) @ U, trana="T", tranb="N", isgn=1)
    X = -(U @ Y @ U.T) / scale / dd
    return 0.5 * (X + X.T)


# ---- the references -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Reference:
    K: np.ndarray
    last_correction: float  # relative size of the last Newton correction (the reference's accuracy)
    engine: str
    seconds: float

    @property
    def converged(self) -> bool:
        return self.last_correction <= REF_TOL


def dd_reference(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, K0: np.ndarray, max_iter: int = 30) -> tuple[np.ndarray, float]:
    """Newton's method with double-double residuals and balanced float64 Lyapunov corrections."""
    S = dd_S(B, R)
    S_hi = S[0] + S[1]
    K = _dd(0.5 * (K0 + K0.T))
    last, previous = np.inf, np.inf
    for _ in range(max_iter):
        res = dd_residual(A, S, Q, K)
        step = balanced_lyapunov(A - S_hi @ K[0], res[0] + res[1])
        K = _sym(dd_add(K, _dd(step)))
        norm_K = float(np.linalg.norm(K[0]))
        last = float(np.linalg.norm(step)) / norm_K if norm_K > 0 else float(np.linalg.norm(step))
        if last <= REF_TOL or not np.isfinite(last) or last > 0.5 * previous:
            break
        previous = last
    return K[0] + K[1], last


def mp_reference(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, K0: np.ndarray, max_iter: int = 40) -> tuple[np.ndarray, float]:
    """Newton-Kleinman in mpmath at 50 digits, Lyapunov equations in Kronecker form."""
    with mpmath.workdps(50):
        n = A.shape[0]
        mA, mB, mQ, mR = (mpmath.matrix(M.tolist()) for M in (A, B, Q, R))
        S = mB * mpmath.inverse(mR) * mB.T
        K = mpmath.matrix((0.5 * (K0 + K0.T)).tolist())
        last = mpmath.inf
        for _ in range(max_iter):
            res = mA.T * K + K * mA - K * S * K + mQ
            A_cl = mA - S * K
            # vec(A_cl^T X + X A_cl) = (I kron A_cl^T + A_cl^T kron I) vec(X), column-major vec
            L = mpmath.matrix(n * n, n * n)
            for j in range(n):
                for i in range(n):
                    row = i + n * j
                    for k in range(n):
                        L[row, k + n * j] += A_cl[k, i]  # (A_cl^T X)_ij = sum_k A_cl[k, i] X[k, j]
                        L[row, i + n * k] += A_cl[k, j]  # (X A_cl)_ij = sum_k X[i, k] A_cl[k, j]
            rhs = mpmath.matrix([-res[i, j] for j in range(n) for i in range(n)])
            x = mpmath.lu_solve(L, rhs)
            step = mpmath.matrix(n, n)
            for j in range(n):
                for i in range(n):
                    step[i, j] = x[i + n * j]
            step = (step + step.T) / 2
            K = K + step
            norm_K = mpmath.mnorm(K, "f")
            last = mpmath.mnorm(step, "f") / norm_K if norm_K > 0 else mpmath.mnorm(step, "f")
            if last <= mpmath.mpf(10) ** -40:
                break
        return np.array(K.tolist(), dtype=np.float64), float(last)


def reference(A: object, B: object, Q: object, R: object, K0: np.ndarray | None = None, engine: str | None = None) -> Reference:
    """High-precision stabilizing solution, started from ``K0`` (default SciPy's answer)."""
    A, B, Q, R = (np.atleast_2d(np.asarray(M, dtype=np.float64)) for M in (A, B, Q, R))
    started = time.perf_counter()
    if K0 is None:
        K0 = _scipy_raw(A, B, Q, R)
    engine = engine or ("mpmath" if A.shape[0] <= MP_MAX_N else "double-double")
    K, last = (mp_reference if engine == "mpmath" else dd_reference)(A, B, Q, R, K0)
    return Reference(K, last, engine, time.perf_counter() - started)


_SCIPY_CACHE: dict[bytes, np.ndarray] = {}
_SOLVE_CARE = sla.solve_continuous_are


def _key(*arrays: np.ndarray) -> bytes:
    return b"".join(np.ascontiguousarray(a, dtype=np.float64).tobytes() + str(np.shape(a)).encode() for a in arrays)


def _scipy_raw(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """SciPy's answer, memoized (CAREX #20 takes 7 s; the scipy path of the test reuses it)."""
    key = _key(A, B, Q, R)
    if key not in _SCIPY_CACHE:
        _SCIPY_CACHE[key] = _SOLVE_CARE(A, B, Q, R)
    return _SCIPY_CACHE[key].copy()


def forward_error(K: np.ndarray, ref: np.ndarray, A: np.ndarray, B: np.ndarray, R: np.ndarray) -> float:
    """||K - K_ref||_F / max(||K_ref||_F, eps ||A||_F / ||S||_F) (module docstring)."""
    S = B @ np.linalg.solve(R, B.T)
    norm_S = float(np.linalg.norm(S))
    floor = EPS * float(np.linalg.norm(A)) / norm_S if norm_S > 0 else 0.0
    denominator = max(float(np.linalg.norm(ref)), floor)
    diff = float(np.linalg.norm(K - ref))
    return diff / denominator if denominator > 0 else (0.0 if diff == 0 else math.inf)


# ---- the problems -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    label: str
    build: Callable[[], Problem]
    big: bool = False  # CAREX #20: the fast paths are skipped (as in test_carex), the scipy path runs once


def _carex(number: int) -> Problem:
    A, B, Q, R = carex.scipy_case(number)
    return tuple(np.atleast_2d(np.asarray(M, dtype=np.float64)) for M in (A, B, Q, R))  # type: ignore[return-value]


def _exact(case: carex.ExactCase) -> Problem:
    return tuple(np.atleast_2d(np.asarray(M, dtype=np.float64)) for M in case.build()[:4])  # type: ignore[return-value]


def zero_solution() -> Problem:
    """Q = 0 with A stable: K = 0."""
    return np.array([[-1.0, 2.0], [0.0, -3.0]]), np.array([[1.0], [1.0]]), np.zeros((2, 2)), np.eye(1)


def zero_block() -> Problem:
    """x1' = u, x2' = x1 - x2, Q = diag(1, 0): the cost ignores x2, so K = diag(1, 0) (one coupled block)."""
    return np.array([[0.0, 0.0], [1.0, -1.0]]), np.array([[1.0], [0.0]]), np.diag([1.0, 0.0]), np.eye(1)


def zero_input_block() -> Problem:
    """A block without input and without weight: K = diag(K_1, 0) with blocks detected."""
    A = np.diag([0.0, 1.0, -2.0])
    A[0, 1] = 1.0
    B = np.array([[0.0], [1.0], [0.0]])
    return A, B, np.diag([1.0, 1.0, 0.0]), np.eye(1)


def random_case(seed: int, n: int, m: int, spread: float = 0.0) -> Problem:
    """``tests.test_riccati.random_stabilizable``; ``spread`` > 0 rescales the states by 10^U(-spread, spread) (badly scaled)."""
    rng = np.random.default_rng(seed)
    A, B, Q, R = random_stabilizable(rng, n, m)
    if spread:
        d = 10.0 ** rng.uniform(-spread, spread, size=n)
        A, B, Q = A * (d[:, None] / d[None, :]), B * d[:, None], Q / np.outer(d, d)
    return A, B, Q, R


CASES = [
    *(Case(f"carex #{k}", lambda k=k: _carex(k), big=k == 20) for k in range(1, 21)),
    *(Case(c.label, lambda c=c: _exact(c)) for c in carex.EXACT_CASES),
    Case("zero solution (Q = 0, A stable)", zero_solution),
    Case("zero block (cost ignores x2)", zero_block),
    Case("zero input block", zero_input_block),
    *(Case(f"random n={n} m={m} seed={s}", lambda s=s, n=n, m=m: random_case(s, n, m)) for s in range(3) for n, m in ((2, 1), (4, 2), (12, 6))),
    *(Case(f"random badly scaled n={n} seed={s}", lambda s=s, n=n: random_case(100 + s, n, 2, spread=3.0)) for s in range(3) for n in (4, 8)),
]
BY_LABEL = {c.label: c for c in CASES}

PATHS: dict[str, Callable[[], object]] = {
    **{m: (lambda m=m: make_solver(m)) for m in METHODS},
    "auto, pure": lambda: FastCareSolver(compiled=False),
    "auto, cold": lambda: FastCareSolver(warm=False),
}
"""Every solver path: the selectable methods, and the fast solver without compiled kernels and without warm start."""
CALLS = ("cold", "warm")


def nearby(problem: Problem, seed: int = 1, size: float = 1e-5) -> Problem:
    """The problem with A's nonzero entries perturbed by about ``size`` relative (the previous control step)."""
    A, B, Q, R = problem
    rng = np.random.default_rng(seed)
    return A * (1.0 + size * rng.standard_normal(A.shape)), B, Q, R


@dataclass(frozen=True)
class Outcome:
    accepted: bool
    reason: str  # "" when accepted
    K: np.ndarray | None
    iterations: int
    estimate: float


def run(path: str, call: str, problem: Problem, warm_from: Problem | None = None) -> Outcome:
    """Solve ``problem`` on ``path``; ``call = "warm"``: the solver first solves ``warm_from`` (default: a nearby problem)."""
    solver = PATHS[path]()
    if call == "warm":
        try:
            solver.solve(*(warm_from if warm_from is not None else nearby(problem)))  # type: ignore[attr-defined]
        except RiccatiError:
            pass
    try:
        res = solver.solve(*problem)  # type: ignore[attr-defined]
    except RiccatiError as err:
        return Outcome(False, err.reason.name, None, 0, math.nan)
    return Outcome(True, "", res.K, res.iterations, getattr(res, "forward_error", math.nan))


_REFERENCES: dict[str, Reference] = {}


def reference_for(label: str) -> Reference:
    """The cached reference of a case (computed on first use)."""
    if label not in _REFERENCES:
        _REFERENCES[label] = reference(*BY_LABEL[label].build())
    return _REFERENCES[label]


@pytest.fixture
def scipy_memoized(monkeypatch: pytest.MonkeyPatch) -> None:
    """SciPy's CARE memoized for the scipy path (the same float64 inputs give the same output): CAREX #20 runs once."""
    monkeypatch.setattr(sla, "solve_continuous_are", lambda A, B, Q, R, *a, **k: _scipy_raw(A, B, Q, R))


def _paths_and_calls(case: Case) -> list[tuple[str, str]]:
    if case.big:  # 421 states: the scipy path only (as in test_carex); it keeps no state, so warm = cold
        return [("scipy", "cold")]
    return [(p, c) for p in PATHS for c in CALLS]


# ---- the tests ----------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.label)
def test_every_accepted_solution_is_accurate(case, scipy_memoized):
    problem = case.build()
    failures = []
    for path, call in _paths_and_calls(case):
        got = run(path, call, problem)
        if not got.accepted:
            assert got.reason, f"{path}/{call}: rejected without a reason"
            continue
        ref = reference_for(case.label)
        assert ref.converged, f"reference did not converge ({ref.engine}, last correction {ref.last_correction:.1e})"
        error = forward_error(got.K, ref.K, problem[0], problem[1], problem[3])
        # the reported estimate describes the error too (measured: at most 6.1 times it, or round-off)
        described = math.isnan(got.estimate) or error <= max(ESTIMATE_FACTOR * got.estimate, 1e-12)  # nan: no estimate reported
        if not (error <= TARGET and described):
            failures.append(f"{path}/{call}: error {error:.2e} (estimate {got.estimate:.1e}, {got.iterations} iterations)")
    assert not failures, "; ".join(failures)


def test_carex_13_fast_path_is_accurate():
    # Residual 8.9e-18, K off by 3.9e-4 before: the unbalanced Hamiltonian Schur start.
    problem = _carex(13)
    ref = reference_for("carex #13")
    for path in ("auto", "auto, pure", "auto, cold"):
        got = run(path, "cold", problem)
        assert got.accepted, got.reason
        assert forward_error(got.K, ref.K, problem[0], problem[1], problem[3]) <= TARGET, path


def test_a_warm_start_with_a_tiny_residual_is_refined_not_returned():
    # CAREX #6 after solving the problem with A perturbed by 1e-5 relative (a control step): the
    # warm start has a residual below 1e-12 and was returned after zero iterations, 1.6e-5 off.
    problem = _carex(6)
    ref = reference_for("carex #6")
    for path in ("auto", "auto, pure"):
        got = run(path, "warm", problem, warm_from=nearby(problem, seed=0))
        assert got.accepted, got.reason
        assert forward_error(got.K, ref.K, problem[0], problem[1], problem[3]) <= TARGET, path
        assert got.iterations >= 1, path


def test_scipy_answer_to_carex_20_is_refined(scipy_memoized):
    # The guarantee: the accepted K is within TARGET (and certified), whatever SciPy returned.
    problem = _carex(20)
    ref = reference_for("carex #20")
    assert ref.converged
    res = ScipyCareSolver().solve(*problem)
    carex.assert_certified(*problem, res.K, res.gain)  # residual, symmetry, PSD, gain, stability (as test_carex)
    assert forward_error(res.K, ref.K, problem[0], problem[1], problem[3]) <= TARGET
    assert res.forward_error <= ScipyCareSolver().checks.accuracy_tol
    # That this shows a refinement depends on SciPy's own K, whose error is its LAPACK's and BLAS's
    # rounding (residual 3.8e-15 either way; 7.3e-6 off with AVX-512 kernels, 3.3e-6 without):
    # only an error above TARGET makes the check informative.
    raw = forward_error(_scipy_raw(*problem), ref.K, problem[0], problem[1], problem[3])
    if raw <= TARGET:
        pytest.skip(f"SciPy's own K for CAREX #20 is already within the target here ({raw:.1e} <= {TARGET:.0e}): no refinement to see")


@pytest.mark.parametrize("build", [zero_solution, zero_block, zero_input_block], ids=lambda b: b.__name__)
def test_zero_solutions_and_zero_blocks_are_accepted(build):
    problem = build()
    ref = reference(*problem)
    if build is zero_solution:
        assert np.abs(ref.K).max() == 0.0
    for path in PATHS:
        for call in CALLS:
            got = run(path, call, problem)
            assert got.accepted, f"{path}/{call}: {got.reason}"
            assert forward_error(got.K, ref.K, problem[0], problem[1], problem[3]) <= TARGET, f"{path}/{call}"


def test_an_unreachable_tolerance_is_rejected_as_inaccurate():
    from sdreapf.errors import RiccatiFailure
    from sdreapf.riccati.core import RiccatiChecks

    problem = carex.integrator_chain(21)[:4]  # K's estimate stalls near 1e-9 (rounding), above 1e-13
    for path in ("scipy", "auto, pure"):
        solver = ScipyCareSolver(RiccatiChecks(accuracy_tol=1e-13)) if path == "scipy" else FastCareSolver(RiccatiChecks(accuracy_tol=1e-13), compiled=False)
        with pytest.raises(RiccatiError) as info:
            solver.solve(*problem)
        assert info.value.reason is RiccatiFailure.INACCURATE, str(info.value)
        assert "forward-error estimate" in info.value.detail


@pytest.mark.parametrize("case", [c for c in carex.EXACT_CASES if c.expected is None and not c.gain_only], ids=lambda c: c.label)
def test_reference_matches_the_exact_solutions(case):
    A, B, Q, R, X = case.build()
    for engine in ("mpmath", "double-double"):
        if engine == "mpmath" and A.shape[0] > MP_MAX_N:
            continue
        ref = reference(A, B, Q, R, engine=engine)
        assert ref.converged, engine
        # the formula is evaluated in float64: agreement to its own rounding
        assert np.linalg.norm(ref.K - X) / np.linalg.norm(X) <= 1e-13, engine


@pytest.mark.parametrize("number", [3, 8, 12, 13])
def test_reference_engines_agree(number):
    problem = _carex(number)
    a, b = reference(*problem, engine="mpmath"), reference(*problem, engine="double-double")
    assert a.converged and b.converged
    assert np.linalg.norm(a.K - b.K) / np.linalg.norm(a.K) <= 1e-15


# ---- the table of docs/reliability.md -----------------------------------------------------------


def table() -> list[str]:
    """Per case group, path and call: accurate / rejected / inaccurate-accepted (and the largest error)."""
    groups = {"SciPy's 20 CAREX cases": [c for c in CASES if c.label.startswith("carex")]}
    groups["exact-solution families (27)"] = [BY_LABEL[c.label] for c in carex.EXACT_CASES]
    groups["zero solution / zero blocks (3)"] = [c for c in CASES if c.label.startswith("zero")]
    groups["random stabilizable (15)"] = [c for c in CASES if c.label.startswith("random")]
    lines = [
        "| problems | path | call | accurate | rejected | inaccurate-accepted | largest error of an accepted K |",
        "|---|---|---|---|---|---|---|",
    ]
    sla.solve_continuous_are = lambda A, B, Q, R, *a, **k: _scipy_raw(A, B, Q, R)  # as the scipy_memoized fixture
    try:
        for group, cases in groups.items():
            for path in PATHS:
                for call in CALLS:
                    counts = {"accurate": 0, "rejected": 0, "wrong": 0, "skipped": 0}
                    worst = 0.0
                    for case in cases:
                        if case.big and path != "scipy":
                            counts["skipped"] += 1
                            continue
                        problem = case.build()
                        got = run(path, "cold" if case.big else call, problem)  # the scipy path keeps no state
                        if not got.accepted:
                            counts["rejected"] += 1
                            continue
                        error = forward_error(got.K, reference_for(case.label).K, problem[0], problem[1], problem[3])
                        worst = max(worst, error)
                        counts["accurate" if error <= TARGET else "wrong"] += 1
                    skipped = f" ({counts['skipped']} skipped)" if counts["skipped"] else ""
                    lines.append(f"| {group} | {path} | {call} | {counts['accurate']}{skipped} | {counts['rejected']} | {counts['wrong']} | {worst:.1e} |")
    finally:
        sla.solve_continuous_are = _SOLVE_CARE
    return lines


def main() -> None:
    with single_blas_thread():
        for line in table():
            print(line, flush=True)


if __name__ == "__main__":
    main()
