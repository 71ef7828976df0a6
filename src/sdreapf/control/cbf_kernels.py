r"""Compiled row building and projections of the CBF-QP filter (:mod:`sdreapf.control.cbf`).

The numpy code of :class:`sdreapf.control.cbf._Team` is the reference; these kernels compute the
same numbers with the same arithmetic, into arrays allocated once per layout (no allocation per
sample apart from each robot's answer), and are used when numba is installed
(:data:`sdreapf.accel.AVAILABLE`). tests/test_cbf_kernels.py asserts that the two give the same
barriers, rows, bounds, costs and filtered inputs, bit for bit.

**The order of the sums.** A contraction of the reference is a ``np.einsum``, whose summation
order is its own; it is reproduced here for the shapes the filter uses (contractions of at most
7 terms, the point's ``dim`` or a robot's column count ``k``):

* a reduction over the innermost axis of contiguous operands (:math:`x^\top y` of two vectors:
  ``"id,id->i"``, ``"ijk,ijk->ij"``, ``"ikl,il->ik"``) runs in two interleaved lanes,
  :func:`_dot` : :math:`\ell_0 = ((0 + x_0 y_0) + x_2 y_2) + \ldots`,
  :math:`\ell_1 = ((0 + x_1 y_1) + x_3 y_3) + \ldots` (a missing odd term adds :math:`0 \cdot 0`),
  then :math:`0 + (\ell_0 + \ell_1)` (numpy's SSE2 baseline loop ``contig_contig_outstride0_two``,
  multiply then add, no fused multiply-add);
* a product with a matrix (:math:`n^\top G`: ``"idk,..."``, the output's innermost axis not summed)
  accumulates term after term, :math:`((0 + n_0 G_0) + n_1 G_1) + \ldots` (:func:`_row_times`).

Three plain ``@`` products of the reference are not einsums: ``H @ -z`` of the decentralized
cost, and the actuator polytope's ``T u`` and ``M a``. They go through BLAS, whose order is not
known, so the kernels compute the first only for a diagonal H (each entry is then one product
and the order cannot matter) and leave the polytope's projection to numpy
(:meth:`sdreapf.control.qp.ActuatorPolytope.project`).

**The QPs** (the native path, :mod:`sdreapf.control.daqp_native`): :func:`decentralized_answers`
(every robot's own QP, one call per sample) and :func:`centralized_answers` (the team's, after
:func:`team_problem`) call DAQP's C entry with the settings and sense flags ``daqp.solve`` uses,
re-solve a QP without a solution relaxed (:func:`solve_relaxing`, ``_Team._solve``) and unpad the
answers, into buffers made once per layout; the fallback and the polytope's projection stay in
numpy. tests/test_cbf_native.py asserts the same runs, bit for bit, as through ``daqp.solve``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import accel
from ..models.base import Array
from .daqp_native import Bytes, Senses, Words, quadprog
from .qp import INFINITY

IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

S_FLOOR_M = 1e-4
"""The same constant as :data:`sdreapf.control.cbf.S_FLOOR_M` (smallest |s| in psi'); repeated so that the kernels read no other file."""

MAX_TERMS = 7
"""The longest sum whose einsum order :func:`_dot` reproduces (beyond 7 numpy's loop is unrolled 4 times)."""


@accel.njit_inline
def _dot(x: Array, y: Array) -> float:
    """``np.einsum("d,d->", x, y)`` of two contiguous vectors (n <= 7): two lanes, then their sum, added to 0."""
    lane0 = 0.0
    lane1 = 0.0
    n = x.shape[0]
    for t in range(0, n, 2):
        lane0 = lane0 + x[t] * y[t]
        if t + 1 < n:
            lane1 = lane1 + x[t + 1] * y[t + 1]
        else:
            lane1 = lane1 + 0.0 * 0.0
    return 0.0 + (lane0 + lane1)


@accel.njit_inline
def _diff_dot(a: Array, b: Array, c: Array, e: Array) -> float:
    """``_dot(a - b, c - e)`` without the two temporaries: the differences are rounded first, as numpy's are."""
    lane0 = 0.0
    lane1 = 0.0
    n = a.shape[0]
    for t in range(0, n, 2):
        lane0 = lane0 + (a[t] - b[t]) * (c[t] - e[t])
        if t + 1 < n:
            lane1 = lane1 + (a[t + 1] - b[t + 1]) * (c[t + 1] - e[t + 1])
        else:
            lane1 = lane1 + 0.0 * 0.0
    return 0.0 + (lane0 + lane1)


@accel.njit_inline
def _dot_of_difference(x: Array, a: Array, b: Array) -> float:
    """``_dot(x, a - b)``: the difference rounded first, as numpy's temporary is."""
    lane0 = 0.0
    lane1 = 0.0
    n = x.shape[0]
    for t in range(0, n, 2):
        lane0 = lane0 + x[t] * (a[t] - b[t])
        if t + 1 < n:
            lane1 = lane1 + x[t + 1] * (a[t + 1] - b[t + 1])
        else:
            lane1 = lane1 + 0.0 * 0.0
    return 0.0 + (lane0 + lane1)


@accel.njit_inline
def _row_times(n: Array, G: Array, out: Array, negate: bool) -> None:
    """``out = np.einsum("d,dk->k", n, G)`` (``-`` of it when ``negate``): term after term over d, negated after the sum."""
    for col in range(G.shape[1]):
        acc = 0.0
        for d in range(G.shape[0]):
            acc = acc + n[d] * G[d, col]
        out[col] = -acc if negate else acc


@accel.njit_inline
def _daqp_bound(x: float) -> float:
    """A bound as DAQP is given it (:func:`sdreapf.control.qp.solve_qp`): within +-INFINITY, nan kept."""
    if x < -INFINITY:
        return -INFINITY
    if x > INFINITY:
        return INFINITY
    return x


@accel.njit_inline
def _psi(s: float, alpha: float) -> tuple[float, float]:
    """psi(s) and psi'(s) as :func:`sdreapf.control.cbf._psi` computes them (|s| floored at S_FLOOR_M in psi')."""
    root = math.sqrt(2.0 * alpha * abs(s))
    return math.copysign(root, s), alpha / math.sqrt(2.0 * alpha * max(abs(s), S_FLOOR_M))


@accel.njit
def columns_changed(Bp: Array, sizes: IntArray, every_input: BoolArray, used: BoolArray) -> bool:
    """The QP columns of each robot from B_p (N, dim, m_max + 1): ``used`` (N, m_max) updated in place; whether it changed.

    Column c of robot i is used when B_p[i, :, c] is not zero (c < sizes[i]); every column below
    sizes[i] when ``every_input[i]`` (a non-diagonal H or actuator rows).
    """
    changed = False
    n, dim = Bp.shape[0], Bp.shape[1]
    for i in range(n):
        for c in range(used.shape[1]):
            flag = False
            if c < sizes[i]:
                if every_input[i]:
                    flag = True
                else:
                    for d in range(dim):
                        if Bp[i, d, c] != 0.0:
                            flag = True
            if flag != used[i, c]:
                used[i, c] = flag
                changed = True
    return changed


@accel.njit
def pairs(
    P: Array,
    V: Array,
    radii: Array,
    alpha: Array,
    margin: float,
    gamma: float,
    range_m: float,
    normal: Array,
    h: Array,
    c: Array,
    near: BoolArray,
) -> None:
    r"""Every pair's unit normal (N, N, dim), barrier h (N, N), row constant c (N, N) and ``near`` (s < range), in place.

    As ``_Team._pairs``: :math:`d = \|p_i - p_j\|` (inf on the diagonal), :math:`n = (p_i - p_j)/\max(d, 10^{-12})`,
    :math:`s = d - ((r_i + r_j) + \text{margin})`, :math:`\dot d = n^\top \Delta v`,
    :math:`\kappa = (\Delta v^\top \Delta v - \dot d^2)/\max(d, 10^{-12})`, :math:`h = \psi(s) + \dot d`,
    :math:`c = -\gamma h - \psi'(s)\dot d - \kappa`; ``alpha`` (N, N) the pairs' braking.
    """
    n, dim = P.shape
    for i in range(n):
        for j in range(n):
            if i == j:
                d = math.inf
            else:
                d = math.sqrt(_diff_dot(P[i], P[j], P[i], P[j]))
            safe_d = max(d, 1e-12)
            for k in range(dim):
                normal[i, j, k] = (P[i, k] - P[j, k]) / safe_d
            s = d - (radii[i] + radii[j] + margin)
            d_dot = _dot_of_difference(normal[i, j], V[i], V[j])
            kappa = (_diff_dot(V[i], V[j], V[i], V[j]) - d_dot * d_dot) / safe_d
            psi, dpsi = _psi(s, alpha[i, j])
            h[i, j] = psi + d_dot
            c[i, j] = -gamma * h[i, j] - dpsi * d_dot - kappa
            near[i, j] = s < range_m


@accel.njit
def own_rows(
    G: Array,
    A0: Array,
    V: Array,
    ob_normal: Array,
    ob_c: Array,
    ob_near: BoolArray,
    act_A: Array,
    act_lower: Array,
    act_upper: Array,
    speed_gain: float,
    speed_limit: float,
    limit_sq: float,
    accel_limit: float,
    A: Array,
    lower: Array,
    upper: Array,
) -> None:
    """Every robot's obstacle, speed, acceleration and actuator rows (``_Team._own_rows``): A (N, R_own, k), bounds (N, R_own), in place."""
    n, dim, k = G.shape
    n_obs = ob_normal.shape[1]
    r_act = act_A.shape[1]
    e = np.empty(dim)
    for i in range(n):
        for o in range(n_obs):
            _row_times(ob_normal[i, o], G[i], A[i, o], True)
            lower[i, o] = -math.inf
            upper[i, o] = _dot(ob_normal[i, o], A0[i]) - ob_c[i, o] if ob_near[i, o] else math.inf
        speed = math.sqrt(_dot(V[i], V[i]))
        moving = speed > 1e-9
        scale = speed if moving else 1.0
        for d in range(dim):
            e[d] = V[i, d] / scale
        _row_times(e, G[i], A[i, n_obs], False)
        lower[i, n_obs] = -math.inf
        if moving and math.isfinite(speed_limit):
            upper[i, n_obs] = speed_gain * (limit_sq - speed * speed) / (2.0 * speed) - _dot(e, A0[i])
        else:
            upper[i, n_obs] = math.inf
        for d in range(dim):
            row = n_obs + 1 + d
            for col in range(k):
                A[i, row, col] = G[i, d, col]
            lower[i, row] = -accel_limit - A0[i, d]
            upper[i, row] = accel_limit - A0[i, d]
        for r in range(r_act):
            row = n_obs + 1 + dim + r
            for col in range(k):
                A[i, row, col] = act_A[i, r, col]
            lower[i, row] = act_lower[i, r]
            upper[i, row] = act_upper[i, r]


@accel.njit
def decentralized_rows(
    normal: Array,
    c: Array,
    near: BoolArray,
    G: Array,
    A0: Array,
    z_lower: Array,
    z_upper: Array,
    own_A: Array,
    own_lower: Array,
    own_upper: Array,
    A: Array,
    lower: Array,
    upper: Array,
) -> None:
    """Every robot's own QP (``_Team._decentralized_rows``), in place: A (N, N + R_own, k), bounds (N, k + N + R_own).

    The bounds are in DAQP's layout (variables, then rows) and clipped as DAQP is given them.
    """
    n, dim, k = G.shape
    r_own = own_A.shape[1]
    for i in range(n):
        for col in range(k):
            lower[i, col] = _daqp_bound(z_lower[i, col])
            upper[i, col] = _daqp_bound(z_upper[i, col])
        for j in range(n):
            _row_times(normal[i, j], G[i], A[i, j], True)
            lower[i, k + j] = -INFINITY
            upper[i, k + j] = _daqp_bound(_dot(normal[i, j], A0[i]) - 0.5 * c[i, j]) if near[i, j] else INFINITY
        for r in range(r_own):
            for col in range(k):
                A[i, n + r, col] = own_A[i, r, col]
            lower[i, k + n + r] = _daqp_bound(own_lower[i, r])
            upper[i, k + n + r] = _daqp_bound(own_upper[i, r])


@accel.njit
def rows(
    P: Array,
    V: Array,
    A0: Array,
    Bp: Array,
    idx: IntArray,
    radii: Array,
    alpha: Array,
    ob_normal: Array,
    ob_c: Array,
    ob_near: BoolArray,
    act_A: Array,
    act_lower: Array,
    act_upper: Array,
    z_lower: Array,
    z_upper: Array,
    margin: float,
    gamma: float,
    range_m: float,
    speed_gain: float,
    speed_limit: float,
    limit_sq: float,
    accel_limit: float,
    decentralized: bool,
    G: Array,
    normal: Array,
    h: Array,
    c: Array,
    near: BoolArray,
    own_A: Array,
    own_lower: Array,
    own_upper: Array,
    dec_A: Array,
    dec_lower: Array,
    dec_upper: Array,
) -> None:
    """One sample's rows (``_Team.measure`` after the obstacles): G = B_p at the QP columns ``idx``, then the pairs and own rows.

    :func:`pairs`, :func:`own_rows` and, when ``decentralized``, :func:`decentralized_rows`.
    """
    n, dim = P.shape
    for i in range(n):  # np.take_along_axis(Bp, idx[:, None, :], axis=2)
        for d in range(dim):
            for a in range(idx.shape[1]):
                G[i, d, a] = Bp[i, d, idx[i, a]]
    pairs(P, V, radii, alpha, margin, gamma, range_m, normal, h, c, near)
    own_rows(G, A0, V, ob_normal, ob_c, ob_near, act_A, act_lower, act_upper, speed_gain, speed_limit, limit_sq, accel_limit, own_A, own_lower, own_upper)
    if decentralized:
        decentralized_rows(normal, c, near, G, A0, z_lower, z_upper, own_A, own_lower, own_upper, dec_A, dec_lower, dec_upper)


@accel.njit
def padded(u: Array, idx: IntArray, ext: Array, z: Array) -> None:
    """One robot's input u (m,) at its QP columns ``idx`` (k,): z (k,) (0 in the padding); ``ext`` (m_max + 1,) scratch."""
    ext[:] = 0.0
    for a in range(u.shape[0]):
        ext[a] = u[a]
    for a in range(idx.shape[0]):
        z[a] = ext[idx[a]]


@accel.njit
def diagonal_cost(H: Array, u: Array, idx: IntArray, ext: Array, z: Array, f: Array) -> None:
    """The decentralized cost f = H @ -z (k,) of a diagonal H (k, k), z = u at the QP columns (:func:`padded`): one product per entry, whatever the order."""
    padded(u, idx, ext, z)
    k = z.shape[0]
    for a in range(k):
        acc = 0.0
        for b in range(k):
            acc = acc + H[a, b] * -z[b]
        f[a] = acc


@accel.njit
def unpadded(u_nom: Array, lower: Array, upper: Array, idx: IntArray, real: BoolArray, z: Array) -> Array:
    """One robot's input (``_Team.unpadded`` before the polytope): clip(u_nom, lower, upper) with u[idx[a]] = z[a] at every real column a."""
    u = np.empty(u_nom.shape[0])
    _unpadded_into(u_nom, lower, upper, idx, real, z, u)
    return u


@accel.njit
def finish(u_nom: Array, lower: Array, upper: Array, idx: IntArray, real: BoolArray, z: Array, multipliers: Array) -> tuple[Array, int]:
    """A decentralized answer (``_Team.solve_one``): :func:`unpadded` and the count of nonzero multipliers of the real bounds and of every row."""
    k = idx.shape[0]
    active = 0
    for a in range(k):
        if real[a] and multipliers[a] != 0.0:
            active += 1
    for r in range(k, multipliers.shape[0]):
        if multipliers[r] != 0.0:
            active += 1
    return unpadded(u_nom, lower, upper, idx, real, z), active


@accel.njit
def team_problem(
    H_r: Array,
    U: Array,
    sizes: IntArray,
    idx: IntArray,
    own_A: Array,
    own_lower: Array,
    own_upper: Array,
    z_lower: Array,
    z_upper: Array,
    normal: Array,
    c: Array,
    near: BoolArray,
    G: Array,
    A0: Array,
    ext: Array,
    Z: Array,
    f: Array,
    A: Array,
    upper: Array,
    lower: Array,
    first: IntArray,
    second: IntArray,
) -> int:
    r"""The centralized QP (``_Team.solve_all``) in place; the number P of pair rows.

    f (N k,), A (rows, N k), bounds (N k + rows,) clipped for DAQP, and each row's robots.

    -P without writing anything when A has fewer than N R_own + P rows. A's entries outside the
    robots' blocks must be zero on entry (the own rows' never change; each pair row is cleared).

    U (N, m_max) the nominal inputs (robot i's first sizes[i] entries); Z (N, k) them at the QP
    columns. Rows: robot after robot its ``own`` rows (in its own block of columns), then one row
    per pair i < j within range (row-major order), :math:`-n^\top G_i z_i + n^\top G_j z_j \le
    n^\top (a_{0,i} - a_{0,j}) - c_{ij}`. ``first``, ``second`` (rows,): the robot(s) of each row
    (-1: none).
    """
    n, dim, k = G.shape
    r_own = own_A.shape[1]
    size = n * k
    wanted = 0
    for i in range(n):
        for j in range(i + 1, n):
            if near[i, j]:
                wanted += 1
    if n * r_own + wanted > A.shape[0]:
        return -wanted  # the caller grows its buffers
    for i in range(n):
        padded(U[i, : sizes[i]], idx[i], ext, Z[i])
    for i in range(n):
        for a in range(k):
            f[i * k + a] = -_dot(H_r[i, a], Z[i])
            lower[i * k + a] = _daqp_bound(z_lower[i, a])
            upper[i * k + a] = _daqp_bound(z_upper[i, a])
    for i in range(n):
        for r in range(r_own):
            row = i * r_own + r
            for col in range(k):
                A[row, i * k + col] = own_A[i, r, col]
            upper[size + row] = _daqp_bound(own_upper[i, r])
            lower[size + row] = _daqp_bound(own_lower[i, r])
            first[row] = i
            second[row] = -1
    row = n * r_own
    pair_row = np.empty(k)
    for i in range(n):
        for j in range(i + 1, n):
            if not near[i, j]:
                continue
            A[row, :] = 0.0
            _row_times(normal[i, j], G[i], pair_row, True)
            for col in range(k):
                A[row, i * k + col] = pair_row[col]
            _row_times(normal[i, j], G[j], pair_row, False)
            for col in range(k):
                A[row, j * k + col] = pair_row[col]
            upper[size + row] = _daqp_bound(_dot_of_difference(normal[i, j], A0[i], A0[j]) - c[i, j])
            lower[size + row] = -INFINITY
            first[row] = i
            second[row] = j
            row += 1
    return row - n * r_own


@accel.njit
def team_active(multipliers: Array, real: BoolArray, first: IntArray, second: IntArray, counts: IntArray) -> None:
    """Each robot's active rows and real bounds at the team's solution (``_Team.solve_all``): counts (N,), in place."""
    n, k = real.shape
    size = n * k
    counts[:] = 0
    for row in range(first.shape[0]):
        if multipliers[size + row] != 0.0:
            counts[first[row]] += 1
            if second[row] >= 0:
                counts[second[row]] += 1
    for i in range(n):
        for a in range(k):
            if real[i, a] and multipliers[i * k + a] != 0.0:
                counts[i] += 1


# --- the QPs through DAQP's C entry (sdreapf.control.daqp_native): the filter's whole step after its rows --------

SOLVED, RELAXED, FALLBACK = 0, 1, 2
"""The statuses of :mod:`sdreapf.control.cbf` (repeated so that the kernels read no other file)."""


@accel.njit
def solve_relaxing(
    H: Array, f: Array, A: Array, size: int, rows: int, upper: Array, lower: Array, soft: Array, weight: float,
    H_r: Array, f_r: Array, A_r: Array, upper_r: Array, lower_r: Array,
    problem: Words, result: Words, settings: Bytes, sense: Senses, z: Array, lam: Array,
) -> tuple[int, int, float, float]:  # fmt: skip
    r"""``_Team._solve``: the hard QP, and if it has no solution the relaxed one; (status, DAQP's last exit flag, slack, DAQP's time in s).

    H (size, size), f (size,), A (>= rows, size), bounds (size + rows,) as DAQP takes them. The
    relaxed QP has one more variable :math:`\delta` (last): ``H_r`` (size + 1, size + 1) =
    diag(H, w), ``f_r`` = (f, 0), row r of ``A_r`` (A_r's buffer may hold more rows) = (A_r, -soft_r), bounds
    :math:`0 \le \delta \le` INFINITY (np.clip of inf). The answer is z[:size] and the multipliers
    lam[:size + rows] (the slack's bound multiplier taken out, as the reference's ``np.delete``);
    the slack (RELAXED) z[size], 0 when SOLVED, nan for FALLBACK.
    """
    flag, solved, seconds = quadprog(H, f, A, size, rows, upper, lower, problem, result, settings, sense, z, lam)
    if solved:
        return SOLVED, flag, 0.0, seconds
    wide = size + 1
    for a in range(wide):
        for b in range(wide):
            H_r[a, b] = 0.0
    for a in range(size):
        for b in range(size):
            H_r[a, b] = H[a, b]
        f_r[a] = f[a]
        upper_r[a] = upper[a]
        lower_r[a] = lower[a]
    H_r[size, size] = weight
    f_r[size] = 0.0
    upper_r[size] = INFINITY
    lower_r[size] = 0.0
    for r in range(rows):
        for b in range(size):
            A_r[r, b] = A[r, b]
        A_r[r, size] = -soft[r]
        upper_r[wide + r] = upper[size + r]
        lower_r[wide + r] = lower[size + r]
    flag, solved, more = quadprog(H_r, f_r, A_r, wide, rows, upper_r, lower_r, problem, result, settings, sense, z, lam)
    seconds += more
    if not solved:
        return FALLBACK, flag, math.nan, seconds
    for c in range(size, size + rows):
        lam[c] = lam[c + 1]
    return RELAXED, flag, z[size], seconds


@accel.njit_inline
def _unpadded_into(u_nom: Array, lower: Array, upper: Array, idx: IntArray, real: BoolArray, z: Array, u: Array) -> None:
    """:func:`unpadded` into u (m,): clip(u_nom, lower, upper), then u[idx[a]] = z[a] at every real column a."""
    for a in range(u.shape[0]):  # np.clip: (x > lo ? x : lo) then (. < hi ? . : hi), nan kept: the same zero signs
        value = u_nom[a]
        if not math.isnan(value):
            value = value if value > lower[a] else lower[a]
            value = value if value < upper[a] else upper[a]
        u[a] = value
    for a in range(idx.shape[0]):
        if real[a]:
            u[idx[a]] = z[a]


@accel.njit
def decentralized_answers(
    count: int, H_r: Array, diagonal: BoolArray, F: Array, U: Array, sizes: IntArray, idx: IntArray, real: BoolArray,
    u_lower: Array, u_upper: Array, dec_A: Array, dec_upper: Array, dec_lower: Array, dec_soft: Array, weight: float,
    ext: Array, z_pad: Array, H_w: Array, f_w: Array, A_w: Array, upper_w: Array, lower_w: Array,
    problem: Words, result: Words, settings: Bytes, sense: Senses, z: Array, lam: Array,
    u_out: Array, status: IntArray, active: IntArray, slack: Array, flag: IntArray, seconds: Array,
) -> None:  # fmt: skip
    """The first ``count`` robots' own QPs (``_Team.solve_one``, every robot in order), in place.

    F (N, k): the cost f = H @ -z of each robot, computed here when ``diagonal[i]`` (else given:
    numpy's product, whose order is BLAS's). U (N, m_max): the nominal inputs; ``u_lower``,
    ``u_upper`` (N, m_max): the input limits. Per robot: its input (``u_out[i, :sizes[i]]``, not
    for a FALLBACK), status, active rows and real bounds, slack, DAQP's last exit flag and time.
    """
    k = idx.shape[1]
    rows = dec_A.shape[1]
    for i in range(count):
        m = sizes[i]
        f = F[i]
        if diagonal[i]:
            diagonal_cost(H_r[i], U[i, :m], idx[i], ext, z_pad, f)
        s, e, d, t = solve_relaxing(
            H_r[i], f, dec_A[i], k, rows, dec_upper[i], dec_lower[i], dec_soft, weight,
            H_w, f_w, A_w, upper_w, lower_w, problem, result, settings, sense, z, lam,
        )  # fmt: skip
        status[i], flag[i], slack[i], seconds[i] = s, e, d, t
        active[i] = 0
        if s == FALLBACK:
            continue
        n_active = 0
        for a in range(k):
            if real[i, a] and lam[a] != 0.0:
                n_active += 1
        for r in range(k, k + rows):
            if lam[r] != 0.0:
                n_active += 1
        active[i] = n_active
        _unpadded_into(U[i, :m], u_lower[i, :m], u_upper[i, :m], idx[i], real[i], z, u_out[i, :m])


@accel.njit
def centralized_answers(
    H: Array, f: Array, A: Array, rows: int, upper: Array, lower: Array, soft: Array, weight: float,
    U: Array, sizes: IntArray, idx: IntArray, real: BoolArray, u_lower: Array, u_upper: Array, first: IntArray, second: IntArray,
    H_w: Array, f_w: Array, A_w: Array, upper_w: Array, lower_w: Array,
    problem: Words, result: Words, settings: Bytes, sense: Senses, z: Array, lam: Array,
    u_out: Array, active: IntArray,
) -> tuple[int, int, float, float]:  # fmt: skip
    """The team's QP (``_Team.solve_all`` after :func:`team_problem`); (status, DAQP's last exit flag, slack, time), the inputs and counts in place.

    Every robot's input ``u_out[i, :sizes[i]]`` and active rows and real bounds ``active`` (N,),
    unless FALLBACK. H (N k, N k), f (N k,), A (>= rows, N k), bounds (N k + rows,) clipped.
    """
    n, k = idx.shape
    size = n * k
    s, e, d, t = solve_relaxing(H, f, A, size, rows, upper, lower, soft, weight, H_w, f_w, A_w, upper_w, lower_w, problem, result, settings, sense, z, lam)
    if s == FALLBACK:
        return s, e, d, t
    team_active(lam[: size + rows], real, first[:rows], second[:rows], active)
    for i in range(n):
        m = sizes[i]
        _unpadded_into(U[i, :m], u_lower[i, :m], u_upper[i, :m], idx[i], real[i], z[i * k : (i + 1) * k], u_out[i, :m])
    return s, e, d, t


# --- one sample of the filter inside a fused segment of the team loop (sdreapf.sim.segment) ---------------------

FILTER_OK, FILTER_IN_PYTHON = 0, 1
"""What :func:`_fused_filter` returns: the inputs are filtered (and the channels and tallies written), or this sample's filter is left to Python."""


def _team_point(which: NDArray[np.int64], X: Array, params: Array, P: Array, V: Array, A0: Array, Bp: Array) -> None:
    """Stands for the robots' compiled team point reader in :func:`_fused_filter` (``TeamPointReader.callee``); :func:`fused_filter_of` binds it."""
    raise NotImplementedError("a fused filter is made by fused_filter_of(kernel)")


def _fused_filter(stage: int, X: Array, u: Array, points: Array, surface: Array, channel_rows: Array, args: tuple[Any, ...]) -> int:
    r"""One sample of the filter (``CBFPolicy._step_native`` after the nominal inputs), in place: :data:`FILTER_OK` or :data:`FILTER_IN_PYTHON`.

    The segment's stage 0 (the scene's ``points``, ``surface``) does nothing: the filter reads its
    own point dynamics. At stage 1,
    ``X`` (N, n): the robots' states; ``u`` (N, m): the nominal inputs on entry, the filtered ones
    on :data:`FILTER_OK`; ``channel_rows`` (N, C): each robot's channels, ``cbf.*`` at
    ``slots[i]``. ``args`` are :meth:`sdreapf.control.cbf._Team.fused_arguments`, the team's own
    arrays: the point dynamics by the team reader, then :func:`rows`, the smallest barrier
    :math:`h_{\min,i} = \min_{j \ne i} h_{ij}` (NaN kept, as ``np.min``), and every robot's QP
    (:func:`decentralized_answers`) or the team's (:func:`team_problem`, :func:`centralized_answers`).

    It leaves the sample to Python, having written nothing of ``u``, the channels or the tallies,
    when Python must act: the QP columns change (a new layout), the team's rows do not fit its
    buffers, or a QP has no hard solution (the relaxed one's event and the fallback are counted in
    Python). Otherwise each robot's ``cbf.*`` channels (status, :math:`h_{\min}`, active rows) are
    written and its tallies (``h_negative``, ``max_time``) carried on.
    """
    if stage == 0:
        return FILTER_OK
    point, layout, world, numbers, out_rows, qp, relaxed, work, team, answers, tally = args
    everyone, params, P, V, A0, Bp = point
    sizes, every_input, used_now, used_scratch, idx, real, radii, alpha = layout
    ob_normal, ob_c, ob_near, act_A, act_lower, act_upper, z_lower, z_upper = world
    margin, gamma, range_m, speed_gain, speed_limit, limit_sq, accel_limit, weight, decentralized = numbers
    G, normal, h, c, near, own_A, own_lower, own_upper, dec_A, dec_lower, dec_upper = out_rows
    H_r, diagonal, F, U, u_lo, u_hi, dec_soft, ext, z_pad = qp
    H_w, f_w, A_w, upper_w, lower_w = relaxed
    problem, result, settings, sense, z, lam = work
    H_team, f_team, A_team, upper_team, lower_team, soft_team, first, second, Z = team
    u_out, status, active, slack, flag, seconds, h_min = answers
    slots, h_negative, max_time = tally
    n = X.shape[0]
    _team_point(everyone, X, params, P, V, A0, Bp)
    for i in range(n):  # a copy: columns_changed updates its argument, and Python's own check must still see the change
        for a in range(used_now.shape[1]):
            used_scratch[i, a] = used_now[i, a]
    if columns_changed(Bp, sizes, every_input, used_scratch):
        return FILTER_IN_PYTHON
    rows(
        P, V, A0, Bp, idx, radii, alpha, ob_normal, ob_c, ob_near, act_A, act_lower, act_upper, z_lower, z_upper,
        margin, gamma, range_m, speed_gain, speed_limit, limit_sq, accel_limit, decentralized,
        G, normal, h, c, near, own_A, own_lower, own_upper, dec_A, dec_lower, dec_upper,
    )  # fmt: skip
    for i in range(n):  # _Team._h_min without obstacles: the smallest pair barrier (nan for a lone robot)
        low = math.inf if n > 1 else math.nan
        for j in range(n):
            if j != i:
                value = h[i, j]
                if value != value or value < low:
                    low = value
                    if value != value:
                        break
        h_min[i] = low
    for i in range(n):
        for a in range(sizes[i]):
            U[i, a] = u[i, a]
    if decentralized:
        decentralized_answers(
            n, H_r, diagonal, F, U, sizes, idx, real, u_lo, u_hi, dec_A, dec_upper, dec_lower, dec_soft, weight, ext, z_pad,
            H_w, f_w, A_w, upper_w, lower_w, problem, result, settings, sense, z, lam, u_out, status, active, slack, flag, seconds,
        )  # fmt: skip
    else:
        pairs = team_problem(
            H_r, U, sizes, idx, own_A, own_lower, own_upper, z_lower, z_upper, normal, c, near, G, A0, ext, Z,
            f_team, A_team, upper_team, lower_team, first, second,
        )  # fmt: skip
        if pairs < 0:
            return FILTER_IN_PYTHON
        s, e, d, t = centralized_answers(
            H_team, f_team, A_team, n * own_A.shape[1] + pairs, upper_team, lower_team, soft_team, weight,
            U, sizes, idx, real, u_lo, u_hi, first, second, H_w, f_w, A_w, upper_w, lower_w,
            problem, result, settings, sense, z, lam, u_out, active,
        )  # fmt: skip
        for i in range(n):
            status[i], flag[i], slack[i], seconds[i] = s, e, d, t
    for i in range(n):
        if status[i] != SOLVED:
            return FILTER_IN_PYTHON
    for i in range(n):
        for a in range(sizes[i]):
            u[i, a] = u_out[i, a]
        row = channel_rows[i]
        slot = slots[i]
        row[slot] = status[i]
        row[slot + 1] = h_min[i]
        row[slot + 2] = active[i]
        if h_min[i] < 0.0:
            h_negative[i] += 1
        if seconds[i] > max_time[i]:
            max_time[i] = seconds[i]
    return FILTER_OK


def fused_filter_of(point_kernel: Any) -> object:
    """The compiled :func:`_fused_filter` of robots read by the numba kernel ``point_kernel``, named ``cbf_filter_<its name>`` (made once per kernel, kept)."""
    return accel.njit_specialized_once(_fused_filter, __name__, f"cbf_filter_{point_kernel.py_func.__name__}", _team_point=point_kernel)
