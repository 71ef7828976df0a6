r"""Compiled kernels of the planar two-link arm: SDC matrices, dynamics, one RK4 period, the SDRE step.

The same formulas as :class:`sdreapf.models.planar_arm.PlanarArm` (the reference, written with the
shared mechanical blocks), as scalar code that numba compiles (:mod:`sdreapf.accel`); tests compare
the two. Parameter vector ``p`` (9,): ``[k0, k1, k2, w1, w2, sdc, eps, q_goal_1, q_goal_2]`` with
:math:`M = [[k_0 + 2 k_1 c_2, k_2 + k_1 c_2], [k_2 + k_1 c_2, k_2]]`,
:math:`g = [w_1 c_1 + w_2 c_{12}, w_2 c_{12}]`, ``sdc`` 1.0 for the ``sdc`` gravity treatment
(guard :math:`\varepsilon` = ``eps``, goal angles for its feed-forward) and 0.0 for ``compensate``.

The Christoffel Coriolis matrix of this M (only :math:`\partial M/\partial\theta_2 = h [[2, 1], [1, 0]]`,
:math:`h = -k_1 s_2`, is non-zero) is :math:`C = h [[\dot\theta_2, \dot\theta_1 + \dot\theta_2], [-\dot\theta_1, 0]]`;
:math:`M^{-1}` is the 2 x 2 cofactor inverse (M is symmetric positive definite).
"""

from __future__ import annotations

import math

import numpy as np

from ..accel import ahead_of_time, njit
from ..riccati.compiled import control_step
from .base import Array


@njit
def _mechanics(x: Array, p: Array) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """M^-1 (m00, m01, m11), C (c00, c01, c10) and g (g0, g1) at x, and the guard factor G_eps's scale."""
    c2, s2 = math.cos(x[1]), math.sin(x[1])
    M00 = p[0] + 2.0 * p[1] * c2
    M01 = p[2] + p[1] * c2
    M11 = p[2]
    det = M00 * M11 - M01 * M01
    i00, i01, i11 = M11 / det, -M01 / det, M00 / det
    h = -p[1] * s2
    C00, C01, C10 = h * x[3], h * (x[2] + x[3]), -h * x[2]
    c12 = math.cos(x[0] + x[1])
    g0 = p[3] * math.cos(x[0]) + p[4] * c12
    g1 = p[4] * c12
    scale = 0.0
    if p[5] > 0.0:  # sdc treatment: G_eps = t1 / (t1^2 + eps^2) g e1^T
        t1 = x[0]
        denom = t1 * t1 + p[6] * p[6]
        scale = t1 / denom if denom > 0.0 else math.inf
    return i00, i01, i11, C00, C01, C10, g0, g1, scale, det


@njit
def arm_sdc(x: Array, p: Array) -> tuple[Array, Array]:
    """A(x) (4, 4) and B(x) (4, 2): [[0, I], [-M^-1 G_eps, -M^-1 C]] and [[0], [M^-1]]."""
    i00, i01, i11, C00, C01, C10, g0, g1, scale, _ = _mechanics(x, p)
    A = np.zeros((4, 4))
    B = np.zeros((4, 2))
    A[0, 2] = 1.0
    A[1, 3] = 1.0
    # -M^-1 C with C11 = 0
    A[2, 2] = -(i00 * C00 + i01 * C10)
    A[2, 3] = -(i00 * C01)
    A[3, 2] = -(i01 * C00 + i11 * C10)
    A[3, 3] = -(i01 * C01)
    if p[5] > 0.0:  # -M^-1 G_eps, G_eps = scale g e1^T (first column only)
        A[2, 0] = -(i00 * g0 + i01 * g1) * scale
        A[3, 0] = -(i01 * g0 + i11 * g1) * scale
    B[2, 0], B[2, 1], B[3, 0], B[3, 1] = i00, i01, i01, i11
    return A, B


@njit
def arm_feedforward(x: Array, p: Array, u_ff: Array) -> None:
    """u_ff = g(q) - G_eps(q)(q - q_g) into ``u_ff`` (2,) (= g(q) for ``compensate``)."""
    _, _, _, _, _, _, g0, g1, scale, _ = _mechanics(x, p)
    if p[5] > 0.0:
        e1 = x[0] - p[7]
        u_ff[0] = g0 - g0 * scale * e1
        u_ff[1] = g1 - g1 * scale * e1
    else:
        u_ff[0], u_ff[1] = g0, g1


@njit
def arm_f(x: Array, u: Array, p: Array) -> Array:
    """State derivative [qdot; M^-1 (tau - C qdot - g)], (4,)."""
    i00, i01, i11, C00, C01, C10, g0, g1, _, _ = _mechanics(x, p)
    r0 = u[0] - (C00 * x[2] + C01 * x[3]) - g0
    r1 = u[1] - C10 * x[2] - g1
    xdot = np.empty(4)
    xdot[0], xdot[1] = x[2], x[3]
    xdot[2] = i00 * r0 + i01 * r1
    xdot[3] = i01 * r0 + i11 * r1
    return xdot


@njit
def arm_rk4(x: Array, u: Array, dt: float, substeps: int, p: Array) -> Array:
    """Advance x over dt (s) with u held: ``substeps`` classical RK4 steps (as :func:`sdreapf.sim.integrators.rk4_step`)."""
    h = dt / substeps
    stage = np.empty(4)
    x = x.copy()
    for _ in range(substeps):
        k1 = arm_f(x, u, p)
        for i in range(4):
            stage[i] = x[i] + 0.5 * h * k1[i]
        k2 = arm_f(stage, u, p)
        for i in range(4):
            stage[i] = x[i] + 0.5 * h * k2[i]
        k3 = arm_f(stage, u, p)
        for i in range(4):
            stage[i] = x[i] + h * k3[i]
        k4 = arm_f(stage, u, p)
        for i in range(4):
            x[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return x


@njit
def sdre_step(
    x: Array,
    p: Array,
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
    """One SDRE control step of the arm in one compiled call (:func:`sdreapf.riccati.compiled.control_step`)."""
    A, B = arm_sdc(x, p)
    arm_feedforward(x, p, u_ff)
    return control_step(A, B, x, goal, Q0, weights, coefs, dt, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, u, u_ff, info)


# Called from Python at every step: the ahead-of-time export when installed (sdreapf.aot_build).
sdre_step_entry = ahead_of_time("models.planar_arm_kernels", "sdre_step", sdre_step)
arm_rk4_entry = ahead_of_time("models.planar_arm_kernels", "arm_rk4", arm_rk4)
arm_sdc_entry = ahead_of_time("models.planar_arm_kernels", "arm_sdc", arm_sdc)
