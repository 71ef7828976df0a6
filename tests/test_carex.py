"""CAREX benchmark: every case is solved to the normalized residual with a stable closed loop,
or rejected with the reason that applies; none returns a wrong answer silently.

Three sets:

* the 20 continuous-time CAREX cases of SciPy's own test suite (``scipy/linalg/tests``): 15 are
  written out there and copied below with SciPy's numbering (``carex #k``); 5 are loaded from the
  ``carex_*.npz`` files of the installed scipy (skipped cleanly when the wheel has no tests);
* parameter families with known exact solutions, built from their formulas (CAREX 1.1, 1.2 and
  the families behind SciPy's cases #7, #9, #10, #11 = CAREX 2.5, #12 = CAREX 2.6, #16, #17),
  where an accepted answer is also compared with the exact one;
* the silent failures measured on plain SciPy (reliability notes), each of which must now be a
  typed rejection.

"Wrong" means an accepted K (or gain) whose relative error ||K - X||_F / ||X||_F exceeds
``WRONG``. Every accepted K has passed the forward-error check of ``riccati.accept`` (Newton
corrections until the estimated error is at most ``accuracy_tol``): SciPy's answer to CAREX 2.6
at eps = 1e6, off by 2.5e-4 with residual 1.8e-4, is refined to 1e-15 and accepted. The errors
against a high-precision reference, on every path, cold and warm, are the subject of
``tests/test_accuracy.py``; here the largest measured error against a formula is 9e-9 (the
21-integrator chain, whose gain spans 1 to 3e4: conditioning, not a solver error).

Every test runs for every solver path (``sdreapf.riccati.select.METHODS``: the SciPy reference and the
fast warm-started solver of the control loop). Where the paths legitimately differ, the table
says so (``BY_METHOD``).

``python -m tests.test_carex`` prints the per-case tables of docs/reliability.md.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import scipy
import scipy.linalg as sla

from sdreapf.blas import single_blas_thread
from sdreapf.errors import RiccatiError, RiccatiFailure
from sdreapf.riccati.core import RiccatiChecks, checked_problem
from sdreapf.riccati.select import METHODS, make_solver

WRONG = 1e-6
CHECKS = RiccatiChecks()
DATA_DIR = Path(os.path.dirname(scipy.__file__)) / "linalg" / "tests" / "data"
AXIS = RiccatiFailure.HAMILTONIAN_AXIS_EIGENVALUES

Problem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _npz(number: int) -> Problem:
    path = DATA_DIR / f"carex_{number}_data.npz"
    if not path.is_file():
        pytest.skip(f"{path} not shipped with this scipy")
    with np.load(path) as data:
        return data["A"], data["B"], data["Q"], data["R"]


_V3 = np.array([[1.0, -2.0, -2.0], [-2.0, 1.0, -2.0], [-2.0, -2.0, 1.0]])


@pytest.fixture(autouse=True)
def _one_blas_thread():
    # As in the control loop: multithreaded OpenBLAS is 3-5x slower on these sizes (case #20: 421 states).
    with single_blas_thread():
        yield


def _inline(number: int) -> Problem:
    bd = sla.block_diag
    cases: dict[int, Callable[[], tuple[object, object, object, object]]] = {
        1: lambda: (np.diag([1.0], 1), [[0], [1]], bd(1.0, 2.0), 1),
        2: lambda: ([[4, 3], [-4.5, -3.5]], [[1], [-1]], [[9, 6], [6, 4.0]], 1),
        3: lambda: (
            [[0, 1, 0, 0], [0, -1.89, 0.39, -5.53], [0, -0.034, -2.98, 2.43], [0.034, -0.0011, -0.99, -0.21]],
            [[0, 0], [0.36, -1.6], [-0.95, -0.032], [0.03, 0]],
            [[2.313, 2.727, 0.688, 0.023], [2.727, 4.271, 1.148, 0.323], [0.688, 1.148, 0.313, 0.102], [0.023, 0.323, 0.102, 0.083]],
            np.eye(2),
        ),
        4: lambda: (
            [
                [-0.991, 0.529, 0, 0, 0, 0, 0, 0],
                [0.522, -1.051, 0.596, 0, 0, 0, 0, 0],
                [0, 0.522, -1.118, 0.596, 0, 0, 0, 0],
                [0, 0, 0.522, -1.548, 0.718, 0, 0, 0],
                [0, 0, 0, 0.922, -1.64, 0.799, 0, 0],
                [0, 0, 0, 0, 0.922, -1.721, 0.901, 0],
                [0, 0, 0, 0, 0, 0.922, -1.823, 1.021],
                [0, 0, 0, 0, 0, 0, 0.922, -1.943],
            ],
            np.array([[3.84, 4.00, 37.60, 3.08, 2.36, 2.88, 3.08, 3.00], [-2.88, -3.04, -2.80, -2.32, -3.32, -3.82, -4.12, -3.96]]).T * 0.001,
            [
                [1.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.1],
                [0.0, 1.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                [0.5, 0.1, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.5, 0.0, 0.0, 0.1, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0],
                [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1],
            ],
            np.eye(2),
        ),
        5: lambda: (
            [
                [-4.019, 5.120, 0.0, 0.0, -2.082, 0.0, 0.0, 0.0, 0.870],
                [-0.346, 0.986, 0.0, 0.0, -2.340, 0.0, 0.0, 0.0, 0.970],
                [-7.909, 15.407, -4.069, 0.0, -6.450, 0.0, 0.0, 0.0, 2.680],
                [-21.816, 35.606, -0.339, -3.870, -17.800, 0.0, 0.0, 0.0, 7.390],
                [-60.196, 98.188, -7.907, 0.340, -53.008, 0.0, 0.0, 0.0, 20.400],
                [0, 0, 0, 0, 94.000, -147.200, 0.0, 53.200, 0.0],
                [0, 0, 0, 0, 0, 94.000, -147.200, 0, 0],
                [0, 0, 0, 0, 0, 12.800, 0.000, -31.600, 0],
                [0, 0, 0, 0, 12.800, 0.000, 0.000, 18.800, -31.600],
            ],
            [
                [0.010, -0.011, -0.151],
                [0.003, -0.021, 0.000],
                [0.009, -0.059, 0.000],
                [0.024, -0.162, 0.000],
                [0.068, -0.445, 0.000],
                [0, 0, 0],
                [0, 0, 0],
                [0, 0, 0],
                [0, 0, 0],
            ],
            np.eye(9),
            np.eye(3),
        ),
        7: lambda: ([[1, 0], [0, -2.0]], [[1e-6], [0]], np.ones((2, 2)), 1.0),
        8: lambda: (bd(-0.1, -0.02), [[0.100, 0.000], [0.001, 0.010]], [[100, 1000], [1000, 10000]], np.ones((2, 2)) + bd(1e-6, 0)),
        9: lambda: ([[0, 1e6], [0, 0]], [[0], [1.0]], np.eye(2), 1.0),
        10: lambda: ([[1.0000001, 1], [1.0, 1.0000001]], np.eye(2), np.eye(2), np.eye(2)),
        11: lambda: ([[3, 1.0], [4, 2]], [[1], [1]], [[-11, -5], [-5, -2.0]], 1.0),
        12: lambda: (
            np.array([[7000000.0, 2000000.0, -0.0], [2000000.0, 6000000.0, -2000000.0], [0.0, -2000000.0, 5000000.0]]) / 3,
            np.eye(3),
            _V3 @ np.diag([1e-6, 1, 1e6]) @ _V3 / 9,
            np.eye(3) * 1e6,
        ),
        13: lambda: ([[0, 0.4, 0, 0], [0, 0, 0.345, 0], [0, -0.524e6, -0.465e6, 0.262e6], [0, 0, 0, -1e6]], [[0], [0], [0], [1e6]], np.diag([1, 0, 1, 0]), 1.0),
        14: lambda: ([[-1e-6, 1, 0, 0], [-1, -1e-6, 0, 0], [0, 0, 1e-6, 1], [0, 0, -1, 1e-6]], np.ones((4, 1)), np.ones((4, 4)), 1.0),
        16: lambda: (np.eye(64, k=-1) - 2.0 * np.eye(64) + np.rot90(bd(1, np.zeros((62, 62)), 1)) + np.eye(64, k=1), np.eye(64), np.eye(64), np.eye(64)),
        17: lambda: (np.diag(np.ones(20), 1), np.flipud(np.eye(21, 1)), np.eye(21, 1) @ np.eye(21, 1).T, 1),
    }
    A, B, Q, R = cases[number]()
    return np.asarray(A), np.asarray(B), np.asarray(Q), np.atleast_2d(np.asarray(R))


FROM_FILE = (6, 15, 18, 19, 20)

# Expected outcome per SciPy case number; None = solved. Each rejection is explained by theory,
# not by what the solver happened to do (see test_rejections_are_justified).
EXPECTED: dict[int, frozenset[RiccatiFailure] | None] = {k: None for k in range(1, 21)}
EXPECTED[4] = frozenset({RiccatiFailure.SOLUTION_NOT_PSD})  # published Q indefinite: the stabilizing K is indefinite
EXPECTED[11] = frozenset({AXIS})  # CAREX 2.5 at eps = 0: Hamiltonian eigenvalues exactly on the axis (+-i)
EXPECTED[14] = frozenset({AXIS, RiccatiFailure.CLOSED_LOOP_UNSTABLE})  # Hamiltonian eigenvalues at +-5e-13 +- i
BY_METHOD: dict[tuple[str, int | str], frozenset[RiccatiFailure] | None] = {
    # The fast path discards non-PSD candidates and tries its next method; it reports that all
    # failed rather than why. Still a rejection, never the indefinite K.
    ("auto", 4): frozenset({RiccatiFailure.SOLVER_FAILED}),
}


def expected_for(method: str, key: int | str, default: frozenset[RiccatiFailure] | None) -> frozenset[RiccatiFailure] | None:
    """Expected rejection reasons (None: solved) of case ``key`` on solver path ``method``."""
    return BY_METHOD.get((method, key), default)


def scipy_case(number: int) -> Problem:
    """The SciPy CAREX case ``carex #number`` with the dtypes SciPy stores (case 19: uint8 Q, R)."""
    return _npz(number) if number in FROM_FILE else _inline(number)


def residual_of(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, K: np.ndarray) -> float:
    """Normalized residual recomputed here, independently of sdreapf.riccati.core."""
    G = B @ sla.solve(R, B.T, assume_a="pos")
    res = A.T @ K + K @ A - K @ G @ K + Q
    fro = np.linalg.norm
    return float(fro(res) / (fro(Q) + 2 * fro(A) * fro(K) + fro(K) ** 2 * fro(G)))


def assert_certified(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, K: np.ndarray, gain: np.ndarray) -> None:
    """What an accepted solution must be, checked from scratch."""
    A, B, Q, R = (np.asarray(M, dtype=np.float64) for M in (A, B, Q, R))
    assert residual_of(A, B, Q, R, K) <= CHECKS.residual_tol
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-14 * np.abs(K).max())
    eigs = np.linalg.eigvalsh(K)
    assert eigs[0] >= -CHECKS.psd_tol * abs(eigs[-1])
    # cond(R) reaches 4e6 (#8), so the two ways of forming R^-1 B^T K agree to about cond(R) eps.
    np.testing.assert_allclose(gain, sla.solve(R, B.T @ K), rtol=1e-8, atol=1e-12 * np.abs(gain).max())
    assert np.linalg.eigvals(A - B @ gain).real.max() < -CHECKS.stability_margin


def outcome(method: str, A: object, B: object, Q: object, R: object) -> tuple[str, float | None, float | None, str]:
    """Run the checked solver: ("solved" | reason name, residual, abscissa, detail)."""
    try:
        res = make_solver(method).solve(A, B, Q, R)  # type: ignore[arg-type]
    except RiccatiError as err:
        return err.reason.name, None, None, err.detail
    return "solved", res.residual, res.spectral_abscissa, ""


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("number", range(1, 21))
def test_scipy_carex_case(number, method):
    if number == 20:
        pytest.skip("421 states, 7 s a SciPy solve: checked on the scipy path by test_accuracy.py::test_scipy_answer_to_carex_20_is_refined")
    A, B, Q, R = scipy_case(number)
    expected = expected_for(method, number, EXPECTED[number])
    if expected is None:
        res = make_solver(method).solve(A, B, Q, R)
        assert res.K.dtype == np.float64
        assert_certified(A, B, Q, R, res.K, res.gain)
        if number == 12:  # SciPy's K is off by 2.5e-4, refined by accept: compare with the exact CAREX 2.6 solution
            X = carex_2_6(1e6)[4]
            assert np.linalg.norm(res.K - X) / np.linalg.norm(X) <= WRONG
    else:
        with pytest.raises(RiccatiError) as info:
            make_solver(method).solve(A, B, Q, R)
        assert info.value.reason in expected, str(info.value)


@pytest.mark.parametrize("method", METHODS)
def test_case_19_integer_weights_are_cast_not_wrapped(method):
    A, B, Q, R = scipy_case(19)
    assert Q.dtype == np.uint8 and R.dtype == np.uint8  # what makes plain SciPy fail on it
    res = make_solver(method).solve(A, B, Q, R)
    assert_certified(A, B, Q, R, res.K, res.gain)


def _hamiltonian_axis_distance_abs(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> float:
    A, B, Q, R = checked_problem(A, B, Q, R)
    G = B @ np.linalg.solve(R, B.T)
    return float(np.abs(np.linalg.eigvals(np.block([[A, -G], [-Q, -A.T]])).real).min())


def test_rejections_are_justified():
    # #4: the published Q is indefinite and the stabilizing solution (tiny residual) is indefinite.
    A, B, Q, R = scipy_case(4)
    assert np.linalg.eigvalsh(Q).min() < -0.1
    K = sla.solve_continuous_are(A, B, Q, R)
    assert residual_of(A, B, Q, R, K) < 1e-12 and np.linalg.eigvalsh(K).min() < -0.01
    # #11 and #14: Hamiltonian eigenvalues on (or 5e-13 from) the imaginary axis: no closed loop
    # with a usable margin exists, whatever the solver.
    for number in (11, 14):
        assert _hamiltonian_axis_distance_abs(*scipy_case(number)) < 1e-6


def test_case_12_is_accepted_refined_when_scipy_answer_is_off():
    # #12 is CAREX 2.6 at eps = 1e6: with its exact solution, the accepted K is within WRONG (the
    # guarantee). Whether that shows a refinement depends on SciPy's own K, whose error is its
    # LAPACK's rounding (measured 2.5e-4 here): only an error above WRONG makes it informative.
    A, B, Q, R, X = carex_2_6(1e6)
    np.testing.assert_allclose(A, scipy_case(12)[0], rtol=1e-14, atol=1e-8)
    res = make_solver("scipy").solve(A, B, Q, R)
    assert_certified(A, B, Q, R, res.K, res.gain)
    assert np.linalg.norm(res.K - X) / np.linalg.norm(X) <= WRONG
    raw = np.linalg.norm(sla.solve_continuous_are(A, B, Q, R) - X) / np.linalg.norm(X)
    if raw <= WRONG:
        pytest.skip(f"SciPy's own K for #12 is already within {WRONG:.0e} of the exact solution here ({raw:.1e}): no refinement to see")


# ---- families with exact solutions -------------------------------------------------------------


def carex_1_1() -> tuple[np.ndarray, ...]:
    """CAREX 1.1 (SciPy #1): X = [[2, 1], [1, 2]]."""
    return np.diag([1.0], 1), np.array([[0.0], [1.0]]), np.diag([1.0, 2.0]), np.eye(1), np.array([[2.0, 1.0], [1.0, 2.0]])


def carex_1_2() -> tuple[np.ndarray, ...]:
    """CAREX 1.2 (SciPy #2): X = (1 + sqrt 2) Q."""
    Q = np.array([[9.0, 6.0], [6.0, 4.0]])
    return np.array([[4.0, 3.0], [-4.5, -3.5]]), np.array([[1.0], [-1.0]]), Q, np.eye(1), (1 + math.sqrt(2)) * Q


def family_7(eps: float) -> tuple[np.ndarray, ...]:
    """SciPy #7 is eps = 1e-6. Entry-wise: 2x11 - eps^2 x11^2 + 1 = 0, -x12 - eps^2 x11 x12 + 1 = 0, -4x22 - eps^2 x12^2 + 1 = 0."""
    x11 = (1 + math.sqrt(1 + eps**2)) / eps**2
    x12 = 1 / (2 + math.sqrt(1 + eps**2))
    x22 = (1 - eps**2 * x12**2) / 4
    return np.diag([1.0, -2.0]), np.array([[eps], [0.0]]), np.ones((2, 2)), np.eye(1), np.array([[x11, x12], [x12, x22]])


def family_9(eps: float) -> tuple[np.ndarray, ...]:
    """SciPy #9 is eps = 1e6: x12 = 1, x22 = sqrt(1 + 2 eps), x11 = x22 / eps."""
    x22 = math.sqrt(1 + 2 * eps)
    return np.array([[0.0, eps], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1), np.array([[x22 / eps, 1.0], [1.0, x22]])


def family_10(eps: float) -> tuple[np.ndarray, ...]:
    """SciPy #10 is eps = 1e-7. A symmetric, B = Q = R = I: X = A + sqrt(A^2 + I) on A's eigenvectors."""
    A = np.array([[1 + eps, 1.0], [1.0, 1 + eps]])
    X = np.zeros((2, 2))
    for lam, v in ((2 + eps, np.array([1.0, 1.0]) / math.sqrt(2)), (eps, np.array([1.0, -1.0]) / math.sqrt(2))):
        X += (lam + math.sqrt(lam * lam + 1)) * np.outer(v, v)
    return A, np.eye(2), np.eye(2), np.eye(2), X


def carex_2_5(eps: float) -> tuple[np.ndarray, ...]:
    """CAREX 2.5 (SciPy #11 is eps = 0): X = [[2, 1], [1, 1]], closed-loop poles -eps +- i."""
    A = np.array([[3 - eps, 1.0], [4.0, 2 - eps]])
    Q = np.array([[4 * eps - 11, 2 * eps - 5], [2 * eps - 5, 2 * eps - 2]])
    return A, np.array([[1.0], [1.0]]), Q, np.eye(1), np.array([[2.0, 1.0], [1.0, 1.0]])


def carex_2_6(eps: float) -> tuple[np.ndarray, ...]:
    """CAREX 2.6 (SciPy #12 is eps = 1e6): A = eps V diag(1, 2, 3) V, Q = V diag(1/eps, 1, eps) V, R = eps I.

    V = I - (2/3) 1 1^T is orthogonal and symmetric, so the CARE splits into scalar ones:
    x_i = eps (a_i + sqrt(a_i^2 + q_i / eps)).
    """
    V = np.array([[1.0, -2.0, -2.0], [-2.0, 1.0, -2.0], [-2.0, -2.0, 1.0]]) / 3
    a = eps * np.array([1.0, 2.0, 3.0])
    q = np.array([1 / eps, 1.0, eps])
    x = eps * (a + np.sqrt(a * a + q / eps))
    return V @ np.diag(a) @ V, np.eye(3), V @ np.diag(q) @ V, eps * np.eye(3), V @ np.diag(x) @ V


def ring(n: int) -> tuple[np.ndarray, ...]:
    """SciPy #16 is n = 64: circulant A = tridiag(1, -2, 1) + corners, B = Q = R = I.

    X = A + sqrt(A^2 + I) is circulant: first row c_j = mean_k mu_k cos(2 pi k j / n), with
    mu_k = lam_k + sqrt(lam_k^2 + 1), lam_k = -2 + 2 cos(2 pi k / n).
    """
    A = -2.0 * np.eye(n) + np.eye(n, k=1) + np.eye(n, k=-1)
    A[0, -1] = A[-1, 0] = 1.0
    k = np.arange(n)
    lam = -2 + 2 * np.cos(2 * np.pi * k / n)
    mu = lam + np.sqrt(lam**2 + 1)
    c = np.array([np.mean(mu * np.cos(2 * np.pi * k * j / n)) for j in range(n)])
    X = c[(k[:, None] - k[None, :]) % n]
    return A, np.eye(n), np.eye(n), np.eye(n), X


def integrator_chain(n: int) -> tuple[np.ndarray, ...]:
    """SciPy #17 is n = 21: x_i' = x_{i+1}, x_n' = u, Q = e1 e1^T, R = 1.

    The closed loop is the Butterworth polynomial (p(s) p(-s) = 1 + (-1)^n s^2n), so the gain is
    its coefficients a_0..a_{n-1}: a_k = prod_{mu=1..k} cos((mu - 1) g) / sin(mu g), g = pi / 2n.
    Returns the gain (1, n) in place of X.
    """
    A = np.diag(np.ones(n - 1), 1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    Q = np.zeros((n, n))
    Q[0, 0] = 1.0
    g = math.pi / (2 * n)
    a = [1.0]
    for k in range(1, n):
        a.append(a[-1] * math.cos((k - 1) * g) / math.sin(k * g))
    return A, B, Q, np.eye(1), np.array([a])


@dataclass(frozen=True)
class ExactCase:
    label: str
    build: Callable[[], tuple[np.ndarray, ...]]
    expected: frozenset[RiccatiFailure] | None = None
    gain_only: bool = False


EXACT_CASES = [
    ExactCase("CAREX 1.1", carex_1_1),
    ExactCase("CAREX 1.2", carex_1_2),
    *(ExactCase(f"#7 family eps={e:g}", lambda e=e: family_7(e)) for e in (1.0, 1e-3, 1e-6)),
    *(ExactCase(f"#9 family eps={e:g}", lambda e=e: family_9(e)) for e in (1.0, 1e3, 1e6)),
    *(ExactCase(f"#10 family eps={e:g}", lambda e=e: family_10(e)) for e in (1.0, 1e-3, 1e-7)),
    *(ExactCase(f"CAREX 2.5 eps={e:g}", lambda e=e: carex_2_5(e)) for e in (1.0, 1e-2, 1e-4)),
    # Closed-loop poles -eps +- i inside the margin (1e-6): no usable stabilizing solution.
    *(ExactCase(f"CAREX 2.5 eps={e:g}", lambda e=e: carex_2_5(e), frozenset({AXIS, RiccatiFailure.CLOSED_LOOP_UNSTABLE})) for e in (1e-8, 0.0)),
    ExactCase("CAREX 2.6 eps=1", lambda: carex_2_6(1.0)),
    ExactCase("CAREX 2.6 eps=1e3", lambda: carex_2_6(1e3)),
    ExactCase("CAREX 2.6 eps=1e6", lambda: carex_2_6(1e6)),
    *(ExactCase(f"#16 ring n={n}", lambda n=n: ring(n)) for n in (3, 8, 64)),
    *(ExactCase(f"#17 chain n={n}", lambda n=n: integrator_chain(n), gain_only=True) for n in (1, 2, 5, 13, 21)),
]


def exact_error(method: str, case: ExactCase) -> tuple[str, float | None]:
    """Outcome of the checked solver and, when solved, its relative error against the formula."""
    A, B, Q, R, X = case.build()
    try:
        res = make_solver(method).solve(A, B, Q, R)
    except RiccatiError as err:
        return err.reason.name, None
    got = res.gain if case.gain_only else res.K
    return "solved", float(np.linalg.norm(got - X) / np.linalg.norm(X))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", EXACT_CASES, ids=lambda c: c.label)
def test_exact_solution_families(case, method):
    A, B, Q, R, X = case.build()
    if not case.gain_only:
        assert residual_of(A, B, Q, R, X) < 1e-14  # the formula itself solves the CARE
    expected = expected_for(method, case.label, case.expected)
    if expected is None:
        res = make_solver(method).solve(A, B, Q, R)
        assert_certified(A, B, Q, R, res.K, res.gain)
        got = res.gain if case.gain_only else res.K
        assert np.linalg.norm(got - X) / np.linalg.norm(X) <= WRONG
    else:
        with pytest.raises(RiccatiError) as info:
            make_solver(method).solve(A, B, Q, R)
        assert info.value.reason in expected, str(info.value)


# ---- the silent failures measured on plain SciPy (reliability notes) --------------------------

PENDULUM_AT_90_DEG = (np.array([[0.0, 1.0], [9.81 / (np.pi / 2), 0.0]]), np.array([[0.0], [np.cos(np.pi / 2)]]), np.eye(2), np.eye(1))
SILENT_IN_SCIPY = [
    ("Q negative", ([[0.0]], [[1.0]], [[-4.0]], [[1.0]]), {AXIS}),
    ("Q indefinite", (np.diag([1.0], 1), [[0.0], [1.0]], np.diag([1.0, -3.0]), np.eye(1)), {AXIS}),
    ("R = -1", ([[1.0]], [[1.0]], [[1.0]], [[-1.0]]), {RiccatiFailure.R_NOT_POSITIVE_DEFINITE}),
    ("R singular", (np.eye(2), np.eye(2), np.eye(2), np.diag([1.0, 0.0])), {RiccatiFailure.R_NOT_POSITIVE_DEFINITE}),
    ("R numerically singular", (np.eye(2), np.eye(2), np.eye(2), np.diag([1.0, 1e-13])), {RiccatiFailure.R_NOT_POSITIVE_DEFINITE}),
    ("Q = 0, modes on the axis", ([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]], np.zeros((2, 2)), np.eye(1)), {AXIS}),
    ("SDC pendulum at theta = pi/2", PENDULUM_AT_90_DEG, {RiccatiFailure.NOT_STABILIZABLE}),
    ("unstable mode not controllable", (np.diag([0.0, 1.0]), [[1.0], [0.0]], np.eye(2), np.eye(1)), {RiccatiFailure.NOT_STABILIZABLE}),
    ("NaN in A", ([[np.nan]], [[1.0]], [[1.0]], [[1.0]]), {RiccatiFailure.NON_FINITE_INPUT}),
    ("inf in Q", ([[0.0]], [[1.0]], [[np.inf]], [[1.0]]), {RiccatiFailure.NON_FINITE_INPUT}),
]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("label, problem, reasons", SILENT_IN_SCIPY, ids=[c[0] for c in SILENT_IN_SCIPY])
def test_silent_scipy_failures_are_rejected_with_reason(label, problem, reasons, method):
    with pytest.raises(RiccatiError) as info:
        make_solver(method).solve(*problem)
    assert info.value.reason in reasons, str(info.value)


def test_pbh_runs_only_on_failure(monkeypatch):
    # The hot path never pays for the stabilizability test; a failed solve is diagnosed with it.
    import sdreapf.riccati.core as ric

    calls = []
    real = ric.pbh_margin
    monkeypatch.setattr(ric, "pbh_margin", lambda *a, **k: calls.append(1) or real(*a, **k))
    make_solver("scipy").solve(*_inline(3))
    assert calls == []
    with pytest.raises(RiccatiError):
        make_solver("scipy").solve(*PENDULUM_AT_90_DEG)
    assert calls


def main() -> None:
    """Print the per-case tables of docs/reliability.md."""
    with single_blas_thread():
        print("| SciPy case | method | expected | outcome | normalized residual | reported spectral abscissa | detail |")
        print("|---|---|---|---|---|---|---|")
        for number in range(1, 21):
            try:
                A, B, Q, R = scipy_case(number)
            except pytest.skip.Exception:
                print(f"| #{number} | | | skipped (no data file) | | | |")
                continue
            for method in METHODS:
                got, residual, abscissa, detail = outcome(method, A, B, Q, R)
                want = expected_for(method, number, EXPECTED[number])
                want_text = "solved" if want is None else " or ".join(sorted(r.name for r in want))
                res_text = "" if residual is None else f"{residual:.1e}"
                abs_text = "" if abscissa is None else f"{abscissa:.3g}"
                print(f"| #{number} | {method} | {want_text} | {got} | {res_text} | {abs_text} | {detail.split(';')[0][:60]} |")
        print()
        print("| exact-solution case | method | expected | outcome | relative error vs formula |")
        print("|---|---|---|---|---|")
        for case in EXACT_CASES:
            for method in METHODS:
                got, err = exact_error(method, case)
                want = expected_for(method, case.label, case.expected)
                want_text = "solved" if want is None else " or ".join(sorted(r.name for r in want))
                print(f"| {case.label} | {method} | {want_text} | {got} | {'' if err is None else f'{err:.1e}'} |")


if __name__ == "__main__":
    main()
