"""The agents of a built scenario with other CARE solvers, and their models' compiled kernels on or off.

What the benchmark's comparisons run: the same team (plants, goals, weights, failure policies,
control periods, how far each robot reads the others), built again by
:func:`sdreapf.config.build.build` from the same validated scenario, with the solver
``make(design, checks)`` given to each SDRE controller (fresh for the run: solvers keep warm starts
between calls) and, when asked, the models' compiled kernels switched
(:meth:`~sdreapf.models.base.ModelCapabilities.with_compiled`; a model that does not derive from it
has no compiled kernels to switch and is kept).
"""

from __future__ import annotations

from typing import TypeVar

from ..config.build import SolverFactory, build
from ..config.scenario import BuiltScenario
from ..models.base import ModelCapabilities
from ..sim.config import Agent

Model = TypeVar("Model")


def kernels_switched(model: Model, enabled: bool) -> Model:
    """``model`` with its compiled kernels on (``enabled``, where numba is available) or off; itself when it declares none."""
    return model.with_compiled(enabled) if isinstance(model, ModelCapabilities) else model


def with_solvers(built: BuiltScenario, make: SolverFactory, *, compiled: bool | None = None) -> list[Agent]:
    """The agents of ``built`` again, every SDRE controller with the solver ``make(design, checks)``, and (``compiled`` not None) the kernels switched."""
    return list(build(built.scenario, solvers=make, compiled=compiled).agents)
