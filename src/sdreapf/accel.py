"""Optional compiled kernels: numba when it is installed (``pip install sdreapf[fast]``), else nothing.

Compiled kernels are an accelerator, never the only implementation: every kernel has a pure
numpy counterpart that is the reference and is tested against it. ``SDREAPF_NUMBA=0`` in the
environment disables them. Compiled functions are cached on disk (numba ``cache=True``), so the
compile cost (about a minute on a busy 2-core machine, see :func:`njit_inline`) is paid once per machine and source version;
:func:`sdreapf.experiments.runner.warm_up_kernels` loads them ahead of a timed run and reports the seconds.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

_numba: ModuleType | None
try:  # pragma: no cover - depends on the environment
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

AVAILABLE = _numba is not None and os.environ.get("SDREAPF_NUMBA", "1") != "0"
"""True when compiled kernels can be used."""


def njit(function: F) -> F:
    """Compile ``function`` with numba (nopython, cached) when available; otherwise return it unchanged."""
    if not AVAILABLE or _numba is None:  # AVAILABLE implies the import succeeded
        return function
    # A numba Dispatcher is called as the function it compiles.
    return cast(F, _numba.njit(cache=True, nogil=True)(function))


def njit_inline(function: F) -> F:
    """As :func:`njit`, and inlined (numba IR) into every compiled caller instead of linked as a library.

    For a kernel whose callers are compiled: numba re-optimizes a callee's whole library (with
    everything it calls) in every library that links it, so a wrapper level over a large call
    tree costs as much LLVM time as the tree itself. Inlined, the callee's code is typed and
    optimized once per caller; the arithmetic is the same (no fast-math), so are the results.
    Called from Python it is compiled as :func:`njit` does.
    """
    if not AVAILABLE or _numba is None:
        return function
    return cast(F, _numba.njit(cache=True, nogil=True, inline="always")(function))
