r"""DAQP's C entry ``daqp_quadprog`` called from compiled code: the same solve as ``daqp.solve``, without its Python wrapper.

The installed ``daqp`` extension module exports DAQP's C API; this module binds

.. code-block:: c

    void daqp_quadprog(DAQPResult *res, DAQPProblem *qp, DAQPSettings *settings);

for numba (:data:`AVAILABLE`) as an external symbol: the extension is loaded into the process's
global symbol table (``llvmlite.binding.load_library_permanently``) and the kernels call it by
name, so a kernel cached on disk (``cache=True``, :mod:`sdreapf.accel`) links to it again in the
next process. :func:`quadprog` solves

.. math::

    \min_z \tfrac12 z^\top H z + f^\top z \quad\text{s.t.}\quad l \le (z, A z) \le u ,

H (n, n), f (n,), A (r, n) row-major, u and l (n + r,) (the variables' bounds, then the rows'),
already within :math:`\pm 10^{30}` (DAQP's infinity), exactly as :func:`sdreapf.control.qp.solve_qp`
hands them to ``daqp.solve``.

**The bound layout is DAQP 0.11.0's** (``csrc/include/types.h`` and ``api.h`` of the ``daqp``
0.11.0 sources, x86-64 / aarch64 LP64, little-endian; offsets in bytes):

* ``DAQPProblem`` (80): ``int n`` 0, ``int m`` 4, ``int ms`` 8, ``double *H`` 16, ``*f`` 24,
  ``*A`` 32, ``*bupper`` 40, ``*blower`` 48, ``int *sense`` 56, ``int *break_points`` 64,
  ``int nh`` 72, ``int problem_type`` 76;
* ``DAQPResult`` (64): ``double *x`` 0, ``*lam`` 8, ``fval`` 16, ``soft_slack`` 24,
  ``int exitflag`` 32, ``iter`` 36, ``nodes`` 40, ``double solve_time`` 48, ``setup_time`` 56;
* ``DAQPSettings``: filled once by the library's own ``daqp_default_settings`` (never read here).

What ``daqp.solve(H, f, A, bupper, blower)`` of 0.11.0 (``daqp.pyx``) passes, this passes too:
``n`` = A's columns, ``m`` = the bounds' length, ``ms = m - r``, every constraint's sense 0 (a plain
inequality; the solver copies it, the buffer is cleared before each call anyway), no break points
(``nh`` 0, NULL), ``problem_type`` 0 (a QP, not an AVI), and settings equal to
``daqp_default_settings``'s (the wrapper's keyword defaults are the same constants: primal
tolerance 1e-6, ..., ``time_limit`` 0, ``eq_reduction`` AUTO, ``presolve`` 1). So the answer, its
exit flag and multipliers are ``daqp.solve``'s, bit for bit (tests/test_cbf_native.py).

Another installed version of daqp (its structs may differ), no daqp, no numba
(``SDREAPF_NUMBA=0``), a big-endian or non-64-bit host: :data:`AVAILABLE` is False and the callers
keep the Python path (:func:`sdreapf.control.qp.solve_qp`). Nothing here raises at import.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import math
import sys
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import accel
from ..models.base import Array

Words = NDArray[np.int64]
"""A struct of DAQP as 64-bit words (``DAQPProblem``, ``DAQPResult``)."""
Bytes = NDArray[np.uint8]
Senses = NDArray[np.int32]

BOUND_VERSION = "0.11.0"
"""The daqp release whose struct layout this module binds (module docstring)."""

PROBLEM_WORDS = 10
"""``DAQPProblem`` in 64-bit words (80 bytes)."""

RESULT_WORDS = 8
"""``DAQPResult`` in 64-bit words (64 bytes)."""

SETTINGS_BYTES = 256
"""Room for ``DAQPSettings`` (136 bytes in 0.11.0), filled by ``daqp_default_settings``."""

_EXITFLAG_INT = 8  # DAQPResult.exitflag, in int32 units (offset 32)
_SOLVE_TIME_WORD, _SETUP_TIME_WORD = 6, 7  # DAQPResult.solve_time and setup_time, in float64 units (offsets 48, 56)

OPTIMAL = (1, 2)
"""DAQP exit flags of a solution (as :data:`sdreapf.control.qp.OPTIMAL`)."""


def _installed_version() -> str | None:
    if importlib.util.find_spec("daqp") is None:
        return None
    try:
        return importlib.metadata.version("daqp")
    except importlib.metadata.PackageNotFoundError:
        return None


def _bind() -> tuple[bool, Any, str]:
    """(whether the C entry is bound, the numba external function or None, why not)."""
    if not accel.AVAILABLE:
        return False, None, "numba is not available"
    version = _installed_version()
    if version != BOUND_VERSION:
        return False, None, f"daqp {version} is installed, this binding is of {BOUND_VERSION}"
    if sys.byteorder != "little" or sys.maxsize != 2**63 - 1:
        return False, None, "the struct layout is bound for 64-bit little-endian hosts"
    spec = importlib.util.find_spec("daqp")
    path = spec.origin if spec is not None else None
    if path is None:
        return False, None, "the daqp extension module is not found"
    try:
        import ctypes

        from llvmlite import binding  # type: ignore[import-untyped]
        from numba import types

        library = ctypes.CDLL(path)  # the extension module itself: its C API is exported (nm -D)
        library.daqp_quadprog  # noqa: B018 - resolves the symbol now: a missing one is an AttributeError here, not at link time
        binding.load_library_permanently(path)
        settings = np.zeros(SETTINGS_BYTES, dtype=np.uint8)
        library.daqp_default_settings.restype = None
        library.daqp_default_settings(ctypes.c_void_p(settings.ctypes.data))
        external = types.ExternalFunction("daqp_quadprog", types.void(types.intp, types.intp, types.intp))
    except (ImportError, OSError, AttributeError) as exc:
        return False, None, f"daqp's C entry cannot be bound ({exc})"
    global SETTINGS
    SETTINGS = settings
    return True, external, ""


SETTINGS = np.zeros(SETTINGS_BYTES, dtype=np.uint8)
"""``daqp_default_settings``'s settings (raw bytes), passed to every solve."""

AVAILABLE, _daqp_quadprog, WHY_NOT = _bind()
"""AVAILABLE: whether :func:`quadprog` calls DAQP's C entry (else the callers use the Python path); WHY_NOT says why not."""


class Workspace:
    """The buffers of one QP layout: DAQP's structs, the sense (m_max,), the answer z (n_max,) and multipliers (m_max,).

    ``n_max``, ``m_max``: the most variables and constraints (bounds plus rows) a solve will have.
    """

    def __init__(self, n_max: int, m_max: int) -> None:
        self.problem = np.zeros(PROBLEM_WORDS, dtype=np.int64)
        self.result = np.zeros(RESULT_WORDS, dtype=np.int64)
        self.settings = SETTINGS
        self.sense = np.zeros(max(1, m_max), dtype=np.int32)
        self.z = np.zeros(max(1, n_max))
        self.lam = np.zeros(max(1, m_max))


@accel.njit
def quadprog(
    H: Array, f: Array, A: Array, n: int, rows: int, upper: Array, lower: Array,
    problem: Words, result: Words, settings: Bytes, sense: Senses, z: Array, lam: Array,
) -> tuple[int, bool, float]:  # fmt: skip
    """DAQP on the QP of the module docstring with n variables and the first ``rows`` rows of A; (exit flag, solved, DAQP's setup + solve time in s).

    H (n, n), f (n,) and A (rows, n) must be C-contiguous blocks (A's buffer may hold more rows),
    upper, lower (>= n + rows,). The answer is z[:n], the multipliers lam[:n + rows] (bounds, then
    rows); ``solved``: the exit flag is optimal and every entry of z finite (as
    :func:`sdreapf.control.qp.solve_qp`'s ``z is not None``).
    """
    m = n + rows
    for c in range(m):
        sense[c] = 0
    problem[0] = np.int64(n) | (np.int64(m) << 32)
    problem[1] = np.int64(n)  # ms: the simple bounds
    problem[2] = np.int64(H.ctypes.data)
    problem[3] = np.int64(f.ctypes.data)
    problem[4] = np.int64(A.ctypes.data) if rows > 0 else np.int64(0)
    problem[5] = np.int64(upper.ctypes.data)
    problem[6] = np.int64(lower.ctypes.data)
    problem[7] = np.int64(sense.ctypes.data)
    problem[8] = np.int64(0)  # break_points: none
    problem[9] = np.int64(0)  # nh 0, problem_type 0 (a QP)
    result[0] = np.int64(z.ctypes.data)
    result[1] = np.int64(lam.ctypes.data)
    for w in range(2, result.shape[0]):
        result[w] = 0
    _daqp_quadprog(np.int64(result.ctypes.data), np.int64(problem.ctypes.data), np.int64(settings.ctypes.data))
    flag = int(result.view(np.int32)[_EXITFLAG_INT])
    times = result.view(np.float64)
    solved = flag == OPTIMAL[0] or flag == OPTIMAL[1]
    if solved:
        for c in range(n):
            if not math.isfinite(z[c]):
                solved = False
    return flag, solved, times[_SOLVE_TIME_WORD] + times[_SETUP_TIME_WORD]


def solve(H: Array, f: Array, A: Array, upper: Array, lower: Array) -> tuple[Array, int, Array, bool]:
    """One QP through :func:`quadprog` from Python (bounds already within +-1e30): copies of (z, exit flag, multipliers, solved), for tests."""
    n, rows = f.shape[0], A.shape[0]
    work = Workspace(n, n + rows)
    H, f, A = (np.ascontiguousarray(a, dtype=np.float64) for a in (H, f, A))
    upper, lower = (np.ascontiguousarray(a, dtype=np.float64) for a in (upper, lower))
    flag, solved, _ = quadprog(H, f, A, n, rows, upper, lower, work.problem, work.result, work.settings, work.sense, work.z, work.lam)
    return work.z[:n].copy(), int(flag), work.lam[: n + rows].copy(), bool(solved)
