r"""ORCA (``controller.kind = "orca"``): reciprocal velocity obstacles, tracked on any robot whose point has relative degree 2.

Two layers per robot i, every ``replan_period_s`` (the ORCA period :math:`\Delta t_o`, a multiple
of the control period) and at every control period respectively:

1. **ORCA** (:mod:`.orca_lp`, RVO2-3D's agent step): from the same sample's positions
   :math:`p_j` and exact velocities :math:`v_j` of every robot (its state through its kind's
   declared point dynamics, :meth:`~sdreapf.models.kind.RobotKind.point_reader`; a team whose
   every robot's kind declares the same vectorized reader, :meth:`~sdreapf.models.kind.RobotKind.team_points`
   (the hexarotor's :func:`~sdreapf.models.hexarotor.team_centres`), reads them all at once; all
   robots read the same sample: synchronous), the preferred velocity toward the goal point :math:`g_i`

   .. math::

       v^{pref}_i = \frac{g_i - p_i}{\|g_i - p_i\|}\,\min\!\Big(v_{max}, \frac{\|g_i - p_i\|}{\tau_g}\Big)

   (``max_speed_m_s``, ``goal_time_constant_s``; zero at the goal) and one half-space per
   neighbour (and one per static obstacle, see :func:`obstacle_anchors`) give the command :math:`v^*_i`, the velocity closest to :math:`v^{pref}_i` in the ball
   :math:`\|v\| \le v_{max}` and in every half-space (or the 4-D fallback's least violation, channel
   ``orca.lp`` = 1, counted as ``lp_fallbacks``). :math:`v^*_i` is held until the next ORCA sample.
   The LP is 3-D; a team of planar robots (points of 2 coordinates, m) is solved in the plane
   :math:`z = 0` of it (every half-space normal and the preferred velocity lie in that plane, so
   does the answer; its third coordinate is dropped).
2. **Velocity tracker**, one per robot, chosen by what the robot's kind declares
   (:attr:`~sdreapf.models.kind.RobotKind.velocity_tracker`; ``trackers`` of :func:`orca_team`):

   * ``None`` (any model): :class:`PointVelocityTracker`, through the kind's point dynamics
     :math:`\ddot p = a_0(x) + B_p(x)\,u` (the checked numerical :mod:`sdreapf.models.kinematics`
     by default). The desired point
     acceleration is a first-order approach of :math:`v^*` with the time constant
     :math:`\tau_v` (``tracker_time_constant_s``), mapped into the inputs by least squares around
     the model's feed-forward :math:`u_{ff}(x)`:

     .. math::

         a^{des} = (v^* - v)/\tau_v, \qquad
         u = u_{ff}(x) + B_p^{+}\big(a^{des} - a_0 - B_p u_{ff}(x)\big),

     so :math:`\ddot p = a^{des}` wherever :math:`B_p` has full row rank (checked at the goal), and
     the inputs in the null space of :math:`B_p` keep their feed-forward value: states the point
     does not determine (e.g. a hexarotor's attitude) are left to their own dynamics. The
     velocity error decays by :math:`1 - \Delta t/\tau_v` per control period, so
     :math:`\tau_v \ge \Delta t` is required. The rule for a model to be served: its point must
     have **relative degree 2**, i.e. no input moves the point's velocity directly:
     :math:`|J_h(x)\,\partial f/\partial u\, e_j| \le 10^{-6}(1 + |\partial f/\partial u\, e_j|)` for
     every input j (checked at the goal, :class:`~sdreapf.errors.InputError` naming the model
     otherwise); a kinematic model (:math:`\dot p = u`, relative degree 1) is refused.
   * ``"hexarotor-hover"`` (:class:`HoverVelocityTracker`, declared by the hexarotor kind): a
     constant-gain LQR of the hexarotor hover model's attitude, body velocity and body rates
     :math:`z = [\eta, \upsilon_1, \upsilon_2]` (the model's states 3..11; position is left to
     ORCA, whose next sample sees where the robot is). Its design pair is the SDC form at the goal
     at rest, without the position rows and columns: ``A[3:, 3:]``, ``B[3:, :]``, solved once with
     :class:`~sdreapf.riccati.core.ScipyCareSolver` with Bryson weights
     :math:`Q = \mathrm{diag}(1/\text{tol}^2)`, :math:`R = \mathrm{diag}(1/\text{scale}^2)`
     (``tracker_*_tol_*``, ``tracker_*_scale_*`` fields). The law, with
     :math:`\upsilon_1^{ref} = R(\eta)^\top v^*` (so that :math:`\dot p = R\upsilon_1 = v^*`) and
     :math:`z^{ref} = [\eta_g, \upsilon_1^{ref}, 0]`:

     .. math::

         u = u_{ff}(x) + \begin{bmatrix} R^\top D\,\upsilon_1^{ref} \\ 0 \end{bmatrix} - G\,(z - z^{ref}),

     the gravity feed-forward of the model plus the drag at the commanded velocity (which makes
     :math:`\upsilon_1 = \upsilon_1^{ref}` an equilibrium of the hover model's
     :math:`\dot\upsilon_1 = (R F_B - m g e_3 - D\upsilon_1)/m`).

   * ``"floating-base-lqr"`` (:class:`FloatingBaseVelocityTracker`, declared by the aerial
     manipulator): the robot's goal LQR (:class:`~sdreapf.control.lqr.LQRController`, the
     scenario's weights of the robot) about the goal with the measured position and the body
     velocity reference :math:`R(\eta)^\top v^*`, for the floating-base convention of
     :mod:`~sdreapf.models.mechanism` (attitude and joints regulated, position left to ORCA).

   Input limits, when given, clip :math:`u` (ORCA's LP is over velocities: the limits cannot enter it).

**Actuator limits** (a robot whose kind declares finite ones, :attr:`~sdreapf.models.kind.RobotKind.actuation`;
read from the run's kinds when it starts, :class:`~sdreapf.control.group.RunContext`). ORCA plans
velocities as if any change were instant; what the community does for a vehicle that cannot
(the acceleration-velocity obstacles of van den Berg et al. 2011 build it into the velocity
obstacle; flight stacks bound the setpoint's rate and plan with a margin) is done here with three
rules, each a parameter of :class:`ORCAParams`:

* **acceleration**: robot i's cap :math:`a_{max,i}` is :math:`\beta_i`
  (:meth:`~sdreapf.control.qp.ActuatorPolytope.braking`), the largest acceleration of its point
  that the actuators give in every direction while they hold it at hover at its goal (attitude
  inputs at their feed-forward; 1.756 m/s^2 for the paper's hexarotor with rotors in [0, 8] N),
  or ``max_accel_m_s2``. The command is kept within one ORCA period's reach of the velocity
  :math:`v_i` measured at the ORCA sample,
  :math:`v^*_i = v_i + \min(1, a_{max,i}\Delta t_o / \|v^{LP}_i - v_i\|)(v^{LP}_i - v_i)`
  (``accel_capped_updates`` counts the updates where this bound changed the LP's answer, which may
  then leave the ORCA half-spaces: the clearance is the margin for it), and the tracker follows a
  reference ramped toward :math:`v^*_i` at :math:`a_{max,i}`: :math:`v^{ref} \leftarrow v^{ref} +
  \min(1, a_{max,i}\Delta t / \|v^* - v^{ref}\|)(v^* - v^{ref})` every control period
  :math:`\Delta t` (from the measured velocity at the first sample). A step of :math:`v^*` would
  make the hover LQR ask a force the rotors cannot give at each ORCA sample; the ramp asks about
  :math:`m\,a_{max}`;
* **speed**: :math:`v_{max,i} = \min(\text{max\_speed\_m\_s}, a_{max,i}\,\tau)`, so that a robot at
  its speed cap can stop within the time horizon :math:`\tau` (2 m/s and 3.5 m/s for the defaults
  and the hexarotor above: the stated 2 m/s binds; it stops from 2 m/s in 1.14 s over 1.14 m);
* **clearance** :math:`c` (``clearance_m``): the LP plans with the radii :math:`r_i + c/2` (and the
  obstacles' with :math:`r_o + c/2`), so a pair plans to keep the surface gap :math:`c` and a robot
  :math:`c` from an obstacle. Default :data:`DEFAULT_CLEARANCE_M` = 0.05 m when some robot of the
  team has actuator limits: ORCA's half-spaces are exact only for instantly reached velocities, and
  with zero clearance its spheres overlap (by micrometres to 6 cm on the ideal circle swaps); 0.05 m
  is the CBF-QP filter's default margin, so both methods plan with the same gap. 0 (today's ORCA,
  bit for bit) when every robot is idealized.

Samples whose tracker input lies outside the robot's actuator polytope (the plant's allocator
then saturates it) are counted as ``outside_actuators_samples``.

Channels: ``orca.lp`` (0 feasible, 1 fallback, of the ORCA sample in force), ``orca.speed``
(:math:`\|v^*\|`, m/s, the ORCA command, not the ramped reference). Report counts: ``lp_fallbacks``,
``orca_updates``, ``saturated_samples``; maximum ``tracker_spectral_abscissa`` (1/s: the hover
LQR's closed loop, :math:`-1/\tau_v` for the point tracker). A team with actuator limits, an
acceleration cap or a clearance also reports the counts ``accel_capped_updates``,
``outside_actuators_samples`` and the maxima ``clearance_m``, ``max_accel_m_s2``
(:math:`a_{max,i}`), ``planned_max_speed_m_s`` (:math:`v_{max,i}`). Every robot of the scene must
belong to the team (ORCA needs every neighbour's velocity and radius), and every robot's point
has the same number of coordinates (2 or 3).

The team is a group policy (:class:`ORCAPolicy`, :mod:`sdreapf.control.group`): one
``step(scene, states, channels, outputs)`` per control period runs the ORCA layer at ORCA samples
(sample k with k a multiple of ``replan_period_s / dt``, dt the run's control period) and every
robot's tracker; its ``range_m`` is inf (every pair is measured).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from functools import partial
from typing import TYPE_CHECKING, Any, Literal, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from .. import accel
from ..errors import ControlFailure, InputError
from ..models.base import Array, ModelCapabilities, SDCModel, dimensions, sdc_function
from ..models.geometry import BoxObstacle, CylinderObstacle, GroundObstacle, Obstacle, SphereObstacle
from ..models.hexarotor import HexarotorHover, rotation_zyx
from ..models.kind import PlantKind, PointReader, RobotKind, TeamPoints
from ..models.kinematics import point_dynamics
from ..riccati.core import ScipyCareSolver
from . import orca_lp
from .base import ControllerReport, ControlOutput
from .group import GroupPolicy, RunContext
from .lqr import LQRController
from .orca_kernels import HoverTrack, hover_tracker_of
from .qp import ActuatorPolytope

if TYPE_CHECKING:
    from ..avoidance.scene import Scene
    from .limits import InputLimits
    from .plan import Made, MethodContext, RobotPlan

HeadOn = Literal["right", "reference"]
Precision = Literal["float64", "float32"]


@dataclass(frozen=True)
class ORCAParams:
    r"""ORCA and tracker settings (validated; :class:`~sdreapf.errors.InputError` names the field).

    ==============================  =======  ===========================================================
    field                           unit     meaning
    ==============================  =======  ===========================================================
    time_horizon_s                  s        tau: how far ahead collisions are avoided (RVO2 timeHorizon)
    neighbor_dist_m                 m        centre distance within which robots are neighbours
    max_neighbors                   --       at most this many nearest neighbours (integer >= 0)
    max_speed_m_s                   m/s      radius of the velocity ball
    responsibility                  --       each robot's share of a pair's avoidance (0.5 reciprocal, in [0, 1])
    obstacle_responsibility         --       share for static obstacles (1: avoided alone)
    goal_time_constant_s            s        tau_g of the preferred speed min(v_max, d / tau_g)
    replan_period_s                 s        ORCA period (a multiple of the control period; 0 = every period)
    head_on                         --       "right": exactly head-on pairs turn right; "reference": ignored as RVO2-3D
    precision                       --       "float32": RVO2-3D's float arithmetic (slow Python path, for parity)
    tracker_velocity_tol_m_s        m/s      Bryson tolerance of the body velocity error
    tracker_attitude_tol_rad        rad      ... of the attitude error
    tracker_rate_tol_rad_s          rad/s    ... of the body rates
    tracker_force_scale_n           N        Bryson scale of the force inputs
    tracker_torque_scale_n_m        N m      ... of the torque inputs
    tracker_time_constant_s         s        tau_v of the point tracker's velocity approach (>= the control period)
    clearance_m                     m        surface gap the plan keeps between robots and to obstacles (None: see below)
    max_accel_m_s2                  m/s^2    cap of the command's change, |v* - v| <= a_max period (None: see below)
    ==============================  =======  ===========================================================

    The ``tracker_*_tol_*`` and ``tracker_*_scale_*`` fields are the hexarotor hover tracker's;
    ``tracker_time_constant_s`` is the point tracker's (every other model).

    ``clearance_m`` None (the default) is decided when a run starts, from the robots' kinds:
    0 when every robot is idealized (today's ORCA, bit for bit), :data:`DEFAULT_CLEARANCE_M` when
    some robot's kind declares actuator limits. ``max_accel_m_s2`` None: each robot's
    :math:`\beta` from its actuators (module docstring, "Actuator limits"), no cap for an idealized
    robot; a number (inf allowed) is the cap of every robot instead.
    """

    time_horizon_s: float = 2.0
    neighbor_dist_m: float = 5.0
    max_neighbors: int = 10
    max_speed_m_s: float = 2.0
    responsibility: float = 0.5
    obstacle_responsibility: float = 1.0
    goal_time_constant_s: float = 0.5
    replan_period_s: float = 0.05
    head_on: HeadOn = "right"
    precision: Precision = "float64"
    tracker_velocity_tol_m_s: float = 0.1
    tracker_attitude_tol_rad: float = 0.1
    tracker_rate_tol_rad_s: float = 1.0
    tracker_force_scale_n: float = 5.0
    tracker_torque_scale_n_m: float = 0.1
    tracker_time_constant_s: float = 0.1
    clearance_m: float | None = None
    max_accel_m_s2: float | None = None

    def __post_init__(self) -> None:
        positive = {"time_horizon_s", "neighbor_dist_m", "max_speed_m_s", "goal_time_constant_s"}
        positive |= {f.name for f in fields(self) if f.name.startswith("tracker_")}
        for name in (*sorted(positive), "responsibility", "obstacle_responsibility", "replan_period_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise InputError(name, value, "must be a finite number")
            if name in positive and value <= 0:
                raise InputError(name, value, "must be > 0")
            if name.endswith("responsibility") and not 0 <= value <= 1:
                raise InputError(name, value, "must be in [0, 1]")
            if name == "replan_period_s" and value < 0:
                raise InputError(name, value, "must be >= 0 (0: every control period)")
            object.__setattr__(self, name, float(value))
        if isinstance(self.max_neighbors, bool) or not isinstance(self.max_neighbors, int) or self.max_neighbors < 0:
            raise InputError("max_neighbors", self.max_neighbors, "must be an integer >= 0")
        if self.head_on not in ("right", "reference"):
            raise InputError("head_on", self.head_on, "must be 'right' or 'reference'")
        if self.precision not in ("float64", "float32"):
            raise InputError("precision", self.precision, "must be 'float64' or 'float32'")
        for name, lowest, finite in (("clearance_m", 0.0, True), ("max_accel_m_s2", None, False)):
            value = getattr(self, name)
            if value is None:
                continue
            number = not isinstance(value, bool) and isinstance(value, int | float) and not math.isnan(value)
            if not number or (finite and not math.isfinite(value)) or (value < lowest if lowest is not None else value <= 0):
                raise InputError(name, value, "must be a finite number >= 0 (m), or left out" if finite else "must be a number > 0 (inf: no cap), or left out")
            object.__setattr__(self, name, float(value))


DEFAULT_CLEARANCE_M = 0.05
"""``clearance_m`` of a team with actuator limits (m): the surface gap ORCA plans with (see :class:`ORCAParams`)."""

OUTSIDE_TOL = 1e-9
"""A tracker command counts as outside the actuator polytope beyond this (actuator units, N or N m): rounding of T u is far below it."""


def preferred_velocities(positions: Array, goals: Array, max_speed: float, time_constant: float) -> Array:
    """(g - p)/|g - p| min(v_max, |g - p|/tau_g) per row, (N, 3), m/s; zero at the goal."""
    delta = goals - positions
    d = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    scale = np.divide(np.minimum(max_speed, d / time_constant), d, out=np.zeros_like(d), where=d > 0)
    return delta * scale[:, None]


def obstacle_anchors(obstacles: Sequence[Obstacle], positions: Array) -> tuple[Array, Array]:
    """Each robot's zero-velocity sphere for each obstacle: centres (N, M, dim) m, radii (M,) m.

    ``positions`` are the robots' points, (N, dim) m. A sphere is itself; a vertical cylinder
    (dim 3) is a sphere of its radius at the axis point nearest the robot (exact for motion at a
    height within the cylinder's, the usual pillar); a box and the ground (dim 3) are their
    nearest point (radius 0): a half-space that is refreshed every ORCA period, a local
    approximation of a large flat face.
    """
    n, dim = positions.shape
    centres, radii = np.empty((n, len(obstacles), dim)), np.empty(len(obstacles))
    for k, ob in enumerate(obstacles):
        if isinstance(ob, SphereObstacle):
            centres[:, k], radii[k] = ob.centre_m, ob.radius_m
        elif isinstance(ob, CylinderObstacle):
            centres[:, k, 0:2], radii[k] = ob.centre_m, ob.radius_m
            centres[:, k, 2] = np.clip(positions[:, 2], ob.z_min_m, ob.z_max_m)
        elif isinstance(ob, BoxObstacle):
            centres[:, k], radii[k] = np.clip(positions, ob.min_m, ob.max_m), 0.0
        elif isinstance(ob, GroundObstacle):
            centres[:, k, 0:2], radii[k] = positions[:, 0:2], 0.0
            centres[:, k, 2] = ob.z_m
        else:  # checked by ORCAPolicy
            raise InputError(f"obstacles[{k}]", ob.describe(), "not an obstacle ORCA can avoid")
    return centres, radii


def _in_space(a: Array) -> Array:
    """Planar rows (..., 2) as rows of the 3-D LP in the plane z = 0 (..., 3); 3-D rows unchanged (the same array)."""
    if a.shape[-1] == 3:
        return a
    out = np.zeros((*a.shape[:-1], 3))
    out[..., :2] = a
    return out


HOVER = "hexarotor-hover"
"""The declared tracker of the hexarotor hover layout (:class:`HoverVelocityTracker`)."""


class VelocityTracker(Protocol):
    """What :class:`ORCAPolicy` needs from a tracker: the input that makes the point's velocity follow v*."""

    @property
    def spectral_abscissa(self) -> float:
        """The largest real part of the tracker's closed-loop design poles, 1/s."""
        ...

    def __call__(self, x: Array, v_star: Array) -> tuple[Array, Array]:
        """(u, u_ff), (m,) each, for state ``x`` (n,) and command ``v_star`` (dim,) m/s."""
        ...


class HoverVelocityTracker:
    """The constant-gain LQR that makes the hexarotor hover model's point velocity follow v* (module docstring).

    For a design model with the hover layout (12 states, 6 inputs, ``params`` of
    :class:`~sdreapf.models.hexarotor.HexarotorParams`): the tracker the hexarotor kind declares
    (:data:`HOVER`).
    """

    def __init__(self, model: SDCModel, goal: Array, params: ORCAParams) -> None:
        if dimensions(model) != (12, 6):
            raise InputError("model", dimensions(model), f"the {HOVER!r} tracker needs the hover model's layout: 12 states, 6 inputs")
        self.model = model
        self.eta_goal = np.array(goal[3:6], dtype=np.float64)
        at_rest = np.array(goal, dtype=np.float64)
        at_rest[6:] = 0.0
        A, B = sdc_function(model)(at_rest)
        p = params
        q = [p.tracker_attitude_tol_rad] * 3 + [p.tracker_velocity_tol_m_s] * 3 + [p.tracker_rate_tol_rad_s] * 3
        r = [p.tracker_force_scale_n] * 3 + [p.tracker_torque_scale_n_m] * 3
        Q, R = np.diag(1.0 / np.square(q)), np.diag(1.0 / np.square(r))
        self.design = ScipyCareSolver().solve(A[3:, 3:], B[3:, :], Q, R)
        self.gain = self.design.gain  # (6, 9)
        self.drag = np.array(cast(HexarotorHover, model).params.drag_kg_per_s, dtype=np.float64)  # the declared layout's parameters
        declared = model.compiled_kernels if isinstance(model, ModelCapabilities) else None
        self._track: HoverTrack | None = None
        if declared is not None and accel.AVAILABLE:
            self._track = accel.dispatcher(hover_tracker_of(declared.kernels).entry)
            self._params = declared.params
            self._gain_c = np.ascontiguousarray(self.gain, dtype=np.float64)
        self.compiled = self._track is not None
        """Track on the compiled kernel of :mod:`.orca_kernels` (the same arithmetic; False: the numpy reference twin).

        True when the design model declares compiled kernels and numba is available; it can be switched off, not on without them.
        """

    @property
    def spectral_abscissa(self) -> float:
        """The LQR design's closed-loop spectral abscissa, 1/s."""
        return self.design.spectral_abscissa

    def __call__(self, x: Array, v_star: Array) -> tuple[Array, Array]:
        """(u, u_ff), (6,) each: the input that drives the point velocity R v1 to ``v_star`` (3,)."""
        if self.compiled and self._track is not None:
            u, u_ff = np.empty(6), np.empty(6)
            self._track(accel.float64_c(x), accel.float64_c(v_star), self._params, self.eta_goal, self._gain_c, self.drag, u, u_ff)
            return u, u_ff
        R = rotation_zyx(x[3:6])
        v1_ref = R.T @ v_star
        u_ff = self.model.feedforward(x)
        u_ff[0:3] += R.T @ (self.drag * v1_ref)
        error = x[3:12].copy()
        error[0:3] -= self.eta_goal
        error[3:6] -= v1_ref
        return u_ff - self.gain @ error, u_ff


class PointVelocityTracker:
    r"""Velocity tracking through the point dynamics p'' = a0 + Bp u, for any model whose point has relative degree 2.

    :math:`u = u_{ff}(x) + B_p^{+}((v^* - v)/\tau_v - a_0 - B_p u_{ff}(x))` (module docstring).
    ``point`` is the robot's point dynamics, ``x -> PointDynamics`` (its kind's
    :meth:`~sdreapf.models.kind.RobotKind.point_reader`); None: the checked numerical
    :func:`~sdreapf.models.kinematics.point_dynamics` of ``model``.

    Raises
    ------
    InputError
        ``tracker_time_constant_s`` below the control period ``dt_s``; at the goal, the point does
        not have relative degree 2 (field ``model``), or the inputs do not reach every direction of
        its acceleration (rank of B_p below the point's coordinates).
    """

    def __init__(self, model: SDCModel, goal: Array, params: ORCAParams, dt_s: float, *, point: PointReader | None = None) -> None:
        tau = params.tracker_time_constant_s
        _check_time_constant(tau, dt_s)
        self.point: PointReader = point if point is not None else partial(point_dynamics, model)
        try:
            at_goal = self.point(np.asarray(goal, dtype=np.float64))
        except InputError as err:
            if not err.field.startswith("input "):  # not the relative-degree check: a bad goal
                raise
            why = f"ORCA tracks its velocity command through p'' = a0(x) + Bp(x) u; at the goal, {err.field} {err.reason}"
            raise InputError("model", type(model).__name__, why) from None
        dim = at_goal.p.shape[0]
        rank = int(np.linalg.matrix_rank(at_goal.Bp))
        if rank < dim:
            why = f"ORCA needs the inputs to move the point's acceleration in all {dim} directions: rank Bp = {rank} at the goal"
            raise InputError("model", type(model).__name__, why)
        self.model = model
        self.rate = 1.0 / tau

    @property
    def spectral_abscissa(self) -> float:
        """-1/tau_v, 1/s: the pole of the point velocity's approach."""
        return -self.rate

    def __call__(self, x: Array, v_star: Array) -> tuple[Array, Array]:
        """(u, u_ff), (m,) each: the input whose point acceleration is (v* - v)/tau_v, least squares around u_ff(x)."""
        point = self.point(x)
        u_ff = np.asarray(self.model.feedforward(x), dtype=np.float64)
        demand = (v_star - point.v) * self.rate - point.acceleration(u_ff)
        return u_ff + np.linalg.lstsq(point.Bp, demand, rcond=None)[0], u_ff


def _check_time_constant(tau: float, dt_s: float) -> None:
    if tau < dt_s:
        raise InputError("tracker_time_constant_s", tau, f"must be >= the control period {dt_s} s (the velocity error decays by 1 - dt / tau per period)")


FLOATING_BASE_LQR = "floating-base-lqr"
"""The declared tracker of a floating-base multibody kind (:class:`FloatingBaseVelocityTracker`)."""


class FloatingBaseVelocityTracker:
    r"""The robot's goal LQR with ORCA's command as its velocity reference, for the floating-base convention of :mod:`~sdreapf.models.mechanism`.

    For a design model with :math:`x = [p(3), \eta(3), q(k), \upsilon(3), \omega(3), \dot q(k)]`
    and :math:`u = [F_B(3), \tau_B(3), \tau_q(k)]` (n = 12 + 2k, m = 6 + k; the point is the base
    origin p, :math:`\eta` ZYX roll-pitch-yaw, :math:`\upsilon, \omega` body frame): :math:`G` the
    gain of :class:`~sdreapf.control.lqr.LQRController` (the design linearized at the goal
    :math:`x_g`, with the robot's weights :math:`Q_0, R` of the scenario), and the reference
    :math:`x^{ref}` = :math:`x_g` with its position replaced by the measured :math:`p` (position is
    ORCA's: its next sample sees where the robot is) and its body velocity by
    :math:`\upsilon^{ref} = R(\eta)^\top v^*` (so that :math:`\dot p = R\upsilon = v^*`):

    .. math::

        u = u_{ff}(x) - G\,(x - x^{ref}),

    the hover tracker's law (:class:`HoverVelocityTracker`) for any floating base: the attitude,
    the joints and every rate are regulated to the goal's, the body velocity to v*.

    Why not the point tracker: it fixes only the point's acceleration and leaves the attitude and
    the joints to their own dynamics (the aerial manipulator diverges at 0.28 s); adding the goal
    LQR's feedback :math:`-G(x - x_g)` in the null space of :math:`B_p` does not fix it (measured on
    ``aerial-manipulators``: no divergence, but the bodies tumble, roll and pitch up to 8.9 rad),
    the gain having been designed for all the inputs, not for what the null space leaves.

    ``spectral_abscissa`` is that of the law's closed loop at the goal without the position (on
    which nothing depends, and which the law does not feed back): the eigenvalues of
    :math:`(A_g - B_g G')_{zz}`, G' = G with zero position columns, z the other states.

    Raises
    ------
    InputError
        A model without the floating-base layout (field ``model``), or what
        :class:`~sdreapf.control.lqr.LQRController` refuses (``goal``, ``Q``, ``R``).
    RiccatiError
        The goal linearization's CARE is rejected.
    """

    def __init__(self, model: SDCModel, goal: Array, Q: Array, R: Array) -> None:
        n, m = dimensions(model)
        joints = m - 6
        if joints < 0 or n != 12 + 2 * joints:
            raise InputError("model", (n, m), f"the {FLOATING_BASE_LQR!r} tracker needs the floating-base layout: 12 + 2k states, 6 + k inputs")
        regulator = LQRController(model, goal, Q, R)
        self.model = model
        self.goal = regulator.goal
        self.gain = regulator.gain.copy()
        self.gain[:, 0:3] = 0.0  # position is ORCA's
        self.velocity = slice(6 + joints, 9 + joints)
        rest = np.arange(3, n)
        closed = (regulator.A_goal - regulator.B_goal @ self.gain)[np.ix_(rest, rest)]
        self._abscissa = float(np.max(np.linalg.eigvals(closed).real))

    @property
    def spectral_abscissa(self) -> float:
        """The largest real part of the law's closed-loop poles at the goal, position left out, 1/s."""
        return self._abscissa

    def __call__(self, x: Array, v_star: Array) -> tuple[Array, Array]:
        """(u, u_ff), (m,) each: the goal LQR about the goal with the measured position and the body velocity R' v*."""
        u_ff = np.asarray(self.model.feedforward(x), dtype=np.float64)
        error = x - self.goal
        error[0:3] = 0.0
        error[self.velocity] = x[self.velocity] - rotation_zyx(x[3:6]).T @ v_star
        return u_ff - self.gain @ error, u_ff


TRACKERS = (HOVER, FLOATING_BASE_LQR)
"""The trackers a kind can declare by name (:attr:`~sdreapf.models.kind.RobotKind.velocity_tracker`); None is the point tracker."""


def _tracker(
    key: str | None, model: SDCModel, goal: Array, params: ORCAParams, dt_s: float, point: PointReader, weights: tuple[Array, Array] | None
) -> VelocityTracker:
    """Robot's tracker ``key`` (None: the point tracker); ``weights`` (Q_0, R) are the goal LQR's of :data:`FLOATING_BASE_LQR`."""
    if key is None:
        return PointVelocityTracker(model, goal, params, dt_s, point=point)
    if key == HOVER:
        return HoverVelocityTracker(model, goal, params)
    if weights is None:
        raise InputError("weights", None, f"the {key!r} tracker regulates to the goal with the robot's LQR: give its (Q, R)")
    return FloatingBaseVelocityTracker(model, goal, weights[0], weights[1])


def _replan_ratio(replan_period_s: float, dt_s: float) -> int:
    """Control periods per ORCA period (1 for ``replan_period_s = 0``); InputError unless it is a multiple of ``dt_s``."""
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise InputError("dt_s", dt_s, "must be a finite number > 0")
    ratio = max(1, round(replan_period_s / dt_s))
    if replan_period_s > 0 and abs(ratio * dt_s - replan_period_s) > 1e-9 * replan_period_s:
        raise InputError("replan_period_s", replan_period_s, f"must be a multiple of the control period {dt_s} s")
    return ratio


class ORCAPolicy(GroupPolicy):
    r"""ORCA for a team: every robot's command v* from one sample, recomputed every ORCA period, and each robot's tracker.

    Made by :func:`orca_team` (by hand) or :func:`orca_group` (a scenario). Robot k's
    ``Agent.controller`` is ``members[k]`` and its ``Agent.policy`` this policy; the robots must be
    the scene's, in the policy's order (ORCA needs every neighbour's velocity and radius).
    ``velocities`` (N, dim) m/s and ``status`` (N,) hold the commands in force (dim = 2 or 3, the
    robots' point). ``wall_s`` and ``agent_steps`` time the ORCA layer (ORCA samples only).

    Parameters
    ----------
    goals
        Each robot's goal state, (n_k,).
    points
        Each robot's point dynamics, ``x -> PointDynamics``.
    team_points
        The robots' vectorized positions and velocities ``X (N, n) -> (P, V)`` when every robot
        declares the same reader, else None (each robot's ``points``).
    trackers
        Each robot's velocity tracker.
    point_tracked
        Whether robot k's tracker is the point tracker (its time constant must cover the control period).
    limits
        Each robot's input limits, or None.
    radii_m
        Each robot's protective sphere radius (m).
    params
        The settings.
    dt_s
        The control period the team is built for (s); the run's is checked again at :meth:`start`.
    obstacles
        Static obstacles (:func:`obstacle_anchors`).
    models
        Each robot's design model (its input count, and its feed-forward at the goal: the hover of
        the actuators' :math:`\beta`).
    """

    range_m = math.inf  # every pair: ORCA reads every neighbour within neighbor_dist_m from the states
    channel_names = ("orca.lp", "orca.speed")

    def __init__(
        self,
        goals: Sequence[Array],
        points: Sequence[PointReader],
        team_points: TeamPoints | None,
        trackers: Sequence[VelocityTracker],
        point_tracked: Sequence[bool],
        limits: Sequence[InputLimits | None],
        radii_m: Sequence[float],
        params: ORCAParams,
        dt_s: float,
        obstacles: Sequence[Obstacle],
        models: Sequence[SDCModel],
    ) -> None:
        n = len(goals)
        if n < 1 or len(radii_m) != n or len(models) != n:
            raise InputError("goals", (n, len(goals), len(radii_m)), "need one goal and one radius per model (and at least one model)")
        super().__init__("orca", [np.asarray(g, dtype=np.float64) for g in goals], [self.channel_names] * n)
        self.ratio = _replan_ratio(params.replan_period_s, dt_s)
        self.period_s = self.ratio * dt_s
        self.params = params
        self.points = tuple(points)
        self.team_points = team_points
        self.trackers = tuple(trackers)
        self.point_tracked = tuple(point_tracked)
        self.limits = tuple(limits)
        goal_points = [read(goal).p for read, goal in zip(self.points, (m.goal for m in self.members), strict=True)]
        sizes = sorted({point.shape for point in goal_points})
        if len(sizes) != 1 or sizes[0] not in ((2,), (3,)):
            raise InputError("models", [list(s) for s in sizes], "ORCA needs every robot's point to have the same 2 or 3 coordinates")
        self.goal_points = np.array(goal_points)
        self.dim = self.goal_points.shape[1]
        radii = np.array(radii_m, dtype=np.float64)
        if not np.all(np.isfinite(radii) & (radii >= 0)):
            raise InputError("radii_m", radii.tolist(), "must be finite and >= 0 (m)")
        self.radii = radii
        self.models = tuple(models)
        self.max_speed = np.full(n, params.max_speed_m_s)
        self.max_accel = np.full(n, math.inf)
        self.braking = np.full(n, math.inf)
        self.polytopes: list[ActuatorPolytope | None] = [None] * n
        self.clearance_m = 0.0
        self.plan_radii = radii
        self.capped = self.extended = False  # decided by the run's kinds at start
        self.reference_step = np.full(n, math.inf)
        self.responsibility = np.full((n, n), params.responsibility)
        np.fill_diagonal(self.responsibility, 0.0)
        for k, ob in enumerate(obstacles):
            if self.dim == 3:
                supported = isinstance(ob, CylinderObstacle | GroundObstacle) or (isinstance(ob, SphereObstacle | BoxObstacle) and ob.dims == (3,))
                if not supported:
                    raise InputError(f"obstacles[{k}]", ob.describe(), "ORCA avoids 3-D spheres, vertical cylinders, 3-D boxes and the ground")
            elif not (isinstance(ob, SphereObstacle | BoxObstacle) and ob.dims == (2,)):
                raise InputError(f"obstacles[{k}]", ob.describe(), "a planar ORCA team avoids 2-D spheres (discs) and 2-D boxes")
        self.obstacles = tuple(obstacles)
        self._forget()

    def _forget(self) -> None:
        n = len(self.members)
        self.velocities = np.zeros((n, self.dim))
        self.status = np.zeros(n, dtype=np.int8)
        self.updates = 0
        self.steps = 0  # policy steps so far: the ORCA samples are every ratio-th (the scene's k counts integration steps)
        self.wall_s = 0.0
        self.agent_steps = 0
        self.reference: Array | None = None  # the trackers' ramped velocity reference (only with an acceleration cap)
        self._fallbacks = [0] * n
        self._saturated = [0] * n
        self._capped = [0] * n
        self._outside = [0] * n
        self._events: list[list[str]] = [[] for _ in range(n)]

    def start(self, context: RunContext) -> None:
        """Take the run's control period (the ORCA period's ratio to it), forget the commands, the counts and the timing.

        Raises
        ------
        InputError
            ``replan_period_s`` is not a multiple of the run's control period, or a point tracker's
            ``tracker_time_constant_s`` is below it; ``kinds[k]``: robot k's actuators cannot hold it at
            its goal and accelerate its point in every direction.
        """
        self.ratio = _replan_ratio(self.params.replan_period_s, context.dt_s)
        self.period_s = self.ratio * context.dt_s
        if any(self.point_tracked):
            _check_time_constant(self.params.tracker_time_constant_s, context.dt_s)
        self._configure([context.kinds[i] for i in self.rows])
        self.reference_step = self.max_accel * context.dt_s
        self._forget()

    def _configure(self, kinds: Sequence[RobotKind]) -> None:
        """The run's actuators (module docstring, "Actuator limits"): each robot's polytope, braking, caps, and the team's clearance."""
        p, n = self.params, len(self.members)
        inputs = [dimensions(model)[1] for model in self.models]
        self.polytopes = [ActuatorPolytope.of(kind.actuation, m, f"kinds[{k}]") for k, (kind, m) in enumerate(zip(kinds, inputs, strict=True))]
        self.braking = np.full(n, math.inf)
        for k, polytope in enumerate(self.polytopes):
            if polytope is None:
                continue
            goal = self.members[k].goal
            self.braking[k] = polytope.braking(self.points[k](goal), np.asarray(self.models[k].feedforward(goal), dtype=np.float64))
            if not self.braking[k] > 0.0:
                why = "its actuators cannot hold it at its goal and accelerate its point in every direction (ORCA's acceleration cap)"
                raise InputError(f"kinds[{k}]", kinds[k].label, why)
        actuated = any(polytope is not None for polytope in self.polytopes)
        self.max_accel = self.braking.copy() if p.max_accel_m_s2 is None else np.full(n, p.max_accel_m_s2)
        # a robot must be able to stop within the time horizon from its speed cap: v_max <= a_max tau
        self.max_speed = np.minimum(p.max_speed_m_s, self.max_accel * p.time_horizon_s)
        self.clearance_m = p.clearance_m if p.clearance_m is not None else (DEFAULT_CLEARANCE_M if actuated else 0.0)
        self.plan_radii = self.radii + self.clearance_m / 2.0 if self.clearance_m > 0.0 else self.radii
        self.capped = bool(np.any(np.isfinite(self.max_accel)))
        self.extended = actuated or self.capped or self.clearance_m > 0.0  # the report says what the plan used

    def step(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput]) -> None:
        """At an ORCA sample every robot's command; then every robot tracks its command; fills ``orca.lp`` and ``orca.speed``."""
        n = len(self.members)
        if len(states) != n:
            raise ControlFailure("control_failure", f"ORCA's team has {n} robots, the scene {len(states)}: every robot must be an ORCA robot")
        mine = [states[i] for i in self.rows]
        replanned = self.steps % self.ratio == 0
        self.steps += 1
        if replanned:
            self._plan(mine)
        if self.capped:
            self._ramp()
        for k, i in enumerate(self.rows):
            v_star = self.velocities[k]
            flag = int(self.status[k])
            if replanned and flag:  # each ORCA sample counted once
                if not self._fallbacks[k]:
                    self._events[k].append(f"first ORCA LP fallback (infeasible half-spaces) at t = {scene.t:.6g} s")
                self._fallbacks[k] += 1
            row = channels[i]
            row[0] = flag
            row[1] = math.sqrt(float(v_star @ v_star))
            u, u_ff = self.trackers[k](mine[k], v_star if self.reference is None else self.reference[k])
            limits = self.limits[k]
            if limits is not None:
                clipped = limits.clip(u)
                if not np.array_equal(clipped, u):
                    self._saturated[k] += 1
                u = clipped
            polytope = self.polytopes[k]
            if polytope is not None and polytope.excess(u) > OUTSIDE_TOL:
                self._outside[k] += 1  # the plant's allocator saturates this command
            outputs[i] = ControlOutput(u, u_ff)

    def _plan(self, states: Sequence[Array]) -> None:
        """Every robot's command v* from the states (the team's order) of this sample."""
        n = len(self.members)
        started = time.perf_counter()
        p = self.params
        if self.team_points is not None:  # the same p and v as each robot's reader, for the whole team at once
            positions, velocities = self.team_points(np.array(states))
        else:
            positions, velocities = np.empty((n, self.dim)), np.empty((n, self.dim))
            for k, (read, x) in enumerate(zip(self.points, states, strict=True)):
                point = read(x)
                positions[k], velocities[k] = point.p, point.v
        preferred = preferred_velocities(positions, self.goal_points, p.max_speed_m_s, p.goal_time_constant_s)
        obstacle_centres, obstacle_radii = obstacle_anchors(self.obstacles, positions)
        if self.clearance_m > 0.0:  # a pair plans with r_i + r_j + c, a robot and an obstacle with r_i + r_o + c
            obstacle_radii = obstacle_radii + self.clearance_m / 2.0
        measured = velocities
        positions, velocities, preferred, obstacle_centres = (_in_space(a) for a in (positions, velocities, preferred, obstacle_centres))
        dtype = np.float32 if p.precision == "float32" else np.float64
        arrays: tuple[NDArray[Any], ...] = (np.ascontiguousarray(positions), velocities, preferred, self.plan_radii, self.max_speed, self.responsibility)
        if dtype is np.float32:
            arrays = tuple(a.astype(np.float32) for a in arrays)
        out, status = orca_lp.team_velocities(
            *arrays,
            neighbor_dist=p.neighbor_dist_m,
            max_neighbors=p.max_neighbors,
            time_horizon=p.time_horizon_s,
            time_step=self.period_s,
            obstacle_centres=obstacle_centres.astype(dtype, copy=False),
            obstacle_radii=obstacle_radii.astype(dtype, copy=False),
            obstacle_responsibility=p.obstacle_responsibility,
            head_on=1 if p.head_on == "right" else 0,
        )
        velocities_out = out.astype(np.float64, copy=False)
        self.velocities = velocities_out if self.dim == 3 else np.ascontiguousarray(velocities_out[:, : self.dim])
        if self.capped:
            if self.reference is None:
                self.reference = measured.copy()
            self._cap_change(measured)
        self.status = status
        self.updates += 1
        self.wall_s += time.perf_counter() - started
        self.agent_steps += n

    def _ramp(self) -> None:
        r"""The trackers' reference one control period on: :math:`v^{ref} \leftarrow v^{ref} + \min(1, a_{max}\Delta t / \|v^* - v^{ref}\|)(v^* - v^{ref})`."""
        reference = cast(Array, self.reference)
        change = self.velocities - reference
        size = np.sqrt(np.einsum("id,id->i", change, change))
        over = size > self.reference_step
        ramped = self.velocities.copy()  # v* itself where it is within one period's change (and for a robot without a cap)
        ramped[over] = reference[over] + change[over] * (self.reference_step[over] / size[over])[:, None]
        self.reference = ramped

    def _cap_change(self, measured: Array) -> None:
        r"""Bound each command's change: :math:`v^* = v + \min(1, a_{max}\Delta t_o / \|v^*_{LP} - v\|)(v^*_{LP} - v)` (only where it binds)."""
        change = self.velocities - measured
        size = np.sqrt(np.einsum("id,id->i", change, change))
        allowed = self.max_accel * self.period_s
        over = size > allowed
        if not over.any():
            return
        capped = self.velocities.copy()
        capped[over] = measured[over] + change[over] * (allowed[over] / size[over])[:, None]
        self.velocities = capped
        for k in np.flatnonzero(over):
            self._capped[k] += 1

    def report(self, member: int) -> ControllerReport:
        """Robot ``member``'s ``lp_fallbacks``, ``orca_updates``, ``saturated_samples``, tracker abscissa; what the plan used (actuators, caps, clearance)."""
        counts = {"lp_fallbacks": self._fallbacks[member], "orca_updates": self.updates, "saturated_samples": self._saturated[member]}
        maxima = {"tracker_spectral_abscissa": self.trackers[member].spectral_abscissa}
        if self.extended:  # an idealized team without caps or clearance reports what it always did
            counts |= {"accel_capped_updates": self._capped[member], "outside_actuators_samples": self._outside[member]}
            maxima |= {"clearance_m": self.clearance_m, "max_accel_m_s2": float(self.max_accel[member]), "planned_max_speed_m_s": float(self.max_speed[member])}
        return ControllerReport(kind=self.kind, counts=counts, maxima=maxima, events=tuple(self._events[member]))


def _team_reader(kinds: Sequence[RobotKind], models: Sequence[SDCModel]) -> TeamPoints | None:
    """The one vectorized reader every robot's kind declares for its design, or None (some declare none, or differ)."""
    readers = [kind.team_points(model) for kind, model in zip(kinds, models, strict=True)]
    first = readers[0]
    return first if first is not None and all(r is first for r in readers) else None


def orca_team(
    models: Sequence[SDCModel],
    goals: Sequence[Array],
    radii_m: Sequence[float],
    limits: Sequence[InputLimits | None],
    params: ORCAParams,
    dt_s: float,
    *,
    obstacles: Sequence[Obstacle] = (),
    trackers: Sequence[str | None] | None = None,
    kinds: Sequence[RobotKind] | None = None,
    weights: Sequence[tuple[Array, Array]] | None = None,
) -> ORCAPolicy:
    """ORCA for a team built by hand: one :class:`ORCAPolicy` (robot k of the team = scene robot k).

    Give robot k's :class:`~sdreapf.sim.config.Agent` ``controller=policy.members[k], policy=policy``.
    ``models`` are the design models; ``goals`` goal states (n,) of the models; ``radii_m`` the
    robots' protective sphere radii; ``limits`` one entry (or None) per robot; ``dt_s`` the control
    period; ``obstacles`` static obstacles (spheres, vertical cylinders, boxes, the ground;
    :func:`obstacle_anchors`), avoided with ``obstacle_responsibility``; ``trackers`` each robot's
    tracker (a key of :data:`TRACKERS`, e.g. ``"hexarotor-hover"``, or None:
    :class:`PointVelocityTracker`; default: what each kind declares, None without ``kinds``);
    ``kinds`` each robot's :class:`~sdreapf.models.kind.RobotKind`, whose declared point dynamics
    ORCA and the point tracker read (the hexarotor's are analytic and vectorized); None: the
    numerical default of every model (:func:`~sdreapf.models.kinematics.point_dynamics`);
    ``weights`` each robot's LQR weights (Q_0, R) ((n, n) or (n,), (m, m) or (m,)), which the
    :data:`FLOATING_BASE_LQR` tracker regulates with (required when a robot has it).

    Raises
    ------
    InputError
        Inconsistent inputs (``models[k]``: a model the point tracker cannot serve, with the rule).
    RiccatiError
        A hover tracker's design is rejected.
    """
    n = len(models)
    if kinds is not None and len(kinds) != n:
        raise InputError("kinds", len(kinds), f"need one entry per robot: {n}")
    given = tuple(kinds) if kinds is not None else tuple(PlantKind(model) for model in models)  # the numerical default of a bare model
    declared = tuple(trackers) if trackers is not None else tuple(kind.velocity_tracker for kind in given)
    if weights is not None and len(weights) != n:
        raise InputError("weights", len(weights), f"need one (Q, R) per robot: {n}")
    return _policy(models, goals, radii_m, limits, params, dt_s, obstacles, declared, given, weights)


def _policy(
    models: Sequence[SDCModel],
    goals: Sequence[Array],
    radii_m: Sequence[float],
    limits: Sequence[InputLimits | None],
    params: ORCAParams,
    dt_s: float,
    obstacles: Sequence[Obstacle],
    declared: Sequence[str | None],
    kinds: Sequence[RobotKind],
    weights: Sequence[tuple[Array, Array]] | None,
) -> ORCAPolicy:
    """The checked policy (:func:`orca_team`)."""
    if not models or len(goals) != len(models) or len(radii_m) != len(models):
        raise InputError("goals", (len(models), len(goals), len(radii_m)), "need one goal and one radius per model (and at least one model)")
    if len(limits) != len(models):
        raise InputError("limits", len(limits), f"need one entry (or None) per robot: {len(models)}")
    if len(declared) != len(models):
        raise InputError("trackers", len(declared), f"need one entry (or None) per robot: {len(models)}")
    for k, (model, goal) in enumerate(zip(models, goals, strict=False)):
        if declared[k] is not None and declared[k] not in TRACKERS:
            raise InputError(f"trackers[{k}]", declared[k], f"unknown tracker; known: {', '.join(TRACKERS)} (or None: the point tracker)")
        n, m = dimensions(model)
        g = np.asarray(goal, dtype=np.float64)
        if g.shape != (n,) or not np.all(np.isfinite(g)):
            raise InputError(f"goals[{k}]", np.asarray(goal).tolist(), f"must be {n} finite numbers (a goal state)")
        lim = limits[k]
        if lim is not None and lim.lower.shape != (m,):
            raise InputError(f"limits[{k}]", lim.lower.tolist(), f"must have {m} entries")
    points = [kind.point_reader(model) for kind, model in zip(kinds, models, strict=True)]
    chosen: list[VelocityTracker] = []
    for k, (model, goal) in enumerate(zip(models, goals, strict=True)):
        key = declared[k]
        try:
            chosen.append(_tracker(key, model, goal, params, dt_s, points[k], weights[k] if weights is not None else None))
        except InputError as err:
            if err.field != "model":
                raise
            raise InputError(f"models[{k}]", err.value, err.reason) from None
    point_tracked = [key is None for key in declared]
    return ORCAPolicy(goals, points, _team_reader(kinds, models), chosen, point_tracked, limits, radii_m, params, dt_s, obstacles, models)


def orca_group(robots: Sequence[RobotPlan], params: ORCAParams, context: MethodContext) -> Made:
    """The factory of ``controller.kind = "orca"`` (:mod:`~sdreapf.control.registry`): one policy over ``robots``.

    Each robot's design model, goal, limits, radius and weights (Q_0, R: the :data:`FLOATING_BASE_LQR`
    tracker's); its kind's point dynamics and declared
    tracker (:attr:`~sdreapf.models.kind.RobotKind.velocity_tracker`); the context's control period
    and obstacles. Returns robot k's ``(policy.members[k], policy)``.

    Raises
    ------
    InputError
        ``models[k]`` for a robot ORCA cannot serve (not one sphere, a tracker that is not known,
        a point the tracker cannot drive); a params field (``replan_period_s``, ...) or
        ``obstacles[k]`` otherwise.
    RiccatiError
        A hover tracker's design is rejected.
    """
    radii = []
    for k, robot in enumerate(robots):
        if robot.radius_m is None:
            raise InputError(f"models[{k}]", robot.kind.label, "ORCA needs a robot that is one sphere at its reference point")
        tracker = robot.kind.velocity_tracker
        if tracker is not None and tracker not in TRACKERS:
            raise InputError(f"models[{k}]", robot.kind.label, f"declares the velocity tracker {tracker!r}; known: {', '.join(TRACKERS)} (or None)")
        radii.append(robot.radius_m)
    models, goals, limits = [r.design for r in robots], [r.goal for r in robots], [r.limits for r in robots]
    declared = [r.kind.velocity_tracker for r in robots]
    weights = [(r.Q0, r.R) for r in robots]
    policy = _policy(models, goals, radii, limits, params, context.dt_s, context.obstacles, declared, [r.kind for r in robots], weights)
    return tuple((member, policy) for member in policy.members)
