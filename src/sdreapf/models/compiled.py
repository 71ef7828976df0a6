r"""A model's compiled kernels as it declares them: named parameters, the kernels, the ones derived from them.

A kind of model with compiled kernels (e.g. :mod:`.hexarotor_kernels`) declares, next to them,

* a :class:`ParameterLayout`: the names of the entries of its parameter vector ``p``, in order
  (the kernels read ``p[PARAMETERS.index("mass_kg")]``, never a bare position);
* a :class:`ModelKernels`: its SDC matrices :math:`A(x), B(x)`, feed-forward :math:`u_{ff}(x)`
  and dynamics :math:`f(x, u)`, each a compiled function of ``(x, ..., p)``. The RK4 control period
  is derived from ``f`` (:func:`sdreapf.rk4.compiled_rk4`), the SDRE control step from ``sdc``
  and ``feedforward`` by the controller (:mod:`sdreapf.control.compiled_step`).

A model instance declares its kernels with its parameter vector, a :class:`BoundKernels`, through
:attr:`sdreapf.models.base.ModelCapabilities.compiled_kernels` (None: no compiled kernels).
Every kernel has a numpy twin in the model class, which is the reference the tests compare with.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import accel
from ..rk4 import PeriodKernel, compiled_rk4

Array = NDArray[np.float64]

_PACKAGE = __name__.partition(".")[0]


@dataclass(frozen=True, slots=True)
class ParameterLayout:
    """The names of a kernel parameter vector's entries, in order.

    An entry of a vector-valued parameter is named ``name[i]`` (e.g. ``drag_kg_per_s[0]``); units are
    part of the names, as in the models' parameter classes.
    """

    names: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"parameter names repeat: {self.names}")

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of the entry ``name`` in the vector."""
        return self.names.index(name)

    def start(self, name: str, count: int) -> int:
        """Position of ``name[0]``, checking that ``name[1]`` ... ``name[count - 1]`` follow it."""
        first = self.index(f"{name}[0]")
        if self.names[first : first + count] != tuple(f"{name}[{i}]" for i in range(count)):
            raise ValueError(f"{name}[0] ... {name}[{count - 1}] are not consecutive in {self.names}")
        return first

    def vector(self, **values: float | Sequence[float]) -> Array:
        """The parameter vector, (len(names),) float64, from every entry's value by name.

        A sequence given for ``name`` fills ``name[0]``, ``name[1]``, ...

        Raises
        ------
        ValueError
            An entry of the layout is missing, or a value names no entry.
        """
        flat: dict[str, float] = {}
        for name, value in values.items():
            if isinstance(value, int | float):
                flat[name] = float(value)
            else:
                flat.update({f"{name}[{i}]": float(v) for i, v in enumerate(value)})
        if set(flat) != set(self.names):
            raise ValueError(f"parameters missing: {sorted(set(self.names) - set(flat))}, unknown: {sorted(set(flat) - set(self.names))}")
        return np.array([flat[name] for name in self.names], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class ModelKernels:
    """The compiled kernels of one kind of model, declared by the module that defines them.

    Attributes
    ----------
    module
        The declaring module's ``__name__``. The kernels derived here are functions of it by name,
        ``<prefix>_rk4`` and the controller's ``<prefix>_sdre_step`` (what :func:`sdreapf.accel.kernel`
        and the ahead-of-time build look up).
    prefix
        Prefix of the derived kernels' names (e.g. ``"hover"``).
    state_size, input_size
        n and m.
    parameters
        The layout of the parameter vector ``p`` every kernel takes last.
    sdc
        ``(x (n,), p) -> (A (n, n), B (n, m))``.
    feedforward
        ``(x (n,), p, u_ff (m,)) -> None``: writes :math:`u_{ff}(x)` into ``u_ff``.
    f
        ``(x (n,), u (m,), p) -> dx/dt (n,)``.
    rk4
        ``(x, u, dt, substeps, p) -> x(t + dt)``: the RK4 control period over ``f`` (derived).
    rk4_entry, sdc_entry
        ``rk4`` and ``sdc`` for calls from Python: their ahead-of-time exports when the extension has them.
    point
        ``(x (n,), p, out (dim,)) -> None``: writes the model's collision point :math:`h(x)` (m) into
        ``out``, the arithmetic of its ``collision_point``; None when the kind declares none (the team
        loop's fused segments, :mod:`sdreapf.sim.segment`, then do not run for it).
    """

    module: str
    prefix: str
    state_size: int
    input_size: int
    parameters: ParameterLayout
    sdc: Callable[..., tuple[Array, Array]]
    feedforward: Callable[..., None]
    f: Callable[..., Array]
    point: Callable[..., None] | None = None
    rk4: PeriodKernel = field(init=False)
    rk4_entry: PeriodKernel = field(init=False)
    sdc_entry: Callable[..., tuple[Array, Array]] = field(init=False)

    def __post_init__(self) -> None:
        rk4 = compiled_rk4(self.f, self.state_size, self.module, f"{self.prefix}_rk4")
        object.__setattr__(self, "rk4", rk4)
        object.__setattr__(self, "rk4_entry", self.ahead_of_time(f"{self.prefix}_rk4", rk4))
        object.__setattr__(self, "sdc_entry", self.ahead_of_time(accel.python_function(self.sdc).__name__, self.sdc))
        accel.hold_kernels(self)  # its just-in-time kernels become dispatchers when numba is bound, as module globals do

    def ahead_of_time(self, function: str, jitted: Any) -> Any:
        """``jitted``, or its ahead-of-time export as the function ``function`` of the declaring module (:func:`sdreapf.accel.ahead_of_time`).

        Only the package's own modules are exported: a user's module of the same name is not one of them.
        """
        if not self.module.startswith(_PACKAGE + "."):
            return jitted
        return accel.ahead_of_time(self.module.removeprefix(_PACKAGE + "."), function, jitted)

    def bind(self, params: Array) -> BoundKernels:
        """These kernels with a model instance's parameter vector."""
        return BoundKernels(self, params)


@dataclass(frozen=True, eq=False, slots=True)
class BoundKernels:
    """A model instance's compiled kernels: the kind's :class:`ModelKernels` and the parameter vector ``params``."""

    kernels: ModelKernels
    params: Array

    def __post_init__(self) -> None:
        params = np.ascontiguousarray(self.params, dtype=np.float64)
        if params.shape != (len(self.kernels.parameters),):
            names = self.kernels.parameters.names
            raise ValueError(f"the {self.kernels.prefix} kernels take {len(names)} parameters {names}, got shape {params.shape}")
        object.__setattr__(self, "params", params)

    def sdc(self, x: Array) -> tuple[Array, Array]:
        """(A(x), B(x)), (n, n) and (n, m); a batch or a list of states takes the just-in-time kernel."""
        k = self.kernels
        return accel.by_shape(k.sdc_entry, k.sdc, x, (k.state_size,), self.params)

    def f(self, x: Array, u: Array) -> Array:
        """dx/dt at (x, u), (n,)."""
        return self.kernels.f(x, u, self.params)

    @property
    def rk4(self) -> Callable[[Array, Array, float, int], Array]:
        """``(x, u, dt, substeps) -> x(t + dt)``: one RK4 control period with u held, compiled (for a loop: fetch it once).

        A just-in-time period is held as its dispatcher (numba is bound now): no stand-in's Python call at every period.
        """
        return accel.guarded_rk4(accel.dispatcher(self.kernels.rk4_entry), self.params)
