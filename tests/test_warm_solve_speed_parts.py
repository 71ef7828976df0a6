"""The workspace forms of the compiled warm solve's helpers (sdreapf.riccati.compiled) against their references.

The warm solve takes every matrix of a call from one scratch buffer: each helper must write every
entry it later reads (a buffer full of NaN gives the same results as a fresh one), and the loops
reordered for speed must compute what the plain products compute.
"""

from __future__ import annotations

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.models.hexarotor import HexarotorHover
from sdreapf.riccati import FastCareSolver, compiled

pytestmark = pytest.mark.skipif(not accel.AVAILABLE, reason="compiled kernels (numba) not available")

Q_HEX = np.diag([1.0, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0])
R_HEX = np.diag([0.01, 0.01, 0.01, 1, 1, 1])


def sparse_problem(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A (half of its columns zero), S = B B^T of a sparse B, Q and X symmetric: the shapes of a second-order SDC block."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A[:, rng.permutation(n)[: n // 2]] = 0.0
    B = rng.normal(size=(n, 2))
    B[rng.permutation(n)[: n // 2]] = 0.0
    S = B @ B.T
    Q = np.diag(rng.uniform(0.0, 2.0, size=n))
    X = rng.normal(size=(n, n))
    return A, S, Q, X + X.T


@pytest.mark.parametrize("n", [1, 2, 6, 9])
def test_pattern_lists_the_exact_non_zeros(n):
    A, S, _, _ = sparse_problem(n, seed=n)
    a_ptr, a_row, s_ptr, s_col, support = (np.full(k, -7, dtype=np.int64) for k in (n + 1, n * n, n + 1, n * n, n))
    count = accel.dispatcher(compiled._pattern_into)(A, S, a_ptr, a_row, s_ptr, s_col, support)
    for j in range(n):
        assert list(a_row[a_ptr[j] : a_ptr[j + 1]]) == list(np.flatnonzero(A[:, j]))
    for i in range(n):
        assert list(s_col[s_ptr[i] : s_ptr[i + 1]]) == list(np.flatnonzero(S[i]))
    assert list(support[:count]) == list(np.flatnonzero(np.any(S != 0.0, axis=1)))


@pytest.mark.parametrize("n", [1, 3, 6, 12])
def test_sparse_residual_is_the_dense_residual(n):
    A, S, Q, X = sparse_problem(n, seed=10 + n)
    a_ptr, a_row, s_ptr, s_col, support = accel.dispatcher(compiled._pattern)(A, S)
    res, SK, KSK = (np.full((n, n), np.nan) for _ in range(3))  # every entry must be written
    accel.dispatcher(compiled._residual_sparse)(A, S, Q, X, res, SK, KSK, a_ptr, a_row, s_ptr, s_col, support)
    scale = np.abs(X).max() * (np.abs(A).max() + np.abs(S).max() * np.abs(X).max()) + 1.0
    np.testing.assert_allclose(SK, S @ X, rtol=0.0, atol=1e-13 * scale)
    np.testing.assert_allclose(KSK, X @ S @ X, rtol=0.0, atol=1e-13 * scale)
    assert np.array_equal(KSK, KSK.T)
    np.testing.assert_allclose(res, X @ A + A.T @ X - X @ S @ X + Q, rtol=0.0, atol=1e-13 * scale)


@pytest.mark.parametrize("n", [2, 6])
def test_lyapunov_in_the_eigenbasis_solves_the_equation_whatever_the_workspace_holds(n):
    rng = np.random.default_rng(n)
    A_ref = rng.normal(size=(n, n)) - 3.0 * np.eye(n)
    values, V = np.linalg.eig(A_ref.astype(complex))
    Vinv = np.linalg.inv(V)
    D = -1.0 / (values[:, None] + values[None, :])
    R = rng.normal(size=(n, n))
    R = R + R.T
    fresh, dirty = np.empty((n, n)), np.empty((n, n))
    accel.dispatcher(compiled._lyapunov_eigen)(R, V, Vinv, D, fresh)
    P, M = np.full((n, n), np.nan + 1j * np.nan), np.full((n, n), np.inf + 0j)
    accel.dispatcher(compiled._lyapunov_eigen_in)(R, V, Vinv, D, dirty, P, M)
    assert np.array_equal(fresh, dirty)
    assert np.array_equal(dirty, dirty.T)
    np.testing.assert_allclose(A_ref.T @ dirty + dirty @ A_ref, -R, rtol=0.0, atol=1e-12 * np.abs(R).max())


@pytest.mark.parametrize(
    "M, expected",
    [
        (np.array([[4.0, 1.0], [1.0, 3.0]]), True),
        (np.array([[1.0, 1.0], [1.0, 1.0]]), False),  # singular
        (np.array([[1.0, 2.0], [2.0, 1.0]]), False),  # indefinite
        (np.eye(5) * 2.0 + 0.1, True),
        (np.zeros((3, 3)), False),
    ],
)
def test_cholesky_verdict_does_not_depend_on_the_workspace(M, expected):
    n = M.shape[0]
    assert accel.dispatcher(compiled._is_positive_definite)(M) is expected
    assert accel.dispatcher(compiled._is_positive_definite_in)(M, np.full((n, n), np.nan)) is expected


def seeded_hexarotor_solver(steps: int) -> tuple[FastCareSolver, HexarotorHover, list[np.ndarray]]:
    """A fast solver warm after ``steps`` problems along a smooth hexarotor path, and the next states of that path."""
    model = HexarotorHover()
    solver = FastCareSolver(blocks=model.sdc_blocks)
    t = np.linspace(0.0, 1.0, steps + 6)
    path = [np.concatenate([[1.0 - s, 0.5 * s, -0.2 * s], 0.3 * np.sin([s, 2 * s, 3 * s]), [0.1 * s, -0.2, 0.05], 0.2 * np.cos([s, s, 2 * s])]) for s in t]
    for x in path[:steps]:
        solver.solve(*model.sdc(x), Q_HEX, R_HEX)
    return solver, model, path[steps:]


def test_warm_core_gives_the_same_solution_whatever_its_workspace_holds():
    solver, model, later = seeded_hexarotor_solver(8)
    warm = solver.compiled_warm_state()
    assert warm is not None
    ix, Rinv, *state = warm.arrays
    n, m = Q_HEX.shape[0], R_HEX.shape[0]
    core_in = accel.dispatcher(compiled._warm_core_in)
    size = accel.dispatcher(compiled._core_work_size)(ix, n, m, state[4].shape[1])
    for x in later:
        A, B = model.sdc(x)
        runs = []
        for fill in (None, np.nan, 0.0, -1e300):
            copies = [a.copy() for a in state]  # Kst, Cst, states, settings, out, K_out, gain_out
            Kst, Cst, states, settings, out, K_out, gain_out = copies
            if fill is None:
                result = accel.dispatcher(compiled.warm_core)(A, B, Q_HEX, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out)
            else:
                work = np.full(size, fill)
                result = core_in(A, B, Q_HEX, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, work)
            runs.append((result, copies))
        (first, first_arrays), *others = runs
        assert first[0] == compiled.OK
        for result, arrays in others:
            assert np.array_equal(np.array(result), np.array(first), equal_nan=True)
            for got, want in zip(arrays, first_arrays, strict=True):
                assert np.array_equal(got, want, equal_nan=True)
        # advance the real warm state along the path
        Kst, Cst, states, settings, out, K_out, gain_out = state
        assert accel.dispatcher(compiled.warm_core)(A, B, Q_HEX, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out)[0] == compiled.OK
