r"""The scene: what every controller may read about the world at one sample.

At sample :math:`k` the loop measures, in preallocated buffers (filled in place every sample):

* ``states``: each robot's full state :math:`x_i` (the loop's arrays, read-only; for controllers
  that need exact velocities or a team-wide decision, such as a centralized safety filter);
* ``points`` (N, dim): each robot's reference point :math:`h_i(x_i)` (m), ``goal_points`` (N, dim);
* ``velocities`` (N, dim): their backward-difference velocities :math:`(h_i^k - h_i^{k-1})/\Delta t`
  (m/s; zero at the first sample);
* ``centre`` (N, N): :math:`\|h_i - h_j\|` (m), ``surface`` (N, N): the surface distance between the
  robots' nearest shapes (m, negative on overlap, see :mod:`sdreapf.models.geometry`); both inf on
  the diagonal;
* ``avoidance`` (N, N): the distance the avoidance terms use, ``centre`` (the paper's d) or
  ``surface`` as the scenario says; ``closing`` (N, N): its closing speed
  :math:`-(d^k - d^{k-1})/\Delta t` (m/s, positive while approaching; zero at the first sample);
* ``yields`` (N, N) bool: :math:`Y_{ij}` = robot i carries the avoidance term for robot j, set by the
  responsibility rule (:mod:`.responsibility`);
* ``nearest`` (N,) and ``nearest_closing`` (N,): :math:`\min_{j: Y_{ij}} d_{ij}` (inf when i yields
  to nobody) and the closing speed of that pair;
* ``obstacle_surface`` (N, n_obs), ``nearest_obstacle`` (N,), ``nearest_obstacle_closing`` (N,): the
  same for static obstacles (a robot is always responsible for obstacles).

Controllers read the scene and never write it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..models.base import Array, Plant
from ..models.geometry import Geometry, Obstacle, Shapes, surface_distance
from .responsibility import ResponsibilityRule

DistanceKind = Literal["centre", "surface"]
BoolArray = NDArray[np.bool_]


class Scene:
    """Per-sample measurements shared by all controllers (see the module docstring).

    Distances are filled at every sample; the rates (``velocities``, ``closing``,
    ``nearest_closing``, ``obstacle_closing``, ``nearest_obstacle_closing``) are computed the first
    time a controller reads them at a sample, so runs that never use them never pay for them.
    """

    def __init__(self, names: Sequence[str], obstacle_names: Sequence[str], dt_s: float, goal_points: Array, distance_kind: DistanceKind) -> None:
        n, dim = goal_points.shape
        n_obs = len(obstacle_names)
        self.names = tuple(names)
        self.obstacle_names = tuple(obstacle_names)
        self.dt_s = dt_s
        self.distance_kind: DistanceKind = distance_kind
        self.goal_points = np.array(goal_points, dtype=np.float64)
        self.t = 0.0
        self.k = 0
        self.spheres_only = False
        """Every robot is one sphere at its reference point (surface = centre - radii)."""
        self.points_finite = True
        """All reference points finite at this sample (else nothing else was measured)."""
        self.shapes: list[Shapes] = []
        self.states: Sequence[Array] = ()
        """Every robot's state at this sample (the loop's own arrays: read, never write)."""
        self.points = np.zeros((n, dim))
        self.centre = np.full((n, n), np.inf)
        self.surface = np.full((n, n), np.inf)
        self.yields: BoolArray = np.zeros((n, n), dtype=bool)
        self.nearest = np.full(n, np.inf)
        self.obstacle_surface = np.full((n, n_obs), np.inf)
        self.nearest_obstacle = np.full(n, np.inf)
        self.avoidance = self.centre if distance_kind == "centre" else self.surface
        """The distance matrix the avoidance terms use (``centre`` or ``surface``)."""
        # the previous sample's buffers (swapped, not copied) and the lazily computed rates
        self._previous_points = np.zeros((n, dim))
        self._previous_centre = np.full((n, n), np.inf)
        self._previous_surface = np.full((n, n), np.inf)
        self._previous_obstacles = np.full((n, n_obs), np.inf)
        self._velocities = np.zeros((n, dim))
        self._closing = np.zeros((n, n))
        self._obstacle_closing = np.zeros((n, n_obs))
        self._nearest_closing = np.zeros(n)
        self._nearest_obstacle_closing = np.zeros(n)
        self._rates_at = -1
        self._rows = np.arange(n)
        self._masked = np.empty((n, n))

    @property
    def n_agents(self) -> int:
        """Number of robots."""
        return len(self.names)

    def _advance_buffers(self) -> None:
        """Make this sample's buffers the previous ones (a swap, no copy)."""
        self.points, self._previous_points = self._previous_points, self.points
        self.centre, self._previous_centre = self._previous_centre, self.centre
        self.surface, self._previous_surface = self._previous_surface, self.surface
        self.obstacle_surface, self._previous_obstacles = self._previous_obstacles, self.obstacle_surface
        self.avoidance = self.centre if self.distance_kind == "centre" else self.surface

    def _rates(self) -> None:
        if self._rates_at == self.k:
            return
        self._rates_at = self.k
        if self.k == 0:
            for buffer in (self._velocities, self._closing, self._obstacle_closing, self._nearest_closing, self._nearest_obstacle_closing):
                buffer.fill(0.0)
            return
        inv_dt = 1.0 / self.dt_s
        np.subtract(self.points, self._previous_points, out=self._velocities)
        self._velocities *= inv_dt
        previous = self._previous_centre if self.distance_kind == "centre" else self._previous_surface
        with np.errstate(invalid="ignore"):  # inf - inf on the diagonal and for robots yielded to by none
            np.subtract(previous, self.avoidance, out=self._closing)
            np.fill_diagonal(self._closing, 0.0)
            self._closing *= inv_dt
            # _masked (avoidance distances, inf where i does not yield) is filled by SceneBuilder.measure
            self._nearest_closing[:] = self._closing[self._rows, self._masked.argmin(axis=1)]
            if self.obstacle_names:
                np.subtract(self._previous_obstacles, self.obstacle_surface, out=self._obstacle_closing)
                self._obstacle_closing *= inv_dt
                self._nearest_obstacle_closing[:] = self._obstacle_closing[self._rows, self.obstacle_surface.argmin(axis=1)]

    @property
    def velocities(self) -> Array:
        """(N, dim) backward-difference velocities of the reference points (m/s; 0 at the first sample)."""
        self._rates()
        return self._velocities

    @property
    def closing(self) -> Array:
        """(N, N) closing speeds of the avoidance distance (m/s, > 0 approaching; 0 at the first sample)."""
        self._rates()
        return self._closing

    @property
    def nearest_closing(self) -> Array:
        """(N,) closing speed of each robot's nearest robot it yields to (m/s)."""
        self._rates()
        return self._nearest_closing

    @property
    def obstacle_closing(self) -> Array:
        """(N, n_obs) closing speeds to the obstacles (m/s)."""
        self._rates()
        return self._obstacle_closing

    @property
    def nearest_obstacle_closing(self) -> Array:
        """(N,) closing speed to each robot's nearest obstacle (m/s)."""
        self._rates()
        return self._nearest_obstacle_closing


def pairwise_centre(points: Array, out: Array) -> Array:
    """Distance matrix of the rows of ``points`` into ``out``, inf on the diagonal."""
    diff = points[:, None, :] - points[None, :, :]
    np.sqrt(np.einsum("ijk,ijk->ij", diff, diff), out=out)
    np.fill_diagonal(out, np.inf)
    return out


class SceneBuilder:
    """Fills a :class:`Scene` from the robots' states, sample after sample.

    Parameters
    ----------
    names, plants, geometries
        Per robot: name, the plant (its ``collision_point`` is the reference point), its shapes.
    goal_points
        (N, dim) reference points of the goals.
    obstacles
        Static obstacles.
    rule
        The responsibility rule that fills ``yields``.
    distance_kind
        What the avoidance terms measure: ``"centre"`` (the paper) or ``"surface"``.
    dt_s
        Sample period (s), for the backward differences.
    """

    def __init__(
        self,
        names: Sequence[str],
        plants: Sequence[Plant],
        geometries: Sequence[Geometry],
        goal_points: Array,
        obstacles: Sequence[Obstacle],
        rule: ResponsibilityRule,
        distance_kind: DistanceKind,
        dt_s: float,
    ) -> None:
        if distance_kind not in ("centre", "surface"):
            raise InputError("avoidance.distance", distance_kind, "must be 'centre' or 'surface'")
        n, dim = goal_points.shape
        for ob in obstacles:
            if dim not in ob.dims:
                raise InputError(f"obstacles.{ob.name}", type(ob).__name__, f"is not defined for {dim}-D robots")
        self.plants = list(plants)
        self.geometries = list(geometries)
        self.obstacles = list(obstacles)
        self.rule = rule
        sphere_radii = [g.sphere_radius() for g in geometries]
        self.spheres_only = all(r is not None for r in sphere_radii)
        radii = np.array(sphere_radii, dtype=np.float64) if self.spheres_only else np.zeros(n)
        self._radius_sum = radii[:, None] + radii[None, :]
        self.scene = Scene(names, [ob.name for ob in obstacles], dt_s, goal_points, distance_kind)
        self.scene.spheres_only = self.spheres_only
        self._mask = np.full((n, n), np.inf)

    def reset(self) -> None:
        """Forget what the rule assigned in an earlier run (the rates restart at zero at sample 0)."""
        self.rule.reset(self.scene.n_agents)

    def measure(self, k: int, t: float, states: Sequence[Array]) -> Scene:
        """Fill and return the scene at sample k, time t (s); points may be non-finite (the loop checks)."""
        sc = self.scene
        sc._advance_buffers()
        sc.k, sc.t = k, t
        sc.states = states
        points = sc.points
        for i, plant in enumerate(self.plants):
            points[i] = plant.collision_point(states[i])
        sc.points_finite = math.isfinite(points.sum())
        if not sc.points_finite:
            return sc
        pairwise_centre(points, sc.centre)
        if self.spheres_only:
            np.subtract(sc.centre, self._radius_sum, out=sc.surface)
        else:
            self._fill_surface(states)
        if self.obstacles:
            self._fill_obstacles(states)
        if not (self.rule.fixed and k):
            self.rule.assign(sc)
            # 0 where i yields to j, inf elsewhere: the nearest robot yielded to is one add and one min
            np.copyto(self._mask, np.where(sc.yields, 0.0, np.inf))
        np.add(sc.avoidance, self._mask, out=sc._masked)  # the scene's rates reuse it for the nearest pair
        sc._masked.min(axis=1, out=sc.nearest)
        if self.obstacles:
            sc.obstacle_surface.min(axis=1, out=sc.nearest_obstacle)
        return sc

    def _fill_surface(self, states: Sequence[Array]) -> None:
        sc = self.scene
        shapes = [g.shapes(states[i], sc.points[i]) for i, g in enumerate(self.geometries)]
        sc.shapes = shapes
        n = len(shapes)
        for i in range(n):
            for j in range(i + 1, n):
                sc.surface[i, j] = sc.surface[j, i] = surface_distance(shapes[i], shapes[j])

    def _fill_obstacles(self, states: Sequence[Array]) -> None:
        sc = self.scene
        shapes = sc.shapes if not self.spheres_only else [g.shapes(states[i], sc.points[i]) for i, g in enumerate(self.geometries)]
        for i, s in enumerate(shapes):
            for o, ob in enumerate(self.obstacles):
                sc.obstacle_surface[i, o] = ob.distance_to(s)
