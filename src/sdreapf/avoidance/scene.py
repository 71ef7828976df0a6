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
* ``nearest`` (N,), ``nearest_partner`` (N,) and ``nearest_closing`` (N,):
  :math:`\min_{j: Y_{ij}} d_{ij}` (inf when i yields to nobody), that j (-1: nobody; ties: the
  smallest j) and the closing speed of that pair (0: nobody);
* ``obstacle_surface`` (N, n_obs), ``nearest_obstacle`` (N,), ``nearest_obstacle_closing`` (N,): the
  same for static obstacles (a robot is always responsible for obstacles);
* ``pair_i``, ``pair_j``, ``pair_centre``, ``pair_surface``, ``pair_avoidance`` (P,): the measured
  pairs (i < j) and their distances, the O(N) view of the matrices (:meth:`Scene.measured_pairs`).

**Culling** (``SceneBuilder(cull_range_m=R)``, every robot one sphere): only the pairs whose
avoidance distance can be below R, or whose surface distance can be below the collision margin,
are measured: the candidates come from a KD-tree over the reference points
(:class:`scipy.spatial.cKDTree`, pairs with :math:`\|h_i - h_j\| \le r_c`,
:math:`r_c = \max(R_c, m + \rho_{max})`, with :math:`R_c = R` for centre distances and
:math:`R + \rho_{max}` for surface distances, :math:`\rho_{max}` the largest sum of two radii and
m the collision margin). Every entry of ``centre``, ``surface`` and ``avoidance`` is then exact
for the measured pairs and inf for the others (``culled`` is True, ``cull_centre_m`` holds
:math:`r_c`); ``closing`` is exact for measured pairs and 0 for the others. Whatever a pair of the
responsibility rule's range needs is measured, so a rule whose yields vanish beyond R (see
:attr:`.responsibility.ResponsibilityRule.range_m`) gives the same ``yields``, ``nearest`` and
``nearest_closing`` as the full measurement: the closing speed of a pair is always computed from
the previous sample's points (not from a previous entry that may not have been measured).

Controllers read the scene and never write it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..models.base import Array
from ..models.geometry import Shapes

DistanceKind = Literal["centre", "surface"]
BoolArray = NDArray[np.bool_]
IndexArray = NDArray[np.intp]

_EMPTY_INDEX: IndexArray = np.zeros(0, dtype=np.intp)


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
        self.culled = False
        """Only pairs within ``cull_centre_m`` (centre distance) are measured; the others are inf."""
        self.cull_range_m = math.inf
        """Avoidance distance (m) below which every pair is measured (inf: every pair, no culling)."""
        self.cull_centre_m = math.inf
        """Centre distance (m) within which pairs are measured when culled."""
        self.radius_sum = np.zeros((n, n))
        """(N, N) sum of the two robots' sphere radii (m; zeros unless ``spheres_only``)."""
        self.shapes: list[Shapes] = []
        self.states: Sequence[Array] = ()
        """Every robot's state at this sample (the loop's own arrays: read, never write)."""
        self.points = np.zeros((n, dim))
        self.centre = np.full((n, n), np.inf)
        self.surface = np.full((n, n), np.inf)
        self.yields: BoolArray = np.zeros((n, n), dtype=bool)
        self.nearest = np.full(n, np.inf)
        self._nearest_partner: IndexArray = np.full(n, -1, dtype=np.intp)
        self._partner_at = -1
        self._closest_at = -1
        self._closest: tuple[float, int, int] = (math.inf, -1, -1)
        self._closest_centre_at = -1
        self._closest_centre: tuple[float, int, int] = (math.inf, -1, -1)
        self.obstacle_surface = np.full((n, n_obs), np.inf)
        self.nearest_obstacle = np.full(n, np.inf)
        self.avoidance = self.centre if distance_kind == "centre" else self.surface
        """The distance matrix the avoidance terms use (``centre`` or ``surface``)."""
        self.pair_i: IndexArray = _EMPTY_INDEX
        """(P,) first robot of each measured pair (culled scenes; see :meth:`measured_pairs`)."""
        self.pair_j: IndexArray = _EMPTY_INDEX
        self.pair_centre: Array = np.zeros(0)
        self.pair_surface: Array = np.zeros(0)
        self.pair_avoidance: Array = self.pair_centre
        # the previous sample's buffers (swapped, not copied) and the lazily computed rates
        self._previous_points = np.zeros((n, dim))
        self._previous_centre = np.full((n, n), np.inf)
        self._previous_surface = np.full((n, n), np.inf)
        self._previous_obstacles = np.full((n, n_obs), np.inf)
        self._written: IndexArray = _EMPTY_INDEX  # flat entries of centre/surface set at this sample (culled)
        self._previous_written: IndexArray = _EMPTY_INDEX
        self._velocities = np.zeros((n, dim))
        self._closing = np.zeros((n, n))
        self._obstacle_closing = np.zeros((n, n_obs))
        self._nearest_closing = np.zeros(n)
        self._nearest_obstacle_closing = np.zeros(n)
        self._rates_at = -1
        self._closing_at = -1
        self._rows = np.arange(n)
        self._masked = np.empty((n, n))
        self._upper: tuple[IndexArray, IndexArray] | None = None

    @property
    def n_agents(self) -> int:
        """Number of robots."""
        return len(self.names)

    @property
    def nearest_partner(self) -> IndexArray:
        """(N,) index of the robot ``nearest`` measures (-1: this robot yields to nobody; ties: the smallest)."""
        if not self.culled and self._partner_at != self.k:  # dense scenes find it on demand
            self._partner_at = self.k
            self._nearest_partner[:] = np.where(np.isfinite(self.nearest), self._masked.argmin(axis=1), -1)
        return self._nearest_partner

    def measured_pairs(self) -> tuple[IndexArray, IndexArray, Array, Array]:
        """``(i, j, centre, surface)`` of the measured pairs, i < j: within range when culled, else all pairs."""
        if self.culled:
            return self.pair_i, self.pair_j, self.pair_centre, self.pair_surface
        if self._upper is None:
            i, j = np.triu_indices(self.n_agents, 1)
            self._upper = (i.astype(np.intp), j.astype(np.intp))
        i, j = self._upper
        return i, j, self.centre[i, j], self.surface[i, j]

    def closest_pair(self) -> tuple[float, int, int]:
        """``(surface distance, i, j)`` of the closest measured pair (i < j; ties: smallest i, then j); (inf, -1, -1) if none."""
        if self._closest_at != self.k:
            self._closest_at = self.k
            self._closest = self._closest_of(self.surface, self.pair_surface)
        return self._closest

    def closest_centre_pair(self) -> tuple[float, int, int]:
        """The same for the centre distance."""
        if self._closest_centre_at != self.k:
            self._closest_centre_at = self.k
            self._closest_centre = self._closest_of(self.centre, self.pair_centre)
        return self._closest_centre

    def _closest_of(self, matrix: Array, pair_values: Array) -> tuple[float, int, int]:
        if self.culled:
            if pair_values.size == 0:
                return math.inf, -1, -1
            best = float(pair_values.min())
            at = np.flatnonzero(pair_values == best)
            if at.size > 1:
                at = at[np.lexsort((self.pair_j[at], self.pair_i[at]))]
            p = int(at[0]) if at.size else int(np.argmin(pair_values))  # NaN: no entry equals the minimum
            return float(pair_values[p]), int(self.pair_i[p]), int(self.pair_j[p])
        if self.n_agents < 2:
            return math.inf, -1, -1
        flat = int(np.argmin(matrix))  # row-major: the first minimum is the i < j entry of smallest i, then j
        i, j = divmod(flat, self.n_agents)
        return float(matrix.flat[flat]), min(i, j), max(i, j)

    def _advance_buffers(self) -> None:
        """Make this sample's buffers the previous ones (a swap, no copy)."""
        self.points, self._previous_points = self._previous_points, self.points
        self.centre, self._previous_centre = self._previous_centre, self.centre
        self.surface, self._previous_surface = self._previous_surface, self.surface
        self._written, self._previous_written = self._previous_written, self._written
        self.obstacle_surface, self._previous_obstacles = self._previous_obstacles, self.obstacle_surface
        self.avoidance = self.centre if self.distance_kind == "centre" else self.surface

    def after_fused(self, samples: int, k: int, t: float, closest: Sequence[float]) -> None:
        """Take the state a fused segment left: it measured ``samples`` samples, the last one k at time t (s), with ``closest`` = [surface, i, j, centre, i, j].

        The segment wrote sample after sample into the buffers of :meth:`fused_buffers`, this
        sample's and the previous one's in turn, as :meth:`SceneBuilder.measure` swaps them.
        """
        if samples % 2 == 1:
            self._advance_buffers()
        if samples:
            self.k, self.t = k, t
            self._closest_at = self._closest_centre_at = k
            self._closest = (float(closest[0]), int(closest[1]), int(closest[2]))
            self._closest_centre = (float(closest[3]), int(closest[4]), int(closest[5]))

    def _previous_pair_distance(self, i: IndexArray, j: IndexArray) -> Array:
        """Avoidance distance of pairs (i, j) at the previous sample, from its points (same arithmetic as the matrices)."""
        d: Array = np.sqrt(_squared_norms(self._previous_points[i] - self._previous_points[j]))
        if self.distance_kind == "surface":
            d = d - self.radius_sum[i, j]
        return d

    def _rates(self) -> None:
        if self._rates_at == self.k:
            return
        self._rates_at = self.k
        if self.k == 0:
            for buffer in (self._velocities, self._obstacle_closing, self._nearest_closing, self._nearest_obstacle_closing):
                buffer.fill(0.0)
            return
        inv_dt = 1.0 / self.dt_s
        np.subtract(self.points, self._previous_points, out=self._velocities)
        self._velocities *= inv_dt
        with np.errstate(invalid="ignore"):  # inf - inf on the diagonal and for robots yielded to by none
            if self.culled:
                self._nearest_closing.fill(0.0)
                who = np.flatnonzero(self.nearest_partner >= 0)
                if who.size:
                    partner = self.nearest_partner[who]
                    self._nearest_closing[who] = (self._previous_pair_distance(who, partner) - self.nearest[who]) * inv_dt
            else:
                closing = self.closing
                # _masked (avoidance distances, inf where i does not yield) is filled by SceneBuilder.measure
                self._nearest_closing[:] = closing[self._rows, self._masked.argmin(axis=1)]
                self._nearest_closing[self.nearest == math.inf] = 0.0  # yields to nobody: no pair, no speed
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
        """(N, N) closing speeds of the avoidance distance (m/s, > 0 approaching; 0 at the first sample; culled: 0 beyond range)."""
        if self._closing_at == self.k:
            return self._closing
        self._closing_at = self.k
        if self.k == 0:
            self._closing.fill(0.0)
            return self._closing
        inv_dt = 1.0 / self.dt_s
        with np.errstate(invalid="ignore"):
            if self.culled:
                self._closing.fill(0.0)
                i, j = self.pair_i, self.pair_j
                if i.size:
                    rate = (self._previous_pair_distance(i, j) - self.pair_avoidance) * inv_dt
                    self._closing[i, j] = rate
                    self._closing[j, i] = rate
            else:
                previous = self._previous_centre if self.distance_kind == "centre" else self._previous_surface
                np.subtract(previous, self.avoidance, out=self._closing)
                np.fill_diagonal(self._closing, 0.0)
                self._closing *= inv_dt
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


def _squared_norms(diff: Array) -> Array:
    """Sum of squares over the last axis, left to right: the arithmetic of :func:`_pair_matrices` (so both agree bit for bit)."""
    acc: Array = diff[..., 0] * diff[..., 0]
    for k in range(1, diff.shape[-1]):
        acc += diff[..., k] * diff[..., k]
    return acc


def pairwise_centre(points: Array, out: Array) -> Array:
    """Distance matrix of the rows of ``points`` into ``out``, inf on the diagonal."""
    diff = points[:, None, :] - points[None, :, :]
    np.sqrt(_squared_norms(diff), out=out)
    np.fill_diagonal(out, np.inf)
    return out


def pair_centre(points: Array, i: IndexArray, j: IndexArray) -> Array:
    """Centre distances of the pairs (i, j) of rows of ``points`` (bit for bit the entries of :func:`pairwise_centre`)."""
    d: Array = np.sqrt(_squared_norms(points[i] - points[j]))
    return d
