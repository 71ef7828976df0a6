"""Optional compiled kernels: numba when it is installed (``pip install sdreapf[fast]``), else nothing.

Compiled kernels are an accelerator, never the only implementation: every kernel has a pure
numpy counterpart that is the reference and is tested against it. ``SDREAPF_NUMBA=0`` in the
environment disables them. Compiled functions are cached on disk (numba ``cache=True``), so the
compile cost (a few seconds) is paid once per machine and kernel; :func:`warm_up_seconds` reports
what a process spent on loading or compiling.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

try:  # pragma: no cover - depends on the environment
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

AVAILABLE = _numba is not None and os.environ.get("SDREAPF_NUMBA", "1") != "0"
"""True when compiled kernels can be used."""

_warm_up: dict[str, float] = {}


def njit(function: F) -> F:
    """Compile ``function`` with numba (nopython, cached) when available; otherwise return it unchanged."""
    if not AVAILABLE:
        return function
    return _numba.njit(cache=True, nogil=True)(function)  # type: ignore[union-attr, no-any-return]


def warm_up(name: str, call: Callable[[], object]) -> float:
    """Run ``call`` once (the first call loads or compiles its kernels) and record the seconds it took."""
    if name not in _warm_up:
        started = time.perf_counter()
        call()
        _warm_up[name] = time.perf_counter() - started
    return _warm_up[name]


def warm_up_seconds() -> dict[str, float]:
    """Seconds spent loading or compiling each warmed-up kernel group in this process."""
    return dict(_warm_up)
