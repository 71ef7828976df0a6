r"""Compiled velocity tracker of ORCA: :class:`~sdreapf.control.orca.HoverVelocityTracker`'s law in one call, one per kind of model.

With :math:`R = R(\eta)` (ZYX, :func:`sdreapf.models.hexarotor_kernels.rotation_zyx_into`),
:math:`\upsilon_1^{ref} = R^\top v^*`, :math:`u_{ff}` from the model kind's ``feedforward``
kernel (:class:`~sdreapf.models.compiled.ModelKernels`) plus :math:`R^\top (D\,\upsilon_1^{ref})`
on the forces, and :math:`z - z^{ref} = [\eta - \eta_g, \upsilon_1 - \upsilon_1^{ref}, \upsilon_2]`:

.. math::

    u = u_{ff} - G\,(z - z^{ref}),

the products by ``np.dot`` (BLAS ``gemv``, as NumPy's ``@``): the arithmetic of the tracker's
numpy call, its reference twin. :func:`hover_tracker_of` generates it per kind of model
(:func:`sdreapf.accel.njit_specialized`), named ``<prefix>_orca_hover_track`` in the kind's module
(its ahead-of-time export is used when the extension has one).

Shapes: ``x`` (12,), ``v_star`` (3,) m/s, ``p`` the kind's parameter vector, ``eta_goal`` (3,) rad,
``gain`` (6, 9) C-contiguous, ``drag`` (3,) kg/s, ``u``, ``u_ff`` (6,) (written).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .. import accel
from ..models.compiled import ModelKernels
from ..models.hexarotor_kernels import rotation_zyx_into

Array = NDArray[np.float64]

HoverTrack = Callable[[Array, Array, Array, Array, Array, Array, Array, Array], None]
"""``(x, v_star, p, eta_goal, gain, drag, u, u_ff) -> None``: writes u and u_ff."""


def _model_feedforward(x: Array, p: Array, u_ff: Array) -> None:
    """Stands for the model's ``feedforward`` kernel in :func:`_hover_track`; :func:`hover_tracker_of` binds the real one."""
    raise NotImplementedError("bound by hover_tracker_of")


def _hover_track(x: Array, v_star: Array, p: Array, eta_goal: Array, gain: Array, drag: Array, u: Array, u_ff: Array) -> None:
    """The hover tracker's (u, u_ff) into ``u`` and ``u_ff`` (module docstring)."""
    R = np.empty((3, 3))
    rotation_zyx_into(math.cos(x[3]), math.sin(x[3]), math.cos(x[4]), math.sin(x[4]), math.cos(x[5]), math.sin(x[5]), R)
    Rt = R.T
    v1_ref = np.dot(Rt, v_star)
    _model_feedforward(x, p, u_ff)
    push = np.dot(Rt, drag * v1_ref)
    for k in range(3):
        u_ff[k] += push[k]
    error = x[3:12].copy()
    for k in range(3):
        error[k] -= eta_goal[k]
        error[3 + k] -= v1_ref[k]
    feedback = np.dot(gain, error)
    for k in range(u.shape[0]):
        u[k] = u_ff[k] - feedback[k]


@dataclass(frozen=True)
class GeneratedTracker:
    """A kind of model's compiled hover tracker: the just-in-time ``kernel`` and what Python calls, ``entry`` (its export, or the kernel)."""

    kernel: HoverTrack
    entry: HoverTrack


_generated: dict[ModelKernels, GeneratedTracker] = {}
_generating = threading.Lock()


def hover_tracker_of(kernels: ModelKernels) -> GeneratedTracker:
    """The compiled hover tracker of the model kind ``kernels``, generated on the first request and kept."""
    with _generating:
        made = _generated.get(kernels)
        if made is None:
            name = f"{kernels.prefix}_orca_hover_track"
            kernel = accel.njit_specialized(_hover_track, kernels.module, name, _model_feedforward=kernels.feedforward)
            made = _generated[kernels] = accel.hold_kernels(GeneratedTracker(kernel, kernels.ahead_of_time(name, kernel)))
        return made
