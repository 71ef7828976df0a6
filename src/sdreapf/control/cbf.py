r"""CBF-QP safety filter around any nominal controller (``controller.kind = "cbf-qp"``).

Each robot i is a protective sphere of radius :math:`r_i` at its reference point :math:`p_i`, whose
acceleration is affine in the input through the design model, as the robot's kind declares it
(:meth:`~sdreapf.models.kind.RobotKind.point_reader`: analytic for the hexarotor, the checked
numerical :mod:`sdreapf.models.kinematics` by default): :math:`\ddot p_i = a_{0,i} + B_{p,i} u_i`,
with the exact velocity :math:`v_i` from the state.

The filter is a group policy (:class:`CBFPolicy`, :mod:`sdreapf.control.group`): one
``step(scene, states, channels, outputs)`` at each sample computes every robot's point dynamics,
barriers and rows once, then the inputs of all its robots. Every robot of the scene must be one of
its robots (the barriers need every neighbour); ``range_m`` of the policy is inf (every pair is
measured; ``CBFParams.range_m`` only decides which barriers get a row).

**Barrier** (Wang, Ames & Egerstedt, "Safety barrier certificates for collisions-free multirobot
systems", IEEE T-RO 2017, arXiv 1609.00651). For a pair, :math:`\Delta p = p_i - p_j`,
:math:`d = \|\Delta p\|`, :math:`n = \Delta p / d`, :math:`s = d - D_s` with
:math:`D_s = r_i + r_j + \text{margin}`, :math:`\dot d = n^\top \Delta v`:

.. math::

    h = \psi(s) + \dot d, \qquad \psi(s) = \operatorname{sign}(s)\sqrt{2\alpha|s|}, \quad \alpha = \alpha_{sum} .

:math:`h \ge 0` says the closing speed :math:`-\dot d` can still be cancelled within the gap
:math:`s` by a relative braking of :math:`\alpha_{sum}` (each robot :math:`\alpha_{sum}/2`); the set
:math:`\{h \ge 0, s \ge 0\}` is forward invariant under :math:`\dot h \ge -\gamma h`. Why this one and
not a high-order CBF on :math:`d^2 - D_s^2`: its safe set is built from the braking the robots can
actually do, so with :math:`\alpha_{sum}/2 \le a_{max}` a pair's row is feasible inside the
acceleration limits (checked by :class:`CBFParams`); an HOCBF's gains ignore the limits and
its rows become infeasible at speed once the limits are rows of the same QP. With
:math:`\ddot d = n^\top \Delta a + \kappa`, :math:`\kappa = (\|\Delta v\|^2 - \dot d^2)/d \ge 0`:

.. math::

    \dot h + \gamma h \ge 0 \iff n^\top (a_i - a_j) \ge c, \qquad
    c = -\gamma h - \psi'(s)\,\dot d - \kappa, \quad \psi'(s) = \alpha / \sqrt{2\alpha\max(|s|, s_\epsilon)} .

:math:`\psi` is extended to :math:`s < 0` (inside the safety distance) by odd symmetry, so that a
robot found inside gets rows that push it out; :math:`s_\epsilon` (:data:`S_FLOOR_M`) only bounds
:math:`\psi'` at contact (where :math:`h \ge 0` already gives :math:`\psi' \dot d \ge -\alpha`).
Obstacles (the robot is fully responsible): :math:`s = \phi_o(p_i) - r_i - \text{margin}` (the scene's
``obstacle_surface`` minus the margin for sphere robots), :math:`n = \nabla\phi_o` (exact for spheres
and the ground, central differences otherwise), :math:`\alpha = \alpha_{sum}/2`,
:math:`\kappa = v^\top \nabla^2\phi_o v` (exact for spheres, 0 otherwise: conservative, since every
shipped obstacle is convex); row :math:`n^\top a_i \ge c`.

**Rows** (all in m/s^2 of the point's acceleration :math:`a_i = a_{0,i} + B_{p,i} u_i`):

* barrier rows of the pairs and obstacles with :math:`s <` ``range_m`` (the others are far from
  active: :math:`h \ge \sqrt{2\alpha\,\text{range}} - 2 v_{max}`);
* the speed barrier :math:`h_v = v_{max}^2 - \|v_i\|^2`, :math:`\dot h_v \ge -\gamma_v h_v`:
  :math:`\hat v^\top a_i \le \gamma_v h_v / (2\|v_i\|)`;
* the acceleration box :math:`-a_{max} \le a_i \le a_{max}` (per axis: it contains the ball of
  radius :math:`a_{max}`, so braking at :math:`a_{max}` is possible in any direction) and the input
  box of :class:`~sdreapf.control.limits.InputLimits` (bounds of the variables). Every limit is
  inside the QP: clipping afterwards would break the barrier's promise.

**QP**: :math:`\min_u \tfrac12 (u - u_{nom})^\top H (u - u_{nom})` subject to the rows, solved by
DAQP (:mod:`.qp`). :math:`H` is the robot's input weight :math:`R`, the nominal SDRE's (``cost =
"nominal-R"``: the smallest change in the nominal's own input cost; the identity for a robot given
none) or the identity (``cost = "identity"``). When :math:`H` is diagonal, inputs whose column of
:math:`B_p` is zero (the hexarotor's torques) do not enter any row: they keep their nominal value
clipped to their limits and the QP is over the others (the problem separates exactly).

* ``decentralized``: robot i solves its own QP with its half of every pair row,
  :math:`n^\top a_i \ge c/2` (robot j takes :math:`-n^\top a_j \ge c/2`; the two add up to the pair
  row). No assumption about the other's acceleration is needed: each robot's half involves its own
  input only; the pair is safe if both comply (a robot without the filter breaks it).
* ``centralized``: one QP over every robot's input at each sample, with the full pair rows: the
  policy's step runs every nominal controller, then solves for the whole team; each robot gets its
  slice.

In the decentralized mode the step runs, robot after robot in the policy's order, that robot's
nominal controller and then its own QP.

**Actuator limits** (a robot whose kind declares finite ones, :attr:`~sdreapf.models.kind.RobotKind.actuation`;
read from the run's kinds when it starts, :class:`~sdreapf.control.group.RunContext`; an
idealized robot is filtered exactly as above). The kind's actuators :math:`a` (k,) give the inputs
:math:`u = M a`, :math:`a_{lo} \le a \le a_{hi}` (the hexarotor's six rotor thrusts, N, through its
allocation M); with :math:`T = M^{-1}` (:class:`~.qp.ActuatorPolytope`; :math:`T = I` without a mixer)

* **polytope rows**: the k hard rows :math:`a_{lo} \le T u \le a_{hi}` join the robot's own rows
  (like the boxes, never relaxed). They couple every input, so every input of such a robot is a QP
  variable (the torques too: the QP may trade attitude torque for force within the rotors). DAQP
  meets a row to its primal tolerance; the answer is then clipped in actuator space,
  :math:`u = M\,\mathrm{clip}(T u, a_{lo}, a_{hi})` (``max_actuator_excess``, in actuator units, is
  the largest amount clipped: 3e-14 N on the tests' runs), so the commanded input is inside the
  polytope at every sample, the braking fallback's included.
* **braking barrier** (``braking = "actuators"``, the default): the barrier above is the
  braking-distance form: with :math:`v_c = -\dot d > 0` the closing speed, :math:`h \ge 0 \iff
  v_c \le \sqrt{2\alpha s} \iff s \ge v_c^2 / (2\alpha)`, i.e. :math:`d - D_s - v_c^2/(2\alpha) \ge 0`
  (the gap covers the braking distance at the relative deceleration :math:`\alpha`). It stays
  feasible only if the robots can brake at :math:`\alpha`: on the boundary :math:`h = 0` the row
  asks :math:`n^\top(a_i - a_j) \ge \alpha - \kappa`. So :math:`\alpha` is taken from the actuators:
  robot i's :math:`\beta_i` (m/s^2, :meth:`~.qp.ActuatorPolytope.braking`) is the largest point
  acceleration its actuators give **in every direction** while they hold it at hover at its goal
  (inputs whose column of :math:`B_p` is zero, the attitude torques, at their feed-forward): the
  radius of the largest ball about zero in the polytope of reachable accelerations, a conservative
  braking along any line of centres (1.756 m/s^2 for the paper's hexarotor with rotors in [0, 8] N,
  against the default :math:`\alpha_{sum}/2` = 10 m/s^2). The pair's
  :math:`\alpha_{ij} = \min(\alpha_{sum}, \beta_i + \beta_j)` (centralized: one QP splits the
  braking) or :math:`\min(\alpha_{sum}, 2\min(\beta_i, \beta_j))` (decentralized: each robot takes
  half of the row, so each must give :math:`\alpha_{ij}/2`); an obstacle's
  :math:`\min(\alpha_{sum}/2, \beta_i)`; :math:`\beta = \infty` for an idealized robot. Why this
  and not a backup-set CBF: it is the same barrier with the braking the robots have, one
  closed-form row per pair at no extra cost, and its feasibility argument (one pair, the hover
  attitude) is the one above; a backup set (integrating a braking policy over a horizon at every
  sample) would also cover tilted attitudes and several neighbours at once, at the price of a
  forward simulation per robot and sample. What it does not cover is counted: several neighbours
  asking braking in opposing directions, a tilted attitude, the drag (hover at speed) can still
  make the rows infeasible (relaxed, below). ``braking = "alpha-sum"`` keeps :math:`\alpha_{sum}`
  with the polytope rows: the plain barrier, whose rows ask braking the rotors cannot give (for
  comparison: tests/test_methods_under_limits.py).

**Infeasibility** (status of the channel ``cbf.status``): 0 solved; 1 relaxed: the barrier and
speed rows are shifted by one slack :math:`\delta \ge 0` (all by the same amount, so :math:`\delta`
is the largest violation) with cost :math:`\tfrac12 w \delta^2`, ``w = relaxation_weight``, the limits
stay hard; 2 fallback: even that failed (the input and acceleration boxes contradict each other):
maximum braking :math:`a^* = -\min(a_{max}, \|v\|/\Delta t)\,\hat v` (:math:`\Delta t` the run's control
period, :attr:`~.group.RunContext.dt_s`) by least squares on :math:`B_p`, clipped to the input limits.

**Sampled data**: the rows hold at the sample instant, for :math:`a_{0,i}` and :math:`B_{p,i}` of
the measured state; the input is then held for :math:`\Delta t` while :math:`a_{0,i}` drifts. For the
hover model at level attitude :math:`a_0` holds the drag :math:`-(D/m) v`, so a robot braking at the box
:math:`a_{max}` brakes on average at :math:`a_{max}(1 - (D/m)\Delta t/2)` over the sample
(:math:`\approx 10^{-4}` relative at 1 ms): a pair held at the box for a whole stop stops after
:math:`v^2 / (2\alpha_{sum}(1 - D\Delta t/(2m)))`, :math:`4.2\cdot10^{-5}` m more than
:math:`v^2/(2\alpha_{sum})` from 4 m/s (tests/test_cbf.py). The box is not violated (the drag only
lowers :math:`|a|`); where the barrier rows are feasible the gap stays within one sample's
:math:`\sqrt3\,a_{max}\Delta t^2` of :math:`D_s` (measured: :math:`-6\cdot10^{-7}` m on circle swaps).

**Compiled path**: three paths give the same numbers (``_Team.path``), the first available by default:

* ``"native"`` (numba, and the daqp release whose C structs :mod:`.daqp_native` binds): the rows
  as below, then every QP of the sample (each robot's own, or the team's) with its relaxed
  re-solve and the unpadding in ONE compiled call (:func:`.cbf_kernels.decentralized_answers`,
  :func:`.cbf_kernels.centralized_answers`) that calls DAQP's C entry ``daqp_quadprog`` as
  ``daqp.solve`` does; the nominals, when the policy is given them as one
  :class:`~.sdre_group.SDREGroup` (:func:`nominal_group`: SDRE regulators of one group key, as
  the scenario factory makes them), are stepped by it (one compiled call for the team) before the
  QPs. In the decentralized mode the nominal inputs do not depend on any robot's QP, so taking
  all nominals first changes no number; a nominal that fails at robot k leaves what the
  per-robot order leaves (the robots before k filtered and counted). ``max_qp_time_us`` is then
  DAQP's own setup and solve time (its profiling clock) instead of a clock around ``daqp.solve``.
  While this module's ``solve_qp`` is not :func:`.qp.solve_qp` (a test's spy, another solver),
  the QPs go through it on the compiled path.
* ``"compiled"`` (numba): the rows of every sample (pairs, own rows, each robot's QP or the
  team's) and the projections of the answers are built by the kernels of :mod:`.cbf_kernels`
  into arrays made once per column layout, the bounds clipped for DAQP in the same pass; one
  ``daqp.solve`` per robot (decentralized) or per team (centralized) in Python, each nominal
  stepped by itself (``_Team.compiled = True`` chooses it).
* ``"numpy"``: the numpy code of :class:`_Team`, the reference twin (``_Team.compiled = False``;
  it runs without numba).

On the compiled paths the point dynamics of a team whose robots are of one kind with a compiled
team reader (:meth:`~sdreapf.models.kind.RobotKind.team_point_reader`, the hexarotor's) are read
in one call per sample (:class:`~sdreapf.models.kind.StackedPointReader`), straight into the rows'
arrays: the numbers of each robot's own reader, bit for bit; otherwise robot by robot.

The same arithmetic in the same order, so the same QPs, inputs and records bit for bit
(tests/test_cbf_kernels.py, tests/test_cbf_native.py).

**Fused samples.** On the native path, around one SDRE group, with one compiled team reader, no
obstacles, no actuator polytope and a diagonal H, the whole sample of the filter (point dynamics,
rows, :math:`h_{\min}`, every QP, the unpadding, the ``cbf.*`` channels and the counts) is also one
compiled function, :func:`.cbf_kernels._fused_filter`, which the team loop's fused segments call
after the group's step at every sample (:meth:`CBFPolicy.segment_parts`, :mod:`sdreapf.sim.segment`).
It calls the same kernels in the same order, so the run is the same bit for bit
(tests/test_segment.py). A sample it cannot finish, a QP without a hard solution (its relaxed
re-solve, the event and the fallback), new QP columns, or more pair rows than the team's buffers
hold, goes back to Python whole (:meth:`CBFPolicy.finish_control`).

Channels: ``cbf.status``, ``cbf.h_min`` (smallest barrier value of the robot's pair and obstacle
barriers at the sample, m/s, before the filter acts: negative means the previous step left the safe
set; nan without any), ``cbf.active`` (rows and bounds of the robot active at the solution). Report
counts (per agent-step: in the centralized mode one team QP counts once for each robot):
``qp_solves``, ``qp_infeasible``, ``qp_relaxed``, ``qp_fallbacks``, ``h_negative_samples``; maxima
``max_qp_time_us`` (the QP solves of the step, the team's in the centralized mode) and
``max_slack_m_s2``; the nominal's report is kept. A robot with actuator limits also reports the
maxima ``braking_m_s2`` (its :math:`\beta_i`) and ``max_actuator_excess``. A study reads the
relaxed and infeasible samples from ``qp_relaxed``, ``qp_fallbacks`` and ``qp_infeasible``.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal, cast

import numpy as np
from numpy.typing import NDArray

from .. import accel
from ..errors import ControlFailure, InputError
from ..models.base import Array, SDCModel, dimensions
from ..models.geometry import GroundObstacle, Obstacle, SphereObstacle
from ..models.kind import PlantKind, PointReader, RobotKind, StackedPointReader, TeamPointReader
from ..models.kinematics import PointDynamics
from . import cbf_kernels as kernels
from . import daqp_native
from . import qp as _qp
from .base import Controller, ControllerReport, ControlOutput
from .group import GroupPolicy, RunContext, SegmentParts
from .limits import InputLimits
from .qp import ActuatorPolytope, QPSolution, require_daqp, solve_qp
from .sdre import SDREController
from .sdre_group import SDREGroup

if TYPE_CHECKING:
    from ..avoidance.scene import Scene
    from .plan import Made, MethodContext, RobotPlan

IntArray = NDArray[np.intp]
Path = Literal["native", "compiled", "numpy"]
Mode = Literal["decentralized", "centralized"]
Cost = Literal["nominal-R", "identity"]
Braking = Literal["actuators", "alpha-sum"]

S_FLOOR_M = 1e-4
"""Smallest |s| (m) in psi'(s): psi' is unbounded at contact; where h >= 0 the product psi' d' stays >= -alpha."""

SOLVED, RELAXED, FALLBACK = 0, 1, 2
CHANNELS = ("cbf.status", "cbf.h_min", "cbf.active")
_FD_STEP_M = 1e-6  # central differences of an obstacle's signed distance (smooth at this scale away from edges)


@dataclass(frozen=True)
class CBFParams:
    r"""Settings of the CBF-QP filter (``[controller.cbf]``); see the module docstring for the symbols.

    Attributes
    ----------
    mode
        ``"decentralized"`` (each robot its own QP, half of each pair row) or ``"centralized"``.
    alpha_sum_m_s2
        :math:`\alpha_{sum}`, the pair's relative braking in the barrier (each robot half), m/s^2.
    margin_m
        Added to the combined radii: :math:`D_s = r_i + r_j + \text{margin}`, m.
    barrier_gain_1_s
        :math:`\gamma` of :math:`\dot h \ge -\gamma h`, 1/s.
    speed_limit_m_s, speed_gain_1_s
        :math:`v_{max}` (inf: no speed row) and :math:`\gamma_v` of the speed barrier.
    accel_limit_m_s2
        :math:`a_{max}`, per axis of the point's acceleration (inf: no rows); must be >= alpha_sum / 2.
    range_m
        Pairs and obstacles with :math:`s` beyond it get no row (their barrier value is still recorded).
    relaxation_weight
        :math:`w` of the slack in the relaxed QP (input units squared per (m/s^2)^2).
    cost
        ``"nominal-R"`` (H = the nominal's R) or ``"identity"``.
    braking
        The braking the barriers assume for robots whose kind declares actuator limits:
        ``"actuators"`` (the pair's :math:`\alpha_{ij} = \min(\alpha_{sum}, \ldots)` from their
        actuators' braking :math:`\beta`, module docstring) or ``"alpha-sum"`` (:math:`\alpha_{sum}`
        whatever the actuators give: the plain barrier, for comparison). Robots without limits
        always use :math:`\alpha_{sum}`.
    """

    mode: Mode = "decentralized"
    alpha_sum_m_s2: float = 20.0
    margin_m: float = 0.05
    barrier_gain_1_s: float = 10.0
    speed_limit_m_s: float = 2.0
    speed_gain_1_s: float = 10.0
    accel_limit_m_s2: float = 10.0
    range_m: float = 5.0
    relaxation_weight: float = 1e6
    cost: Cost = "nominal-R"
    braking: Braking = "actuators"

    def __post_init__(self) -> None:
        if self.mode not in ("decentralized", "centralized"):
            raise InputError("mode", self.mode, "must be 'decentralized' or 'centralized'")
        if self.cost not in ("nominal-R", "identity"):
            raise InputError("cost", self.cost, "must be 'nominal-R' or 'identity'")
        if self.braking not in ("actuators", "alpha-sum"):
            raise InputError("braking", self.braking, "must be 'actuators' or 'alpha-sum'")
        for name in ("alpha_sum_m_s2", "barrier_gain_1_s", "speed_gain_1_s", "relaxation_weight"):
            _number(name, getattr(self, name), positive=True, finite=True)
        _number("margin_m", self.margin_m, positive=False, finite=True)
        for name in ("speed_limit_m_s", "accel_limit_m_s2", "range_m"):
            _number(name, getattr(self, name), positive=True, finite=False)
        if self.alpha_sum_m_s2 > 2.0 * self.accel_limit_m_s2:
            raise InputError(
                "alpha_sum_m_s2", self.alpha_sum_m_s2, f"must be <= 2 accel_limit_m_s2 = {2.0 * self.accel_limit_m_s2:g} (each robot brakes at alpha_sum / 2)"
            )


def _number(name: str, value: object, *, positive: bool, finite: bool) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and not math.isnan(value)
    if ok and finite and not math.isfinite(float(value)):  # type: ignore[arg-type]
        ok = False
    if ok:
        v = float(value)  # type: ignore[arg-type]
        ok = v > 0 if positive else v >= 0
    if not ok:
        what = ("a finite number" if finite else "a number (inf allowed)") + (" > 0" if positive else " >= 0")
        raise InputError(name, value, f"must be {what}")


def _psi(s: Array, alpha: float | Array) -> tuple[Array, Array]:
    """psi(s) = sign(s) sqrt(2 alpha |s|) and psi'(s) with |s| floored at S_FLOOR_M (alpha one number or one per entry of s)."""
    root = np.sqrt(2.0 * alpha * np.abs(s))
    return np.copysign(root, s), alpha / np.sqrt(2.0 * alpha * np.maximum(np.abs(s), S_FLOOR_M))


def _obstacle_geometry(ob: Obstacle, P: Array, V: Array) -> tuple[Array, Array, Array]:
    """For every robot's point (N, dim): signed distance phi (N,), unit gradient n (N, dim), curvature term v' Hess(phi) v (N,)."""
    if isinstance(ob, SphereObstacle):
        diff = P - np.asarray(ob.centre_m)
        dist = np.maximum(np.sqrt(np.einsum("id,id->i", diff, diff)), 1e-12)
        n = diff / dist[:, None]
        vn = np.einsum("id,id->i", n, V)
        return dist - ob.radius_m, n, (np.einsum("id,id->i", V, V) - vn**2) / dist
    if isinstance(ob, GroundObstacle):
        n = np.zeros_like(P)
        n[:, -1] = 1.0
        return P[:, -1] - ob.z_m, n, np.zeros(P.shape[0])
    steps = np.eye(P.shape[1]) * _FD_STEP_M
    grad = (ob.signed_distance(P[:, None, :] + steps) - ob.signed_distance(P[:, None, :] - steps)) / (2.0 * _FD_STEP_M)
    size = np.sqrt(np.einsum("id,id->i", grad, grad))
    return ob.signed_distance(P), grad / np.where(size > 0, size, 1.0)[:, None], np.zeros(P.shape[0])


class _Team:
    """The filter's numbers for its robots: settings, per-sample point dynamics, barriers and rows, the QPs.

    Layout: robot i's QP variables are its inputs ``idx[i]`` (k of them; the columns of B_p that
    are not zero, or all of them when H is not diagonal), padded to the team's largest k with
    variables fixed at 0 (``real[i]`` False) so that every robot's rows are one (N, R, k) array.
    Rows of robot i: N pair rows (its half; inactive, bound inf, for itself and robots out of
    range), then ``own``: one per obstacle, the speed row, ``dim`` acceleration rows and, when some
    robot of the team has actuator limits (:meth:`configure`), ``r_act`` actuator rows (the team's
    largest count; zero rows with infinite bounds for a robot without limits).

    ``stacked``: the robots' point dynamics in one call (the team twin of ``readers``, with one
    column of ``B_p`` per input of every robot), or None: each robot's reader.
    """

    def __init__(
        self,
        readers: Sequence[PointReader],
        models: Sequence[SDCModel],
        goals: Sequence[Array],
        sizes: Sequence[int],
        radii_m: Sequence[float],
        limits: Sequence[InputLimits | None],
        costs: Sequence[Array],
        params: CBFParams,
        obstacles: Sequence[Obstacle],
        stacked: StackedPointReader | None = None,
    ) -> None:
        self.readers, self.params, self.obstacles = tuple(readers), params, list(obstacles)
        self.radii = np.asarray(radii_m, dtype=np.float64)
        self.n = len(self.readers)
        self.sizes = list(sizes)
        self.m_max = max(self.sizes)
        # the team reader writes Bp[:, :, :m] of every robot: it serves a team whose robots all have its m inputs
        self.stacked = stacked if stacked is not None and stacked.X.shape[0] == self.n and all(m == stacked.inputs for m in self.sizes) else None
        self.u_lower = [np.full(m, -np.inf) if lim is None else np.asarray(lim.lower) for m, lim in zip(self.sizes, limits, strict=True)]
        self.u_upper = [np.full(m, np.inf) if lim is None else np.asarray(lim.upper) for m, lim in zip(self.sizes, limits, strict=True)]
        self.H = list(costs)
        self.diagonal = [bool(np.count_nonzero(H - np.diag(np.diag(H))) == 0) for H in self.H]
        self.not_self = ~np.eye(self.n, dtype=bool)
        self.qp_time_s = 0.0
        self.dt_s = math.nan  # the run's control period, set by CBFPolicy.start
        self._used: NDArray[np.bool_] | None = None
        self.models, self.goals = tuple(models), tuple(np.asarray(g, dtype=np.float64) for g in goals)
        self.polytopes: list[ActuatorPolytope | None] = [None] * self.n
        self.actuated = False
        self.braking = np.full(self.n, math.inf)
        self.pair_alpha: float | Array = params.alpha_sum_m_s2
        self.obstacle_alpha: float | Array = params.alpha_sum_m_s2 / 2.0
        self.excess = np.zeros(self.n)  # each robot's last answer's distance outside its polytope, before the clip (actuator units)
        self.path: Path = "native" if daqp_native.AVAILABLE else "compiled" if accel.AVAILABLE else "numpy"
        """The switch (module docstring, *Compiled path*): ``"native"``, ``"compiled"`` or ``"numpy"`` (the reference); the same numbers on each."""
        self._layout_version = 0  # bumped by every new column layout: the compiled path's buffers follow it
        self._buffers_of: tuple[int, int] | None = None  # (layout version, dim) of the compiled path's buffers

    @property
    def compiled(self) -> bool:
        """Whether the rows are built by :mod:`.cbf_kernels` (``path`` is not ``"numpy"``).

        Setting it chooses ``"compiled"`` (True: the compiled rows, every QP through
        :func:`~.qp.solve_qp`) or ``"numpy"`` (False: the reference).
        """
        return self.path != "numpy"

    @compiled.setter
    def compiled(self, value: bool) -> None:
        self.path = "compiled" if value else "numpy"

    def configure(self, kinds: Sequence[RobotKind]) -> None:
        """The actuators of the run's robots (``kinds``, the team's order): each robot's polytope, braking and the barriers' braking.

        Raises
        ------
        InputError
            ``kinds[k]``: a mixer the rows cannot take (:meth:`~.qp.ActuatorPolytope.of`), or
            actuators that cannot hold robot k at its goal and accelerate its point in every direction.
        """
        if len(kinds) != self.n:
            raise InputError("kinds", len(kinds), f"the cbf-qp filter has {self.n} robots")
        self.polytopes = [ActuatorPolytope.of(kind.actuation, m, f"kinds[{i}]") for i, (kind, m) in enumerate(zip(kinds, self.sizes, strict=True))]
        self.actuated = any(p is not None for p in self.polytopes)
        self.braking = np.full(self.n, math.inf)
        self.excess = np.zeros(self.n)
        for i, polytope in enumerate(self.polytopes):
            if polytope is None:
                continue
            goal = self.goals[i]
            self.braking[i] = polytope.braking(self.readers[i](goal), np.asarray(self.models[i].feedforward(goal), dtype=np.float64))
            if not self.braking[i] > 0.0:
                why = "its actuators cannot hold it at its goal and accelerate its point in every direction (cbf-qp brakes along any line of centres)"
                raise InputError(f"kinds[{i}]", kinds[i].label, why)
        prm = self.params
        if self.actuated and prm.braking == "actuators":
            b = self.braking  # inf for a robot without limits: the pair then keeps alpha_sum
            pair = b[:, None] + b[None, :] if prm.mode == "centralized" else 2.0 * np.minimum(b[:, None], b[None, :])
            self.pair_alpha = np.minimum(prm.alpha_sum_m_s2, pair)
            self.obstacle_alpha = np.minimum(prm.alpha_sum_m_s2 / 2.0, b)
        else:
            self.pair_alpha, self.obstacle_alpha = prm.alpha_sum_m_s2, prm.alpha_sum_m_s2 / 2.0
        self._used = None  # the QP's columns follow the actuators

    # --- once per sample: point dynamics, barriers, rows ---------------------------------------

    def measure(self, scene: Scene, states: Sequence[Array]) -> None:
        """Point dynamics of every robot (``states``, the team's order), every barrier and every robot's rows at this sample."""
        stacked = self.stacked
        if stacked is not None and self.path != "numpy":
            self._measure_stacked(scene, stacked, states)
            return
        dyn = [read(x) for read, x in zip(self.readers, states, strict=True)]
        if self.compiled:
            self._measure_compiled(scene, dyn)
            return
        self.P = np.array([d.p for d in dyn])
        self.V = np.array([d.v for d in dyn])
        self.A0 = np.array([d.a0 for d in dyn])
        self.dim = self.P.shape[1]
        Bp = np.zeros((self.n, self.dim, self.m_max + 1))  # the last column stays zero: the padding's
        for i, d in enumerate(dyn):
            Bp[i, :, : self.sizes[i]] = d.Bp
        self.Bp = Bp
        self._select_columns(Bp)
        self.G = np.take_along_axis(Bp, self.idx[:, None, :], axis=2)  # (N, dim, k)
        self._pairs()
        self._measure_obstacles(scene)
        self._h_min()
        self._own_rows()
        if self.params.mode == "decentralized":
            self._decentralized_rows()

    def _select_columns(self, Bp: Array) -> None:
        """QP columns of each robot (cached while the pattern of B_p's nonzero columns holds)."""
        used = np.any(Bp[:, :, : self.m_max] != 0.0, axis=1)
        for i, m in enumerate(self.sizes):
            used[i, m:] = False
            if not self.diagonal[i] or self.polytopes[i] is not None:  # the actuator rows couple every input
                used[i, :m] = True
        if self._used is not None and np.array_equal(used, self._used):
            return
        self._layout(used)

    def _layout(self, used: NDArray[np.bool_]) -> None:
        """The QP's columns ``used`` (N, m_max) of each robot: the padded layout, H and the bounds of the variables, the actuator rows."""
        self._used = used
        self._layout_version += 1
        self.cols = [np.flatnonzero(row) for row in used]
        k = max(1, max(len(c) for c in self.cols))
        self.k = k
        self.idx = np.full((self.n, k), self.m_max, dtype=np.intp)
        self.real = np.zeros((self.n, k), dtype=bool)
        self.H_r = np.zeros((self.n, k, k))
        self.z_lower, self.z_upper = np.zeros((self.n, k)), np.zeros((self.n, k))
        for i, c in enumerate(self.cols):
            r = len(c)
            self.idx[i, :r], self.real[i, :r] = c, True
            self.H_r[i, :r, :r] = self.H[i][np.ix_(c, c)]
            self.H_r[i, np.arange(r, k), np.arange(r, k)] = 1.0
            self.z_lower[i, :r], self.z_upper[i, :r] = self.u_lower[i][c], self.u_upper[i][c]
        self.H_team = np.zeros((self.n * k, self.n * k))
        for i in range(self.n):
            self.H_team[i * k : (i + 1) * k, i * k : (i + 1) * k] = self.H_r[i]
        r_act = max((p.rows.shape[0] for p in self.polytopes if p is not None), default=0)
        self.act_A = np.zeros((self.n, r_act, k))
        self.act_lower, self.act_upper = np.full((self.n, r_act), -np.inf), np.full((self.n, r_act), np.inf)
        for i, (c, polytope) in enumerate(zip(self.cols, self.polytopes, strict=True)):
            if polytope is not None:  # every input is a QP column (above): T u = T[:, c] z
                r = polytope.rows.shape[0]
                self.act_A[i, :r, : len(c)] = polytope.rows[:, c]
                self.act_lower[i, :r], self.act_upper[i, :r] = polytope.lower, polytope.upper

    def _pairs(self) -> None:
        prm = self.params
        dP = self.P[:, None, :] - self.P[None, :, :]
        dV = self.V[:, None, :] - self.V[None, :, :]
        d = np.sqrt(np.einsum("ijk,ijk->ij", dP, dP))
        np.fill_diagonal(d, np.inf)
        safe_d = np.maximum(d, 1e-12)
        self.normal = dP / safe_d[:, :, None]  # (N, N, dim): unit vector from j to i (zero on the diagonal)
        s = d - (self.radii[:, None] + self.radii[None, :] + prm.margin_m)
        d_dot = np.einsum("ijk,ijk->ij", self.normal, dV)
        kappa = (np.einsum("ijk,ijk->ij", dV, dV) - d_dot**2) / safe_d
        psi, dpsi = _psi(s, self.pair_alpha)
        self.h = psi + d_dot  # inf on the diagonal
        with np.errstate(invalid="ignore"):
            self.c = -prm.barrier_gain_1_s * self.h - dpsi * d_dot - kappa
        self.near = s < prm.range_m  # False on the diagonal

    def _measure_obstacles(self, scene: Scene) -> None:
        prm, n_obs = self.params, len(self.obstacles)
        if tuple(o.name for o in self.obstacles) != tuple(scene.obstacle_names):
            names = [o.name for o in self.obstacles]
            raise InputError("obstacles", list(scene.obstacle_names), f"the cbf-qp filter knows {names}: use cbf_team(obstacles=world.obstacles)")
        self.ob_normal = np.zeros((self.n, n_obs, self.dim))
        self.ob_h = np.full((self.n, n_obs), np.inf)
        self.ob_c = np.full((self.n, n_obs), -np.inf)
        self.ob_near = np.zeros((self.n, n_obs), dtype=bool)
        for o, ob in enumerate(self.obstacles):
            phi, normal, kappa = _obstacle_geometry(ob, self.P, self.V)
            surface = scene.obstacle_surface[:, o] if scene.spheres_only else phi - self.radii
            s = surface - prm.margin_m
            psi, dpsi = _psi(s, self.obstacle_alpha)
            s_dot = np.einsum("id,id->i", normal, self.V)
            self.ob_normal[:, o] = normal
            self.ob_h[:, o] = psi + s_dot
            self.ob_c[:, o] = -prm.barrier_gain_1_s * self.ob_h[:, o] - dpsi * s_dot - kappa
            self.ob_near[:, o] = s < prm.range_m

    def _h_min(self) -> None:
        """Each robot's smallest pair and obstacle barrier (nan for a lone robot without obstacles)."""
        n_obs = len(self.obstacles)
        h_pairs = np.min(self.h, axis=1, initial=np.inf, where=self.not_self)
        self.h_min = np.minimum(h_pairs, np.min(self.ob_h, axis=1, initial=np.inf))
        if self.n == 1 and not n_obs:
            self.h_min[:] = math.nan

    def _own_rows(self) -> None:
        """Every robot's obstacle, speed and acceleration rows: ``own_A`` (N, R_own, k), bounds (N, R_own)."""
        prm, G, A0, V, n_obs = self.params, self.G, self.A0, self.V, len(self.obstacles)
        r_act = self.act_A.shape[1]
        r_own = n_obs + 1 + self.dim + r_act
        A = np.empty((self.n, r_own, self.k))
        lower, upper = np.full((self.n, r_own), -np.inf), np.empty((self.n, r_own))
        A[:, :n_obs] = -np.einsum("iod,idk->iok", self.ob_normal, G)
        upper[:, :n_obs] = np.where(self.ob_near, np.einsum("iod,id->io", self.ob_normal, A0) - self.ob_c, np.inf)
        speed = np.sqrt(np.einsum("id,id->i", V, V))
        moving = speed > 1e-9
        e = V / np.where(moving, speed, 1.0)[:, None]
        A[:, n_obs] = np.einsum("id,idk->ik", e, G)
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = prm.speed_gain_1_s * (prm.speed_limit_m_s**2 - speed**2) / (2.0 * speed) - np.einsum("id,id->i", e, A0)
        upper[:, n_obs] = np.where(moving & math.isfinite(prm.speed_limit_m_s), bound, np.inf)
        box = slice(n_obs + 1, n_obs + 1 + self.dim)
        A[:, box] = G
        lower[:, box] = -prm.accel_limit_m_s2 - A0
        upper[:, box] = prm.accel_limit_m_s2 - A0
        if r_act:  # the actuator polytope: hard, like the boxes
            A[:, n_obs + 1 + self.dim :] = self.act_A
            lower[:, n_obs + 1 + self.dim :], upper[:, n_obs + 1 + self.dim :] = self.act_lower, self.act_upper
        self.own_A, self.own_lower, self.own_upper = A, lower, upper
        self.own_soft = np.array([1.0] * (n_obs + 1) + [0.0] * (self.dim + r_act))

    def _decentralized_rows(self) -> None:
        """Every robot's own QP: its half of each pair row, then its own rows; bounds in DAQP's layout."""
        pair_A = -np.einsum("ijd,idk->ijk", self.normal, self.G)
        with np.errstate(invalid="ignore"):
            pair_upper = np.where(self.near, np.einsum("ijd,id->ij", self.normal, self.A0) - 0.5 * self.c, np.inf)
        self.dec_A = np.concatenate([pair_A, self.own_A], axis=1)
        self.dec_upper = np.concatenate([self.z_upper, pair_upper, self.own_upper], axis=1)
        self.dec_lower = np.concatenate([self.z_lower, np.full((self.n, self.n), -np.inf), self.own_lower], axis=1)
        self.dec_soft = np.concatenate([np.ones(self.n), self.own_soft])

    # --- the compiled twin of measure (the same numbers, into buffers made once per layout) ----

    def _measure_compiled(self, scene: Scene, dyn: Sequence[PointDynamics]) -> None:
        """:meth:`measure` through :mod:`.cbf_kernels` from the robots' point dynamics ``dyn``."""
        dim = dyn[0].p.shape[0]
        if self._buffers_of is None or self._buffers_of[1] != dim:
            self._point_buffers(dim)
        P, V, A0, Bp = self._P, self._V, self._A0, self._Bp
        for i, d in enumerate(dyn):
            P[i], V[i], A0[i] = d.p, d.v, d.a0
            Bp[i, :, : self.sizes[i]] = d.Bp
        self._rows_compiled(scene, dim)

    def _measure_stacked(self, scene: Scene, stacked: StackedPointReader, states: Sequence[Array]) -> None:
        """:meth:`_measure_compiled` with every robot's point dynamics by the team reader: one call, into the same arrays."""
        dim = stacked.dim
        if self._buffers_of is None or self._buffers_of[1] != dim:
            self._point_buffers(dim)
        stacked.X[:] = states  # made float64 as each robot's reader makes its state
        stacked.read(stacked.everyone, self._P, self._V, self._A0, self._Bp)  # Bp's padding column (the last) stays zero
        self._rows_compiled(scene, dim)

    def _rows_compiled(self, scene: Scene, dim: int) -> None:
        """The compiled rest of :meth:`measure` once the point arrays hold this sample's point dynamics."""
        P, V, A0, Bp = self._P, self._V, self._A0, self._Bp
        self.P, self.V, self.A0, self.Bp, self.dim = P, V, A0, Bp, dim
        if self._used is None:  # a new run's actuators (configure): the layout from scratch
            self._every_input = np.array([not diag or poly is not None for diag, poly in zip(self.diagonal, self.polytopes, strict=True)])
            self._used_now[:] = False
            kernels.columns_changed(Bp, self._sizes, self._every_input, self._used_now)
            self._layout(self._used_now.copy())
        elif kernels.columns_changed(Bp, self._sizes, self._every_input, self._used_now):
            self._layout(self._used_now.copy())
        if self._buffers_of != (self._layout_version, dim):
            self._row_buffers(dim)
        self._measure_obstacles(scene)  # needs only the points: before the rows, which need its barriers
        prm = self.params
        kernels.rows(
            P, V, A0, Bp, self.idx, self.radii, self._pair_alpha, self.ob_normal, self.ob_c, self.ob_near,
            self.act_A, self.act_lower, self.act_upper, self.z_lower, self.z_upper,
            prm.margin_m, prm.barrier_gain_1_s, prm.range_m, prm.speed_gain_1_s, prm.speed_limit_m_s, prm.speed_limit_m_s**2, prm.accel_limit_m_s2,
            prm.mode == "decentralized",
            self.G, self.normal, self.h, self.c, self.near, self.own_A, self.own_lower, self.own_upper, self.dec_A, self.dec_lower, self.dec_upper,
        )  # fmt: skip
        self._h_min()

    def _point_buffers(self, dim: int) -> None:
        """The compiled path's arrays of the point dynamics and the pairs (dim: the point's coordinates)."""
        n = self.n
        self._P, self._V, self._A0 = np.zeros((n, dim)), np.zeros((n, dim)), np.zeros((n, dim))
        self._Bp = np.zeros((n, dim, self.m_max + 1))  # the last column stays zero: the padding's
        self._sizes = np.asarray(self.sizes, dtype=np.intp)
        self._used_now = np.zeros((n, self.m_max), dtype=bool)
        self._every_input = np.ones(n, dtype=bool)
        self.normal = np.zeros((n, n, dim))
        self.h, self.c = np.zeros((n, n)), np.zeros((n, n))
        self.near = np.zeros((n, n), dtype=bool)
        self._used = None
        self._buffers_of = (-1, dim)

    def _row_buffers(self, dim: int) -> None:
        """The compiled path's arrays of the rows and QPs of the current layout (k columns per robot)."""
        n, k, n_obs, r_act = self.n, self.k, len(self.obstacles), self.act_A.shape[1]
        r_own = n_obs + 1 + dim + r_act
        self._pair_alpha = np.broadcast_to(np.asarray(self.pair_alpha, dtype=np.float64), (n, n)).copy()
        self.G = np.zeros((n, dim, k))
        self.own_A, self.own_lower, self.own_upper = np.zeros((n, r_own, k)), np.zeros((n, r_own)), np.zeros((n, r_own))
        self.own_soft = np.array([1.0] * (n_obs + 1) + [0.0] * (dim + r_act))
        self.dec_A = np.zeros((n, n + r_own, k))
        self.dec_lower, self.dec_upper = np.zeros((n, k + n + r_own)), np.zeros((n, k + n + r_own))
        self.dec_soft = np.concatenate([np.ones(n), self.own_soft])
        self._ext, self._z, self._f = np.zeros(self.m_max + 1), np.zeros(k), np.zeros((n, k))
        self._U, self._Z, self._f_team = np.zeros((n, self.m_max)), np.zeros((n, k)), np.zeros(n * k)
        self._counts = np.zeros(n, dtype=np.intp)
        self._native_buffers(n + r_own)
        self._team_rows(4 * n)
        self._buffers_of = (self._layout_version, dim)

    def _native_buffers(self, rows: int) -> None:
        """The native path's arrays: the input limits (N, m_max), each robot's answer, the decentralized relaxed QP (``rows`` rows per robot)."""
        n = self.n
        self._u_lo, self._u_hi = np.full((n, self.m_max), -np.inf), np.full((n, self.m_max), np.inf)
        for i, (lo, hi) in enumerate(zip(self.u_lower, self.u_upper, strict=True)):
            self._u_lo[i, : lo.shape[0]], self._u_hi[i, : hi.shape[0]] = lo, hi
        self._diagonal = np.array(self.diagonal, dtype=bool)
        self._status, self._active, self._flag = (np.zeros(n, dtype=np.intp) for _ in range(3))
        self._slack, self._seconds = np.zeros(n), np.zeros(n)
        if self.params.mode == "decentralized":
            self._relaxed_buffers(self.k, rows)

    def _relaxed_buffers(self, size: int, rows: int) -> None:
        """The relaxed QP's arrays (``size`` variables and the slack, up to ``rows`` rows) and DAQP's workspace of the native path."""
        wide = size + 1
        self._H_w, self._f_w, self._A_w = np.zeros((wide, wide)), np.zeros(wide), np.zeros((rows, wide))
        self._upper_w, self._lower_w = np.zeros(wide + rows), np.zeros(wide + rows)
        self._work = daqp_native.Workspace(wide, wide + rows)

    def _team_rows(self, pairs: int) -> None:
        """The centralized QP's arrays for up to ``pairs`` pair rows (grown when more pairs are in range)."""
        n, k, r_own = self.n, self.k, self.own_A.shape[1]
        rows = n * r_own + min(pairs, n * (n - 1) // 2)
        self._A_team = np.zeros((rows, n * k))
        self._upper_team, self._lower_team = np.zeros(n * k + rows), np.zeros(n * k + rows)
        self._soft_team = np.concatenate([np.tile(self.own_soft, n), np.ones(rows - n * r_own)])
        self._first, self._second = np.zeros(rows, dtype=np.intp), np.zeros(rows, dtype=np.intp)
        if self.params.mode == "centralized":
            self._relaxed_buffers(n * k, rows)

    # --- solving ------------------------------------------------------------------------------

    def padded(self, i: int, u: Array) -> Array:
        """Robot i's input at its QP columns, (k,) (0 in the padding)."""
        ext = np.zeros(self.m_max + 1)
        ext[: u.shape[0]] = u
        return ext[self.idx[i]]

    def unpadded(self, i: int, u_nom: Array, z: Array) -> Array:
        """The full input: z at robot i's QP columns, the others nominal within their limits (inside its actuator polytope, :meth:`inside`)."""
        u = np.clip(u_nom, self.u_lower[i], self.u_upper[i])
        u[self.cols[i]] = z[self.real[i]]
        return self.inside(i, u)

    def inside(self, i: int, u: Array) -> Array:
        """The input u (m,) inside robot i's actuator polytope: the QP's answer is, up to DAQP's primal tolerance, clipped off in actuator space."""
        polytope = self.polytopes[i]
        if polytope is None:
            return u
        self.excess[i] = polytope.excess(u)
        return polytope.project(u)

    def solve_one(self, i: int, u_nom: Array) -> _Answer:
        """Robot i's own QP (decentralized)."""
        if self.compiled:
            return self._solve_one_compiled(i, u_nom)
        H = self.H_r[i]
        z, status, slack, sol = self._solve(H, H @ -self.padded(i, u_nom), self.dec_A[i], self.dec_upper[i], self.dec_lower[i], self.dec_soft)
        if z is None:
            return _Answer(self._fallback(i, u_nom), FALLBACK, 0, slack, sol)
        active = int(np.count_nonzero(sol.multipliers[: self.k][self.real[i]])) + int(np.count_nonzero(sol.multipliers[self.k :]))
        return _Answer(self.unpadded(i, u_nom, z), status, active, slack, sol)

    def _solve_one_compiled(self, i: int, u_nom: Array) -> _Answer:
        """:meth:`solve_one` through :mod:`.cbf_kernels` (H @ -z by numpy's BLAS when H is not diagonal: its order is BLAS's)."""
        H = self.H_r[i]
        if self.diagonal[i]:
            f = self._f[i]
            kernels.diagonal_cost(H, u_nom, self.idx[i], self._ext, self._z, f)
        else:
            f = H @ -self.padded(i, u_nom)
        z, status, slack, sol = self._solve(H, f, self.dec_A[i], self.dec_upper[i], self.dec_lower[i], self.dec_soft, True)
        if z is None:
            return _Answer(self._fallback(i, u_nom), FALLBACK, 0, slack, sol)
        u, active = kernels.finish(u_nom, self.u_lower[i], self.u_upper[i], self.idx[i], self.real[i], z, sol.multipliers)
        return _Answer(self.inside(i, u), status, active, slack, sol)

    def solve_all(self, u_noms: Sequence[Array]) -> list[_Answer]:
        """One QP over every robot's input (centralized), with the full pair rows."""
        if self.compiled:
            return self._solve_all_compiled(u_noms)
        n, k, r_own = self.n, self.k, self.own_A.shape[1]
        size = n * k
        f = -np.einsum("ikl,il->ik", self.H_r, np.array([self.padded(i, u) for i, u in enumerate(u_noms)])).ravel()
        every = np.arange(n)
        own = np.zeros((n, r_own, n, k))
        own[every, :, every, :] = self.own_A
        pi, pj = np.nonzero(np.triu(self.near, 1))
        normal = self.normal[pi, pj]  # (P, dim)
        pairs = np.zeros((pi.size, n, k))
        pairs[np.arange(pi.size), pi] = -np.einsum("pd,pdk->pk", normal, self.G[pi])
        pairs[np.arange(pi.size), pj] = np.einsum("pd,pdk->pk", normal, self.G[pj])
        A = np.vstack([own.reshape(n * r_own, size), pairs.reshape(pi.size, size)])
        upper = np.concatenate([self.z_upper.ravel(), self.own_upper.ravel(), np.einsum("pd,pd->p", normal, self.A0[pi] - self.A0[pj]) - self.c[pi, pj]])
        lower = np.concatenate([self.z_lower.ravel(), self.own_lower.ravel(), np.full(pi.size, -np.inf)])
        soft = np.concatenate([np.tile(self.own_soft, n), np.ones(pi.size)])
        z, status, slack, sol = self._solve(self.H_team, f, A, upper, lower, soft)
        if z is None:
            return [_Answer(self._fallback(i, u), FALLBACK, 0, slack, sol) for i, u in enumerate(u_noms)]
        active = sol.multipliers[size:] != 0.0
        first, second = np.concatenate([np.repeat(every, r_own), pi]), np.concatenate([np.full(n * r_own, -1), pj])
        per_robot = np.bincount(first[active], minlength=n) + np.bincount(second[active & (second >= 0)], minlength=n)
        per_robot += np.count_nonzero((sol.multipliers[:size].reshape(n, k) != 0.0) & self.real, axis=1)
        Z = z.reshape(n, k)
        return [_Answer(self.unpadded(i, u, Z[i]), status, int(per_robot[i]), slack, sol) for i, u in enumerate(u_noms)]

    def _team_problem(self, U: Array) -> int:
        """The centralized QP's f, rows and bounds of this sample from the nominal inputs U (N, m_max) (:func:`.cbf_kernels.team_problem`); its pair rows.

        The row buffers grow (:meth:`_team_rows`) until the sample's pair rows fit.
        """
        while True:
            pairs = kernels.team_problem(
                self.H_r, U, self._sizes, self.idx, self.own_A, self.own_lower, self.own_upper, self.z_lower, self.z_upper,
                self.normal, self.c, self.near, self.G, self.A0, self._ext, self._Z, self._f_team,
                self._A_team, self._upper_team, self._lower_team, self._first, self._second,
            )  # fmt: skip
            if pairs >= 0:
                return int(pairs)
            self._team_rows(2 * -pairs)

    def _solve_all_compiled(self, u_noms: Sequence[Array]) -> list[_Answer]:
        """:meth:`solve_all` through :mod:`.cbf_kernels`."""
        n, k, r_own = self.n, self.k, self.own_A.shape[1]
        size = n * k
        U = self._U
        for i, u in enumerate(u_noms):
            U[i, : u.shape[0]] = u
        rows = n * r_own + self._team_problem(U)
        z, status, slack, sol = self._solve(
            self.H_team, self._f_team, self._A_team[:rows], self._upper_team[: size + rows], self._lower_team[: size + rows], self._soft_team[:rows], True
        )
        if z is None:
            return [_Answer(self._fallback(i, u), FALLBACK, 0, slack, sol) for i, u in enumerate(u_noms)]
        counts = self._counts
        kernels.team_active(sol.multipliers, self.real, self._first[:rows], self._second[:rows], counts)
        Z = z.reshape(n, k)
        answers = []
        for i, u in enumerate(u_noms):
            v = kernels.unpadded(u, self.u_lower[i], self.u_upper[i], self.idx[i], self.real[i], Z[i])
            answers.append(_Answer(self.inside(i, v), status, int(counts[i]), slack, sol))
        return answers

    def answers_native(self, u_noms: Sequence[Array]) -> Array:
        """The QPs of the first ``len(u_noms)`` robots (decentralized; all of them: centralized) through DAQP's C entry (:mod:`.daqp_native`).

        Returns the inputs (N, m_max) before the actuator polytope (robot i's first ``sizes[i]``
        entries; not for a FALLBACK); each robot's status, active count, slack, exit flag and
        DAQP's time are in ``_status``, ``_active``, ``_slack``, ``_flag``, ``_seconds``. The same
        arithmetic as :meth:`solve_one` and :meth:`solve_all` on the compiled rows.
        """
        n, w = self.n, self.params.relaxation_weight
        U = self._U
        for i, u in enumerate(u_noms):
            U[i, : u.shape[0]] = u
        u_out = np.empty((n, self.m_max))  # a new one per sample: each output keeps its own row
        if self.params.mode == "centralized":
            r_own = self.own_A.shape[1]
            pairs = self._team_problem(U)
            work = self._work
            status, flag, slack, seconds = kernels.centralized_answers(
                self.H_team, self._f_team, self._A_team, n * r_own + pairs, self._upper_team, self._lower_team, self._soft_team, w,
                U, self._sizes, self.idx, self.real, self._u_lo, self._u_hi, self._first, self._second,
                self._H_w, self._f_w, self._A_w, self._upper_w, self._lower_w,
                work.problem, work.result, work.settings, work.sense, work.z, work.lam, u_out, self._active,
            )  # fmt: skip
            self._status[:], self._flag[:], self._slack[:], self._seconds[:] = status, flag, slack, seconds
            if status == FALLBACK:
                self._active[:] = 0
            return u_out
        for i, u in enumerate(u_noms):
            if not self.diagonal[i]:  # numpy's product (BLAS's order), as the compiled path's
                self._f[i] = self.H_r[i] @ -self.padded(i, u)
        work = self._work
        kernels.decentralized_answers(
            len(u_noms), self.H_r, self._diagonal, self._f, U, self._sizes, self.idx, self.real, self._u_lo, self._u_hi,
            self.dec_A, self.dec_upper, self.dec_lower, self.dec_soft, w, self._ext, self._z,
            self._H_w, self._f_w, self._A_w, self._upper_w, self._lower_w,
            work.problem, work.result, work.settings, work.sense, work.z, work.lam,
            u_out, self._status, self._active, self._slack, self._flag, self._seconds,
        )  # fmt: skip
        return u_out

    def fused_arguments(self, slots: NDArray[np.int64], fused: _FusedTally) -> tuple[object, ...] | None:
        """The arguments of :func:`.cbf_kernels._fused_filter` (this team's own arrays, in its order), or None where it does not apply.

        It applies on the native path once a sample has made this layout's buffers, for robots
        read by one compiled team reader, without obstacles, actuator polytopes (their projection
        is numpy's) or a non-diagonal H (its product is BLAS's). ``slots`` (N,): where each robot's
        ``cbf.*`` channels start; ``fused``: the buffers of the fused samples' answers and tallies.
        """
        stacked = self.stacked
        if self.path != "native" or stacked is None or stacked.callee is None or self.obstacles or self.actuated or not all(self.diagonal):
            return None
        if self._used is None or self._buffers_of != (self._layout_version, stacked.dim):
            return None
        prm = self.params
        numbers = (
            prm.margin_m, prm.barrier_gain_1_s, prm.range_m, prm.speed_gain_1_s, prm.speed_limit_m_s, prm.speed_limit_m_s**2,
            prm.accel_limit_m_s2, prm.relaxation_weight, prm.mode == "decentralized",
        )  # fmt: skip
        work = self._work
        return (
            (stacked.everyone, stacked.params, self._P, self._V, self._A0, self._Bp),
            (self._sizes, self._every_input, self._used_now, np.empty_like(self._used_now), self.idx, self.real, self.radii, self._pair_alpha),
            (self.ob_normal, self.ob_c, self.ob_near, self.act_A, self.act_lower, self.act_upper, self.z_lower, self.z_upper),
            numbers,
            (self.G, self.normal, self.h, self.c, self.near, self.own_A, self.own_lower, self.own_upper, self.dec_A, self.dec_lower, self.dec_upper),
            (self.H_r, self._diagonal, self._f, self._U, self._u_lo, self._u_hi, self.dec_soft, self._ext, self._z),
            (self._H_w, self._f_w, self._A_w, self._upper_w, self._lower_w),
            (work.problem, work.result, work.settings, work.sense, work.z, work.lam),
            (self.H_team, self._f_team, self._A_team, self._upper_team, self._lower_team, self._soft_team, self._first, self._second, self._Z),
            (fused.u, self._status, self._active, self._slack, self._flag, self._seconds, fused.h_min),
            (slots, fused.h_negative, fused.max_time),
        )

    def _solve(
        self, H: Array, f: Array, A: Array, upper: Array, lower: Array, soft: Array, clipped: bool = False
    ) -> tuple[Array | None, int, float, QPSolution]:
        """The hard QP; if infeasible the relaxed one (slack last). Returns (z or None, status, slack, last solution).

        ``clipped``: the bounds are DAQP's already (within +-:data:`~.qp.INFINITY`, the compiled path's).
        """
        size = f.shape[0]
        sol = solve_qp(H, f, A, upper, lower, clipped)
        self.qp_time_s = sol.solve_time_s
        if sol.z is not None:
            return sol.z, SOLVED, 0.0, sol
        # relaxed: every soft row gets -delta, delta >= 0 costs w delta^2 / 2; the limits stay hard
        H_r = np.zeros((size + 1, size + 1))
        H_r[:size, :size] = H
        H_r[size, size] = self.params.relaxation_weight
        A_r = np.hstack([A, -soft[:, None]])
        upper_r = np.concatenate([upper[:size], [np.inf], upper[size:]])
        lower_r = np.concatenate([lower[:size], [0.0], lower[size:]])
        relaxed = solve_qp(H_r, np.append(f, 0.0), A_r, upper_r, lower_r)
        self.qp_time_s += relaxed.solve_time_s
        z = relaxed.z
        if z is None:
            return None, FALLBACK, math.nan, relaxed
        # drop the slack's bound multiplier: the layout is then [variables, rows] as for the hard QP
        relaxed = replace(relaxed, multipliers=np.delete(relaxed.multipliers, size))
        return z[:size], RELAXED, float(z[size]), relaxed

    def _fallback(self, i: int, u_nom: Array) -> Array:
        """Maximum braking within the limits: a* = -min(a_max, |v| / dt) v / |v| by least squares on Bp, clipped."""
        v, a0, Bp = self.V[i], self.A0[i], self.Bp[i, :, : self.sizes[i]]
        speed = float(np.linalg.norm(v))
        target = np.zeros_like(v)
        if speed > 0.0:
            target = -min(self.params.accel_limit_m_s2, self.braking[i], speed / self.dt_s) * v / speed
        correction = np.linalg.lstsq(Bp, target - a0 - Bp @ u_nom, rcond=None)[0]
        return self.inside(i, np.clip(u_nom + correction, self.u_lower[i], self.u_upper[i]))


@dataclass(frozen=True, slots=True)
class _Answer:
    u: Array
    status: int
    active: int
    slack: float
    solution: QPSolution


class _CBFTally:
    def __init__(self) -> None:
        self.solves = self.relaxed = self.fallbacks = self.h_negative = 0
        self.max_time_s = self.max_slack = self.max_excess = 0.0
        self.events: list[str] = []

    def add(self, t: float, answer: _Answer, h_min: float, qp_time_s: float, excess: float) -> None:
        self.count(t, answer.status, answer.slack, answer.solution.exitflag, h_min, qp_time_s, excess)

    def count(self, t: float, status: int, slack: float, exitflag: int, h_min: float, qp_time_s: float, excess: float) -> None:
        self.solves += 1
        self.max_time_s = max(self.max_time_s, qp_time_s)
        self.max_excess = max(self.max_excess, excess)
        if h_min < 0.0:
            self.h_negative += 1
        if status == RELAXED:
            if not self.relaxed:
                self.events.append(f"CBF-QP infeasible at t = {t:.6g} s: barrier rows relaxed by {slack:.3g} m/s^2")
            self.relaxed += 1
            self.max_slack = max(self.max_slack, slack)
        elif status == FALLBACK:
            if not self.fallbacks:
                self.events.append(f"CBF-QP relaxation failed at t = {t:.6g} s (DAQP exit flag {exitflag}): maximum braking")
            self.fallbacks += 1


@dataclass(frozen=True)
class _FusedTally:
    """What the fused samples of one segment leave for :meth:`CBFPolicy.settle_segment`: the answers' buffers and each robot's tallies.

    ``u`` (N, m_max) the filtered inputs, ``h_min`` (N,) the smallest barriers (both of the last
    sample), ``h_negative`` (N,) int64 the samples with a negative one, ``max_time`` (N,) DAQP's
    longest time (s).
    """

    u: Array
    h_min: Array
    h_negative: NDArray[np.int64]
    max_time: Array

    @staticmethod
    def zeros(n: int, m_max: int) -> _FusedTally:
        return _FusedTally(np.zeros((n, m_max)), np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n))


class CBFPolicy(GroupPolicy):
    """The CBF-QP filter of a team around each robot's nominal controller: one step for all its robots.

    Made by :func:`cbf_team` (by hand) or :func:`cbf_group` (a scenario). Robot k's
    ``Agent.controller`` is ``members[k]`` and its ``Agent.policy`` this policy; its goal and first
    channels are the nominal's, then :data:`CHANNELS`; ``u_ff`` is the nominal's feed-forward. The
    robots must be the scene's, in the policy's order (every barrier needs every neighbour).

    Attributes
    ----------
    params
        The filter's settings.
    nominals
        Each robot's nominal controller, (N,).
    """

    range_m = math.inf  # every pair: the barriers of CBFParams.range_m are decided from the measured gaps

    def __init__(self, nominals: Sequence[Controller], team: _Team, group: SDREGroup | None = None) -> None:
        super().__init__("cbf-qp", [nom.goal for nom in nominals], [(*nom.channel_names, *CHANNELS) for nom in nominals])
        self.nominals = tuple(nominals)
        self.params = team.params
        self._team = team
        self._slots = [len(nom.channel_names) for nom in self.nominals]
        self._scratch = [np.empty(slot) for slot in self._slots]  # the nominals' channels of a centralized step
        self._tallies = [_CBFTally() for _ in self.nominals]
        if group is not None and (len(group.controllers) != len(self.nominals) or not all(map(operator.is_, group.controllers, self.nominals))):
            raise InputError("group", len(group.controllers), "an SDRE group of the nominals must hold exactly the nominals, in their order")
        self._group = group
        self._group_channels: list[Array] = []  # the group's channel rows of a centralized step, by scene row
        self._slots_array = np.array(self._slots, dtype=np.int64)  # where each robot's cbf.* channels start
        self._fused = _FusedTally.zeros(0, 0)  # the last fused segment's answers and tallies (segment_parts)

    def start(self, context: RunContext) -> None:
        """Take the control period (the braking fallback's) and the robots' actuators (their kinds), reset the nominal controllers and the counts.

        Raises
        ------
        InputError
            ``kinds[k]``: robot k's actuators cannot be rows of the QP or cannot brake (:meth:`_Team.configure`).
        """
        self._team.dt_s = context.dt_s
        self._team.configure([context.kinds[i] for i in self.rows])
        if self._group is not None:
            self._group.reset(context, self.rows)  # each nominal's reset, and the group's own state
            by_row = [np.empty(0)] * (max(self.rows) + 1)  # indexed by scene row, as the group writes them
            for k, i in enumerate(self.rows):
                by_row[i] = np.empty(self._slots[k] + len(CHANNELS))
            self._group_channels = by_row
        else:
            for nominal in self.nominals:
                nominal.reset()
        self._tallies = [_CBFTally() for _ in self.nominals]

    def step(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput]) -> None:
        """Every robot's nominal input, filtered; fills the nominals' channels and ``cbf.*`` of each row."""
        team, rows = self._team, self.rows
        if len(states) != team.n:
            why = f"the cbf-qp policy has {team.n} robots, the scene {len(states)}: every robot must be a cbf-qp robot (the barriers need every neighbour)"
            raise ControlFailure("control_failure", why)
        mine = [states[i] for i in rows]
        team.measure(scene, mine)
        if team.path == "native" and solve_qp is _qp.solve_qp:  # a replaced solve_qp (a spy, another solver) takes every QP
            self._step_native(scene, states, mine, channels, outputs)
        elif self.params.mode == "centralized":
            nominal = [nom.step(i, x, scene, scratch) for i, x, nom, scratch in zip(rows, mine, self.nominals, self._scratch, strict=True)]
            answers = team.solve_all([out.u for out in nominal])
            for k, i in enumerate(rows):
                channels[i][: self._slots[k]] = self._scratch[k]
                outputs[i] = self._filtered(k, channels[i], scene.t, nominal[k], answers[k])
        else:  # each robot's nominal, then its own QP: the order of the arithmetic is the robots'
            for k, i in enumerate(rows):
                out = self.nominals[k].step(i, mine[k], scene, channels[i][: self._slots[k]])
                outputs[i] = self._filtered(k, channels[i], scene.t, out, team.solve_one(k, out.u))

    def segment_parts(self) -> SegmentParts | None:
        """The nominal group's parts (:meth:`~.sdre_group.SDREGroup.segment_parts`) with the filter's compiled sample (``cbf_kernels._fused_filter``), or None.

        Ready when the nominals form one SDRE group that is ready, the QPs go through DAQP's C
        entry (no replaced :func:`~.qp.solve_qp`) and the team's arrays fit the compiled sample
        (:meth:`_Team.fused_arguments`).
        """
        group, team = self._group, self._team
        if group is None or team.path != "native" or solve_qp is not _qp.solve_qp:
            return None
        parts = group.segment_parts()
        if parts is None:
            return None
        fused = _FusedTally.zeros(team.n, team.m_max)
        args = team.fused_arguments(self._slots_array, fused)
        if args is None:
            return None
        self._fused = fused
        stacked = cast(StackedPointReader, team.stacked)  # fused_arguments gave arguments: one compiled team reader, with its callee
        return replace(parts, group=self, filter=kernels.fused_filter_of(stacked.callee), filter_name="cbf", filter_args=args)

    def settle_segment(self, parts: SegmentParts, count: int, guards: np.ndarray) -> None:
        """The nominal group's bookkeeping of ``count`` fused samples, then this filter's: every robot's QP solved hard at each of them."""
        assert self._group is not None  # noqa: S101 - segment_parts gave the parts
        self._group.settle_segment(parts, count, guards)
        if count <= 0:
            return
        team, fused = self._team, self._fused
        team.h_min = fused.h_min.copy()
        team.qp_time_s = float(team._seconds[-1])
        for tally, negative, longest in zip(self._tallies, fused.h_negative.tolist(), fused.max_time.tolist(), strict=True):
            tally.solves += count
            tally.h_negative += negative
            tally.max_time_s = max(tally.max_time_s, longest)

    def finish_control(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput], u: Array, u_ff: Array) -> None:
        """The rest of :meth:`step` after a fused segment stopped in it: the nominal inputs ``u``, ``u_ff`` (N, m) settled by the group, then the filter."""
        assert self._group is not None  # noqa: S101 - segment_parts gave the parts
        mine = [states[i] for i in self.rows]
        self._team.measure(scene, mine)
        self._step_native(scene, states, mine, channels, outputs, (u, u_ff))

    def _step_native(
        self,
        scene: Scene,
        states: Sequence[Array],
        mine: Sequence[Array],
        channels: Sequence[Array],
        outputs: list[ControlOutput],
        computed: tuple[Array, Array] | None = None,
    ) -> None:
        """:meth:`step` on the native path: the nominals (one :class:`~.sdre_group.SDREGroup` call when they form one), then every QP in one compiled call.

        ``computed``: a fused segment's outputs of the group's compiled call at this sample (None:
        the group steps, :meth:`~.sdre_group.SDREGroup.step_or_finish`). What a failing nominal (robot k) leaves is the
        per-robot order's: decentralized, the robots before k have their filtered inputs, channels
        and counts; centralized, no robot has.
        """
        rows, group = self.rows, self._group
        nominal = [_NOT_STEPPED] * len(states)
        if self.params.mode == "centralized":
            if group is not None:
                group.step_or_finish(scene, states, self._group_channels, nominal, computed)
                scratch = [self._group_channels[i] for i in rows]
            else:
                for k, i in enumerate(rows):
                    nominal[i] = self.nominals[k].step(i, mine[k], scene, self._scratch[k])
                scratch = self._scratch
            self._finish_native(scene.t, channels, outputs, nominal, len(rows))
            for k, i in enumerate(rows):
                slot = self._slots[k]
                channels[i][:slot] = scratch[k][:slot]
            return
        try:
            if group is not None:
                group.step_or_finish(scene, states, channels, nominal, computed)
            else:
                for k, i in enumerate(rows):
                    nominal[i] = self.nominals[k].step(i, mine[k], scene, channels[i][: self._slots[k]])
        except BaseException:
            done = 0
            while done < len(rows) and nominal[rows[done]] is not _NOT_STEPPED:
                done += 1
            if done:  # the robots stepped before the failure are filtered, as in the per-robot order
                self._finish_native(scene.t, channels, outputs, nominal, done)
            raise
        self._finish_native(scene.t, channels, outputs, nominal, len(rows))

    def _finish_native(self, t: float, channels: Sequence[Array], outputs: list[ControlOutput], nominal: list[ControlOutput], count: int) -> None:
        """The QPs of the first ``count`` robots (:meth:`_Team.answers_native`), then their outputs, ``cbf.*`` channels and counts."""
        team, rows, slots, tallies, polytopes = self._team, self.rows, self._slots, self._tallies, self._team.polytopes
        outs = [nominal[i] for i in rows[:count]]
        u_out = team.answers_native([out.u for out in outs])
        status, active, slack = team._status.tolist(), team._active.tolist(), team._slack.tolist()
        flag, seconds, h_min, sizes = team._flag.tolist(), team._seconds.tolist(), team.h_min.tolist(), team.sizes
        team.qp_time_s = seconds[count - 1]
        for k in range(count):
            i, out, s = rows[k], outs[k], status[k]
            if s == FALLBACK:
                u = team._fallback(k, out.u)
            else:
                u = u_out[k, : sizes[k]]
                if polytopes[k] is not None:
                    u = team.inside(k, u)
            row, slot = channels[i], slots[k]
            row[slot] = s
            row[slot + 1] = h_min[k]
            row[slot + 2] = active[k]
            tallies[k].count(t, s, slack[k], flag[k], h_min[k], seconds[k], float(team.excess[k]))
            outputs[i] = ControlOutput(u, out.u_ff)

    def _filtered(self, k: int, channels: Array, t: float, nominal: ControlOutput, answer: _Answer) -> ControlOutput:
        """Robot k's ``cbf.*`` channels and counts of this sample; its output."""
        slot, h_min = self._slots[k], float(self._team.h_min[k])
        channels[slot] = answer.status
        channels[slot + 1] = h_min
        channels[slot + 2] = answer.active
        self._tallies[k].add(t, answer, h_min, self._team.qp_time_s, float(self._team.excess[k]))
        return ControlOutput(answer.u, nominal.u_ff)

    def report(self, member: int) -> ControllerReport:
        """The nominal's report of robot ``member`` with the filter's counts, maxima and first events added."""
        inner, t = self.nominals[member].report(), self._tallies[member]
        counts = {
            **inner.counts,
            "qp_solves": t.solves,
            "qp_infeasible": t.relaxed + t.fallbacks,
            "qp_relaxed": t.relaxed,
            "qp_fallbacks": t.fallbacks,
            "h_negative_samples": t.h_negative,
        }
        maxima = {**inner.maxima, "max_qp_time_us": t.max_time_s * 1e6, "max_slack_m_s2": t.max_slack}
        if self._team.polytopes[member] is not None:  # only robots with actuator limits: an idealized robot's report is unchanged
            maxima["braking_m_s2"] = float(self._team.braking[member])
            maxima["max_actuator_excess"] = t.max_excess
        return ControllerReport(kind=self.kind, counts=counts, maxima=maxima, breakdown=inner.breakdown, events=(*inner.events, *t.events))


_NOT_STEPPED = ControlOutput(np.zeros(0), np.zeros(0))
"""Marks a robot whose nominal has not given its output (yet) in the native step."""


def nominal_group(nominals: Sequence[SDREController]) -> SDREGroup | None:
    """One :class:`~.sdre_group.SDREGroup` of SDRE nominals when they share a group key (each with a solver of its own), else None."""
    sdre = list(nominals)
    keys = [controller.group_key for controller in sdre]
    if not keys or keys[0] is None or any(key != keys[0] for key in keys):
        return None
    if len({id(controller.stackable_solver) for controller in sdre}) != len(sdre):
        return None  # a solver shared between robots cannot have one row of the group's warm state each
    return SDREGroup(sdre)


def _cost_matrix(field: str, weight: Array | None, m: int, cost: Cost) -> Array:
    """H of one robot: its input weight R (m, m) for ``cost = "nominal-R"`` (the identity without one), else the identity."""
    if cost != "nominal-R" or weight is None:
        return np.eye(m)
    R = np.array(weight, dtype=np.float64)
    if R.shape != (m, m):
        raise InputError(field, R.shape, f"must be an ({m}, {m}) input weight")
    return R


def _policy(
    nominals: Sequence[Controller],
    models: Sequence[SDCModel],
    readers: Sequence[PointReader],
    radii_m: Sequence[float],
    limits: Sequence[InputLimits | None],
    weights: Sequence[Array | None],
    params: CBFParams,
    obstacles: Sequence[Obstacle],
    team_readers: Sequence[TeamPointReader | None] = (),
    group: SDREGroup | None = None,
) -> CBFPolicy:
    """The checked policy (see :func:`cbf_team` for what is checked); ``team_readers``: each robot's compiled team reader, if any (or none given)."""
    require_daqp()
    n = len(nominals)
    if n < 1:
        raise InputError("nominals", n, "need at least one robot")
    for name, seq in (("models", models), ("radii_m", radii_m), ("limits", limits), ("input_weights", weights)):
        if len(seq) != n:
            raise InputError(name, len(seq), f"must have one entry per robot ({n})")
    for i, r in enumerate(radii_m):
        if not (isinstance(r, int | float) and math.isfinite(r) and r >= 0):
            raise InputError(f"radii_m[{i}]", r, "must be a finite number >= 0 (m)")
    sizes = [dimensions(model)[1] for model in models]
    for i, (m, lim) in enumerate(zip(sizes, limits, strict=True)):
        if lim is not None and lim.size != m:
            raise InputError(f"limits[{i}]", lim.size, f"has {lim.size} entries, the model has {m} inputs")
    costs = [_cost_matrix(f"input_weights[{i}]", w, m, params.cost) for i, (w, m) in enumerate(zip(weights, sizes, strict=True))]
    goals = [nominal.goal for nominal in nominals]
    stacked = StackedPointReader.of(team_readers) if len(team_readers) == n else None
    return CBFPolicy(nominals, _Team(readers, models, goals, sizes, radii_m, limits, costs, params, obstacles, stacked), group)


def cbf_team(
    nominals: Sequence[Controller],
    models: Sequence[SDCModel],
    radii_m: Sequence[float],
    limits: Sequence[InputLimits | None],
    params: CBFParams,
    *,
    obstacles: Sequence[Obstacle] = (),
    input_weights: Sequence[Array | None] | None = None,
    kinds: Sequence[RobotKind] | None = None,
    group: SDREGroup | None = None,
) -> CBFPolicy:
    """The CBF-QP filter of a team built by hand, around each robot's nominal controller.

    Robot k of the team is robot k of the scene: give its :class:`~sdreapf.sim.config.Agent`
    ``controller=policy.members[k], policy=policy``.

    Parameters
    ----------
    nominals
        Each robot's nominal controller (the SDRE by default).
    models
        Each robot's design model (its point dynamics give the rows).
    radii_m
        Each robot's protective sphere radius (m).
    limits
        Each robot's input limits, or None.
    params
        The filter's settings.
    obstacles
        The world's static obstacles, in the world's order (the scene's ``obstacle_names``).
    input_weights
        Each robot's input weight R (m, m), H of ``cost = "nominal-R"`` (pass the nominal SDRE's
        ``R``); None (for all, or for a robot): the identity.
    kinds
        Each robot's :class:`~sdreapf.models.kind.RobotKind`, whose declared point dynamics the
        rows use (the hexarotor's are analytic); None: the numerical default of every model
        (:func:`~sdreapf.models.kinematics.point_dynamics`).
    group
        The nominals stepped together, when they are SDRE regulators that can be
        (:func:`nominal_group` of them: one :class:`~.sdre_group.SDREGroup`); None: one by one.

    Raises
    ------
    InputError
        Lengths that differ, a radius that is not finite and >= 0, limits or an input weight of
        the wrong size, a group that is not of the nominals, or daqp not installed.
    """
    if kinds is not None and len(kinds) != len(models):
        raise InputError("kinds", len(kinds), f"must have one entry per model ({len(models)})")
    weights: Sequence[Array | None] = input_weights if input_weights is not None else [None] * len(nominals)
    given = kinds if kinds is not None else [PlantKind(model) for model in models]  # the numerical default of a bare model
    readers = [kind.point_reader(model) for kind, model in zip(given, models, strict=True)]
    team_readers = [kind.team_point_reader(model) for kind, model in zip(given, models, strict=True)]
    return _policy(nominals, models, readers, radii_m, limits, weights, params, obstacles, team_readers, group)


def cbf_group(nominals: Sequence[SDREController], robots: Sequence[RobotPlan], params: CBFParams, context: MethodContext) -> Made:
    """The factory of ``controller.kind = "cbf-qp"`` (:mod:`~sdreapf.control.registry`): one policy over ``robots``.

    Each robot's rows use its kind's point dynamics of its design model, its limits, its radius and
    (``cost = "nominal-R"``) its input weight R; the obstacles are the context's. Returns robot k's
    ``(policy.members[k], policy)``.

    Raises
    ------
    InputError
        ``models[k]`` for a robot that is not one sphere; the fields of :func:`cbf_team` otherwise.
    """
    radii = []
    for k, robot in enumerate(robots):
        if robot.radius_m is None:
            raise InputError(f"models[{k}]", robot.kind.label, "cbf-qp needs a robot that is one sphere at its reference point")
        radii.append(robot.radius_m)
    readers = [robot.kind.point_reader(robot.design) for robot in robots]
    team_readers = [robot.kind.team_point_reader(robot.design) for robot in robots]
    models, limits, weights = [r.design for r in robots], [r.limits for r in robots], [r.R for r in robots]
    policy = _policy(nominals, models, readers, radii, limits, weights, params, context.obstacles, team_readers, nominal_group(nominals))
    return tuple((member, policy) for member in policy.members)
