r"""The model interface a user implements to put a robot into the SDRE + APF loop.

Two roles are kept apart, so that robustness studies can simulate one model and design with
another:

* a :class:`Plant` is what is simulated: :math:`\dot x = f(x, u)`;
* an :class:`SDCModel` is what the controller believes: the state-dependent coefficient form

  .. math::

      f(x, u_{ff}(x) + u) = A(x)\,x + B(x)\,u ,

  where :math:`u_{ff}(x)` is a feed-forward (e.g. gravity compensation) that makes the goal an
  equilibrium. An SDC model is also a plant (its own ``f``), so the paper's set-up, where the
  design model is simulated, needs one object.

Conventions: SI units and radians; a state is a 1-D float64 array of shape ``(n,)``, an input
``(m,)``; the collision point ``h(x)`` is a position in the world frame, shape ``(dim,)`` with
dim = 2 (planar) or 3, in metres. The controller regulates the error ``e = x - x_goal`` with
``A(x)``; this is exact when ``A(x) x_goal = 0``, which holds for goals at rest when the SDC
columns of the configuration states are zero (both bundled models), and is the usual SDRE
approximation otherwise.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, Self, runtime_checkable

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .compiled import BoundKernels

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class StateGroup:
    """A named slice of the state for plots and summaries (e.g. position, unit ``m``)."""

    name: str
    indices: tuple[int, ...]
    unit: str


class OutputMap(Protocol):
    """Extra per-sample outputs of an agent (e.g. rotor thrusts), computed from (x, u)."""

    @property
    def output_names(self) -> tuple[str, ...]:
        """One name per output."""
        ...

    def __call__(self, x: Array, u: Array) -> Array:
        """Return the outputs, (len(output_names),)."""
        ...


@runtime_checkable
class Plant(Protocol):
    """What is simulated.

    Attributes
    ----------
    state_names, input_names
        One name per state and input entry; their lengths are n and m.
    state_groups
        Named groups of states for plots (position, attitude, ...).

    Notes
    -----
    A plant may also declare ``input_units``, one unit string per input (e.g. ``("N", "N m")``),
    for the unit of the control effort in the summaries. It is optional and so not a member of
    the protocol (an ``isinstance`` check would demand it); :func:`sdreapf.models.kind.input_units_of`
    reads it, and an input without a declared unit counts as ``u`` (effort in ``(u)^2 s``).
    """

    @property
    def state_names(self) -> tuple[str, ...]:
        """One name per state, (n,)."""
        ...

    @property
    def input_names(self) -> tuple[str, ...]:
        """One name per input, (m,)."""
        ...

    @property
    def state_groups(self) -> tuple[StateGroup, ...]:
        """Named groups of states."""
        ...

    def f(self, x: Array, u: Array) -> Array:
        """Return the state derivative, shape (n,)."""
        ...

    def collision_point(self, x: Array) -> Array:
        """Return the point h(x) used for inter-agent distances, shape (dim,), metres."""
        ...


@runtime_checkable
class SDCModel(Plant, Protocol):
    """What the controller believes: A(x), B(x) and a feed-forward, consistent with ``f``."""

    def A(self, x: Array) -> Array:
        """Return the SDC state matrix, shape (n, n)."""
        ...

    def B(self, x: Array) -> Array:
        """Return the SDC input matrix, shape (n, m)."""
        ...

    def feedforward(self, x: Array) -> Array:
        """Return u_ff(x), shape (m,), with f(x, u_ff(x) + u) = A(x) x + B(x) u."""
        ...


def dimensions(model: Plant) -> tuple[int, int]:
    """Return (n, m), the state and input dimensions of a model."""
    return len(model.state_names), len(model.input_names)


def christoffel_coriolis(dM: Array, qd: Array) -> Array:
    r"""Coriolis matrix from the partial derivatives of a mass matrix (Christoffel symbols).

    .. math::

        C_{ij} = \sum_k \tfrac12\left(\frac{\partial M_{ij}}{\partial q_k}
                 + \frac{\partial M_{ik}}{\partial q_j} - \frac{\partial M_{jk}}{\partial q_i}\right)
                 \dot q_k

    With this choice :math:`\dot M - 2C` is skew-symmetric.

    Parameters
    ----------
    dM
        ``dM[k] = dM/dq_k``, shape (n, n, n).
    qd
        Generalized velocities, shape (n,).
    """
    dM_qd = np.tensordot(qd, dM, axes=(0, 0))  # sum_k dM_ij/dq_k qd_k
    # term2_ij = sum_k dM_ik/dq_j qd_k ; term3_ij = sum_k dM_jk/dq_i qd_k
    term2 = np.einsum("jik,k->ij", dM, qd)
    return 0.5 * (dM_qd + term2 - term2.T)


def check_sdc_identity(model: SDCModel, x: Array, u: Array) -> float:
    """Return ``max |f(x, u_ff + u) - (A x + B u)|`` scaled by ``1 + max |f|`` (for tests)."""
    lhs = model.f(x, model.feedforward(x) + u)
    rhs = model.A(x) @ x + model.B(x) @ u
    return float(np.max(np.abs(lhs - rhs)) / (1.0 + np.max(np.abs(lhs))))


Blocks = Sequence[tuple[Sequence[int], Sequence[int]]]
"""Independent (state indices, input indices) blocks: A(x), B(x) and the weights never couple them.

The same type as :data:`sdreapf.riccati.blocks.Blocks`, which the solvers take; declared here so that
the models need nothing from the solvers."""

SDCBlocks = Blocks
"""Independent (state indices, input indices) blocks of an SDC model (see :mod:`sdreapf.riccati.blocks`)."""


class ModelCapabilities:
    """Optional base class of a model: declares what the fast paths may use, with safe defaults.

    A model that derives from it may override

    * ``sdc(x) -> (A, B)``: both matrices from one evaluation (default: ``A(x)``, ``B(x)``);
    * ``sdc_blocks``: the independent blocks of the SDC form (default None: detected by the solver);
    * ``compiled_kernels``: its compiled kernels with their parameters (:class:`~sdreapf.models.compiled.BoundKernels`;
      default None), from which the SDRE controller generates its compiled control step;
    * ``period_kernels``: the kernels whose RK4 is the model's control period (default
      ``compiled_kernels``; None for a model whose period is its own, e.g. a physics engine's);
    * ``compiled_rk4``: ``(x, u, dt, substeps) -> x_next``, a compiled RK4 control period (default:
      the one of ``period_kernels``, None without them);
    * ``with_compiled(enabled)``: the same model with its compiled kernels switched on or off
      (default: the model itself).

    Models that only implement the :class:`Plant` / :class:`SDCModel` protocols get the defaults
    through :func:`sdc_function`, :func:`sdc_blocks_of` and :func:`compiled_rk4_of`.
    """

    sdc_blocks: SDCBlocks | None = None

    def sdc(self, x: Array) -> tuple[Array, Array]:
        """Return (A(x), B(x))."""
        return self.A(x), self.B(x)  # type: ignore[attr-defined]

    @property
    def compiled_kernels(self) -> BoundKernels | None:
        """The model's compiled kernels and their parameter vector, or None (the numpy code only)."""
        return None

    @property
    def period_kernels(self) -> BoundKernels | None:
        """The compiled kernels whose RK4 is this model's control period (default ``compiled_kernels``).

        A model whose period is its own (a physics engine's step) while it declares kernels for its
        controller declares None here: the team loop then steps it with its own ``compiled_rk4``.
        """
        return self.compiled_kernels

    @property
    def compiled_rk4(self) -> Callable[[Array, Array, float, int], Array] | None:
        """A compiled RK4 control period ``(x, u, dt, substeps) -> x_next``, or None (default: the RK4 of ``period_kernels``)."""
        kernels = self.period_kernels
        return None if kernels is None else kernels.rk4

    def with_compiled(self, enabled: bool) -> Self:
        """The same model with its compiled kernels switched on (``enabled``) or off.

        The default returns the model itself: a model without compiled kernels has nothing to switch.
        """
        return self


def sdc_function(model: SDCModel) -> Callable[[Array], tuple[Array, Array]]:
    """``x -> (A(x), B(x))`` of a model, through its ``sdc`` when it declares one."""
    if isinstance(model, ModelCapabilities):
        return model.sdc
    return lambda x: (model.A(x), model.B(x))


def sdc_blocks_of(model: object) -> SDCBlocks | None:
    """The model's declared SDC blocks, or None."""
    return model.sdc_blocks if isinstance(model, ModelCapabilities) else None


def compiled_rk4_of(model: object) -> Callable[[Array, Array, float, int], Array] | None:
    """The model's compiled RK4 control period, or None."""
    return model.compiled_rk4 if isinstance(model, ModelCapabilities) else None


def period_kernels_of(model: object) -> BoundKernels | None:
    """The kernels whose RK4 is the model's control period (:attr:`ModelCapabilities.period_kernels`), or None."""
    return model.period_kernels if isinstance(model, ModelCapabilities) else None
