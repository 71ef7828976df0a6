r"""The compiled warm solve's rearranged loops keep the roundings of the plain loops they replace.

The Lyapunov solve in the eigenbasis (``compiled._lyapunov_eigen``) once formed its first
product :math:`\mathcal{R} V` in complex arithmetic, the real factor promoted to complex; it now
adds the real and imaginary parts in two real sums, without the products of the promoted factor's
zero imaginary part. The reference below is the old loop nest in plain Python complex arithmetic,
whose product is the same :math:`(ac - bd) + (ad + bc) i` as numba's: the two must agree bit for
bit (every trajectory of the paper runs rests on it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdreapf import accel
from sdreapf.riccati import compiled

pytestmark = pytest.mark.skipif(not accel.AVAILABLE, reason="compiled kernels need numba")


def _complex_loops_lyapunov(res: np.ndarray, V: np.ndarray, Vinv: np.ndarray, D: np.ndarray) -> np.ndarray:
    """The former kernel, loop for loop: P = R V, M = D o (V^T P) (upper half), P = M Vinv, delta = Re(Vinv^T P), symmetrized."""
    n = res.shape[0]
    R = res.tolist()
    Vl, Wl, Dl = V.tolist(), Vinv.tolist(), D.tolist()
    P = [[0j] * n for _ in range(n)]
    M = [[0j] * n for _ in range(n)]
    for k in range(n):
        for j in range(n):
            acc = 0j
            for r in range(n):
                acc += complex(R[k][r]) * Vl[r][j]  # numba promotes the real factor to complex
            P[k][j] = acc
    for i in range(n):
        for j in range(i, n):
            acc = 0j
            for k in range(n):
                acc += Vl[k][i] * P[k][j]
            M[i][j] = acc * Dl[i][j]
            M[j][i] = acc * Dl[j][i]
    for k in range(n):
        for j in range(n):
            acc = 0j
            for r in range(n):
                acc += M[k][r] * Wl[r][j]
            P[k][j] = acc
    delta = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                v, p = Wl[k][i], P[k][j]
                acc += v.real * p.real - v.imag * p.imag
            delta[i][j] = acc
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (delta[i][j] + delta[j][i])
            delta[i][j] = s
            delta[j][i] = s
    return np.array(delta)


def _eigenbasis(A_cl: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    values, V = np.linalg.eig(A_cl.astype(np.complex128))
    Vinv = np.linalg.inv(V)
    D = -1.0 / (values[:, None] + values[None, :])
    return np.ascontiguousarray(V), np.ascontiguousarray(Vinv), np.ascontiguousarray(D)


@pytest.mark.parametrize("n", [1, 2, 3, 6, 12, compiled.SMALL])
def test_lyapunov_in_the_eigenbasis_matches_the_complex_loops_bit_for_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    for trial in range(4):
        A_cl = rng.standard_normal((n, n)) - 3.0 * np.eye(n)  # complex eigenvalues, none summing to 0
        V, Vinv, D = _eigenbasis(A_cl)
        res = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-14, 2)
        res = res + res.T
        if trial >= 2:  # exact zeros of both signs: the left-out products 0 * Im(V) must not show in the sums
            zero, negative = rng.random((2, n, n)) < [[[0.4]], [[0.2]]]
            res[zero | zero.T] = 0.0
            res[negative | negative.T] = -0.0  # a residual is symmetric, its zeros too
        delta = np.empty((n, n))
        compiled._lyapunov_eigen(res, V, Vinv, D, delta)
        expected = _complex_loops_lyapunov(res, V, Vinv, D)
        assert delta.tobytes() == expected.tobytes()
        # and it solves the equation it is meant to: A_cl^T delta + delta A_cl = -res
        if np.abs(res).max() > 0.0:
            assert np.abs(A_cl.T @ delta + delta @ A_cl + res).max() <= 1e-8 * np.abs(res).max()


def test_lyapunov_of_a_real_eigenbasis() -> None:
    """A closed loop with real eigenvalues only (V real but stored complex, Im = +0)."""
    n = 6
    rng = np.random.default_rng(7)
    A_cl = np.triu(rng.standard_normal((n, n))) - np.diag(np.arange(1.0, n + 1.0))
    V, Vinv, D = _eigenbasis(A_cl)
    res = rng.standard_normal((n, n))
    res = res + res.T
    delta = np.empty((n, n))
    compiled._lyapunov_eigen(res, V, Vinv, D, delta)
    assert delta.tobytes() == _complex_loops_lyapunov(res, V, Vinv, D).tobytes()


@pytest.mark.parametrize("shape", [(1, 1), (6, 6), (3, 5)])
def test_frobenius_norm_adds_the_squares_row_by_row(shape: tuple[int, int]) -> None:
    M = np.random.default_rng(1).standard_normal(shape) * 1e3
    acc = 0.0
    for v in M.ravel().tolist():
        acc += v * v
    assert compiled._fro(M) == math.sqrt(acc)
