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

from .. import accel
from ..accel import ahead_of_time, njit
from ..errors import InputError
from ..models.base import Array, Plant
from ..models.geometry import Geometry, Obstacle, Shapes, surface_distance
from .responsibility import ResponsibilityRule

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


@njit
def _pair_matrices(points: Array, radius_sum: Array, centre: Array, surface: Array, closest: Array) -> None:
    """``centre`` as :func:`pairwise_centre` and ``surface = centre - radius_sum``, in one pass (N, N).

    The same operations in the same order as the NumPy path (compiled without fast-math, hence no
    fused multiply-add): the two give the same bits, which the tests check. ``closest`` (6,)
    receives ``[surface, i, j, centre, i, j]`` of the closest pairs as :meth:`Scene.closest_pair`
    defines them (first minimum over i < j in row order; inf, -1, -1 without pairs).
    """
    n, dim = points.shape
    closest[0], closest[1], closest[2] = math.inf, -1.0, -1.0
    closest[3], closest[4], closest[5] = math.inf, -1.0, -1.0
    for i in range(n):
        centre[i, i] = math.inf
        surface[i, i] = math.inf - radius_sum[i, i]
        for j in range(i + 1, n):
            acc = (points[i, 0] - points[j, 0]) * (points[i, 0] - points[j, 0])
            for k in range(1, dim):
                acc += (points[i, k] - points[j, k]) * (points[i, k] - points[j, k])
            d = math.sqrt(acc)
            centre[i, j] = centre[j, i] = d
            s = d - radius_sum[i, j]
            surface[i, j] = s
            surface[j, i] = d - radius_sum[j, i]
            if s < closest[0] or (s != s and closest[0] == closest[0]):  # the first NaN, as argmin
                closest[0], closest[1], closest[2] = s, i, j
            if d < closest[3] or (d != d and closest[3] == closest[3]):
                closest[3], closest[4], closest[5] = d, i, j


@njit
def _masked_row_minima(avoidance: Array, mask: Array, masked: Array, nearest: Array) -> None:
    """``masked = avoidance + mask`` and ``nearest = masked.min(axis=1)`` (a NaN propagates, as in NumPy)."""
    n = avoidance.shape[0]
    for i in range(n):
        best = math.inf
        for j in range(avoidance.shape[1]):
            v = avoidance[i, j] + mask[i, j]
            masked[i, j] = v
            if v < best or v != v:  # once NaN, nothing is smaller: NaN stays
                best = v
        nearest[i] = best


# the builder's own buffers only (float64, C order): the ahead-of-time exports when installed
_pair_matrices_entry = ahead_of_time("avoidance.scene", "_pair_matrices", _pair_matrices)
_masked_row_minima_entry = ahead_of_time("avoidance.scene", "_masked_row_minima", _masked_row_minima)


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
    cull_range_m
        Avoidance distance R (m) beyond which pairs need not be measured (see the module
        docstring); inf (the default) measures every pair. Culling needs every robot to be one
        sphere and the rule to support it (:meth:`.ResponsibilityRule.assign_pairs`); otherwise
        every pair is measured (``scene.culled`` says which).
    margin_m
        Collision margin (m): pairs whose surface distance can be below it are always measured.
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
        *,
        cull_range_m: float = math.inf,
        margin_m: float = 0.0,
    ) -> None:
        if distance_kind not in ("centre", "surface"):
            raise InputError("avoidance.distance", distance_kind, "must be 'centre' or 'surface'")
        if not (cull_range_m > 0):
            raise InputError("cull_range_m", cull_range_m, "must be > 0 (m; inf: no culling)")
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
        self.scene.radius_sum = self._radius_sum
        self._mask = np.full((n, n), np.inf)
        self._closest = np.empty(6)
        self.culled = bool(math.isfinite(cull_range_m) and self.spheres_only and rule.supports_pairs and n > 1)
        """Whether this builder measures only the pairs within range (see the module docstring)."""
        if self.culled:
            rho = float(self._radius_sum.max())
            reach = cull_range_m + (rho if distance_kind == "surface" else 0.0)
            # a relative margin: the tree and the pair arithmetic may round a boundary pair differently
            self.cull_centre_m = max(reach, margin_m + rho) * (1.0 + 1e-9) + 1e-9
            self.scene.culled = True
            self.scene.cull_range_m = cull_range_m
            self.scene.cull_centre_m = self.cull_centre_m
            from scipy.spatial import cKDTree  # only culled runs need it

            self._tree = cKDTree

    def reset(self) -> None:
        """Forget what the rule assigned in an earlier run (the rates restart at zero at sample 0)."""
        self.rule.reset(self.scene.n_agents)
        sc = self.scene
        sc._rates_at = sc._closing_at = sc._partner_at = sc._closest_at = sc._closest_centre_at = -1
        if self.culled:  # a builder may serve several runs: clear what the last one left in the buffers
            for buffer in (sc.centre, sc.surface, sc._previous_centre, sc._previous_surface):
                buffer.fill(np.inf)
            sc._written = sc._previous_written = _EMPTY_INDEX
            sc.yields.fill(False)

    def measure(self, k: int, t: float, states: Sequence[Array]) -> Scene:
        """Fill and return the scene at sample k, time t (s); points may be non-finite (the loop checks)."""
        sc = self.scene
        sc._advance_buffers()
        sc.k, sc.t = k, t
        sc.states = states
        points = sc.points
        for i, plant in enumerate(self.plants):
            points[i] = plant.collision_point(states[i])
        sc.points_finite = math.isfinite(sum(points.ravel().tolist()))  # NaN or inf exactly when an entry is; cheaper than NumPy's sum here
        if not sc.points_finite:
            return sc
        if self.culled:
            self._measure_culled()
        else:
            self._measure_all(k, states)
        if self.obstacles:
            self._fill_obstacles(states)
            sc.obstacle_surface.min(axis=1, out=sc.nearest_obstacle)
        return sc

    def _measure_all(self, k: int, states: Sequence[Array]) -> None:
        sc = self.scene
        compiled = accel.AVAILABLE  # a few NumPy calls cost more than the arithmetic of a small team
        if self.spheres_only and compiled:
            best = self._closest
            _pair_matrices_entry(sc.points, self._radius_sum, sc.centre, sc.surface, best)
            sc._closest_at = sc._closest_centre_at = k
            sc._closest = best.item(0), int(best.item(1)), int(best.item(2))
            sc._closest_centre = best.item(3), int(best.item(4)), int(best.item(5))
        else:
            pairwise_centre(sc.points, sc.centre)
            if self.spheres_only:
                np.subtract(sc.centre, self._radius_sum, out=sc.surface)
            else:
                self._fill_surface(states)
        if not (self.rule.fixed and k):
            self.rule.assign(sc)
            # 0 where i yields to j, inf elsewhere: the nearest robot yielded to is one add and one min
            np.copyto(self._mask, np.where(sc.yields, 0.0, np.inf))
        # the scene's rates reuse _masked for the nearest pair
        if compiled:
            _masked_row_minima_entry(sc.avoidance, self._mask, sc._masked, sc.nearest)
        else:
            np.add(sc.avoidance, self._mask, out=sc._masked)
            sc._masked.min(axis=1, out=sc.nearest)

    def _measure_culled(self) -> None:
        sc = self.scene
        n = sc.n_agents
        found = self._tree(sc.points).query_pairs(self.cull_centre_m, output_type="ndarray")
        i = np.ascontiguousarray(found[:, 0], dtype=np.intp)
        j = np.ascontiguousarray(found[:, 1], dtype=np.intp)
        centre = pair_centre(sc.points, i, j)
        surface = centre - self._radius_sum[i, j]
        # this sample's buffers last held the sample before the previous one: clear what it wrote
        old = sc._written
        sc.centre.flat[old] = np.inf
        sc.surface.flat[old] = np.inf
        flat = np.concatenate((i * n + j, j * n + i))
        sc.centre.flat[flat] = np.concatenate((centre, centre))
        sc.surface.flat[flat] = np.concatenate((surface, surface))
        sc._written = flat
        sc.pair_i, sc.pair_j, sc.pair_centre, sc.pair_surface = i, j, centre, surface
        sc.pair_avoidance = centre if sc.distance_kind == "centre" else surface
        self.rule.assign_pairs(sc)
        # the nearest robot each one yields to, over the measured pairs (ties: the smallest j, as argmin)
        d = sc.pair_avoidance
        ij, ji = sc.yields[i, j], sc.yields[j, i]
        src = np.concatenate((i[ij], j[ji]))
        sc.nearest.fill(np.inf)
        sc._nearest_partner.fill(-1)
        if src.size:
            dst = np.concatenate((j[ij], i[ji]))
            dd = np.concatenate((d[ij], d[ji]))
            order = np.lexsort((dst, dd, src))
            s = src[order]
            first = np.ones(s.size, dtype=bool)
            first[1:] = s[1:] != s[:-1]
            chosen = order[first]
            sc.nearest[src[chosen]] = dd[chosen]
            sc._nearest_partner[src[chosen]] = dst[chosen]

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
