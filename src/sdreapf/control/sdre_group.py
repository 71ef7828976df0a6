r"""SDRE regulators of many robots of one kind stepped by one compiled call per sample: :class:`SDREGroup`.

Each robot k keeps its own :class:`~sdreapf.control.sdre.SDREController` (its ``Agent.controller``:
goal, channels, report), and the group runs what each of them would run at a sample,

.. math::

    Q_k = Q_{0,k} + \sum_t c_{k,t} \mathrm{diag}(w_{k,t}), \qquad
    K_k = \mathrm{CARE}(A(x_k), B(x_k), Q_k, R_k), \qquad
    u_k = u_{ff}(x_k) - R_k^{-1} B(x_k)^\top K_k (x_k - x_{g,k}),

with the compiled steps of all its robots in ONE call, ``<prefix>_sdre_group_step``
(:func:`~sdreapf.control.compiled_step.sdre_group_step_of`), over stacked arrays: states (N, n),
parameters (N, p), goals (N, n), :math:`Q_0` (N, n, n), entry weights (N, T, n) and coefficients
:math:`c_{k,t} = L_t q_t` (N, T) zero-padded to the largest term count T, and the solvers' warm
states. Those live in the group's arrays: each robot's solver keeps views of its rows
(:meth:`sdreapf.riccati.fast._CompiledState.adopt`); when a solver lays its blocks out anew (a
reset, a broken partition) it has arrays of its own again, which the group notices (its
``arrays`` are not the ones the group holds) and adopts again, or, with a layout unlike the
group's, leaves to the robot's own compiled step.

Everything around the compiled call is the per-robot controller's own code: the coefficients
(:class:`~sdreapf.avoidance.weights.TeamCoefficients`, the twin over the group of each weight's
:meth:`~sdreapf.avoidance.weights.StateWeight.coefficients`), the handling of an OK (:meth:`~sdreapf.control.sdre.SDREController.accept_compiled`),
and of a declined solve (:meth:`~sdreapf.control.sdre.SDREController.continue_declined`: the
solver's continuation, the failure policy, the tallies). A robot the compiled call cannot take
(no warm start yet, another layout, a state that is not C-contiguous float64) is stepped by
:meth:`~sdreapf.control.sdre.SDREController.step_weighted`. Robots are taken in the group's
order, and a failure ends the sample at the robot that failed, as :class:`~.group.PerRobot`
policies in that order do: every recorded series and report is the per-robot path's, bit for bit
(``tests/test_sdre_group.py``).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from .. import accel
from ..avoidance.weights import TeamCoefficients
from ..errors import InputError
from ..models.base import Array
from ..riccati.compiled import STEP_INFO
from ..riccati.core import CareSolver
from ..riccati.fast import GAIN_OUT
from .base import Controller, ControlOutput
from .compiled_step import CompiledGroupStep, sdre_group_step_of
from .group import Policy, RunContext, SegmentParts
from .plan import Made
from .sdre import SAMPLING_RATIO_LIMIT, SDREController, accept_compiled_team

if TYPE_CHECKING:
    from ..avoidance.scene import Scene


class SDREGroup(Policy):
    """SDRE controllers of robots that share a compiled step, stepped together (module docstring).

    Parameters
    ----------
    controllers
        The robots' controllers, in the group's order; every one with the same
        :attr:`~sdreapf.control.sdre.SDREController.group_key` (not None) and a solver of its own.
        Give each robot's ``Agent`` its controller and this policy.
    """

    kind = "sdre"
    range_m = 0.0  # as the per-robot SDRE: it reads only what the responsibility rule gives (scene.nearest)

    def __init__(self, controllers: Sequence[SDREController]) -> None:
        group = tuple(controllers)
        if not group:
            raise InputError("controllers", 0, "an SDRE group needs at least one controller")
        key = group[0].group_key
        if key is None or any(c.group_key != key for c in group):
            raise InputError("controllers", [str(c.group_key) for c in group], "must share one compiled step (SDREController.group_key, not None)")
        solvers = [c.stackable_solver for c in group]
        if len({id(s) for s in solvers}) != len(group):
            raise InputError("controllers", len(group), "each controller needs a solver of its own")
        self._controllers = group
        self._solvers: tuple[CareSolver, ...] = tuple(s for s in solvers if s is not None)
        arguments = [c.step_arguments for c in group]
        args = [a for a in arguments if a is not None]  # all of them: a controller with a group key has a compiled step
        first = args[0]
        kernels = first.kernels
        self._kernels = kernels
        self._step: CompiledGroupStep = accel.dispatcher(sdre_group_step_of(kernels).entry)
        self._dt = first.dt
        N, n, m = len(group), kernels.state_size, kernels.input_size
        self._shape = (n,)
        terms = max(a.weights.shape[0] for a in args)
        self._params = np.ascontiguousarray(np.stack([a.params for a in args]), dtype=np.float64)
        self._goals = np.ascontiguousarray(np.stack([a.goal for a in args]), dtype=np.float64)
        self._Q0 = np.ascontiguousarray(np.stack([a.Q0 for a in args]), dtype=np.float64)
        weights = np.zeros((N, terms, n))
        for k, a in enumerate(args):
            weights[k, : a.weights.shape[0]] = a.weights
        weights.setflags(write=False)  # rows of the type the per-robot step is compiled for (a read-only weight table)
        self._weights = weights
        self._coefs = np.zeros((N, terms))
        for k, c in enumerate(group):
            c.keep_coefficients_in(self._coefs[k, : c.coefficients.shape[0]])
        self._team = TeamCoefficients([c.weight for c in group], self._coefs)
        # what a fused segment reads of each robot besides the arrays above: where its residual goes, when a sample is undersampled
        self._residual_slots = np.array([c.residual_slot for c in group], dtype=np.int64)
        self._ratio_limits = np.array([SAMPLING_RATIO_LIMIT if c.dt_s is not None else math.inf for c in group], dtype=np.float64)
        self._fixed = (self._params, self._goals, self._Q0, self._weights, self._coefs, self._dt)  # the step's arguments after x, before the warm state
        self._uses_closing = any(c.weight.uses_closing_speed for c in group)
        self._x = np.zeros((N, n))
        self._info = np.zeros((N, STEP_INFO))
        self._codes = np.zeros(N, dtype=np.int64)
        self._everyone = np.arange(N, dtype=np.int64)
        self._m = m
        self.rows: tuple[int, ...] = ()
        self._scene_rows = np.zeros(0, dtype=np.int64)
        self.names: tuple[str, ...] = ()
        self._current = 0
        self._drop_layout()

    @property
    def controllers(self) -> tuple[Controller, ...]:
        """The SDRE controllers, in the group's order (each robot's ``Agent.controller``)."""
        return self._controllers

    def reset(self, context: RunContext, rows: tuple[int, ...]) -> None:
        """Reset every controller (solvers, held gains, counters) and forget the stacked warm state."""
        if len(rows) != len(self._controllers):
            raise InputError("rows", list(rows), f"the sdre group has {len(self._controllers)} robots")
        self.rows = rows
        self._scene_rows = np.asarray(rows, dtype=np.int64)
        self.names = tuple(context.names[i] for i in rows)
        for c in self._controllers:
            c.reset()
        self._drop_layout()

    def _drop_layout(self) -> None:
        """No stacked warm state: the next sample lays it out from the solvers' own arrays."""
        self._layout: tuple[object, ...] | None = None
        self._stacked: tuple[np.ndarray, ...] = ()
        self._held: list[tuple[np.ndarray, ...] | None] = [None] * len(self._controllers)  # the views robot k's solver keeps
        self._seen: list[tuple[np.ndarray, ...] | None] = [None] * len(self._controllers)  # arrays found not to fit the layout
        self._gains: list[Array | None] = [None] * len(self._controllers)  # robot k's gain_out: a view its solver keeps (what its own step passes)

    def _adopt(self, k: int, arrays: tuple[np.ndarray, ...]) -> bool:
        """Give robot k's solver views of row k of the stacked warm state (laid out from its arrays if there is none); False if its layout differs."""
        layout = (arrays[0].tobytes(), *(a.shape for a in arrays[1:]))
        if self._layout is None or not any(held is not None for held in self._held):
            N = len(self._controllers)
            self._layout = layout
            self._stacked = (arrays[0].copy(), *(np.zeros((N, *a.shape), dtype=a.dtype) for a in arrays[1:]))
            self._held = [None] * N
            self._gains = [None] * N
        elif layout != self._layout:
            self._seen[k] = arrays
            return False
        ix = self._stacked[0]
        views = (ix, *(stacked[k] for stacked in self._stacked[1:]))
        solver_state = self._solvers[k].compiled_warm_state()
        assert solver_state is not None  # noqa: S101 - the caller found it seeded
        solver_state.adopt(views)
        self._held[k] = solver_state.arrays
        self._gains[k] = solver_state.arrays[GAIN_OUT]
        return True

    def step(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput]) -> None:
        """Every robot's input of this sample: the coefficients, one compiled call, then each robot's OK or continuation, in order."""
        rows = self.rows
        nearest = scene.nearest
        if self._uses_closing:  # the closing speeds are computed on first use: only then
            self._team.compute(self._scene_rows, nearest, scene.nearest_closing, scene.nearest_obstacle, scene.nearest_obstacle_closing)
        else:
            self._team.compute(self._scene_rows, nearest, nearest, scene.nearest_obstacle, nearest)
        solvers, held = self._solvers, self._held
        shape, f8, X = self._shape, np.float64, self._x
        batch: list[int] = []
        for k, i in enumerate(rows):
            x = states[i]
            if x.dtype.type is f8 and x.shape == shape and x.flags.c_contiguous:
                c = solvers[k].compiled_warm_state()
                if c is None:
                    continue
                arrays = c.arrays
                if arrays is not held[k] and (arrays is self._seen[k] or not self._adopt(k, arrays)):
                    continue  # a layout unlike the group's: the robot's own compiled step
                X[k] = x
                batch.append(k)
        uu = np.empty((2, len(rows), self._m))  # new rows at every sample: each output keeps its own
        u, u_ff = uu
        everyone = len(batch) == len(rows)
        if batch:
            self._step(self._everyone if everyone else np.array(batch, dtype=np.int64), X, *self._fixed, *self._stacked, u, u_ff, self._info, self._codes)
        self._settle(scene, states, channels, outputs, batch, u, u_ff)

    def _settle(
        self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput], batch: list[int], u: Array, u_ff: Array
    ) -> None:
        """After the compiled call over ``batch``: each robot's OK, continuation or own step, in order (``u``, ``u_ff`` (N, m) its outputs)."""
        rows, group = self.rows, self._controllers
        info, codes = self._info, self._codes
        everyone = len(batch) == len(group)
        apf = self._team.q.tolist()
        if everyone and not any(codes.tolist()):  # every robot's compiled step said OK: the accepts in one loop
            accept_compiled_team(group, rows, scene, channels, self._gains, info[:, 0].tolist(), info[:, 4].tolist(), apf)  # type: ignore[arg-type]
            for i, u_k, u_ff_k in zip(rows, u, u_ff, strict=True):
                outputs[i] = ControlOutput(u_k, u_ff_k)
            return
        # the apf.* channels of every robot first, as the per-robot coefficients write them
        for i, q, count in zip(rows, apf, self._team.channel_counts, strict=True):
            channels[i][:count] = q[:count]
        in_batch = None if everyone else set(batch)
        gains = self._gains  # robot k's gain_out, as its own compiled step hands it over (set for every robot of the batch)
        code_of, info_of = codes.tolist(), info.tolist()
        k = 0
        try:
            for k, i in enumerate(rows):
                self._current = k
                controller = group[k]
                if everyone or k in in_batch:  # type: ignore[operator]
                    if code_of[k] == 0:
                        row = info_of[k]
                        controller.accept_compiled(scene, channels[i], gains[k], row[0], row[4])  # type: ignore[arg-type]  # set: k is in the batch
                        outputs[i] = ControlOutput(u[k], u_ff[k])
                    else:
                        outputs[i] = controller.continue_declined(i, states[i], scene, channels[i])
                else:
                    outputs[i] = controller.step_weighted(i, states[i], scene, channels[i])
        except BaseException:
            # the sample ends at robot k, as per-robot policies in this order end it: the robots after it never weighed this sample
            for later in range(k + 1, len(group)):
                _uncount(group[later], rows[later], scene)
            raise

    def segment_parts(self) -> SegmentParts | None:
        """What the team loop's fused segments (:mod:`sdreapf.sim.segment`) run this group with, or None when its next sample needs this Python step.

        Ready when the group steps robots 0..N-1 of the scene, in order, and every robot's solver
        lends the compiled warm state the group holds (after the group's first compiled sample):
        the same condition under which :meth:`step` would put every robot in its one call.
        """
        N = len(self._controllers)
        if self.rows != tuple(range(N)) or self._layout is None:
            return None
        for k, solver in enumerate(self._solvers):
            c = solver.compiled_warm_state()
            if c is None or c.arrays is not self._held[k]:
                return None
        group = self._controllers
        maxima = np.array([c.compiled_maxima for c in group], dtype=np.float64)
        laws, against = self._team.tables
        return SegmentParts(
            kernels=self._kernels,
            fixed=(*self._fixed, *self._stacked),
            laws=laws,
            against=against,
            q=self._team.q,
            guards=self._team.guards,
            info=self._info,
            codes=self._codes,
            rows=self._scene_rows,
            residual_slot=self._residual_slots,
            ratio_limit=self._ratio_limits,
            maxima=maxima,
            uses_closing=self._uses_closing,
            group=self,
        )

    def settle_segment(self, parts: SegmentParts, count: int, guards: np.ndarray) -> None:
        """The bookkeeping of ``count`` fused samples (every robot OK, none undersampled): tallies, held gains, guard counters (``guards`` (N, 2), summed)."""
        if count <= 0:
            return
        for c, gain, (max_residual, max_ratio) in zip(self._controllers, self._gains, parts.maxima.tolist(), strict=True):
            c.accept_compiled_samples(gain, count, max_residual, max_ratio)  # type: ignore[arg-type]  # set: every robot was adopted
        self._team.credit(guards)

    def finish_control(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput], u: Array, u_ff: Array) -> None:
        """The rest of :meth:`step` after a fused segment ran this sample's coefficients and compiled call over every robot and stopped there.

        This sample's guard activations (in the team's ``guards``) are added first, as
        :meth:`~sdreapf.avoidance.weights.TeamCoefficients.compute` adds them; then each robot's
        OK or continuation, in order, from ``info``, ``codes`` and ``u``, ``u_ff`` (N, m).
        """
        self._team.credit(self._team.guards)
        self._settle(scene, states, channels, outputs, list(range(len(self._controllers))), u, u_ff)

    def step_or_finish(
        self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput], computed: tuple[Array, Array] | None
    ) -> None:
        """:meth:`step`, or with ``computed`` = (u, u_ff) (N, m), a fused segment's outputs of this sample's compiled call, :meth:`finish_control`.

        For a policy around the group (a filter) whose own step runs either way.
        """
        if computed is None:
            self.step(scene, states, channels, outputs)
        else:
            self.finish_control(scene, states, channels, outputs, *computed)

    def blame(self) -> str:
        """The controller of the robot being stepped, as for a per-robot policy."""
        return f"the controller of {self.names[self._current]}" if self.names else "the sdre group"


def _uncount(controller: SDREController, i: int, scene: Scene) -> None:
    """Take back the guard activations that this sample's coefficients added to the controller's weight (computed again: the same flags)."""
    weight = controller.weight
    floors, caps = weight.floor_activations, weight.cap_activations
    scratch, row = np.zeros_like(controller.coefficients), np.zeros(len(controller.channel_names))
    closing = scene.nearest_closing.item(i) if weight.uses_closing_speed else 0.0
    obstacle_closing = scene.nearest_obstacle_closing.item(i) if weight.uses_closing_speed else 0.0
    weight.coefficients(scene.nearest.item(i), closing, scene.nearest_obstacle.item(i), obstacle_closing, row, scratch)
    weight.floor_activations = 2 * floors - weight.floor_activations
    weight.cap_activations = 2 * caps - weight.cap_activations


def grouped(made: Made) -> Made:
    """The pairs (controller, policy) of robots made one at a time, the SDRE controllers in one :class:`SDREGroup` per group key.

    A pair whose policy declares a :attr:`~sdreapf.control.group.Policy.group_key` (the SDRE method
    declares its controller's :attr:`~sdreapf.control.sdre.SDREController.group_key` when the
    controller is not wrapped, e.g. in input limits) joins the group of its key, in the pairs' order.
    Any other pair is kept as it is.
    """
    keys: dict[Hashable, list[int]] = {}
    for k, (_, policy) in enumerate(made):
        key = policy.group_key
        if key is not None:
            keys.setdefault(key, []).append(k)
    out = list(made)
    for members in keys.values():
        group = SDREGroup([made[k][0] for k in members])  # type: ignore[misc]
        for k in members:
            out[k] = (made[k][0], group)
    return tuple(out)
