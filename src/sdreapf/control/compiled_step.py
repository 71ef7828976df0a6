r"""The SDRE control step in one compiled call, generated once per kind of model from the kernels it declares.

At the state :math:`x` the step forms :math:`A(x), B(x)` with the model's ``sdc`` kernel and
:math:`u_{ff}(x)` with its ``feedforward`` kernel (:class:`~sdreapf.models.compiled.ModelKernels`),
then runs :func:`sdreapf.riccati.compiled.control_step`: :math:`Q(x)`, the checked warm solve of
:math:`K`, and :math:`u = u_{ff}(x) - R^{-1} B^\top K (x - x_g)`. It is what
:class:`~sdreapf.control.sdre.SDREController` calls at every step when the model declares compiled
kernels and the solver lends its compiled warm state; its numpy twin is the controller's general
path (``tests/test_compiled_step.py`` compares the two).

:func:`sdre_step_of` makes one compiled copy of :func:`_sdre_step` per :class:`ModelKernels` with the
model's kernels linked in (:func:`sdreapf.accel.njit_specialized`), named ``<prefix>_sdre_step``
in the module that declares them; the ahead-of-time build (:mod:`sdreapf.aot_build`) exports those
of the package's models.

:func:`sdre_group_step_of` makes the team version ``<prefix>_sdre_group_step`` of the same kind: one call
that runs the kind's compiled step for each robot k of a list over stacked arrays (row k of each
is robot k's argument), for :class:`~sdreapf.control.sdre_group.SDREGroup`. It calls the very
per-robot step (the same compiled function), so each robot's outputs and warm state are those of
its own call, bit for bit.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import accel
from ..models.base import Array
from ..models.compiled import ModelKernels
from ..riccati.compiled import control_step

CompiledStep = Callable[..., int]
"""``(x, p, goal, Q0, weights, coefs, dt, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, u, u_ff, info) -> code``:
the model's parameters ``p``, the controller's goal and weights, the solver's compiled warm state
(:class:`~sdreapf.riccati.core.CompiledWarmState`), the outputs; the code of :func:`~sdreapf.riccati.compiled.control_step`."""
CompiledGroupStep = Callable[..., None]
"""``(members, x, p, goal, Q0, weights, coefs, dt, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, u, u_ff, info, codes) -> None``:
:data:`CompiledStep`'s arguments stacked over N robots (a leading axis N; ``dt`` and ``ix`` shared), for the robots
``members`` (int64 indices into that axis); ``codes[k]`` receives robot k's code."""


def _model_sdc(x: Array, p: Array) -> tuple[Array, Array]:
    """Stands for the model's ``sdc`` kernel in :func:`_sdre_step`; :func:`sdre_step_of` binds the real one."""
    raise NotImplementedError("a compiled SDRE step is made by sdre_step_of(kernels)")


def _model_feedforward(x: Array, p: Array, u_ff: Array) -> None:
    """Stands for the model's ``feedforward`` kernel in :func:`_sdre_step`; :func:`sdre_step_of` binds the real one."""
    raise NotImplementedError("a compiled SDRE step is made by sdre_step_of(kernels)")


def _sdre_step(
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
    """One SDRE control step of a model: A(x), B(x) and ``u_ff`` (written into ``u_ff``) from its kernels, then :func:`control_step`."""
    A, B = _model_sdc(x, p)
    _model_feedforward(x, p, u_ff)
    return control_step(A, B, x, goal, Q0, weights, coefs, dt, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, u, u_ff, info)


@dataclass(frozen=True)
class GeneratedStep:
    """A kind of model's compiled SDRE step.

    Attributes
    ----------
    kernel
        The just-in-time kernel (:data:`CompiledStep`).
    entry
        What Python calls: the ahead-of-time export when the extension has it, else ``kernel``.
        An export does not check its arguments: every array is C-contiguous with the declared dtype.
    """

    kernel: CompiledStep
    entry: CompiledStep


_generated: dict[ModelKernels, GeneratedStep] = {}
_generating = threading.Lock()


def sdre_step_of(kernels: ModelKernels) -> GeneratedStep:
    """The compiled SDRE step of the model kind ``kernels``, generated on the first request and kept."""
    with _generating:
        made = _generated.get(kernels)
        if made is None:
            name = f"{kernels.prefix}_sdre_step"
            kernel = accel.njit_specialized(_sdre_step, kernels.module, name, _model_sdc=kernels.sdc, _model_feedforward=kernels.feedforward)
            made = _generated[kernels] = accel.hold_kernels(GeneratedStep(kernel, kernels.ahead_of_time(name, kernel)))
        return made


def _member_step(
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
    """Stands for the kind's compiled :func:`_sdre_step` in :func:`_sdre_group_step`; :func:`sdre_group_step_of` binds the real one."""
    raise NotImplementedError("a compiled group step is made by sdre_group_step_of(kernels)")


def _sdre_group_step(
    members: np.ndarray,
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
    codes: np.ndarray,
) -> None:
    """The kind's SDRE step for each robot ``k`` of ``members`` on row k of every stacked array; its code into ``codes[k]``.

    ``weights`` (N, T, n) and ``coefs`` (N, T) are zero-padded to the largest term count T: a
    padded term adds nothing (its entry weights are 0, which :func:`control_step` skips).
    """
    for j in range(members.shape[0]):
        k = members[j]
        codes[k] = _member_step(
            x[k],
            p[k],
            goal[k],
            Q0[k],
            weights[k],
            coefs[k],
            dt,
            ix,
            Rinv[k],
            Kst[k],
            Cst[k],
            states[k],
            settings[k],
            out[k],
            K_out[k],
            gain_out[k],
            u[k],
            u_ff[k],
            info[k],
        )


@dataclass(frozen=True)
class GeneratedGroupStep:
    """A kind of model's compiled SDRE step over a group of robots (:data:`CompiledGroupStep`).

    Attributes
    ----------
    kernel
        The just-in-time kernel.
    entry
        What Python calls: the ahead-of-time export when the extension has it, else ``kernel``
        (an export does not check its arguments: C-contiguous arrays of the declared dtypes).
    """

    kernel: CompiledGroupStep
    entry: CompiledGroupStep


_generated_groups: dict[ModelKernels, GeneratedGroupStep] = {}


def sdre_group_step_of(kernels: ModelKernels) -> GeneratedGroupStep:
    """The compiled group step of the model kind ``kernels`` (over its :func:`sdre_step_of` kernel), generated on the first request and kept."""
    single = sdre_step_of(kernels)
    with _generating:
        made = _generated_groups.get(kernels)
        if made is None:
            name = f"{kernels.prefix}_sdre_group_step"
            kernel = accel.njit_specialized(_sdre_group_step, kernels.module, name, _member_step=single.kernel)
            made = _generated_groups[kernels] = accel.hold_kernels(GeneratedGroupStep(kernel, kernels.ahead_of_time(name, kernel)))
        return made
