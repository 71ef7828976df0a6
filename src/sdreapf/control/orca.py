r"""ORCA in 3-D (``controller.kind = "orca"``): reciprocal velocity obstacles, tracked on the hexarotor.

Two layers per robot i, every ``replan_period_s`` (the ORCA period :math:`\Delta t_o`, a multiple
of the control period) and at every control period respectively:

1. **ORCA** (:mod:`.orca_lp`, RVO2-3D's agent step): from the same sample's positions
   :math:`p_j` and exact velocities :math:`v_j` of every robot (``scene.states`` through
   :func:`~sdreapf.models.kinematics.point_dynamics`; all robots read the same sample:
   synchronous), the preferred velocity toward the goal point :math:`g_i`

   .. math::

       v^{pref}_i = \frac{g_i - p_i}{\|g_i - p_i\|}\,\min\!\Big(v_{max}, \frac{\|g_i - p_i\|}{\tau_g}\Big)

   (``max_speed_m_s``, ``goal_time_constant_s``; zero at the goal) and one half-space per
   neighbour (and one per static obstacle, see :func:`obstacle_anchors`) give the command :math:`v^*_i`, the velocity closest to :math:`v^{pref}_i` in the ball
   :math:`\|v\| \le v_{max}` and in every half-space (or the 4-D fallback's least violation, channel
   ``orca.lp`` = 1, counted as ``lp_fallbacks``). :math:`v^*_i` is held until the next ORCA sample.
2. **Velocity tracker**: a constant-gain LQR of the hexarotor hover model's attitude, body velocity
   and body rates :math:`z = [\eta, \upsilon_1, \upsilon_2]` (the model's states 3..11; position
   is left to ORCA, whose next sample sees where the robot is). Its design pair is the SDC form at
   the goal at rest, without the position rows and columns: ``A[3:, 3:]``, ``B[3:, :]``, solved once
   with :class:`~sdreapf.riccati.core.ScipyCareSolver` with Bryson weights
   :math:`Q = \mathrm{diag}(1/\text{tol}^2)`, :math:`R = \mathrm{diag}(1/\text{scale}^2)`
   (``tracker_*`` fields). The law, with :math:`\upsilon_1^{ref} = R(\eta)^\top v^*` (so that
   :math:`\dot p = R\upsilon_1 = v^*`) and :math:`z^{ref} = [\eta_g, \upsilon_1^{ref}, 0]`:

   .. math::

       u = u_{ff}(x) + \begin{bmatrix} R^\top D\,\upsilon_1^{ref} \\ 0 \end{bmatrix} - G\,(z - z^{ref}),

   the gravity feed-forward of the model plus the drag at the commanded velocity (which makes
   :math:`\upsilon_1 = \upsilon_1^{ref}` an equilibrium of the hover model's
   :math:`\dot\upsilon_1 = (R F_B - m g e_3 - D\upsilon_1)/m`). Input limits, when given, clip
   :math:`u` (ORCA's LP is over velocities: the limits cannot enter it).

Channels: ``orca.lp`` (0 feasible, 1 fallback, of the ORCA sample in force), ``orca.speed``
(:math:`\|v^*\|`, m/s). Report counts: ``lp_fallbacks``, ``orca_updates``, ``saturated_samples``.
Only the hexarotor hover design model is supported (the tracker uses its layout), and every robot
of the scene must belong to the team (ORCA needs every neighbour's velocity and radius).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ControlFailure, InputError
from ..models.base import Array, SDCModel, dimensions, sdc_function
from ..models.geometry import BoxObstacle, CylinderObstacle, GroundObstacle, Obstacle, SphereObstacle
from ..models.hexarotor import HexarotorHover, HexarotorRigidBody, rotation_zyx
from ..models.kinematics import point_dynamics
from ..riccati.core import ScipyCareSolver
from . import orca_lp
from .base import ControllerReport, ControlOutput

if TYPE_CHECKING:
    from ..avoidance.scene import Scene
    from .limits import InputLimits

HeadOn = Literal["right", "reference"]
Precision = Literal["float64", "float32"]


@dataclass(frozen=True)
class ORCAParams:
    """ORCA and tracker settings (validated; :class:`~sdreapf.errors.InputError` names the field).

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
    ==============================  =======  ===========================================================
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


def preferred_velocities(positions: Array, goals: Array, max_speed: float, time_constant: float) -> Array:
    """(g - p)/|g - p| min(v_max, |g - p|/tau_g) per row, (N, 3), m/s; zero at the goal."""
    delta = goals - positions
    d = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    scale = np.divide(np.minimum(max_speed, d / time_constant), d, out=np.zeros_like(d), where=d > 0)
    return delta * scale[:, None]


def hexarotor_point_velocities(X: Array) -> Array:
    """World velocities R(eta) v1 of hexarotor states X (N, 12), (N, 3), m/s (vectorized :func:`rotation_zyx`)."""
    cph, sph = np.cos(X[:, 3]), np.sin(X[:, 3])
    cth, sth = np.cos(X[:, 4]), np.sin(X[:, 4])
    cps, sps = np.cos(X[:, 5]), np.sin(X[:, 5])
    u, v, w = X[:, 6], X[:, 7], X[:, 8]
    out = np.empty((X.shape[0], 3))
    out[:, 0] = cps * cth * u + (cps * sth * sph - sps * cph) * v + (cps * sth * cph + sps * sph) * w
    out[:, 1] = sps * cth * u + (sps * sth * sph + cps * cph) * v + (sps * sth * cph - cps * sph) * w
    out[:, 2] = -sth * u + cth * sph * v + cth * cph * w
    return out


def obstacle_anchors(obstacles: Sequence[Obstacle], positions: Array) -> tuple[Array, Array]:
    """Each robot's zero-velocity sphere for each obstacle: centres (N, M, 3) m, radii (M,) m.

    A sphere is itself; a vertical cylinder is a sphere of its radius at the axis point nearest the
    robot (exact for motion at a height within the cylinder's, the usual pillar); a box and the
    ground are their nearest point (radius 0): a half-space that is refreshed every ORCA period,
    a local approximation of a large flat face.
    """
    n = positions.shape[0]
    centres, radii = np.empty((n, len(obstacles), 3)), np.empty(len(obstacles))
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
        else:  # checked by ORCATeam
            raise InputError(f"obstacles[{k}]", ob.describe(), "not an obstacle ORCA can avoid")
    return centres, radii


class ORCATeam:
    """The ORCA layer of a team: every robot's command v* from one sample, recomputed every ORCA period.

    ``update(scene)`` is called by each member's ``step``; the first call of a sample computes
    (at ORCA samples) and the others read. ``velocities`` (N, 3) m/s and ``status`` (N,) hold the
    commands in force. ``wall_s`` and ``agent_steps`` time the layer (ORCA samples only).
    """

    def __init__(
        self,
        models: Sequence[SDCModel],
        goals: Sequence[Array],
        radii_m: Sequence[float],
        params: ORCAParams,
        dt_s: float,
        obstacles: Sequence[Obstacle] = (),
    ) -> None:
        n = len(models)
        if n < 1 or len(goals) != n or len(radii_m) != n:
            raise InputError("goals", (n, len(goals), len(radii_m)), "need one goal and one radius per model (and at least one model)")
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise InputError("dt_s", dt_s, "must be a finite number > 0")
        ratio = max(1, round(params.replan_period_s / dt_s))
        if params.replan_period_s > 0 and abs(ratio * dt_s - params.replan_period_s) > 1e-9 * params.replan_period_s:
            raise InputError("replan_period_s", params.replan_period_s, f"must be a multiple of the control period {dt_s} s")
        self.params = params
        self.models = tuple(models)
        self._hexarotors = all(isinstance(mdl, HexarotorHover | HexarotorRigidBody) for mdl in models)
        self.ratio = ratio
        self.period_s = ratio * dt_s
        self.goal_points = np.array([point_dynamics(mdl, np.asarray(g, dtype=np.float64)).p for mdl, g in zip(models, goals, strict=True)])
        if self.goal_points.shape != (n, 3):
            raise InputError("models", self.goal_points.shape, "ORCA is 3-D: every robot's point must have 3 coordinates")
        radii = np.array(radii_m, dtype=np.float64)
        if not np.all(np.isfinite(radii) & (radii >= 0)):
            raise InputError("radii_m", radii.tolist(), "must be finite and >= 0 (m)")
        self.radii = radii
        self.max_speed = np.full(n, params.max_speed_m_s)
        self.responsibility = np.full((n, n), params.responsibility)
        np.fill_diagonal(self.responsibility, 0.0)
        for k, ob in enumerate(obstacles):
            supported = isinstance(ob, CylinderObstacle | GroundObstacle) or (isinstance(ob, SphereObstacle | BoxObstacle) and ob.dims == (3,))
            if not supported:
                raise InputError(f"obstacles[{k}]", ob.describe(), "ORCA avoids 3-D spheres, vertical cylinders, 3-D boxes and the ground")
        self.obstacles = tuple(obstacles)
        self.reset()

    def reset(self) -> None:
        """Forget the commands, the last sample seen and the timing."""
        n = len(self.models)
        self.velocities = np.zeros((n, 3))
        self.status = np.zeros(n, dtype=np.int8)
        self.updates = 0
        self.wall_s = 0.0
        self.agent_steps = 0
        self._k = -1

    def update(self, scene: Scene) -> None:
        """Compute every robot's command at an ORCA sample (once per sample); a no-op otherwise."""
        if scene.k == self._k:
            return
        self._k = scene.k
        if scene.k % self.ratio:
            return
        n = len(self.models)
        if len(scene.states) != n:
            raise ControlFailure("control_failure", f"ORCA's team has {n} robots, the scene {len(scene.states)}: every robot must be an ORCA robot")
        started = time.perf_counter()
        p = self.params
        if self._hexarotors:  # the same p and v as point_dynamics, for the whole team at once
            X = np.array(scene.states)
            positions, velocities = X[:, 0:3], hexarotor_point_velocities(X)
        else:
            positions, velocities = np.empty((n, 3)), np.empty((n, 3))
            for i, (model, x) in enumerate(zip(self.models, scene.states, strict=True)):
                point = point_dynamics(model, x)
                positions[i], velocities[i] = point.p, point.v
        preferred = preferred_velocities(positions, self.goal_points, p.max_speed_m_s, p.goal_time_constant_s)
        obstacle_centres, obstacle_radii = obstacle_anchors(self.obstacles, positions)
        dtype = np.float32 if p.precision == "float32" else np.float64
        arrays: tuple[NDArray[Any], ...] = (np.ascontiguousarray(positions), velocities, preferred, self.radii, self.max_speed, self.responsibility)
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
        self.velocities = out.astype(np.float64, copy=False)
        self.status = status
        self.updates += 1
        self.wall_s += time.perf_counter() - started
        self.agent_steps += n


class VelocityTracker:
    """The constant-gain LQR that makes the hexarotor hover model's point velocity follow v* (module docstring)."""

    def __init__(self, model: SDCModel, goal: Array, params: ORCAParams) -> None:
        if not isinstance(model, HexarotorHover):
            raise InputError("model", type(model).__name__, "ORCA's velocity tracker is designed for the hexarotor hover model")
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
        self.drag = np.array(model.params.drag_kg_per_s, dtype=np.float64)

    def __call__(self, x: Array, v_star: Array) -> tuple[Array, Array]:
        """(u, u_ff), (6,) each: the input that drives the point velocity R v1 to ``v_star`` (3,)."""
        R = rotation_zyx(x[3:6])
        v1_ref = R.T @ v_star
        u_ff = self.model.feedforward(x)
        u_ff[0:3] += R.T @ (self.drag * v1_ref)
        error = x[3:12].copy()
        error[0:3] -= self.eta_goal
        error[3:6] -= v1_ref
        return u_ff - self.gain @ error, u_ff


class ORCAController:
    """One robot of an :class:`ORCATeam` with its :class:`VelocityTracker` (a :class:`~sdreapf.control.base.Controller`)."""

    kind = "orca"
    channel_names = ("orca.lp", "orca.speed")

    def __init__(self, team: ORCATeam, index: int, goal: Array, tracker: VelocityTracker, limits: InputLimits | None = None) -> None:
        self.team = team
        self.index = index
        self.goal = np.asarray(goal, dtype=np.float64)
        self.tracker = tracker
        self.limits = limits
        self.reset()

    def reset(self) -> None:
        """Reset the team's commands (idempotent across members) and this robot's counts."""
        self.team.reset()
        self.fallbacks = 0
        self.saturated = 0
        self._seen = -1
        self._events: list[str] = []

    def step(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """Track this robot's ORCA command; fill ``orca.lp`` and ``orca.speed``."""
        team = self.team
        team.update(scene)
        j = self.index
        v_star = team.velocities[j]
        flag = int(team.status[j])
        if team.updates != self._seen:  # count each ORCA sample once
            self._seen = team.updates
            if flag:
                if not self.fallbacks:
                    self._events.append(f"first ORCA LP fallback (infeasible half-spaces) at t = {scene.t:.6g} s")
                self.fallbacks += 1
        channels[0] = flag
        channels[1] = math.sqrt(float(v_star @ v_star))
        u, u_ff = self.tracker(x, v_star)
        if self.limits is not None:
            clipped = self.limits.clip(u)
            if not np.array_equal(clipped, u):
                self.saturated += 1
            u = clipped
        return ControlOutput(u, u_ff)

    def report(self) -> ControllerReport:
        """``lp_fallbacks``, ``orca_updates``, ``saturated_samples``; the tracker's design abscissa."""
        return ControllerReport(
            kind=self.kind,
            counts={"lp_fallbacks": self.fallbacks, "orca_updates": self.team.updates, "saturated_samples": self.saturated},
            maxima={"tracker_spectral_abscissa": self.tracker.design.spectral_abscissa},
            events=tuple(self._events),
        )


def orca_team(
    models: Sequence[SDCModel],
    goals: Sequence[Array],
    radii_m: Sequence[float],
    limits: Sequence[InputLimits | None],
    params: ORCAParams,
    dt_s: float,
    *,
    obstacles: Sequence[Obstacle] = (),
) -> list[ORCAController]:
    """One :class:`ORCAController` per robot, sharing one :class:`ORCATeam` (robot i = scene robot i).

    ``goals`` are goal states (n,) of the models; ``radii_m`` the robots' protective sphere radii;
    ``limits`` one entry (or None) per robot; ``dt_s`` the control period; ``obstacles`` static
    obstacles (spheres, vertical cylinders, boxes, the ground; :func:`obstacle_anchors`), avoided
    with ``obstacle_responsibility``. Raises :class:`InputError` for
    inconsistent inputs, :class:`~sdreapf.errors.RiccatiError` if a tracker design is rejected.
    """
    if len(limits) != len(models):
        raise InputError("limits", len(limits), f"need one entry (or None) per robot: {len(models)}")
    for k, (model, goal) in enumerate(zip(models, goals, strict=False)):
        if not isinstance(model, HexarotorHover):
            raise InputError(f"models[{k}]", type(model).__name__, "ORCA's velocity tracker is designed for the hexarotor hover model")
        n, m = dimensions(model)
        g = np.asarray(goal, dtype=np.float64)
        if g.shape != (n,) or not np.all(np.isfinite(g)):
            raise InputError(f"goals[{k}]", np.asarray(goal).tolist(), f"must be {n} finite numbers (a goal state)")
        lim = limits[k]
        if lim is not None and lim.lower.shape != (m,):
            raise InputError(f"limits[{k}]", lim.lower.tolist(), f"must have {m} entries")
    team = ORCATeam(models, goals, radii_m, params, dt_s, obstacles)
    return [ORCAController(team, k, goal, VelocityTracker(model, goal, params), limits[k]) for k, (model, goal) in enumerate(zip(models, goals, strict=True))]
