r"""The classical repulsive-force potential field (Khatib 1986) added to a nominal input.

For robot i with reference point :math:`p_i` (m), at every sample, over every other robot j and
(if ``obstacles``) every static obstacle o whose surface distance :math:`d` (m, the scene's
``surface`` / ``obstacle_surface``) is below the influence distance :math:`d_0`:

.. math::

    \tilde d = \max(d, d_{floor}), \qquad
    a_{rep} = \sum_{d < d_0} k_{rep}\Big(\frac{1}{\tilde d} - \frac{1}{d_0}\Big)\frac{1}{\tilde d^{2}}\, n ,
    \qquad a_{rep} \leftarrow a_{rep}\,\min\Big(1, \frac{a_{max}}{\|a_{rep}\|}\Big),

with :math:`n` the unit vector away from the other one: :math:`(p_i - p_j)/\|p_i - p_j\|` for a robot
(between reference points, exact for spheres), the normalized gradient of the obstacle's signed
distance at :math:`p_i` (central differences) for an obstacle. :math:`a_{rep}` (dim,) is an
acceleration demand on the point (m/s^2), the negative gradient of Khatib's
:math:`U = \tfrac12 k_{rep}(1/d - 1/d_0)^2`. It is mapped into the input through the design
model's point dynamics :math:`\ddot p = a_0 + B_p u` (:mod:`sdreapf.models.kinematics`) by least
squares,

.. math::

    \delta u = B_p^{+} a_{rep}, \qquad u = u_{nom} + \delta u ,

where :math:`u_{nom}` is the nominal controller's input (the SDRE regulator toward the goal). For
the hexarotor :math:`B_p = [R R/m, 0]`, so :math:`\delta u` is a body force only. Unlike the SDRE's
APF term in Q, which only rescales the regulator's gains (the robot slows down along its path),
this force has a component along :math:`n`: it pushes sideways as soon as the encounter is not
exactly head-on. Every robot reacts to every other one (no responsibility rule).

Defaults (:class:`APFForceParams`): :math:`k_{rep}` = 1 m^4/s^2 (``gain_m4_s2``: 4 m/s^2 at 0.5 m,
26 m/s^2 at 0.3 m before the cap), :math:`d_0` = 1 m (``d0_m``, the SDRE law's ``d_ref_m`` in the
circle swap), :math:`d_{floor}` = 0.02 m (``d_floor_m``: contact and overlap give the force of
2 cm instead of infinity), :math:`a_{max}` = 50 m/s^2 (``max_accel_m_s2``, the cap near contact:
above the nominal SDRE's own peak demand in the circle swap, about 35 m/s^2 (42 N on 1.2 kg,
measured), so that the push can win against the regulator before contact; a cap at g lets the
regulator fly through it). Channel ``apf_force.magnitude`` = :math:`\|a_{rep}\|` after the cap (m/s^2); report counts
``active_samples`` (:math:`a_{rep} \ne 0`) and ``capped_samples``; maximum ``max_magnitude_m_s2``.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import NDArray

from .. import accel
from ..errors import InputError
from ..models.base import Array, Plant
from ..models.geometry import Obstacle
from ..models.kind import PointReader, StackedPointReader, TeamPointReader
from ..models.kinematics import point_dynamics
from . import apf_force_kernels as _kernels
from .base import Controller, ControllerReport, ControlOutput
from .group import Policy, RunContext, SegmentParts
from .plan import Made
from .sdre import SDREController
from .sdre_group import SDREGroup

if TYPE_CHECKING:
    from ..avoidance.scene import Scene

_GRADIENT_STEP = 1e-6  # m, central differences of an obstacle's signed distance


def _check_positive(name: str, value: object) -> None:
    if isinstance(value, bool) or not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise InputError(name, value, "must be a finite number > 0")


@dataclass(frozen=True)
class APFForceParams:
    """Parameters of the repulsive force (symbols of the module docstring; units in the names).

    Raises :class:`~sdreapf.errors.InputError` for a non-positive or non-finite number, or
    ``d_floor_m >= d0_m``.
    """

    gain_m4_s2: float = 1.0
    """k_rep (m^4/s^2): the demand is k_rep (1/d - 1/d0) / d^2 (m/s^2)."""
    d0_m: float = 1.0
    """d_0 (m): surface distance beyond which nothing pushes."""
    d_floor_m: float = 0.02
    """d_floor (m): distances below it (contact, overlap) count as d_floor."""
    max_accel_m_s2: float = 50.0
    """a_max (m/s^2): cap on the norm of the summed demand."""
    obstacles: bool = True
    """Push away from static obstacles too."""

    def __post_init__(self) -> None:
        for name in ("gain_m4_s2", "d0_m", "d_floor_m", "max_accel_m_s2"):
            _check_positive(name, getattr(self, name))
        if not isinstance(self.obstacles, bool):
            raise InputError("obstacles", self.obstacles, "must be true or false")
        if self.d_floor_m >= self.d0_m:
            raise InputError("d_floor_m", self.d_floor_m, f"must be below d0_m = {self.d0_m}")

    def magnitude(self, d: float) -> float:
        """k_rep (1/d~ - 1/d0) / d~^2 for d < d0 (else 0), m/s^2, before the cap."""
        if not d < self.d0_m:
            return 0.0
        dt = max(d, self.d_floor_m)
        return self.gain_m4_s2 * (1.0 / dt - 1.0 / self.d0_m) / (dt * dt)


def obstacle_normal(obstacle: Obstacle, point: Array) -> Array:
    """Unit vector (dim,) along the gradient of the obstacle's signed distance at ``point`` (zero if flat)."""
    dim = point.shape[0]
    probes = np.repeat(point[None, :], 2 * dim, axis=0)
    for k in range(dim):
        probes[2 * k, k] += _GRADIENT_STEP
        probes[2 * k + 1, k] -= _GRADIENT_STEP
    sd = obstacle.signed_distance(probes)
    grad = (sd[0::2] - sd[1::2]) / (2 * _GRADIENT_STEP)
    norm = float(np.linalg.norm(grad))
    return grad / norm if norm > 0 and math.isfinite(norm) else np.zeros(dim)


class APFForceController:
    """A nominal controller plus the repulsive force of the module docstring (a :class:`~sdreapf.control.base.Controller`).

    Parameters
    ----------
    nominal
        The controller whose input the force is added to (e.g. an SDRE regulator without its APF term).
    model
        The design model whose point dynamics map the demand into the input (same inputs as ``nominal``).
    params
        Gain, influence distance, floor, cap.
    obstacles
        The world's static obstacles, in the scene's order (their names are checked at the first step).
    point
        ``x -> PointDynamics`` of the robot's reference point (its kind's
        :meth:`~sdreapf.models.kind.RobotKind.point_reader`); None: the numerical default of ``model``.
    team_point
        The compiled team twin of ``point`` (its kind's :meth:`~sdreapf.models.kind.RobotKind.team_point_reader`
        of ``model``: the same numbers), with which an :class:`APFForceGroup` reads its robots' B_p
        in one call; None (and without ``point``): robot by robot through ``point``.
    compiled
        Step on the compiled kernels of :mod:`.apf_force_kernels` (the same arithmetic as the numpy
        reference, which ``False`` runs); None: when numba is available (:data:`sdreapf.accel.AVAILABLE`).
    """

    kind = "apf-force"

    def __init__(
        self,
        nominal: Controller,
        model: Plant,
        params: APFForceParams | None = None,
        obstacles: Sequence[Obstacle] = (),
        point: PointReader | None = None,
        *,
        team_point: TeamPointReader | None = None,
        compiled: bool | None = None,
    ) -> None:
        self.nominal = nominal
        self.compiled = accel.AVAILABLE if compiled is None else bool(compiled)
        self.model = model
        self.point: PointReader = point if point is not None else partial(point_dynamics, model)
        self.team_point = team_point if point is not None else None  # the twin of a reader given, never of the numerical default
        self.params = params if params is not None else APFForceParams()
        self.obstacles = tuple(obstacles)
        self.goal = nominal.goal
        self.channel_names = (*nominal.channel_names, "apf_force.magnitude")
        self._slot = len(nominal.channel_names)
        self._total = np.zeros(0)  # the compiled path's demand, (dim,): sized at the first step
        self._checked = False
        self._active = self._capped = 0
        self._max = 0.0

    def reset(self) -> None:
        """Reset the nominal controller and the counters."""
        self.nominal.reset()
        self._reset_counts()

    def _reset_counts(self) -> None:
        self._active = self._capped = 0
        self._max = 0.0

    def demand(self, i: int, scene: Scene) -> tuple[Array, bool]:
        """Return (a_rep (dim,) after the cap, whether the cap applied) for robot i in the scene (the numpy reference)."""
        p = self.params
        points = scene.points
        here = points[i]
        total = np.zeros(here.shape[0])
        surface = scene.surface[i]
        for j in np.flatnonzero(surface < p.d0_m):
            if j == i:
                continue
            away = here - points[j]
            norm = float(np.linalg.norm(away))
            if norm > 0:  # coincident points give no direction: nothing to push along
                total += (p.magnitude(float(surface[j])) / norm) * away
        self._add_obstacles(i, scene, total)
        size = float(np.linalg.norm(total))
        if size > p.max_accel_m_s2:
            return total * (p.max_accel_m_s2 / size), True
        return total, False

    def _add_obstacles(self, i: int, scene: Scene, total: Array) -> None:
        """Add robot i's obstacle demands to ``total`` (dim,) in place, the scene's order (nothing without ``params.obstacles``)."""
        p = self.params
        if not (p.obstacles and self.obstacles):
            return
        if not self._checked:
            if tuple(o.name for o in self.obstacles) != scene.obstacle_names:
                raise InputError("obstacles", [o.name for o in self.obstacles], f"must be the scene's obstacles {list(scene.obstacle_names)}")
            self._checked = True
        here = scene.points[i]
        row = scene.obstacle_surface[i]
        for o in np.flatnonzero(row < p.d0_m):
            total += p.magnitude(float(row[o])) * obstacle_normal(self.obstacles[o], here)

    def step(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """The input u = u_nom + pinv(B_p) a_rep; channel ``apf_force.magnitude`` = |a_rep| (m/s^2).

        With ``compiled`` the demand and the input come from :mod:`.apf_force_kernels` (the same
        arithmetic); else from :meth:`demand` and ``np.linalg.lstsq`` (the reference twin).
        """
        out = self.nominal.step(i, x, scene, channels[: self._slot])
        if self.compiled:
            return self._compiled_step(i, x, scene, channels, out)
        a_rep, capped = self.demand(i, scene)
        size = float(np.linalg.norm(a_rep))
        channels[self._slot] = size
        if size == 0.0:
            return out
        self._count(size, capped)
        Bp = self.point(x).Bp
        delta_u = np.linalg.lstsq(Bp, a_rep, rcond=None)[0]
        return ControlOutput(out.u + delta_u, out.u_ff)

    def _compiled_step(self, i: int, x: Array, scene: Scene, channels: Array, out: ControlOutput) -> ControlOutput:
        """:meth:`step` after the nominal input, on the compiled kernels."""
        p = self.params
        points = accel.float64_c(scene.points)
        surface = accel.float64_c(scene.surface[i])
        total = self._total
        if total.shape[0] != points.shape[1]:
            self._total = total = np.zeros(points.shape[1])
        if p.obstacles and self.obstacles:  # the obstacles' demands come between the pairs' and the cap, as in demand()
            _kernels.pairs_only(i, points, surface, p.gain_m4_s2, p.d0_m, p.d_floor_m, total)
            self._add_obstacles(i, scene, total)
            size, capped = _kernels.cap(total, p.max_accel_m_s2)
        else:
            size, capped = _kernels.demand(i, points, surface, p.gain_m4_s2, p.d0_m, p.d_floor_m, p.max_accel_m_s2, total)
        channels[self._slot] = size
        if size == 0.0:
            return out
        self._count(size, capped)
        Bp = accel.float64_c(self.point(x).Bp)
        u = np.empty(Bp.shape[1])
        _kernels.add_input(Bp, total, _kernels.lstsq_rcond(Bp), accel.float64_c(out.u), u)
        return ControlOutput(u, out.u_ff)

    def _count(self, size: float, capped: bool) -> None:
        self._active += 1
        self._capped += int(capped)
        self._max = max(self._max, size)

    def report(self) -> ControllerReport:
        """The nominal report with the force's counts and maximum added, under this kind."""
        inner = self.nominal.report()
        return replace(
            inner,
            kind=self.kind,
            counts={**inner.counts, "active_samples": self._active, "capped_samples": self._capped},
            maxima={**inner.maxima, "max_magnitude_m_s2": self._max},
        )


_PENDING = ControlOutput(np.zeros(0), np.zeros(0))
"""Marks the rows of :class:`APFForceGroup`'s scratch outputs that the nominal group has not stepped (yet)."""


def group_key(force: APFForceController, nominal: SDREController) -> Hashable | None:
    """What the APF-force controllers that one :class:`APFForceGroup` steps share; None: this one is stepped alone.

    ``nominal`` is ``force``'s nominal controller as its maker knows it (an SDRE regulator): its
    :attr:`~sdreapf.control.sdre.SDREController.group_key` when the force runs on the compiled
    kernels and the nominal can be stepped in an :class:`~sdreapf.control.sdre_group.SDREGroup`.
    The method declares it on the robot's :class:`~sdreapf.control.group.PerRobot` policy when
    the controller is not wrapped (e.g. in input limits); :func:`grouped` then joins the robots of one key.
    """
    if force.nominal is not nominal or not force.compiled:
        return None
    key = nominal.group_key
    return None if key is None else ("apf-force", key)


@dataclass(frozen=True)
class _FusedCounts:
    """Each force's counts over one fused segment's samples (N,): active and capped samples, the largest demand (m/s^2)."""

    active: NDArray[np.int64]
    capped: NDArray[np.int64]
    largest: Array


class APFForceGroup(Policy):
    r"""APF-force controllers of robots whose nominal SDREs share a compiled step, stepped together.

    At every sample, for the robots k of the group (scene rows :math:`i_k`, in the group's order):

    1. every robot's capped demand :math:`a_{rep,k}` in one compiled call
       (:func:`~.apf_force_kernels.team_demand`; with obstacles the pairs' call, each robot's
       obstacle demands, then the caps' call, as :meth:`APFForceController.demand` orders them);
    2. :math:`B_{p,k}` of the pushed robots (:math:`a_{rep,k} \ne 0`) at their states: in one compiled
       call when every robot's controller has a team reader of one kernel
       (:attr:`APFForceController.team_point`, :class:`~sdreapf.models.kind.StackedPointReader`),
       else by each pushed robot's point reader;
    3. every nominal input :math:`u_{nom,k}` by one :class:`~sdreapf.control.sdre_group.SDREGroup`;
    4. :math:`u_k = u_{nom,k} + B_{p,k}^{+} a_{rep,k}` of the pushed robots in one compiled call
       (:func:`~.apf_force_kernels.team_add_inputs`); the channel, the counters.

    Each step is the per-robot :meth:`APFForceController.step`'s arithmetic on the same numbers:
    every recorded series and report is the per-robot path's (:class:`~sdreapf.control.group.PerRobot`
    policies, the reference twin), bit for bit. In the team loop's fused segments
    (:mod:`sdreapf.sim.segment`) the four steps are compiled, around the nominal group's fused step
    (:meth:`segment_parts`, ``apf_force_kernels._fused_force``): the same kernels, the same numbers
    (``tests/test_segment.py``). A nominal that fails ends the sample at its robot,
    as the per-robot policies in this order end it: the robots before it have their force (counts,
    channel), the ones after it were never stepped (the SDRE group takes back their weights' counts).
    A point reader that raises or gives a non-finite :math:`B_p` makes the sample the per-robot
    path's, robot by robot (its error then names the robot). Each robot's ``Agent.controller``
    stays its :class:`APFForceController` (goal, channels, report), its ``Agent.policy`` this group.

    Parameters
    ----------
    controllers
        The robots' controllers, in the group's order: each on the compiled kernels, its nominal an
        :class:`~sdreapf.control.sdre.SDREController`, all with one :func:`group_key` (not None).
    """

    kind = APFForceController.kind
    range_m = math.inf  # every robot reacts to every other one: it reads every pair

    def __init__(self, controllers: Sequence[APFForceController]) -> None:
        forces = tuple(controllers)
        if not forces:
            raise InputError("controllers", 0, "an apf-force group needs at least one controller")
        nominals = [cast(SDREController, f.nominal) for f in forces]  # the maker declared each key from its nominal SDRE (group_key)
        keys = [group_key(f, n) for f, n in zip(forces, nominals, strict=True)]
        if keys[0] is None or any(k != keys[0] for k in keys):
            raise InputError("controllers", [str(k) for k in keys], "must share one apf_force.group_key (compiled, the nominal SDREs in one SDRE group)")
        self._forces = forces
        self._nominals = SDREGroup(nominals)
        N = len(forces)
        self._stacked = StackedPointReader.of([f.team_point for f in forces])
        self._points = np.zeros((3, N, 0))  # the team reader's P, V, A0 (not used here), sized with B_p
        self._params = np.array([[f.params.gain_m4_s2, f.params.d0_m, f.params.d_floor_m, f.params.max_accel_m_s2] for f in forces], dtype=np.float64)
        self._obstacles = any(f.params.obstacles and f.obstacles for f in forces)
        self._slots = [f._slot for f in forces]
        self._sizes = np.zeros(N)
        self._capped = np.zeros(N, dtype=np.bool_)
        self._totals = np.zeros((N, 0))  # (N, dim) and the stacked B_p (N, dim, m): sized at the first step
        self._Bp = np.zeros((N, 0, 0))
        self._u_nom = np.zeros((N, 0))
        self.rows: tuple[int, ...] = ()
        self.names: tuple[str, ...] = ()
        self._scene_rows = np.zeros(0, dtype=np.int64)
        self._nominal_out: list[ControlOutput] = []
        self._alone: int | None = None  # the robot being stepped alone (the per-robot path of a sample), for blame()
        self._fused = _FusedCounts(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0))  # the last fused segment's counts

    @property
    def controllers(self) -> tuple[Controller, ...]:
        """The APF-force controllers, in the group's order (each robot's ``Agent.controller``)."""
        return self._forces

    def reset(self, context: RunContext, rows: tuple[int, ...]) -> None:
        """Reset the nominal group (controllers, solvers, stacked warm state) and every force's counters."""
        if len(rows) != len(self._forces):
            raise InputError("rows", list(rows), f"the apf-force group has {len(self._forces)} robots")
        self._nominals.reset(context, rows)
        for f in self._forces:
            f._reset_counts()
        self.rows = rows
        self.names = tuple(context.names[i] for i in rows)
        self._scene_rows = np.asarray(rows, dtype=np.int64)
        self._nominal_out = [_PENDING] * (max(rows) + 1)
        self._alone = None

    def step(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput]) -> None:
        """Every robot's input of this sample (class docstring): the demands, the B_p, the nominal group, the inputs."""
        measured = self._measure(scene, states)
        if measured is None:
            self._one_by_one(scene, states, channels, outputs)
            return
        self._control(scene, states, channels, outputs, *measured)

    def _measure(self, scene: Scene, states: Sequence[Array]) -> tuple[list[int], NDArray[np.int64], list[float]] | None:
        """Steps 1 and 2: every robot's demand, the pushed robots' B_p; (pushed, the same as an array, each robot's demand size), or None: a B_p unread."""
        forces, rows = self._forces, self.rows
        self._alone = None
        points = accel.float64_c(scene.points)
        surface = accel.float64_c(scene.surface)
        N, dim = len(forces), points.shape[1]
        totals, sizes, capped = self._totals, self._sizes, self._capped
        if totals.shape[1] != dim:
            self._totals = totals = np.zeros((N, dim))
        if self._obstacles:  # the obstacles' demands come between the pairs' and the cap, as in demand()
            _kernels.team_pairs(self._scene_rows, points, surface, self._params, totals)
            for k, i in enumerate(rows):
                forces[k]._add_obstacles(i, scene, totals[k])
            _kernels.team_cap(totals, self._params, sizes, capped)
        else:
            _kernels.team_demand(self._scene_rows, points, surface, self._params, totals, sizes, capped)
        size_of = sizes.tolist()
        pushed_rows = np.flatnonzero(sizes)  # the pushed robots (a_rep != 0), ascending
        pushed = pushed_rows.tolist()
        if pushed and not (self._read_Bp if self._stacked is None else self._read_Bp_stacked)(pushed, pushed_rows, states, dim):
            return None
        return pushed, pushed_rows, size_of

    def _control(
        self,
        scene: Scene,
        states: Sequence[Array],
        channels: Sequence[Array],
        outputs: list[ControlOutput],
        pushed: list[int],
        pushed_rows: NDArray[np.int64],
        size_of: list[float],
        computed: tuple[Array, Array] | None = None,
    ) -> None:
        """Steps 3 and 4 after :meth:`_measure`: the nominal inputs (``SDREGroup.step_or_finish``, ``computed`` a fused segment's), then the inputs."""
        rows, N = self.rows, len(self._forces)
        done = self._nominal_out
        for i in rows:
            done[i] = _PENDING
        try:
            self._nominals.step_or_finish(scene, states, channels, done, computed)
        except BaseException:
            # the sample ends at the robot whose nominal failed: the ones before it get their force, as per-robot policies in this order give it
            stepped = [k for k, i in enumerate(rows) if done[i] is not _PENDING]
            reached = [k for k in pushed if done[rows[k]] is not _PENDING]
            self._finish(stepped, reached, np.array(reached, dtype=np.int64), size_of, channels, outputs)
            raise
        self._finish(range(N), pushed, pushed_rows, size_of, channels, outputs)

    def _read_Bp(self, pushed: list[int], pushed_rows: NDArray[np.int64], states: Sequence[Array], dim: int) -> bool:
        """Fill ``_Bp[k]`` of the pushed robots from their point readers; False if a reader raised or gave another shape or a non-finite B_p."""
        forces, rows, Bp = self._forces, self.rows, self._Bp
        try:
            for k in pushed:
                B = forces[k].point(states[rows[k]]).Bp
                if Bp.shape[1:] != B.shape:
                    if Bp.shape[1] or B.ndim != 2 or B.shape[0] != dim:
                        return False
                    self._Bp = Bp = np.zeros((len(forces), *B.shape))  # the first B_p: every robot of the group has the nominal's inputs
                    self._u_nom = np.zeros((len(forces), B.shape[1]))
                Bp[k] = B
        except Exception:  # noqa: BLE001 - the per-robot path raises it again, at its robot
            return False
        return bool(_kernels.all_finite(Bp, pushed_rows))

    def _read_Bp_stacked(self, pushed: list[int], pushed_rows: NDArray[np.int64], states: Sequence[Array], dim: int) -> bool:
        """:meth:`_read_Bp` by the team reader, in one call: the same rows, the same numbers (the readers' team twin)."""
        stacked, rows, Bp = cast(StackedPointReader, self._stacked), self.rows, self._Bp  # step() chose this path for a group with one
        if stacked.dim != dim:  # as a reader's B_p of another shape
            return False
        if Bp.shape[1:] != (dim, stacked.inputs):  # the first B_p, as _read_Bp sizes it
            self._stacked_buffers(stacked)
            Bp = self._Bp
        X = stacked.X
        try:
            for k in pushed:
                X[k] = states[rows[k]]
        except Exception:  # noqa: BLE001 - a state of another shape: the per-robot path raises it again, at its robot
            return False
        P, V, A0 = self._points
        stacked.read(pushed_rows, P, V, A0, Bp)
        return bool(_kernels.all_finite(Bp, pushed_rows))

    def _stacked_buffers(self, stacked: StackedPointReader) -> None:
        """The team reader's arrays: B_p (N, dim, m), the nominal inputs (N, m), its P, V, A0 (3, N, dim)."""
        N, dim = len(self._forces), stacked.dim
        self._Bp = np.zeros((N, dim, stacked.inputs))
        self._u_nom = np.zeros((N, stacked.inputs))
        self._points = np.zeros((3, N, dim))

    def segment_parts(self) -> SegmentParts | None:
        """The nominal group's parts (``SDREGroup.segment_parts``) with the forces' compiled sample (``apf_force_kernels._fused_force``), or None.

        Ready when the nominal group is, every robot is read by one compiled team reader, no robot
        reacts to obstacles, and a sample has sized the demands.
        """
        stacked = self._stacked
        if stacked is None or stacked.callee is None or self._obstacles or self._totals.shape[1] != stacked.dim:
            return None
        parts = self._nominals.segment_parts()
        if parts is None:
            return None
        if self._Bp.shape[1:] != (stacked.dim, stacked.inputs):
            self._stacked_buffers(stacked)
        N = len(self._forces)
        counts = _FusedCounts(np.zeros(N, dtype=np.int64), np.zeros(N, dtype=np.int64), np.zeros(N))
        P, V, A0 = self._points
        args = (
            self._scene_rows, self._params, self._totals, self._sizes, self._capped, np.zeros(N, dtype=np.int64), np.zeros(1, dtype=np.int64),
            stacked.params, P, V, A0, self._Bp, _kernels.lstsq_rcond(self._Bp[0]), self._u_nom, np.array(self._slots, dtype=np.int64),
            counts.active, counts.capped, counts.largest,
        )  # fmt: skip
        self._fused = counts
        return replace(parts, group=self, filter=_kernels.fused_force_of(stacked.callee), filter_name="apf_force", filter_args=args)

    def settle_segment(self, parts: SegmentParts, count: int, guards: np.ndarray) -> None:
        """The nominal group's bookkeeping of ``count`` fused samples, then each force's counts."""
        self._nominals.settle_segment(parts, count, guards)
        counts = self._fused
        for force, active, capped, largest in zip(self._forces, counts.active.tolist(), counts.capped.tolist(), counts.largest.tolist(), strict=True):
            force._active += active
            force._capped += capped
            force._max = max(force._max, largest)

    def finish_control(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput], u: Array, u_ff: Array) -> None:
        """The rest of :meth:`step` after a fused segment stopped in its control: the demands, the nominal ``u``, ``u_ff`` settled by the group, the inputs."""
        measured = self._measure(scene, states)
        # the segment's first stage read every pushed B_p finite at these states: the same reads, the same numbers
        assert measured is not None  # noqa: S101
        self._control(scene, states, channels, outputs, *measured, (u, u_ff))

    def _finish(
        self,
        stepped: Sequence[int],
        pushed: list[int],
        pushed_rows: NDArray[np.int64],
        size_of: list[float],
        channels: Sequence[Array],
        outputs: list[ControlOutput],
    ) -> None:
        """Outputs, channels and counters of the robots in ``stepped`` (nominal outputs in the scratch list), ``pushed`` (and ``pushed_rows``) among them."""
        forces, rows, slots, done = self._forces, self.rows, self._slots, self._nominal_out
        u = self._u_nom  # read below only for pushed robots: then the new inputs
        if pushed:
            u_nom, Bp = self._u_nom, self._Bp
            for k in pushed:
                u_nom[k] = done[rows[k]].u
            u = np.empty_like(u_nom)  # new rows at every sample: each output keeps its own
            _kernels.team_add_inputs(pushed_rows, Bp, self._totals, _kernels.lstsq_rcond(Bp[0]), u_nom, u)
        capped_of = self._capped.tolist()
        for k in stepped:
            i = rows[k]
            size = size_of[k]
            channels[i][slots[k]] = size
            out = done[i]
            if size == 0.0:
                outputs[i] = out
            else:
                forces[k]._count(size, capped_of[k])
                outputs[i] = ControlOutput(u[k], out.u_ff)

    def _one_by_one(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput]) -> None:
        """The sample by each robot's own :meth:`APFForceController.step`, in order (the per-robot path)."""
        for k, i in enumerate(self.rows):
            self._alone = k
            outputs[i] = self._forces[k].step(i, states[i], scene, channels[i])
        self._alone = None

    def blame(self) -> str:
        """The controller of the robot being stepped, as for a per-robot policy."""
        if self._alone is not None:
            return f"the controller of {self.names[self._alone]}"
        return self._nominals.blame()


def grouped(made: Made) -> Made:
    """The pairs (controller, policy) of robots made one at a time, the APF-force controllers of one :func:`group_key` in one :class:`APFForceGroup`.

    A pair whose policy declares a :attr:`~sdreapf.control.group.Policy.group_key` (the method
    declares :func:`group_key` when the controller is not wrapped) joins the group of its key, in
    the pairs' order; any other pair is kept as it is.
    """
    keys: dict[Hashable, list[int]] = {}
    for k, (_, policy) in enumerate(made):
        key = policy.group_key
        if key is not None:
            keys.setdefault(key, []).append(k)
    out = list(made)
    for members in keys.values():
        group = APFForceGroup([cast(APFForceController, made[k][0]) for k in members])
        for k in members:
            out[k] = (made[k][0], group)
    return tuple(out)
