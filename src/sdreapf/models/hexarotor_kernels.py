r"""Compiled kernels of the hexarotor hover model: SDC matrices, feed-forward and dynamics (:data:`HOVER`).

The same formulas as :class:`sdreapf.models.hexarotor.HexarotorHover` (the reference, written
with the shared mechanical blocks), written as scalar loops that numba compiles
(:mod:`sdreapf.accel`); tests compare the two. The parameter vector ``p`` (8,) has the entries
:data:`PARAMETERS`, named as the fields of :class:`~sdreapf.models.hexarotor.HexarotorParams` (SI
units). The RK4 control period (``hover_rk4``) is derived from :func:`hover_f`
(:func:`sdreapf.rk4.compiled_rk4`) and the SDRE control step (``hover_sdre_step``) from
:func:`hover_sdc` and :func:`hover_feedforward` by the controller (:mod:`sdreapf.control.compiled_step`).

Rotational terms at :math:`\eta = (\phi, \theta, \psi)`, body rates :math:`\omega`:
:math:`J = W^\top I W`, :math:`\partial J/\partial\eta_k = \partial W_k^\top I W + (\cdot)^\top`
(zero for :math:`\psi`), :math:`\dot\eta = T\omega`, Christoffel
:math:`C_{ij} = \tfrac12\sum_k(\partial_k J_{ij} + \partial_j J_{ik} - \partial_i J_{jk})\dot\eta_k`,
then :math:`M^{-1} = J^{-1}` and :math:`-J^{-1}C`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..accel import njit, njit_inline
from .base import Array
from .compiled import ModelKernels, ParameterLayout

PARAMETERS = ParameterLayout(
    ("mass_kg", "gravity_m_s2", "drag_kg_per_s[0]", "drag_kg_per_s[1]", "drag_kg_per_s[2]", "inertia_kg_m2[0]", "inertia_kg_m2[1]", "inertia_kg_m2[2]")
)
"""The entries of ``p``: mass m (kg), gravity g (m/s^2), drag D (kg/s, x y z), inertia I (kg m^2, xx yy zz)."""

_MASS = PARAMETERS.index("mass_kg")
_GRAVITY = PARAMETERS.index("gravity_m_s2")
_DRAG = PARAMETERS.start("drag_kg_per_s", 3)
_INERTIA = PARAMETERS.start("inertia_kg_m2", 3)

IndexArray = NDArray[np.int64]


@njit_inline
def rotation_zyx_into(cph: float, sph: float, cth: float, sth: float, cps: float, sps: float, R: Array) -> None:
    """Body-to-world R = Rz(psi) Ry(theta) Rx(phi) into ``R`` (3, 3) from the cosines and sines of (phi, theta, psi).

    The arithmetic of :func:`sdreapf.models.hexarotor.rotation_zyx`. The callers compute the six
    once: most of them need them again (the Euler-rate maps).
    """
    R[0, 0], R[0, 1], R[0, 2] = cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph
    R[1, 0], R[1, 1], R[1, 2] = sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph
    R[2, 0], R[2, 1], R[2, 2] = -sth, cth * sph, cth * cph


@njit
def _rotational(x: Array, p: Array) -> tuple[Array, Array, Array, Array]:
    """Return R (body to world), T (Euler-rate map), J^-1 and -J^-1 C, each (3, 3).

    Explicit 3 x 3 loops and the cofactor inverse: on these sizes BLAS and LAPACK calls cost more
    than the arithmetic.
    """
    cph, sph = math.cos(x[3]), math.sin(x[3])
    cth, sth = math.cos(x[4]), math.sin(x[4])
    cps, sps = math.cos(x[5]), math.sin(x[5])
    R = np.empty((3, 3))
    rotation_zyx_into(cph, sph, cth, sth, cps, sps, R)
    W = np.zeros((3, 3))
    W[0, 0], W[0, 2] = 1.0, -sth
    W[1, 1], W[1, 2] = cph, cth * sph
    W[2, 1], W[2, 2] = -sph, cth * cph
    T = np.zeros((3, 3))
    T[0, 0], T[0, 1], T[0, 2] = 1.0, sph * sth / cth, cph * sth / cth
    T[1, 1], T[1, 2] = cph, -sph
    T[2, 1], T[2, 2] = sph / cth, cph / cth
    dW = np.zeros((2, 3, 3))  # d/dphi, d/dtheta (W does not depend on psi)
    dW[0, 1, 1], dW[0, 1, 2], dW[0, 2, 1], dW[0, 2, 2] = -sph, cth * cph, -cph, -cth * sph
    dW[1, 0, 2], dW[1, 1, 2], dW[1, 2, 2] = -cth, -sth * sph, -sth * cph
    J = np.zeros((3, 3))
    dJ = np.zeros((3, 3, 3))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for m in range(3):
                acc += p[_INERTIA + m] * W[m, i] * W[m, j]
            J[i, j] = acc
            for k in range(2):
                acc = 0.0
                for m in range(3):
                    acc += p[_INERTIA + m] * (dW[k, m, i] * W[m, j] + W[m, i] * dW[k, m, j])
                dJ[k, i, j] = acc
    qd = np.zeros(3)
    for i in range(3):
        for j in range(3):
            qd[i] += T[i, j] * x[9 + j]
    C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += dJ[k, i, j] * qd[k] + dJ[j, i, k] * qd[k] - dJ[i, j, k] * qd[k]
            C[i, j] = 0.5 * acc
    # cofactor inverse of the symmetric positive definite J (det > 0 away from theta = +-90 deg)
    J_inv = np.empty((3, 3))
    J_inv[0, 0] = J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1]
    J_inv[0, 1] = J[0, 2] * J[2, 1] - J[0, 1] * J[2, 2]
    J_inv[0, 2] = J[0, 1] * J[1, 2] - J[0, 2] * J[1, 1]
    J_inv[1, 0] = J[1, 2] * J[2, 0] - J[1, 0] * J[2, 2]
    J_inv[1, 1] = J[0, 0] * J[2, 2] - J[0, 2] * J[2, 0]
    J_inv[1, 2] = J[0, 2] * J[1, 0] - J[0, 0] * J[1, 2]
    J_inv[2, 0] = J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]
    J_inv[2, 1] = J[0, 1] * J[2, 0] - J[0, 0] * J[2, 1]
    J_inv[2, 2] = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    det = J[0, 0] * J_inv[0, 0] + J[0, 1] * J_inv[1, 0] + J[0, 2] * J_inv[2, 0]
    minus_Jinv_C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            J_inv[i, j] /= det
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += J_inv[i, k] * C[k, j]
            minus_Jinv_C[i, j] = -acc
    return R, T, J_inv, minus_Jinv_C


@njit
def hover_sdc(x: Array, p: Array) -> tuple[Array, Array]:
    """A(x) (12, 12) and B(x) (12, 6) of the hover model."""
    R, T, J_inv, minus_Jinv_C = _rotational(x, p)
    A = np.zeros((12, 12))
    B = np.zeros((12, 6))
    for i in range(3):
        A[6 + i, 6 + i] = -p[_DRAG + i] / p[_MASS]
        for j in range(3):
            A[i, 6 + j] = R[i, j]
            A[3 + i, 9 + j] = T[i, j]
            A[9 + i, 9 + j] = minus_Jinv_C[i, j]
            B[6 + i, j] = R[i, j] / p[_MASS]
            B[9 + i, 3 + j] = J_inv[i, j]
    return A, B


@njit
def hover_f(x: Array, u: Array, p: Array) -> Array:
    """Hover-model dynamics f(x, u), (12,): A(x) x + B(x) u - g e_z on the vertical velocity."""
    R, T, J_inv, minus_Jinv_C = _rotational(x, p)
    xdot = np.empty(12)
    for i in range(3):
        pos = 0.0
        att = 0.0
        vel = -p[_DRAG + i] / p[_MASS] * x[6 + i]
        rate = 0.0
        for j in range(3):
            pos += R[i, j] * x[6 + j]
            att += T[i, j] * x[9 + j]
            vel += R[i, j] / p[_MASS] * u[j]
            rate += minus_Jinv_C[i, j] * x[9 + j] + J_inv[i, j] * u[3 + j]
        xdot[i], xdot[3 + i], xdot[6 + i], xdot[9 + i] = pos, att, vel, rate
    xdot[8] -= p[_GRAVITY]
    return xdot


@njit_inline  # into the generated SDRE step, as the few lines it is
def hover_feedforward(x: Array, p: Array, u_ff: Array) -> None:
    """Gravity compensation u_ff = [m g R^T e3, 0] into ``u_ff`` (6,), as :meth:`~sdreapf.models.hexarotor.HexarotorHover.feedforward`."""
    mg = p[_MASS] * p[_GRAVITY]
    cth = math.cos(x[4])
    u_ff[0] = mg * -math.sin(x[4])
    u_ff[1] = mg * (cth * math.sin(x[3]))
    u_ff[2] = mg * (cth * math.cos(x[3]))
    u_ff[3] = u_ff[4] = u_ff[5] = 0.0


HOVER_POINT_INPUTS = 6
"""m of the hover model's point dynamics: :math:`B_p` has six columns (force, then the torques' zero columns)."""


@njit_inline  # into hover_point and hover_point_team: one robot's arithmetic, written once
def hover_point_into(x: Array, p: Array, R: Array, v1: Array, inner: Array, RR: Array, P: Array, V: Array, A0: Array, Bp: Array) -> None:
    r"""One robot's centre dynamics into ``P``, ``V``, ``A0`` (3,) and ``Bp[:, :6]`` (3, >= 6); ``R``, ``RR`` (3, 3), ``v1``, ``inner`` (3,) are scratch.

    The formulas of :func:`sdreapf.models.hexarotor.hover_point_dynamics` (its reference twin):
    :math:`v = R\upsilon_1`, :math:`a_0 = R(\upsilon_2\times\upsilon_1 - D\upsilon_1/m) - g R e_3`,
    :math:`B_p = [R R / m,\ 0]`. The products are ``np.dot`` into the outputs (BLAS, as NumPy's ``@`` in the twin).
    Columns of ``Bp`` past the sixth are not written.
    """
    rotation_zyx_into(math.cos(x[3]), math.sin(x[3]), math.cos(x[4]), math.sin(x[4]), math.cos(x[5]), math.sin(x[5]), R)
    mass, g = p[_MASS], p[_GRAVITY]
    v1[0], v1[1], v1[2] = x[6], x[7], x[8]
    w0, w1, w2 = x[9], x[10], x[11]
    inner[0] = (w1 * v1[2] - w2 * v1[1]) - (p[_DRAG] * v1[0]) / mass
    inner[1] = (w2 * v1[0] - w0 * v1[2]) - (p[_DRAG + 1] * v1[1]) / mass
    inner[2] = (w0 * v1[1] - w1 * v1[0]) - (p[_DRAG + 2] * v1[2]) / mass
    np.dot(R, inner, A0)
    for i in range(3):
        A0[i] -= g * R[i, 2]
    np.dot(R, R, RR)
    for i in range(3):
        for j in range(3):
            Bp[i, j] = RR[i, j] / mass
        for j in range(3, HOVER_POINT_INPUTS):
            Bp[i, j] = 0.0
        P[i] = x[i]
    np.dot(R, v1, V)


@njit
def hover_point(x: Array, p: Array) -> tuple[Array, Array, Array, Array]:
    r"""The centre's position, velocity and :math:`\ddot p = a_0 + B_p u` under the hover model: (p (3,), v (3,), a0 (3,), Bp (3, 6)).

    :func:`hover_point_into` into new arrays (the reference twin:
    :func:`sdreapf.models.hexarotor.hover_point_dynamics`); :func:`hover_point_team` is its team twin.
    """
    P, V, A0 = np.empty(3), np.empty(3), np.empty(3)
    Bp = np.empty((3, HOVER_POINT_INPUTS))
    hover_point_into(x, p, np.empty((3, 3)), np.empty(3), np.empty(3), np.empty((3, 3)), P, V, A0, Bp)
    return P, V, A0, Bp


@njit
def hover_point_team(which: IndexArray, X: Array, params: Array, P: Array, V: Array, A0: Array, Bp: Array) -> None:
    r"""The centre dynamics of the robots ``which`` (K,) of a team in one call: :func:`hover_point` of each, into the rows of the outputs.

    For every k in ``which``: ``P[k], V[k], A0[k]`` (3,) and ``Bp[k, :, :6]`` from the state ``X[k]``
    (12,) and the parameters ``params[k]`` (8,) (:data:`PARAMETERS`); the other rows, and the columns of
    ``Bp`` (N, 3, >= 6) past the sixth, are not written. The arithmetic of :func:`hover_point`
    (:func:`hover_point_into`), with its scratch made once per call: no array per robot.
    """
    R, RR = np.empty((3, 3)), np.empty((3, 3))
    v1, inner = np.empty(3), np.empty(3)
    for k in which:
        hover_point_into(X[k], params[k], R, v1, inner, RR, P[k], V[k], A0[k], Bp[k])


@njit
def hover_collision_point(x: Array, p: Array, out: Array) -> None:
    """The centre of mass (x, y, z) (m) into ``out`` (3,): :meth:`~sdreapf.models.hexarotor.HexarotorHover.collision_point`."""
    out[0] = x[0]
    out[1] = x[1]
    out[2] = x[2]


HOVER = ModelKernels(__name__, "hover", 12, 6, PARAMETERS, sdc=hover_sdc, feedforward=hover_feedforward, f=hover_f, point=hover_collision_point)
"""The hover model's kernels, as :class:`~sdreapf.models.hexarotor.HexarotorHover` declares them."""
