r"""The SDRE regulator of one robot: a :class:`~sdreapf.control.base.Controller`.

At every control sample, with error :math:`e = x - x_g` and the scene's distances,

.. math::

    K = \mathrm{CARE}(A(x), B(x), Q(x), R), \qquad
    u = u_{ff}(x) - R^{-1} B(x)^\top K\, e ,

with :math:`Q(x) = Q_0 + \sum_t L_t q_t \mathrm{diag}(w_t)` from :class:`~sdreapf.avoidance.weights.StateWeight`
(the term over the nearest robot this one yields to, and over the nearest obstacle). What happens
when a solve is rejected is the :class:`FailurePolicy`. Diagnostic channels: ``apf.q``
(``apf.obstacles``) and ``riccati.residual`` (nan where a gain was held).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from .. import accel
from ..avoidance.scene import Scene
from ..avoidance.weights import StateWeight, weight_matrix
from ..errors import ControlFailure, InputError, RiccatiError
from ..models.base import Array, ModelCapabilities, SDCModel, dimensions, sdc_function
from ..models.compiled import ModelKernels
from ..riccati import compiled
from ..riccati.core import CareSolver, RiccatiResult, ScipyCareSolver, check_weights, checked_problem, diagnose
from .base import ControllerReport, ControlOutput
from .compiled_step import CompiledStep, sdre_step_of


class FailurePolicy(enum.Enum):
    """What to do when a Riccati solve fails or is rejected."""

    STOP = "stop"
    """End the run with status ``riccati_failure``, keeping what was computed."""
    HOLD = "hold"
    """Apply the last accepted gain to the current error (counted); stop if there is none."""


SAMPLING_RATIO_LIMIT = 1.0
"""The input is held over each control period dt, so a closed-loop pole lambda acts like
1 + lambda dt per sample: accurate for |lambda| dt << 1, unstable beyond about 2. Samples whose
``||G_K B||_F dt`` (an estimate from above, tight at high gain, of the fastest pole the feedback
sets) exceeds this limit are counted, and the first one is reported as an event: the run is then
not a faithful picture of the continuous design."""


def _declared_kernels(model: object) -> ModelKernels | None:
    """The compiled kernels of the model's kind (:attr:`~sdreapf.models.base.ModelCapabilities.compiled_kernels`), or None."""
    declared = model.compiled_kernels if isinstance(model, ModelCapabilities) else None
    return None if declared is None else declared.kernels


def compiled_step_of(model: object) -> tuple[CompiledStep, Array] | None:
    """The compiled control step of the model's kind (:mod:`.compiled_step`) and its parameter vector, or None (the general path).

    From the kernels the model declares (:attr:`~sdreapf.models.base.ModelCapabilities.compiled_kernels`).
    """
    declared = model.compiled_kernels if isinstance(model, ModelCapabilities) else None
    if declared is None:
        return None
    # the dispatcher of a just-in-time step rather than its stand-in: one Python call fewer at every step
    return accel.dispatcher(sdre_step_of(declared.kernels).entry), declared.params


@dataclass(frozen=True)
class StepArguments:
    """The constant arguments of a controller's compiled step (:data:`~sdreapf.control.compiled_step.CompiledStep`).

    Attributes
    ----------
    kernels
        The model kind's compiled kernels (what :func:`~sdreapf.control.compiled_step.sdre_step_of` is made from).
    params
        The model's parameter vector ``p``.
    goal, Q0
        The goal state (n,) and the constant weight (n, n), C-contiguous.
    weights
        The entry weights of the weight's terms, (T, n), read-only.
    dt
        The control period (s), 0 for no sampling diagnostic.
    """

    kernels: ModelKernels
    params: Array
    goal: Array
    Q0: Array
    weights: Array
    dt: float


def _frobenius(M: Array) -> float:
    # np.linalg.norm costs several microseconds of dispatch; this is on the per-step path.
    flat = M.ravel()
    return math.sqrt(float(flat @ flat))


class SDREController:
    """SDRE regulator of one robot toward a fixed goal (implements :class:`~sdreapf.control.base.Controller`).

    Parameters
    ----------
    model
        The SDC design model (what the controller believes).
    goal
        Goal state x_g, (n,).
    weight
        State weight Q(x) with its APF terms.
    R
        Input weight, (m, m) symmetric PD, or (m,) for a diagonal.
    solver
        CARE solver instance owned by this controller (it may keep a warm start).
    failure_policy
        What to do with a rejected solve.
    dt_s
        The control period (s), for the sampling diagnostic; None to skip it.
    """

    kind = "sdre"

    def __init__(
        self,
        model: SDCModel,
        goal: Array,
        weight: StateWeight,
        R: Array,
        *,
        solver: CareSolver | None = None,
        failure_policy: FailurePolicy = FailurePolicy.STOP,
        dt_s: float | None = None,
    ) -> None:
        n, m = dimensions(model)
        goal = np.asarray(goal, dtype=np.float64)
        if goal.shape != (n,) or not np.all(np.isfinite(goal)):
            raise InputError("goal", goal.tolist(), f"must be {n} finite numbers")
        R = weight_matrix(R)
        if R.shape != (m, m):
            raise InputError("R", R.tolist(), f"must be ({m}, {m}) or {m} diagonal entries")
        check_weights(weight.Q0, R, field="weights")
        if weight.n != n:
            raise InputError("weight", weight.n, f"Q has size {weight.n}, model has {n} states")
        self.model = model
        self.goal = goal
        self.weight = weight
        self.R = R
        self.solver = solver if solver is not None else ScipyCareSolver()
        self.failure_policy = failure_policy
        self.dt_s = dt_s
        self.channel_names = (*weight.channel_names, "riccati.residual")
        self._residual_slot = len(weight.channel_names)
        self._sdc = sdc_function(model)
        self._last_gain: Array | None = None
        self._tally = _Tally()
        self._m = m
        self._x_shape = (n,)
        self._coefs = np.zeros(len(weight.terms))
        # The compiled step (weights, SDC, warm solve, feedback in one call) needs a model kernel
        # and a solver that lends its compiled warm state; anything else takes the general path.
        step = compiled_step_of(model) if self.solver.supports_compiled_step else None
        self._kernel: CompiledStep | None = None
        self._kernel_params: Array | None = None
        self._kernels: ModelKernels | None = None
        if step is not None:
            self._kernel, self._kernel_params = step
            self._kernels = _declared_kernels(model)
        self.stackable_solver: CareSolver | None = self.solver if self.solver.stacks_compiled_warm_state else None
        """The solver when its compiled warm state can live in a group's stacked arrays (see :attr:`group_key`), else None."""
        self._warm_state = self.solver.compiled_warm_state
        self._goal_c = np.ascontiguousarray(goal)
        self._Q0_c = np.ascontiguousarray(weight.Q0, dtype=np.float64)
        self._diagonal = np.ascontiguousarray(weight.diagonal_weights)
        self._dt_or_0 = float(dt_s) if dt_s is not None else 0.0
        self._info = np.zeros(compiled.STEP_INFO)
        # the kernel's arguments after x and before (u, u_ff, info), built once per warm-state layout:
        # a 19-argument call costs microseconds of Python at every step otherwise
        self._warm_arrays: tuple[Array, ...] | None = None
        self._kernel_args: tuple[object, ...] = ()

    def reset(self) -> None:
        """Forget the held gain, the solver's warm start and the counters."""
        self._last_gain = None
        self.solver.reset()
        self.weight.reset()
        self._tally = _Tally()

    @property
    def group_key(self) -> Hashable | None:
        """What the controllers that :class:`~sdreapf.control.sdre_group.SDREGroup` steps in one compiled call share; None: none.

        The kind's compiled kernels and the control period, when this controller has the
        compiled step and a solver whose warm state can live in a team's stacked arrays
        (:meth:`sdreapf.riccati.fast.FastCareSolver.compiled_warm_state`, ``adopt``); None otherwise.
        """
        if self._kernel is None or self.stackable_solver is None:
            return None
        return (self._kernels, self._dt_or_0)

    @property
    def step_arguments(self) -> StepArguments | None:
        """The constant arguments of this controller's compiled step (the kind's kernels, p, goal, Q0, entry weights, dt), or None without one."""
        if self._kernel is None or self._kernels is None or self._kernel_params is None:
            return None
        return StepArguments(self._kernels, self._kernel_params, self._goal_c, self._Q0_c, self._diagonal, self._dt_or_0)

    def step(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """The input at state x; raises ControlFailure when the policy cannot absorb a failed solve."""
        weight = self.weight
        # .item() gives Python floats: the scalar law is cheaper on them than on NumPy scalars
        if weight.uses_closing_speed:  # the rates are computed on first use: only then
            d, d_obstacle = scene.nearest.item(i), scene.nearest_obstacle.item(i)
            weight.coefficients(d, scene.nearest_closing.item(i), d_obstacle, scene.nearest_obstacle_closing.item(i), channels, self._coefs)
        else:
            weight.coefficients(scene.nearest.item(i), 0.0, scene.nearest_obstacle.item(i), 0.0, channels, self._coefs)
        return self.step_weighted(i, x, scene, channels)

    def step_weighted(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """:meth:`step` after the weight coefficients of this sample are in :attr:`coefficients` (and the ``apf.*`` channels written)."""
        if self._kernel is not None and x.dtype.type is np.float64 and x.shape == self._x_shape and x.flags.c_contiguous:
            c = self._warm_state()
            if c is not None:
                if c.arrays is not self._warm_arrays:
                    self._warm_arrays = c.arrays
                    self._kernel_args = (self._kernel_params, self._goal_c, self._Q0_c, self._diagonal, self._coefs, self._dt_or_0, *c.arrays)
                u, u_ff, info = np.empty(self._m), np.empty(self._m), self._info
                code = self._kernel(x, *self._kernel_args, u, u_ff, info)
                if code == 0:
                    self.accept_compiled(scene, channels, c.gain_out, info.item(0), info.item(4))
                    return ControlOutput(u, u_ff)
                return self.continue_declined(i, x, scene, channels)
        return self._general(i, x, scene, channels, after_compiled=False)

    def accept_compiled(self, scene: Scene, channels: Array, gain: Array, residual: float, ratio: float) -> None:
        """Take a compiled step's OK: the solver's handshake, the held gain, the tallies, ``riccati.residual``, the sampling diagnostic.

        ``gain`` is the warm state's ``gain_out`` (rewritten only by the next accepted compiled
        solve), ``residual`` and ``ratio`` the step's ``info[0]`` and ``info[4]``. What the
        per-robot step and :class:`~sdreapf.control.sdre_group.SDREGroup` do after an OK.
        """
        self.solver.compiled_step_done()
        self._last_gain = gain
        tally = self._tally
        tally.solves += 1
        tally.compiled += 1
        if residual > tally.max_residual:
            tally.max_residual = residual
        channels[self._residual_slot] = residual
        if self.dt_s is not None:
            self._sampling(scene, ratio)

    @property
    def compiled_maxima(self) -> tuple[float, float]:
        """``(largest residual, largest sampling ratio)`` over the run's solves so far (0 before any): what :meth:`accept_compiled_samples` continues."""
        return self._tally.max_residual, self._tally.max_ratio

    def accept_compiled_samples(self, gain: Array, count: int, max_residual: float, max_ratio: float) -> None:
        """:meth:`accept_compiled` of ``count`` samples in a row whose compiled steps all said OK and none was undersampled: their bulk twin.

        ``max_residual`` and ``max_ratio`` are :attr:`compiled_maxima` carried over those samples
        (the largest of the old value and every sample's, NaN never taken); the channels were written
        by the caller, as :func:`accept_compiled_team` writes them (the fused segments of
        :mod:`sdreapf.sim.segment`).
        """
        if count <= 0:
            return
        self.solver.compiled_step_done()
        self._last_gain = gain
        tally = self._tally
        tally.solves += count
        tally.compiled += count
        tally.max_residual = max_residual
        if self.dt_s is not None:
            tally.max_ratio = max_ratio

    @property
    def residual_slot(self) -> int:
        """The index of ``riccati.residual`` in :attr:`channel_names` (after the weight's ``apf.*`` channels)."""
        return self._residual_slot

    def continue_declined(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """The rest of a step whose compiled step declined (a code other than OK): the solver continues as after its own compiled attempt.

        The general path from this sample's coefficients, then the failure policy; what the
        per-robot step and :class:`~sdreapf.control.sdre_group.SDREGroup` do after a decline.
        """
        return self._general(i, x, scene, channels, after_compiled=True)

    def _general(self, i: int, x: Array, scene: Scene, channels: Array, *, after_compiled: bool) -> ControlOutput:
        """The general (numpy) path of a step from this sample's coefficients: solve, failure policy, feedback."""
        Q = self.weight.assemble(self._coefs)
        e = x - self.goal
        A, B = self._sdc(x)
        tally = self._tally
        try:
            result = self._solve(A, B, Q, after_compiled)
        except RiccatiError as err:
            tally.failure(err)
            if self.failure_policy is FailurePolicy.HOLD and self._last_gain is not None:
                tally.hold(scene, err, x)
                channels[self._residual_slot] = math.nan
                gain = self._last_gain
            else:
                where = f"{scene.names[i]}, t = {scene.t:.6g} s, x = {np.array2string(x, precision=4, max_line_width=10**4)}"
                raise ControlFailure("riccati_failure", f"Riccati failure at t = {scene.t:.6g} s: {err.with_context(where)}", err) from None
        else:
            tally.solved(result)
            channels[self._residual_slot] = result.residual
            self._last_gain = gain = result.gain
        u_ff = self.model.feedforward(x)
        if self.dt_s is not None:
            self._sampling(scene, _frobenius(gain @ B) * self.dt_s)
        return ControlOutput(u_ff - gain @ e, u_ff)

    @property
    def coefficients(self) -> Array:
        """The sample's weight coefficients :math:`L_t q_t`, one per term (:meth:`StateWeight.coefficients`), written by :meth:`step`."""
        return self._coefs

    def keep_coefficients_in(self, row: Array) -> None:
        """Write the weight coefficients into ``row`` from now on (C-contiguous float64, one entry per term): e.g. a group's stacked row."""
        if row.shape != self._coefs.shape or row.dtype != np.float64 or not row.flags.c_contiguous:
            raise InputError("coefficients", list(row.shape), f"must be a C-contiguous float64 row of {self._coefs.shape[0]} entries")
        row[...] = self._coefs
        self._coefs = row
        self._warm_arrays = None  # the kernel's arguments name the coefficients: rebuild them at the next step

    def _sampling(self, scene: Scene, ratio: float) -> None:
        tally = self._tally
        if ratio > tally.max_ratio:
            tally.max_ratio = ratio
        if ratio > SAMPLING_RATIO_LIMIT:
            tally.undersampled_sample(scene, ratio)

    def report(self) -> ControllerReport:
        """Solves, failures, held gains, guard activations, sampling; the first of each trouble as an event."""
        t = self._tally
        return ControllerReport(
            kind=self.kind,
            counts={
                "solves": t.solves,
                "failures": t.failures,
                "held_gains": t.held,
                "d_floor_activations": self.weight.floor_activations,
                "q_max_activations": self.weight.cap_activations,
                "undersampled_samples": t.undersampled,
            },
            maxima={"max_residual": t.max_residual, "max_sampling_ratio": t.max_ratio},
            breakdown={"methods": t.method_counts(), "failure_reasons": dict(t.reasons)},
            events=tuple(t.events),
        )

    def _solve(self, A: Array, B: Array, Q: Array, after_compiled: bool = False) -> RiccatiResult:
        """The solver's checked result; any other exception from it becomes a diagnosed RiccatiError."""
        try:
            if after_compiled:
                return self.solver.continue_after_compiled_failure(A, B, Q, self.R)
            return self.solver.solve(A, B, Q, self.R)
        except RiccatiError:
            raise
        except (ArithmeticError, ValueError, LookupError) as exc:  # a solver defect must end as a typed failure, never a traceback or a gain
            A_, B_, Q_, R_ = checked_problem(A, B, Q, self.R)
            raise diagnose(A_, B_, Q_, R_, self.solver.checks, f"{self.solver.name} raised {type(exc).__name__}: {exc}") from None


def accept_compiled_team(
    controllers: Sequence[SDREController],
    rows: Sequence[int],
    scene: Scene,
    channels: Sequence[Array],
    gains: Sequence[Array],
    residuals: Sequence[float],
    ratios: Sequence[float],
    apf: Sequence[Sequence[float]],
) -> None:
    """:meth:`SDREController.accept_compiled` of every controller k, in order, after each one's compiled step returned OK: its bulk twin.

    Controller k's channels are ``channels[rows[k]]``: its ``apf.*`` channels receive ``apf[k]``
    first (the first one or two, as many as its weight has), then what :meth:`~SDREController.accept_compiled`
    writes, from ``gains[k]``, ``residuals[k]`` and ``ratios[k]``. The same handshakes, tallies,
    channels and events, with one Python loop instead of three calls per robot.
    """
    limit = SAMPLING_RATIO_LIMIT
    for c, i, gain, residual, ratio, q in zip(controllers, rows, gains, residuals, ratios, apf, strict=True):
        c.solver.compiled_step_done()
        c._last_gain = gain
        tally = c._tally
        tally.solves += 1
        tally.compiled += 1
        if residual > tally.max_residual:
            tally.max_residual = residual
        row = channels[i]
        slot = c._residual_slot
        row[0] = q[0]
        if slot > 1:
            row[1] = q[1]
        row[slot] = residual
        if c.dt_s is not None:  # SDREController._sampling
            if ratio > tally.max_ratio:
                tally.max_ratio = ratio
            if ratio > limit:
                tally.undersampled_sample(scene, ratio)


class _Tally:
    """Counts and first events of one controller's run."""

    def __init__(self) -> None:
        self.solves = self.failures = self.held = self.undersampled = 0
        self.max_residual = self.max_ratio = 0.0
        self.methods: dict[str, int] = {}
        self.compiled = 0  # Newton-Kleinman solves of the compiled step, counted apart: it is the per-step path
        self.reasons: dict[str, int] = {}
        self.events: list[str] = []

    def method_counts(self) -> dict[str, int]:
        """Solves per method, the compiled step's included."""
        counts = dict(self.methods)
        if self.compiled:
            counts["newton-kleinman"] = counts.get("newton-kleinman", 0) + self.compiled
        return counts

    def solved(self, result: RiccatiResult) -> None:
        self.solves += 1
        self.methods[result.method] = self.methods.get(result.method, 0) + 1
        if result.residual > self.max_residual:
            self.max_residual = result.residual

    def failure(self, err: RiccatiError) -> None:
        self.failures += 1
        self.reasons[err.reason.value] = self.reasons.get(err.reason.value, 0) + 1

    def hold(self, scene: Scene, err: RiccatiError, x: Array) -> None:
        if not self.held:  # the first hold says where and why
            self.events.append(f"holding the last gain from t = {scene.t:.6g} s: {err.with_context(f'x = {x.tolist()}')}")
        self.held += 1

    def undersampled_sample(self, scene: Scene, ratio: float) -> None:
        """Count a sample whose control period is too long; the first one is an event."""
        if not self.undersampled:
            why = f"||G_K B|| dt = {ratio:.3g} > {SAMPLING_RATIO_LIMIT:g}; reduce simulation.dt_s"
            self.events.append(f"control period too long at t = {scene.t:.6g} s: {why}")
        self.undersampled += 1
