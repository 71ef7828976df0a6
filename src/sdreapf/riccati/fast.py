r"""The fast CARE solver of the control loop: warm Newton-Kleinman, Schur fallback, SciPy last.

Per call, for each independent block (see :mod:`sdreapf.riccati.blocks`) of
:math:`A^\top K + K A - K S K + Q = 0`, :math:`S = B R^{-1} B^\top`:

1. **newton-kleinman** from the block's previous solution (the previous control step's,
   extrapolated), within ``max_iter`` corrections;
2. **hamiltonian-sign** (compiled path only, no warm start): K from the matrix sign function of
   the balanced Hamiltonian matrix, refined and certified like a warm solve; then
   **schur**: the ordered Schur form of the balanced Hamiltonian (first step, or when the warm
   start fails), refined by up to four Newton steps;
3. **scipy**: ``scipy.linalg.solve_continuous_are`` on the block, refined the same way.

Every candidate is refined by Newton corrections until its forward-error estimate (the relative
size of the correction, :func:`~sdreapf.riccati.kernels.newton_kleinman`) is at most
``accuracy_tol``, always at least once: a warm start is never returned on its residual alone,
which does not bound the error. Then it is certified, with the thresholds of
:class:`~sdreapf.riccati.RiccatiChecks`: the normalized residual of the whole problem (assembled
exactly from the blocks' parts) at most ``residual_tol``; K positive semidefinite; and the
spectral abscissa of :math:`A - B G_K` below ``-stability_margin``, proved for the returned K by
the Lyapunov bound :func:`~sdreapf.riccati.kernels.lyapunov_bound` (``spectral_abscissa`` of a
fast result is that certified upper bound) or, when the bound is inconclusive (K only
semidefinite: a zero block, K = 0), by the closed-loop eigenvalues. A candidate that fails goes
to the next method; when every method fails and one of them was refined as far as it would go
without reaching ``accuracy_tol``, the rejection is ``INACCURATE`` with that estimate. A
whole-problem residual above ``residual_tol`` is decided by :func:`sdreapf.riccati.accept`, so
the fast path is never weaker than the reference checks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from .. import accel
from ..errors import RiccatiError, RiccatiFailure
from . import blocks as blk
from . import compiled
from .blocks import Blocks
from .core import Array, CareSolver, RiccatiChecks, RiccatiResult, accept, checked_problem, diagnose
from .kernels import Factored, NewtonOutcome, Residual, closed_loop_abscissa, hamiltonian_schur, is_psd, lyapunov_bound, newton_kleinman, relative_correction

METHOD_RANK = {"newton-kleinman": 0, "hamiltonian-sign": 1, "schur": 2, "scipy": 3}
"""A result made of blocks is named after the costliest method any block needed."""


def _same_layout(A: object, B: object, Q: object, R: object, shape: tuple[int, int] | None) -> bool:
    """True for float64 arrays of the shapes validated before (what the compiled kernel may index)."""
    if shape is None or type(A) is not np.ndarray or type(B) is not np.ndarray or type(Q) is not np.ndarray or type(R) is not np.ndarray:
        return False
    n, m = shape
    f8 = np.float64
    dtypes = A.dtype == f8 and B.dtype == f8 and Q.dtype == f8 and R.dtype == f8
    # C order too: another memory layout would make numba compile a new specialization mid-run
    layout = A.flags.c_contiguous and B.flags.c_contiguous and Q.flags.c_contiguous and R.flags.c_contiguous
    return dtypes and layout and A.shape == (n, n) and B.shape == shape and Q.shape == (n, n) and R.shape == (m, m)


def _fro(M: Array) -> float:
    return float(np.sqrt(np.einsum("ij,ij->", M, M)))


@dataclass(slots=True)
class _BlockSolution:
    K: Array
    residual: Residual
    abscissa: float  # spectral abscissa of A_b - S_b K_b, or a certified upper bound of it
    method: str
    iterations: int
    gain: Array  # R_b^-1 B_b^T K_b, (m_b, n_b)
    norm_S: float  # ||B_b R_b^-1 B_b^T||_F
    norm_delta: float  # ||last Newton correction||_F (the forward-error estimate's numerator)


GAIN_OUT = 8
"""Position of ``gain_out`` (the last accepted gain, (m, n)) in a compiled warm state's ``arrays``."""


class _CompiledState:
    """Warm-start arrays of the compiled path (layout of :func:`sdreapf.riccati.compiled.warm_core`); ``seeded`` False = no warm start."""

    def __init__(self) -> None:
        self.seeded = False
        self._layout: tuple[object, object] | None = None
        self.arrays: tuple[np.ndarray, ...] = ()

    def seed(self, part: blk.Partition, K_full: Array | None, Rinv_parts: list[Array] | None, settings: tuple[float, ...]) -> None:
        """Start from an accepted full solution (zeros for a cold start), without a factorization or an older K."""
        if Rinv_parts is None:
            self.seeded = False
            return
        if self._layout is None or self._layout[0] is not part or self._layout[1] is not Rinv_parts:
            self._allocate(part, Rinv_parts)
        self.settings[:4] = settings[:4]
        self.settings[5:] = settings[4:]
        self.states[:] = 0.0
        self.Kst[0] = 0.0
        if K_full is not None:
            for s, (k0, k1) in zip(self._block_states, self._square, strict=True):
                self.Kst[0, k0:k1] = K_full[np.ix_(s, s)].ravel()
        self.seeded = True

    def _allocate(self, part: blk.Partition, Rinv_parts: list[Array]) -> None:
        n, m, nb = part.n, part.m, len(part.blocks)
        index = part.index  # type: ignore[attr-defined]
        perm = np.concatenate([s for s, _ in index]).astype(np.int64)
        perm_u = np.concatenate([u for _, u in index]).astype(np.int64) if m else np.zeros(0, dtype=np.int64)
        offsets = np.asarray(part.offsets, dtype=np.int64)  # type: ignore[attr-defined]
        input_offsets = np.asarray(part.input_offsets, dtype=np.int64)  # type: ignore[attr-defined]
        self.ix = compiled.layout_index(perm, perm_u, offsets, input_offsets)
        sizes = np.diff(offsets)
        square = np.concatenate([[0], np.cumsum(sizes * sizes)])
        self._square = [(int(square[b]), int(square[b + 1])) for b in range(nb)]
        self._block_states = [s for s, _ in index]
        total = int(square[-1])
        self.Kst = np.zeros((5, total))  # K, the three previous solutions (extrapolation), A_ref
        self.Cst = np.zeros((3, total), dtype=np.complex128)  # V, V^-1, D of the factorized closed loops
        self.Rinv = np.concatenate([np.ascontiguousarray(R_b, dtype=np.float64).ravel() for R_b in Rinv_parts]) if m else np.zeros(0)
        self.states = np.zeros((nb, 5))
        self.settings = np.zeros(compiled.N_SETTINGS)  # see compiled.N_SETTINGS
        self.K_out = np.zeros((n, n))
        self.gain_out = np.zeros((m, n))
        self.out = np.zeros((nb, 11))
        self._layout = (part, Rinv_parts)
        # in the order of the kernels' signatures; a new tuple whenever the arrays are new
        self.arrays = (self.ix, self.Rinv, self.Kst, self.Cst, self.states, self.settings, self.out, self.K_out, self.gain_out)
        assert self.arrays[GAIN_OUT] is self.gain_out  # noqa: S101 - the position the group step reads

    def adopt(self, arrays: tuple[np.ndarray, ...]) -> None:
        """Keep the warm state in ``arrays`` from now on: e.g. one robot's rows of a team's stacked arrays (:class:`~sdreapf.control.sdre_group.SDREGroup`).

        ``arrays`` is in the order of :attr:`arrays`, each of the same shape and dtype and
        C-contiguous, ``ix`` equal to this layout's; the current contents are copied into them
        first, so nothing of the warm start is lost. :attr:`arrays` becomes ``arrays``; a later
        allocation (a new layout) makes new arrays of the solver's own again.

        Raises
        ------
        ValueError
            No arrays allocated yet, or ``arrays`` do not fit this layout.
        """
        mine = self.arrays
        if not mine:
            raise ValueError("no warm-state arrays to adopt into: the solver has not laid out its blocks yet")
        fits = len(arrays) == len(mine) and all(
            a.shape == b.shape and a.dtype == b.dtype and a.flags.c_contiguous and a.flags.writeable for a, b in zip(arrays, mine, strict=False)
        )
        if not fits or not np.array_equal(arrays[0], mine[0]):
            raise ValueError("the given arrays do not fit the solver's warm-state layout (shapes, dtypes, block index)")
        for target, source in zip(arrays[1:], mine[1:], strict=True):
            target[...] = source
        self.ix, self.Rinv, self.Kst, self.Cst, self.states, self.settings, self.out, self.K_out, self.gain_out = arrays
        self.arrays = tuple(arrays)


class FastCareSolver(CareSolver):
    """Warm-started, block-aware CARE solver for one agent's consecutive control steps.

    Parameters
    ----------
    checks
        Acceptance thresholds (the same as for the SciPy solver).
    blocks
        Declared independent blocks ``((states, inputs), ...)``, e.g. a model's ``sdc_blocks``.
        ``None``: detected from the sparsity of the first problem. Verified at every call either way.
    use_blocks
        False solves the full matrices as one block.
    warm
        False forgets every solution (each call is a cold Schur solve): the "schur" method.
    tol
        Normalized residual a Newton-Kleinman result must also reach (dimensionless); None:
        ``checks.residual_tol``. Newton-Kleinman stops on the forward-error estimate
        (``checks.accuracy_tol``), which the residual does not bound.
    max_iter
        Cap on warm Newton-Kleinman corrections per block and call.
    accuracy_check
        False is for benchmarks only (``sdreapf bench`` measures what the check costs): the
        acceptance before the forward-error check, where a warm start whose residual is at most
        ``tol`` is returned after zero iterations. Use with ``tol=1e-12``, the old setting.
    contraction
        The stored factorization of an earlier closed loop is kept (chord steps) while the
        residual contracts by at least this factor per step and consecutive corrections by
        :data:`~sdreapf.riccati.kernels.CHORD_CONTRACTION` (see
        :func:`~sdreapf.riccati.kernels.newton_kleinman`).
    """

    name = "auto"

    def __init__(
        self,
        checks: RiccatiChecks | None = None,
        *,
        blocks: Blocks | None = None,
        use_blocks: bool = True,
        warm: bool = True,
        tol: float | None = None,
        max_iter: int = 6,
        contraction: float = 0.05,
        extrapolate: bool = True,
        accuracy_check: bool = True,
        compiled: bool = True,
    ) -> None:
        super().__init__(checks)
        self.declared_blocks = None if blocks is None else tuple((tuple(s), tuple(u)) for s, u in blocks)
        self.use_blocks = use_blocks
        self.warm = warm
        self.tol = self.checks.residual_tol if tol is None else min(float(tol), self.checks.residual_tol)
        self.max_iter = int(max_iter)
        self.contraction = float(contraction)
        self.accuracy_check = bool(accuracy_check)
        self.extrapolate = bool(extrapolate)
        self.use_compiled = bool(compiled) and accel.AVAILABLE
        self.repartitions = 0
        """How often a verified partition failed and blocks were merged (diagnostic)."""
        self.reset()

    def reset(self) -> None:
        """Forget the warm start, the partition and the cached factors of R."""
        self._shape: tuple[int, int] | None = None
        self._R: Array | None = None
        self._partition: blk.Partition | None = None
        self._Rinv_parts: list[Array] | None = None
        self._warm: list[Array | None] = []
        self._factored: list[Factored | None] = []
        self._older: list[Array | None] = []
        self._inaccurate: float | None = None
        self._K_full: Array | None = None
        self._compiled = _CompiledState() if self.use_compiled else None
        self._pure_warm_stale = False

    # ---- input handling -------------------------------------------------------------------
    def _inputs(self, A: Array, B: Array, Q: Array, R: Array) -> tuple[Array, Array, Array, Array]:
        """Cheap path for float64 arrays of the known shapes and the same R; full checks otherwise."""
        shape = self._shape
        known = (
            shape is not None
            and type(A) is np.ndarray
            and type(B) is np.ndarray
            and type(Q) is np.ndarray
            and A.dtype == np.float64
            and B.dtype == np.float64
            and Q.dtype == np.float64
            and A.shape == (shape[0], shape[0])
            and B.shape == shape
            and Q.shape == A.shape
            and np.array_equal(R, self._R)  # type: ignore[arg-type]
        )
        if known and np.isfinite(A.sum() + B.sum() + Q.sum()):
            return A, B, Q, self._R  # type: ignore[return-value]
        A, B, Q, R = checked_problem(A, B, Q, R)
        if self._shape != B.shape or not np.array_equal(R, self._R):  # type: ignore[arg-type]
            if self._shape != B.shape:
                self._partition, self._warm, self._K_full = None, [], None
            self._shape, self._R, self._Rinv_parts = B.shape, np.ascontiguousarray(R), None
        return A, B, Q, R

    def _current_partition(self, A: Array, B: Array, Q: Array, R: Array) -> blk.Partition:
        n, m = B.shape
        part = self._partition
        if part is None:
            if not self.use_blocks:
                part = blk.single_block(n, m)
            elif self.declared_blocks is not None:
                part = blk.from_declaration(self.declared_blocks, n, m)
            else:
                part = blk.components(A != 0, B != 0, R != 0) if not Q.any() else blk.components((A != 0) | (Q != 0), B != 0, R != 0)
            self._set_partition(part)
        if not part.holds(A, B, Q, R):
            part = blk.components(*blk.merge_patterns(part, A, B, Q, R))
            self.repartitions += 1
            self._set_partition(part)
        return part

    def _set_partition(self, part: blk.Partition) -> None:
        self._partition = part
        self._Rinv_parts = None
        K = self._K_full
        self._warm = [None if K is None else K[np.ix_(s, s)] for s, _ in part.index]  # type: ignore[attr-defined]
        self._factored = [None] * len(part.blocks)
        self._older = [None] * len(part.blocks)
        if self._compiled is not None:
            self._compiled.seeded = False

    # ---- solving --------------------------------------------------------------------------
    def solve(self, A: Array, B: Array, Q: Array, R: Array) -> RiccatiResult:
        """Solve the CARE for (A, B, Q, R), warm-starting from the previous call, and certify it."""
        c = self._compiled
        if c is not None and _same_layout(A, B, Q, R, self._shape):
            # The kernel checks R, finiteness and the partition itself; None means "use the pure path".
            cold_tried = False
            if c.seeded and self.warm:
                result = self._compiled_solve(A, B, Q, R)
            elif self._partition is not None and self._Rinv_parts is not None:
                result = self._compiled_cold(A, B, Q, R, self._partition)
                cold_tried = True
            else:
                result = None
            if result is not None:
                return result
            self._pure_warm_stale = self._partition is not None
            return self._solve_uncompiled(A, B, Q, R, try_cold=not cold_tried)
        return self._solve_uncompiled(A, B, Q, R, try_cold=True)

    def _solve_uncompiled(self, A: Array, B: Array, Q: Array, R: Array, *, try_cold: bool) -> RiccatiResult:
        """The rest of :meth:`solve` once the compiled path has declined (or was not tried).

        Unless it has just declined, the compiled cold start (sign function, then Newton-Kleinman)
        comes first: after a declined warm solve (a jump of Q(x) in a collision transient) it is
        about ten times cheaper than the pure path's balanced Schur solve; only then the pure path.
        """
        c = self._compiled
        A, B, Q, R = self._inputs(A, B, Q, R)
        part = self._current_partition(A, B, Q, R)
        index = part.index  # type: ignore[attr-defined]
        trivial = len(index) == 1
        if self._Rinv_parts is None:  # R is constant along a run; B is not
            self._Rinv_parts = [np.asarray(np.linalg.inv(R[np.ix_(u, u)]), dtype=np.float64) for _, u in index]
        if c is not None and try_cold:
            contiguous = np.ascontiguousarray
            result = self._compiled_cold(contiguous(A), contiguous(B), contiguous(Q), contiguous(R), part)
            if result is not None:
                return result
            self._pure_warm_stale = True
        if self._pure_warm_stale:  # the compiled path ran last: continue from its last accepted K
            K = self._K_full
            self._warm = [None if K is None else K[ss] for ss, _, _, _ in part.slices]  # type: ignore[attr-defined]
            self._factored = [None] * len(index)
            self._older = [None] * len(index)
            self._pure_warm_stale = False
        results: list[_BlockSolution] = []
        for b, (s, _) in enumerate(index):
            if trivial:
                A_b, B_b, Q_b, R_b = A, B, Q, R
            else:
                ss, su, uu, _ = part.slices[b]  # type: ignore[attr-defined]
                A_b, B_b, Q_b, R_b = A[ss], B[su], Q[ss], R[uu]
            RinvBt = self._Rinv_parts[b] @ B_b.T
            S_b = B_b @ RinvBt
            found = self._solve_block(b, A_b, B_b, Q_b, R_b, S_b)
            if found is None:
                self._warm[b] = None
                self._factored[b] = None
                detail = f"fast solver: every method failed on block {b} (states {s.tolist()})"
                if self._inaccurate is not None:
                    estimate, tol = self._inaccurate, self.checks.accuracy_tol
                    detail = f"forward-error estimate {estimate:.3g} > {tol:.3g} on block {b} (states {s.tolist()}), every method tried"
                    raise diagnose(A, B, Q, R, self.checks, detail, RiccatiFailure.INACCURATE)
                raise diagnose(A, B, Q, R, self.checks, detail)
            found.gain = RinvBt @ found.K
            found.norm_S = _fro(S_b)
            results.append(found)
        result = self._assemble(A, B, Q, R, part, results)
        if self._compiled is not None:
            self._compiled.seed(part, self._K_full, self._Rinv_parts, self._settings())
        return result

    def _compiled_cold(self, A: Array, B: Array, Q: Array, R: Array, part: blk.Partition) -> RiccatiResult | None:
        """Compiled solve from the Hamiltonian sign function (no warm start); None if the pure path must take over."""
        c = self._compiled
        assert c is not None  # noqa: S101 - checked by the caller
        c.seed(part, None, self._Rinv_parts, self._settings())
        c.settings[4] = 1.0
        result = self._compiled_solve(A, B, Q, R, "hamiltonian-sign")
        c.settings[4] = 0.0
        if result is not None and not self.warm:
            c.seeded = False
        return result

    def _compiled_solve(self, A: Array, B: Array, Q: Array, R: Array, method: str = "newton-kleinman") -> RiccatiResult | None:
        """All blocks in one compiled call; None if any block needs the pure path."""
        c = self._compiled
        assert c is not None and c.seeded and self._R is not None  # noqa: S101 - checked by the caller
        code, residual, abscissa, iterations, estimate = compiled.warm_solve_entry(
            A, B, Q, R, self._R, c.ix, c.Rinv, c.Kst, c.Cst, c.states, c.settings, c.out, c.K_out, c.gain_out
        )
        if code != compiled.OK or not residual <= self.checks.residual_tol:
            c.seeded = False
            return None
        K, gain = c.K_out.copy(), c.gain_out.copy()
        self._K_full = K
        return RiccatiResult(K=K, gain=gain, residual=residual, spectral_abscissa=abscissa, method=method, iterations=iterations, forward_error=estimate)

    # ---- the controller's compiled step (sdreapf.control.compiled_step) -------------------
    @property
    def supports_compiled_step(self) -> bool:
        """True with the compiled path (``compiled`` and numba available)."""
        return self.use_compiled

    @property
    def stacks_compiled_warm_state(self) -> bool:
        """True with the compiled path: its warm state can live in a group's stacked arrays (:meth:`_CompiledState.adopt`)."""
        return self.use_compiled

    def compiled_warm_state(self) -> _CompiledState | None:
        """The compiled path's warm-start arrays when a compiled warm solve can run now, else None.

        For a caller that runs :func:`~sdreapf.riccati.compiled.warm_core` itself inside a larger
        compiled step (the SDRE controller). After its OK it must call :meth:`compiled_step_done`;
        after any other code :meth:`continue_after_compiled_failure` with the same problem.
        """
        c = self._compiled
        return c if c is not None and c.seeded and self.warm else None

    def compiled_step_done(self) -> None:
        """Record that a caller's compiled warm solve succeeded: ``K_out`` is the last accepted K."""
        c = self._compiled
        assert c is not None  # noqa: S101 - only after compiled_warm_state()
        self._K_full = c.K_out

    def continue_after_compiled_failure(self, A: Array, B: Array, Q: Array, R: Array) -> RiccatiResult:
        """Solve (A, B, Q, R) as :meth:`solve` does after its own compiled warm attempt declined."""
        c = self._compiled
        assert c is not None  # noqa: S101 - only after compiled_warm_state()
        c.seeded = False
        self._pure_warm_stale = self._partition is not None
        if self._K_full is c.K_out:  # K_out is rewritten by the next compiled success: keep the accepted K
            self._K_full = c.K_out.copy()
        return self._solve_uncompiled(A, B, Q, R, try_cold=True)

    def _settings(self) -> tuple[float, ...]:
        """Settings of the compiled kernel: tol, max_iter, contraction, margin, accuracy_tol, psd_tol, residual only, residual_tol."""
        checks = self.checks
        residual_only = 0.0 if self.accuracy_check else 1.0
        return (self.tol, self.max_iter, self.contraction, checks.stability_margin, checks.accuracy_tol, checks.psd_tol, residual_only, checks.residual_tol)

    def _solve_block(self, b: int, A: Array, B: Array, Q: Array, R: Array, S: Array) -> _BlockSolution | None:
        """Warm Newton-Kleinman, then balanced Schur, then SciPy, each refined and certified; None if all fail.

        ``self._inaccurate`` keeps the smallest forward-error estimate of a candidate that was
        refined as far as it would go without reaching ``accuracy_tol`` (None if none was), so
        that a failure caused by accuracy is reported as ``INACCURATE``.
        """
        norms: dict[str, Any] = {"norm_A": _fro(A), "norm_S": _fro(S), "norm_Q": _fro(Q)}
        settings: dict[str, Any] = {"tol": self.tol, "accuracy_tol": self.checks.accuracy_tol, "residual_only": not self.accuracy_check}
        self._inaccurate = None
        K0 = self._warm[b] if self.warm else None
        if K0 is not None:
            older = self._older[b]
            if self.extrapolate and older is not None:
                # K(t) is smooth along a trajectory: K_k ~ 2 K_{k-1} - K_{k-2} is a second-order guess.
                K0 = 2.0 * K0 - older
            out = newton_kleinman(A, S, Q, K0, self._factored[b], max_iter=self.max_iter, contraction=self.contraction, **settings, **norms)
            found = self._certified(b, A, Q, out, "newton-kleinman")
            if found is not None:
                return found
        for method in ("schur", "scipy"):
            K = hamiltonian_schur(A, S, Q) if method == "schur" else self._scipy(A, B, Q, R)
            if K is None:
                continue
            out = newton_kleinman(A, S, Q, K, None, max_iter=4, **settings, **norms)
            found = self._certified(b, A, Q, out, method)
            if found is not None:
                return found
        return None

    def _certified(self, b: int, A: Array, Q: Array, out: NewtonOutcome | None, method: str) -> _BlockSolution | None:
        """Accuracy, stability of A - S K and K PSD for a candidate; None if it fails (the caller tries the next method)."""
        if out is None:
            return None
        if not out.converged:
            if out.estimate < np.inf and (self._inaccurate is None or out.estimate < self._inaccurate):
                self._inaccurate = out.estimate
            return None
        margin = self.checks.stability_margin
        # K > 0 and the Lyapunov bound below -margin prove both checks; otherwise use eigenvalues.
        abscissa = lyapunov_bound(out.K, Q, out.residual)
        if not abscissa < -margin:
            abscissa = closed_loop_abscissa(A - out.residual.SK)
            if not (abscissa < -margin and is_psd(out.K, self.checks.psd_tol)):
                return None
        self._older[b] = self._warm[b] if method == "newton-kleinman" else None
        self._warm[b], self._factored[b] = out.K, out.factored
        return _BlockSolution(out.K, out.residual, abscissa, method, out.iterations, out.K, 0.0, out.correction)

    @staticmethod
    def _scipy(A: Array, B: Array, Q: Array, R: Array) -> Array | None:
        if B.shape[1] == 0:  # SciPy cannot take a block without inputs (Schur handles it: S = 0)
            return None
        try:
            K = sla.solve_continuous_are(A, B, Q, R)
        except (np.linalg.LinAlgError, ValueError):
            return None
        return 0.5 * (K + K.T) if np.all(np.isfinite(K)) else None

    def _assemble(self, A: Array, B: Array, Q: Array, R: Array, part: blk.Partition, results: list[_BlockSolution]) -> RiccatiResult:
        n, m = B.shape
        if part.trivial:
            K, gain, method = results[0].K, results[0].gain, results[0].method
        else:
            K = np.zeros((n, n))
            gain = np.zeros((m, n))
            for (ss, _, _, us), r in zip(part.slices, results, strict=True):  # type: ignore[attr-defined]
                K[ss] = r.K
                gain[us] = r.gain
            method = max((r.method for r in results), key=METHOD_RANK.__getitem__)
        self._K_full = K
        # Frobenius norms of a block-diagonal matrix are root sums of the blocks' squares.
        res_norm = float(np.sqrt(sum(r.residual.norm**2 for r in results)))
        norm_S = float(np.sqrt(sum(r.norm_S**2 for r in results)))
        norm_K, norm_A = _fro(K), _fro(A)
        scale = _fro(Q) + 2.0 * norm_A * norm_K + norm_K * norm_K * norm_S
        residual = res_norm / scale if scale > 0 else res_norm
        abscissa = max(r.abscissa for r in results)
        iterations = sum(r.iterations for r in results)
        # Each block met accuracy_tol relative to its own K, so the whole does relative to the whole K.
        estimate = relative_correction(float(np.sqrt(sum(r.norm_delta**2 for r in results))), norm_K, norm_A, norm_S)
        if residual <= self.checks.residual_tol:
            return RiccatiResult(K=K, gain=gain, residual=residual, spectral_abscissa=abscissa, method=method, iterations=iterations, forward_error=estimate)
        try:
            return accept(A, B, Q, R, K, self.checks, method, iterations)
        except RiccatiError:
            self.reset_warm_start()
            raise

    def reset_warm_start(self) -> None:
        """Forget the blocks' previous solutions and factorizations (keeps the partition)."""
        count = len(self._warm)
        self._warm, self._factored, self._older = [None] * count, [None] * count, [None] * count
        self._K_full = None
        if self._compiled is not None:
            self._compiled.seeded = False
