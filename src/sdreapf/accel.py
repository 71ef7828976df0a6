"""Optional compiled kernels: numba when it is installed (``pip install sdreapf[fast]``), else nothing.

Compiled kernels are an accelerator, never the only implementation: every kernel has a pure
numpy counterpart that is the reference and is tested against it. ``SDREAPF_NUMBA=0`` in the
environment disables them. Compiled functions are cached on disk (numba ``cache=True``), so the
compile cost (about a minute on a busy 2-core machine, see :func:`njit_inline`) is paid once per machine and source version;
:func:`sdreapf.experiments.runner.warm_up_kernels` loads them ahead of a timed run and reports the seconds.

numba itself (0.3 s to import) is imported when a just-in-time kernel is first needed: with the
ahead-of-time extension (:func:`aot_module`) a run of the package's models may need none.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import threading
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

AVAILABLE = os.environ.get("SDREAPF_NUMBA", "1") != "0" and importlib.util.find_spec("numba") is not None
"""True when compiled kernels can be used (numba is installed; it is imported on first use)."""

KERNEL_SOURCES = (
    "accel.py",
    "aot_build.py",
    "riccati/compiled.py",
    "riccati/kernels.py",
    "models/hexarotor_kernels.py",
    "models/planar_arm_kernels.py",
    "avoidance/scene.py",
)
"""The package's files (relative to it) that hold compiled kernels; each kernel's cache entry is
keyed on all of them together (see :func:`kernel_sources_stamp`)."""

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))


def kernel_sources_stamp() -> bytes:
    """SHA-256 over the contents of :data:`KERNEL_SOURCES`: the freshness stamp of every cached kernel.

    Numba keys a cached function on its own file only, but a model's control step inlines the
    solver of ``riccati/compiled.py``: an edit there would otherwise leave a stale compiled step
    in the cache. Re-read on every call, so an edit during a session is seen by the next compile.
    """
    digest = hashlib.sha256()
    for name in KERNEL_SOURCES:
        digest.update(name.encode())
        with open(os.path.join(_PACKAGE_DIR, name), "rb") as source:
            digest.update(source.read())
    return digest.digest()


def _install_cache_locators() -> None:  # pragma: no cover - depends on the environment
    """Put locators for this package's kernels first in numba's list; any other function is left to numba's own.

    They differ from numba's in the stamp only (:func:`kernel_sources_stamp`); the folder (the
    user's ``NUMBA_CACHE_DIR``, else ``__pycache__`` next to the source) is numba's choice.
    """
    from numba.core import caching

    def ours(py_file: str) -> bool:
        return os.path.abspath(py_file).startswith(_PACKAGE_DIR + os.sep)

    class _PackageStamp:
        def get_source_stamp(self) -> bytes:
            return kernel_sources_stamp()

    def package_only(locator: Any) -> Any:
        class Locator(_PackageStamp, locator):
            @classmethod
            def from_function(cls, py_func: Any, py_file: str) -> Any:
                return super().from_function(py_func, py_file) if ours(py_file) else None

        Locator.__name__ = Locator.__qualname__ = f"sdreapf{locator.__name__}"
        return Locator

    kinds = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator)
    caching.CacheImpl._locator_classes[0:0] = [package_only(k) for k in kinds]


class _LazyKernel:
    """Stands in for a kernel's numba dispatcher until first use: a call, or any attribute of a dispatcher."""

    def __init__(self, function: Callable[..., Any], options: dict[str, Any]) -> None:
        self.py_func = function
        self.options = options
        self.dispatcher: Any = None
        functools.update_wrapper(self, function)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return (self.dispatcher or _dispatcher_of(self))(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:  # only for names the instance does not have
        if name in ("py_func", "options", "dispatcher"):
            raise AttributeError(name)
        return getattr(self.dispatcher or _dispatcher_of(self), name)


_lazy: list[_LazyKernel] = []
_numba: ModuleType | None = None
_binding = threading.Lock()


def _dispatcher_of(kernel: _LazyKernel) -> Any:
    """Import numba and make every kernel's dispatcher (once); the dispatcher of ``kernel``."""
    with _binding:
        if kernel.dispatcher is None:
            _bind_all()
    return kernel.dispatcher


def _bind_all() -> None:
    global _numba
    if _numba is None:
        try:
            import numba
        except ImportError as exc:  # installed (find_spec found it) but broken, e.g. against this NumPy
            raise RuntimeError(f"numba is installed but cannot be imported ({exc}); set SDREAPF_NUMBA=0 to run without compiled kernels") from exc
        _install_cache_locators()
        _numba = numba
    for kernel in _lazy:
        if kernel.dispatcher is None:
            kernel.dispatcher = _numba.njit(**kernel.options)(kernel.py_func)
    # numba resolves a kernel's callees among its globals when it compiles it: they must be dispatchers there
    for namespace in {id(k.py_func.__globals__): k.py_func.__globals__ for k in _lazy}.values():
        for name, value in list(namespace.items()):
            if isinstance(value, _LazyKernel):
                namespace[name] = value.dispatcher


def dispatcher(kernel: Any) -> Any:
    """The numba dispatcher of a kernel made by :func:`njit` (numba is imported and every kernel bound first)."""
    return _dispatcher_of(kernel) if isinstance(kernel, _LazyKernel) else kernel


def _compiled(function: F, **options: Any) -> F:
    if not AVAILABLE:
        return function
    options = {"cache": True, "nogil": True, **options}
    if _numba is not None:  # defined after the others were bound (a module imported later)
        return cast(F, _numba.njit(**options)(function))
    kernel = _LazyKernel(function, options)
    _lazy.append(kernel)
    # A numba Dispatcher (and this stand-in for one) is called as the function it compiles.
    return cast(F, kernel)


def njit(function: F) -> F:
    """Compile ``function`` with numba (nopython, cached) when available; otherwise return it unchanged."""
    return _compiled(function)


def njit_inline(function: F) -> F:
    """As :func:`njit`, and inlined (numba IR) into every compiled caller instead of linked as a library.

    For a kernel whose callers are compiled: numba re-optimizes a callee's whole library (with
    everything it calls) in every library that links it, so a wrapper level over a large call
    tree costs as much LLVM time as the tree itself. Inlined, the callee's code is typed and
    optimized once per caller; the arithmetic is the same (no fast-math), so are the results.
    Called from Python it is compiled as :func:`njit` does.
    """
    return _compiled(function, inline="always")


_AOT_MISSING = object()
_aot: Any = _AOT_MISSING


def aot_module() -> ModuleType | None:
    """The ahead-of-time compiled kernels (:mod:`sdreapf.aot_build`) built from these very sources, or None.

    None without numba (``AVAILABLE``), with ``SDREAPF_AOT=0`` in the environment, or when no
    extension of the current kernel sources is installed (then the kernels compile on first use).
    """
    global _aot
    if _aot is _AOT_MISSING:
        _aot = None
        if AVAILABLE and os.environ.get("SDREAPF_AOT", "1") != "0":
            import importlib

            from .aot_build import module_name

            try:
                _aot = importlib.import_module(f"{__package__}.{module_name()}")
            except ImportError:
                pass
    return cast(ModuleType | None, _aot)


def ahead_of_time(module: str, function: str, jitted: F) -> F:
    """``module.function``'s ahead-of-time compiled export when :func:`aot_module` has it, else ``jitted``.

    For calls from Python on the hot path only: an exported function does not check its
    arguments (a wrong dtype or number of dimensions is undefined behaviour), so every caller
    passes arrays the package made with the declared types (C-contiguous float64). Calls from
    compiled code keep using the numba kernel.
    """
    aot = aot_module()
    if aot is None:
        return jitted
    from .aot_build import export_name

    return cast(F, getattr(aot, export_name(module, function), jitted))


def float64_c(a: Any) -> Any:
    """``a`` as a C-contiguous float64 array (itself when it already is one): what an ahead-of-time export may be given."""
    import numpy as np

    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


def guarded_rk4(kernel: Callable[..., Any], p: Any) -> Callable[[Any, Any, float, int], Any]:
    """``(x, u, dt, substeps) -> x_next`` over a model's RK4 kernel ``kernel(x, u, dt, substeps, p)``.

    x and u may come from a user's controller or code: they are made C-contiguous float64 first
    (free when they are), as an ahead-of-time export requires.
    """

    def step(x: Any, u: Any, dt: float, substeps: int) -> Any:
        return kernel(float64_c(x), float64_c(u), float(dt), int(substeps), p)

    return step


def by_shape(export: Callable[..., Any], jitted: Callable[..., Any], x: Any, shape: tuple[int, ...], *args: Any) -> Any:
    """``export(x, *args)`` when ``x`` (made C-contiguous float64) has the one shape the export was built for, else ``jitted(x, *args)``.

    For a model's public kernels (``sdc``), which a user may call with a list or a batch of states.
    """
    x = float64_c(x)
    return (export if x.shape == shape else jitted)(x, *args)
