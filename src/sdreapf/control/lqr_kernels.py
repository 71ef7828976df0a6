r"""The compiled control step of :class:`~sdreapf.control.lqr.LQRController`, one per kind of model.

:math:`u = u_{ff}(x) - G\,(x - x_g)` with :math:`u_{ff}` from the model kind's ``feedforward``
kernel (:class:`~sdreapf.models.compiled.ModelKernels`) and :math:`G(x - x_g)` by ``np.dot``
(BLAS ``gemv``, as NumPy's ``@``): the arithmetic of the controller's numpy step, its reference
twin. :func:`lqr_step_of` generates it per kind (:func:`sdreapf.accel.njit_specialized`), named
``<prefix>_lqr_step`` in the kind's module (its ahead-of-time export is used when the extension
has one).

Shapes: ``x``, ``goal`` (n,); ``p`` the kind's parameter vector; ``gain`` (m, n) C-contiguous;
``u``, ``u_ff`` (m,) (written).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .. import accel
from ..models.compiled import ModelKernels

Array = NDArray[np.float64]

LQRStep = Callable[[Array, Array, Array, Array, Array, Array], None]
"""``(x, p, goal, gain, u, u_ff) -> None``: writes u and u_ff."""


def _model_feedforward(x: Array, p: Array, u_ff: Array) -> None:
    """Stands for the model's ``feedforward`` kernel in :func:`_lqr_step`; :func:`lqr_step_of` binds the real one."""
    raise NotImplementedError("bound by lqr_step_of")


def _lqr_step(x: Array, p: Array, goal: Array, gain: Array, u: Array, u_ff: Array) -> None:
    """u_ff(x) into ``u_ff``, u = u_ff - gain (x - goal) into ``u``."""
    _model_feedforward(x, p, u_ff)
    feedback = np.dot(gain, x - goal)
    for k in range(u.shape[0]):
        u[k] = u_ff[k] - feedback[k]


@dataclass(frozen=True)
class GeneratedLQRStep:
    """A kind of model's compiled LQR step: the just-in-time ``kernel`` and what Python calls, ``entry`` (its export, or the kernel)."""

    kernel: LQRStep
    entry: LQRStep


_generated: dict[ModelKernels, GeneratedLQRStep] = {}
_generating = threading.Lock()


def lqr_step_of(kernels: ModelKernels) -> GeneratedLQRStep:
    """The compiled LQR step of the model kind ``kernels``, generated on the first request and kept."""
    with _generating:
        made = _generated.get(kernels)
        if made is None:
            name = f"{kernels.prefix}_lqr_step"
            kernel = accel.njit_specialized(_lqr_step, kernels.module, name, _model_feedforward=kernels.feedforward)
            made = _generated[kernels] = accel.hold_kernels(GeneratedLQRStep(kernel, kernels.ahead_of_time(name, kernel)))
        return made
