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
import re
import threading
from collections.abc import Callable
from types import FunctionType, ModuleType
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])
T = TypeVar("T")

AVAILABLE = os.environ.get("SDREAPF_NUMBA", "1") != "0" and importlib.util.find_spec("numba") is not None
"""True when compiled kernels can be used (numba is installed; it is imported on first use)."""

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
_PACKAGE = __name__.rpartition(".")[0]

_STAMPED_ALWAYS = ("accel.py", "aot_build.py")
"""Stamped whatever they hold: the kernels' options and cache locator, and the ahead-of-time build spec."""

_COMPILES = (
    re.compile(rb"njit"),  # njit / njit_inline: a decorator, a call (``accel.njit(f)``) or an import
    re.compile(rb"numba\s*\.\s*(?:jit|vectorize|guvectorize|cfunc|stencil)\b"),
    re.compile(rb"from[ \t]+numba[ \t]+import[^\n]*\b(?:jit|vectorize|guvectorize|cfunc|stencil)\b"),
)
"""A file that compiles a kernel names :func:`njit` / :func:`njit_inline` or one of numba's compilers (one literal-led pattern each: fast)."""

_FROM_IMPORT = re.compile(rb"^[ \t]*from[ \t]+(\.*)([\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]*)", re.MULTILINE)
"""``from .x import a, b`` (relative, or absolute from the package): where a kernel file's globals come from."""


def _imported_files(name: str, text: bytes, present: set[str]) -> set[str]:
    """The package's files that the file ``name`` (a path relative to the package) imports names from."""
    here = name.split("/")[:-1]
    found: set[str] = set()
    for dots, module, names in _FROM_IMPORT.findall(text):
        parts = [part for part in module.decode().split(".") if part]
        if dots:
            up = len(dots) - 1
            if up > len(here):
                continue
            target = here[: len(here) - up] + parts
        elif parts[:1] == [_PACKAGE]:
            target = parts[1:]
        else:  # another package's module
            continue
        for imported in names.strip(b"()").split(b","):
            words = imported.split()
            candidates = [target + [words[0].decode()]] if words else []  # a submodule, as in ``from .. import accel``
            candidates.append(target)  # else the module that defines the name
            for path in candidates:
                hit = next((f for f in ("/".join(path) + ".py", "/".join([*path, "__init__.py"])) if f in present), None)
                if hit is not None:
                    found.add(hit)
                    break
    return found


def _scan(root: str) -> tuple[tuple[str, ...], tuple[tuple[int, int], ...], bytes]:
    """Read every ``.py`` file under ``root``: the stamped files (see :func:`kernel_sources`), their stats and their stamp.

    Each file's (mtime in ns, size) is taken before it is read: a file that changes while the
    package is read shows other stats at the next call, which then reads it again.
    """
    texts: dict[str, bytes] = {}
    stats: dict[str, tuple[int, int]] = {}
    for folder, subfolders, names in os.walk(root):
        subfolders[:] = [d for d in subfolders if d != "__pycache__" and not d.startswith(".")]
        for name in names:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                key = os.path.relpath(path, root).replace(os.sep, "/")
                info = os.stat(path)
                stats[key] = (info.st_mtime_ns, info.st_size)
                with open(path, "rb") as source:
                    texts[key] = source.read()
    kernels = {name for name, text in texts.items() if any(pattern.search(text) for pattern in _COMPILES)}
    stamped = kernels | {name for name in _STAMPED_ALWAYS if name in texts}
    for name in kernels:
        stamped |= _imported_files(name, texts[name], set(texts))
    ordered = tuple(sorted(stamped))
    digest = hashlib.sha256()
    for name in ordered:
        digest.update(f"{name}\0{len(texts[name])}\0".encode())
        digest.update(texts[name])
    return ordered, tuple(stats[name] for name in ordered), digest.digest()


def _file_stats(root: str, names: tuple[str, ...]) -> tuple[tuple[int, int], ...] | None:
    """(mtime in ns, size) of each file, or None when one is gone."""
    try:
        return tuple((info.st_mtime_ns, info.st_size) for info in (os.stat(os.path.join(root, name)) for name in names))
    except OSError:
        return None


_scanned: dict[str, tuple[tuple[str, ...], tuple[tuple[int, int], ...], bytes]] = {}
"""Per package folder: the stamped files, their stats when they were read, and the stamp."""


def _sources_and_stamp() -> tuple[tuple[str, ...], bytes]:
    root = _PACKAGE_DIR
    known = _scanned.get(root)
    if known is None or _file_stats(root, known[0]) != known[1]:
        known = _scanned[root] = _scan(root)
    return known[0], known[2]


def kernel_sources() -> tuple[str, ...]:
    """The package's files (paths relative to it, sorted) whose contents stamp every cached kernel.

    Found by reading the package, never listed by hand: every file that compiles a kernel (it
    names ``njit``/``njit_inline``, or one of numba's compilers), the package's files those import
    names from (numba freezes a global such as ``riccati.core.SHRINK`` into the compiled code), and
    ``accel.py`` and ``aot_build.py`` (the kernels' options and cache locator, the ahead-of-time build).
    """
    return _sources_and_stamp()[0]


def kernel_sources_stamp() -> bytes:
    """SHA-256 over the names and contents of :func:`kernel_sources`: the freshness stamp of every cached kernel.

    Numba keys a cached function on its own file and bytecode, but a model's control step inlines
    the solver of ``riccati/compiled.py``, ORCA's ``_team`` links its helpers, and a kernel reads
    constants of other files: an edit there would otherwise leave stale compiled code in the
    cache. This stamp replaces numba's own for the package's kernels, so a file with kernels
    missing from it would lose even numba's protection (``control/orca_lp.py`` once did).

    Numba asks for the stamp once per kernel (about 50 when the kernels are bound),
    :func:`aot_module` once. The package is read once per process (about 1 MB, some ms); a later
    call stats the stamped files only (a fraction of a ms) and reads the package again when one
    of them has changed (mtime or size), so an edit of a stamped file during a session is seen
    by the next compile. A kernel added to another file during a session joins the stamp in
    the next process, whose stamp then differs: nothing cached under the old one is loaded.
    """
    return _sources_and_stamp()[1]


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
    for holder in _holders:
        _swap_in(holder)


def _swap_in(holder: Any) -> None:
    """Replace each bound stand-in among ``holder``'s attributes by its dispatcher (frozen dataclasses too)."""
    for name, value in list(vars(holder).items()):
        if isinstance(value, _LazyKernel) and value.dispatcher is not None:
            object.__setattr__(holder, name, value.dispatcher)


_holders: list[Any] = []
"""Objects whose attributes hold kernels (:func:`hold_kernels`), bound as the modules' globals are."""


def hold_kernels(holder: T) -> T:
    """Register ``holder``, an object whose attributes hold kernels (e.g. a model's declared kernels); return it.

    Once numba is bound, every stand-in among its attributes is replaced by its dispatcher, as in
    the modules' globals: a call through the holder then costs no extra Python call.
    """
    with _binding:
        _holders.append(holder)
        if _numba is not None:
            _swap_in(holder)
    return holder


def dispatcher(kernel: Any) -> Any:
    """The numba dispatcher of a kernel made by :func:`njit` (numba is imported and every kernel bound first)."""
    return _dispatcher_of(kernel) if isinstance(kernel, _LazyKernel) else kernel


_made: list[Any] = []


def kernels() -> tuple[Any, ...]:
    """Every kernel :func:`njit` and :func:`njit_inline` have made so far, in order: stand-ins, dispatchers, or without numba the functions themselves.

    Each one's Python function is its ``py_func`` (the function itself without numba); its file is
    in :func:`kernel_sources` (``tests/test_kernel_cache.py``).
    """
    return tuple(_made)


def kernel(module: str, name: str) -> Any:
    """The kernel made from the function ``name`` of ``module`` (e.g. ``"sdreapf.control.orca_lp"``, ``"_team"``), once ``module`` is imported.

    Also finds a kernel that is no module attribute, such as the compiled copies of
    :mod:`sdreapf.control.orca_lp`. KeyError when there is none (or without numba, when
    :func:`njit` returns the function itself).
    """
    for made in reversed(_made):  # the latest, should a module be re-imported
        function = getattr(made, "py_func", None)
        if function is not None and function.__module__ == module and function.__name__ == name:
            return made
    raise KeyError(f"{module}.{name}")


def _compiled(function: F, **options: Any) -> F:
    if not AVAILABLE:
        _made.append(function)
        return function
    options = {"cache": True, "nogil": True, **options}
    if _numba is not None:  # defined after the others were bound (a module imported later)
        made = _numba.njit(**options)(function)
    else:
        made = _LazyKernel(function, options)
        _lazy.append(made)
    _made.append(made)
    # A numba Dispatcher (and this stand-in for one) is called as the function it compiles.
    return cast(F, made)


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


def njit_specialized(template: F, module: str, name: str, **callees: Any) -> F:
    """Compile a copy of the Python function ``template`` whose global names ``callees`` are bound to these kernels.

    One template serves many kernels: e.g. one RK4 control period over whichever model's ``f``
    is bound to the name it calls. A number bound to a name (e.g. a state dimension) is a constant
    of the compiled code, as every global number is for numba. The copy is the function ``name`` of ``module`` (its
    ``__module__`` and ``__name__``, as for a named tuple: :func:`kernel` and the ahead-of-time
    build find it there), and numba caches it under that name beside the template's file, stamped
    with the package's kernel sources (:func:`kernel_sources_stamp`). That stamp does not cover a
    callee from outside the package: a copy bound to one is compiled in every process, never cached.

    Raises
    ------
    ValueError
        A name of ``callees`` is not a global name that ``template`` reads.
    """
    source = cast(FunctionType, template)
    unknown = sorted(set(callees) - set(source.__code__.co_names))
    if unknown:
        raise ValueError(f"{source.__name__} reads no global named {unknown}")
    namespace = dict(source.__globals__)
    # before numba is bound every kernel is a stand-in (the binding swaps them in this namespace too); after, a dispatcher
    namespace.update({key: callee if _numba is None else dispatcher(callee) for key, callee in callees.items()})
    copy = FunctionType(source.__code__, namespace, name, source.__defaults__, source.__closure__)
    copy.__kwdefaults__ = source.__kwdefaults__
    copy.__qualname__ = f"{module.rpartition('.')[2]}.{name}"  # the name of its cache files: one per copy
    copy.__module__ = module
    copy.__doc__ = source.__doc__
    copy.__annotations__ = dict(source.__annotations__)
    kernels = [callee for callee in callees.values() if not isinstance(callee, int | float)]
    return cast(F, _compiled(copy, cache=all(_in_package(kernel) for kernel in kernels)))


def python_function(kernel: Any) -> FunctionType:
    """The Python function a kernel compiles: a stand-in's or dispatcher's ``py_func``; without numba, the kernel itself."""
    return cast(FunctionType, kernel if isinstance(kernel, FunctionType) else kernel.py_func)


def _in_package(kernel: Any) -> bool:
    """Whether a kernel is defined in this package's files (and so covered by :func:`kernel_sources_stamp`)."""
    return os.path.abspath(python_function(kernel).__code__.co_filename).startswith(_PACKAGE_DIR + os.sep)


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

            try:
                _aot = importlib.import_module(f"{__package__}.{module_name()}")
            except ImportError:
                pass
    return cast(ModuleType | None, _aot)


def export_name(module: str, function: str) -> str:
    """The exported symbol of ``module.function`` in the ahead-of-time extension (e.g. ``hexarotor_kernels__hover_rk4``)."""
    return f"{module.rsplit('.', 1)[-1]}__{function.lstrip('_')}"


def module_name() -> str:
    """The ahead-of-time extension's module name: ``_aot_<first 16 hex digits of the kernel sources' stamp>``."""
    return "_aot_" + kernel_sources_stamp().hex()[:16]


_specialized: dict[tuple[Any, ...], Any] = {}


def njit_specialized_once(template: F, module: str, name: str, **callees: Any) -> F:
    """:func:`njit_specialized`, made once per template, name and callees and kept: a second call returns the first copy."""
    key = (template, module, name, *sorted(callees.items()))
    made = _specialized.get(key)
    if made is None:
        made = _specialized[key] = njit_specialized(template, module, name, **callees)
    return cast(F, made)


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
