"""Measuring the scene at each sample: :class:`SceneBuilder` fills a :class:`~.scene.Scene` (with culling), and its two kernels.

The builder owns the scene it fills; everything the controllers read is described in :mod:`.scene`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .. import accel
from ..accel import ahead_of_time, njit
from ..errors import InputError
from ..models.base import Array, Plant
from ..models.geometry import Geometry, Obstacle, surface_distance
from .responsibility import ResponsibilityRule
from .scene import _EMPTY_INDEX, DistanceKind, Scene, pair_centre, pairwise_centre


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
_pair_matrices_entry = ahead_of_time("avoidance.measure", "_pair_matrices", _pair_matrices)
_masked_row_minima_entry = ahead_of_time("avoidance.measure", "_masked_row_minima", _masked_row_minima)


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

    def fused_buffers(self) -> tuple[Array, ...]:
        """The buffers a fused segment of the team loop fills in place (:mod:`sdreapf.sim.segment`), in its argument order.

        The scene's ``points, centre, surface`` of this sample and of the previous one (the
        segment writes them in turn, as :meth:`measure` swaps them; :meth:`Scene.after_fused`),
        the sums of radii, the yield mask (0 where i yields to j, inf elsewhere), the masked
        avoidance distances, ``nearest``, its closing speed, ``nearest_obstacle`` and its closing speed.
        """
        sc = self.scene
        return (
            sc.points,
            sc.centre,
            sc.surface,
            sc._previous_points,
            sc._previous_centre,
            sc._previous_surface,
            self._radius_sum,
            self._mask,
            sc._masked,
            sc.nearest,
            sc._nearest_closing,
            sc.nearest_obstacle,
            sc._nearest_obstacle_closing,
        )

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
            surface, i, j, centre, ci, cj = best.tolist()  # one conversion of the six
            sc._closest, sc._closest_centre = (surface, int(i), int(j)), (centre, int(ci), int(cj))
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
