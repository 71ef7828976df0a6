r"""One ORCA step in 3-D: the velocity half-spaces and the linear programs of RVO2-3D ``src/Agent.cc``.

For robot A at :math:`p_A` with velocity :math:`v_A` and each neighbour B (the ``max_neighbors``
nearest whose centres are closer than ``neighbor_dist``, ascending: the incremental LP depends on
the order; static spheres come first, then robots), with :math:`p = p_B - p_A`,
:math:`v = v_A - v_B`, :math:`r = r_A + r_B`, :math:`\tau` the time horizon and :math:`\Delta t`
the ORCA period:

* **no overlap**, :math:`|p| > r`, :math:`w = v - p/\tau`: if :math:`w\cdot p < 0` and
  :math:`(w\cdot p)^2 > r^2|w|^2` the closest boundary point of the truncated velocity obstacle is on
  the cut-off sphere: :math:`n = w/|w|`, :math:`u = (r/\tau - |w|)\,n`; otherwise it is on the
  cone, :math:`t = (b + \sqrt{b^2 - a c})/a` with :math:`a = |p|^2`, :math:`b = p\cdot v`,
  :math:`c = |v|^2 - |p\times v|^2/(|p|^2 - r^2)`, :math:`w' = v - t p`, :math:`n = w'/|w'|`,
  :math:`u = (r t - |w'|)\,n`;
* **overlap**, :math:`|p| \le r`: the same cut-off construction with :math:`1/\Delta t` in place of
  :math:`1/\tau` (leave the overlap within one period);
* the half-space :math:`\{v' : n\cdot(v' - q) \ge 0\}` through :math:`q = v_A + \rho\,u`, with the
  pair's responsibility :math:`\rho` (0.5 reciprocal; 1 for a static sphere, a zero-velocity
  neighbour the robot avoids alone).

**Exactly head-on** (:math:`w' = 0`: the relative velocity on the cone's axis) the reference
divides by zero and its half-space is NaN, which every comparison ignores: RVO2-3D then drives the
pair into each other. ``head_on = 0`` reproduces that (the half-space is left out);
``head_on = 1`` (the default of :class:`~sdreapf.control.orca.ORCAParams`) takes the axis'
"keep right" perpendicular :math:`n = p\times e_z/|p\times e_z|` (:math:`p\times e_x` for a vertical
axis), :math:`u = r t\, n`, whenever :math:`|w'| \le 10^{-6} r t`: both robots of the pair turn to
their own right.

**LP** (velocity closest to the preferred one, in the ball :math:`|v'| \le v_{max}`):
``_lp3`` adds the half-spaces one by one, re-solving on a plane (``_lp2``) and a line (``_lp1``)
when the current optimum violates the new one. If a plane is infeasible, ``_lp4`` keeps the
half-spaces so far and minimises the largest violation over the rest (the 4-D fallback: velocity
plus violation), status 1. Constants and the order of operations are the reference's, so that
:func:`team_velocities_reference` run on float32 arrays reproduces RVO2-3D's float arithmetic.

Two implementations of the same code:

* :func:`team_velocities_reference`: plain Python on 3-tuples; the arithmetic follows the arrays'
  dtype (float32 arrays give float32 arithmetic, NumPy >= 2 keeps Python scalars weak). About 1 ms
  per agent-step: the reference and the float32 parity path of the tests;
* :func:`team_velocities`: the same functions compiled by numba (:mod:`sdreapf.accel`; float64),
  falling back to the reference when numba is absent. The compiled copies are made from the same
  code objects with their helper names bound to the compiled helpers (``_compile``).

Shapes: ``positions``, ``velocities``, ``preferred`` (N, 3) (m, m/s); ``radii``, ``max_speed``
(N,) (m, m/s); ``responsibility`` (N, N), entry (i, j) robot i's share of pair (i, j);
``neighbors`` (N, K) int indices (-1 pads) from :func:`neighbor_table`; ``obstacle_centres`` (N, M, 3)
(each robot's own view of the M static obstacles: a sphere's centre, or the point of another shape
that stands in for it, see :func:`sdreapf.control.orca.obstacle_anchors`), ``obstacle_radii`` (M,). Outputs: new velocities (N, 3), status (N,) int8
(0 feasible, 1 fallback).
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from .. import accel

Array = NDArray[Any]
Vec = tuple[Any, Any, Any]

EPSILON = float(np.float32(1e-5))
"""RVO2-3D's ``RVO3D_EPSILON`` (a float32 1e-5): parallelism and zero-length tests."""

HEAD_ON_TOL = 1e-6
"""|w'| below this fraction of the leg distance r t counts as exactly head-on (``head_on = 1``)."""

KD_TREE_ABOVE = 100
"""Above this many robots :func:`neighbor_table` uses scipy's cKDTree instead of all pairs."""


def _dot(a: Vec, b: Vec) -> Any:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale(s: Any, a: Vec) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def _div(a: Vec, s: Any) -> Vec:
    inv = 1.0 / s  # the reference divides by multiplying with the reciprocal
    return (a[0] * inv, a[1] * inv, a[2] * inv)


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _normalize(a: Vec) -> Vec:
    return _div(a, np.sqrt(_dot(a, a)))


def _row(planes: Array, i: int) -> tuple[Vec, Vec]:
    """(point, normal) of half-space i of a (K, 6) table."""
    return (planes[i, 0], planes[i, 1], planes[i, 2]), (planes[i, 3], planes[i, 4], planes[i, 5])


def _set_row(planes: Array, i: int, point: Vec, normal: Vec) -> None:
    planes[i, 0], planes[i, 1], planes[i, 2] = point
    planes[i, 3], planes[i, 4], planes[i, 5] = normal


def _lp1(planes: Array, plane_no: int, line_point: Vec, line_dir: Vec, radius: Any, opt: Vec, direction_opt: bool) -> tuple[bool, Vec]:
    """Best point on a line within the ball and the half-spaces 0..plane_no-1; (False, _) if none."""
    dot_product = _dot(line_point, line_dir)
    discriminant = dot_product * dot_product + radius * radius - _dot(line_point, line_point)
    if discriminant < 0.0:  # the ball excludes the whole line
        return False, line_point
    sqrt_discriminant = np.sqrt(discriminant)
    t_left = -dot_product - sqrt_discriminant
    t_right = -dot_product + sqrt_discriminant
    for i in range(plane_no):
        point, normal = _row(planes, i)
        numerator = _dot(_sub(point, line_point), normal)
        denominator = _dot(line_dir, normal)
        if denominator * denominator <= EPSILON:  # line (almost) parallel to plane i
            if numerator > 0.0:
                return False, line_point
            continue
        t = numerator / denominator
        if denominator >= 0.0:
            t_left = max(t_left, t)
        else:
            t_right = min(t_right, t)
        if t_left > t_right:
            return False, line_point
    if direction_opt:
        t = t_right if _dot(opt, line_dir) > 0.0 else t_left
    else:
        t = _dot(line_dir, _sub(opt, line_point))
        if t < t_left:
            t = t_left
        elif t > t_right:
            t = t_right
    return True, _add(line_point, _scale(t, line_dir))


def _lp2(planes: Array, plane_no: int, radius: Any, opt: Vec, direction_opt: bool) -> tuple[bool, Vec]:
    """Best point on plane plane_no within the ball and the half-spaces before it."""
    point_no, normal_no = _row(planes, plane_no)
    plane_dist = _dot(point_no, normal_no)
    plane_dist_sq = plane_dist * plane_dist
    radius_sq = radius * radius
    if plane_dist_sq > radius_sq:  # the ball excludes the whole plane
        return False, opt
    plane_radius_sq = radius_sq - plane_dist_sq
    plane_centre = _scale(plane_dist, normal_no)
    if direction_opt:
        plane_opt = _sub(opt, _scale(_dot(opt, normal_no), normal_no))
        plane_opt_sq = _dot(plane_opt, plane_opt)
        if plane_opt_sq <= EPSILON:
            result = plane_centre
        else:
            result = _add(plane_centre, _scale(np.sqrt(plane_radius_sq / plane_opt_sq), plane_opt))
    else:
        result = _add(opt, _scale(_dot(_sub(point_no, opt), normal_no), normal_no))
        if _dot(result, result) > radius_sq:  # outside the plane's disc: onto its circle
            plane_result = _sub(result, plane_centre)
            plane_result_sq = _dot(plane_result, plane_result)
            result = _add(plane_centre, _scale(np.sqrt(plane_radius_sq / plane_result_sq), plane_result))
    for i in range(plane_no):
        point, normal = _row(planes, i)
        if _dot(normal, _sub(point, result)) > 0.0:
            cross_product = _cross(normal, normal_no)
            if _dot(cross_product, cross_product) <= EPSILON:  # parallel: plane i excludes plane plane_no
                return False, result
            line_dir = _normalize(cross_product)
            line_normal = _cross(line_dir, normal_no)
            along = _dot(_sub(point, point_no), normal) / _dot(line_normal, normal)
            line_point = _add(point_no, _scale(along, line_normal))
            ok, result = _lp1(planes, i, line_point, line_dir, radius, opt, direction_opt)
            if not ok:
                return False, result
    return True, result


def _lp3(planes: Array, n_planes: int, radius: Any, opt: Vec, direction_opt: bool) -> tuple[int, Vec]:
    """Best velocity in the ball and half-spaces 0..n_planes-1: (n_planes, v) or (first failing plane, v so far)."""
    if direction_opt:  # opt is a unit direction here
        result = _scale(radius, opt)
    elif _dot(opt, opt) > radius * radius:
        result = _scale(radius, _normalize(opt))
    else:
        result = opt
    for i in range(n_planes):
        point, normal = _row(planes, i)
        if _dot(normal, _sub(point, result)) > 0.0:
            ok, candidate = _lp2(planes, i, radius, opt, direction_opt)
            if not ok:
                return i, result
            result = candidate
    return n_planes, result


def _lp4(planes: Array, n_planes: int, begin: int, radius: Any, result: Vec, proj: Array) -> Vec:
    """The fallback: from plane ``begin`` on, the velocity of least largest violation (``proj`` is scratch, (K, 6))."""
    distance = 0.0 * radius
    for i in range(begin, n_planes):
        point_i, normal_i = _row(planes, i)
        if _dot(normal_i, _sub(point_i, result)) > distance:
            n_proj = 0
            for j in range(i):
                point_j, normal_j = _row(planes, j)
                cross_product = _cross(normal_j, normal_i)
                if _dot(cross_product, cross_product) <= EPSILON:  # parallel planes
                    if _dot(normal_i, normal_j) > 0.0:
                        continue  # same direction: nothing to trade
                    point = _scale(0.5, _add(point_i, point_j))
                else:
                    line_normal = _cross(cross_product, normal_i)
                    along = _dot(_sub(point_j, point_i), normal_j) / _dot(line_normal, normal_j)
                    point = _add(point_i, _scale(along, line_normal))
                _set_row(proj, n_proj, point, _normalize(_sub(normal_j, normal_i)))
                n_proj += 1
            fail, candidate = _lp3(proj, n_proj, radius, normal_i, True)
            if fail >= n_proj:  # else rounding: keep the current result (as the reference)
                result = candidate
            distance = _dot(normal_i, _sub(point_i, result))
    return result


def _half_space(p: Vec, v: Vec, combined: Any, inv_horizon: Any, inv_step: Any, head_on: int) -> tuple[bool, Vec, Vec]:
    """(ok, n, u) for relative position p, relative velocity v; ok False for a head-on pair the reference ignores."""
    dist_sq = _dot(p, p)
    combined_sq = combined * combined
    if dist_sq > combined_sq:
        w = _sub(v, _scale(inv_horizon, p))
        w_length_sq = _dot(w, w)
        dot_product = _dot(w, p)
        if dot_product < 0.0 and dot_product * dot_product > combined_sq * w_length_sq:  # cut-off sphere
            w_length = np.sqrt(w_length_sq)
            unit_w = _div(w, w_length)
            return True, unit_w, _scale(combined * inv_horizon - w_length, unit_w)
        a = dist_sq  # cone leg
        b = _dot(p, v)
        pv = _cross(p, v)
        c = _dot(v, v) - _dot(pv, pv) / (dist_sq - combined_sq)
        t = (b + np.sqrt(b * b - a * c)) / a
        ww = _sub(v, _scale(t, p))
        ww_length = np.sqrt(_dot(ww, ww))
        leg = combined * t
        if head_on == 1 and ww_length <= HEAD_ON_TOL * leg:
            side = _cross(p, (0.0, 0.0, 1.0))
            if _dot(side, side) <= EPSILON * dist_sq:  # vertical axis
                side = _cross(p, (1.0, 0.0, 0.0))
            unit_side = _normalize(side)
            return True, unit_side, _scale(leg, unit_side)
        if ww_length == 0.0:
            return False, ww, ww
        unit_ww = _div(ww, ww_length)
        return True, unit_ww, _scale(leg - ww_length, unit_ww)
    w = _sub(v, _scale(inv_step, p))  # overlap: leave it within one period
    w_length = np.sqrt(_dot(w, w))
    unit_w = _div(w, w_length)
    return True, unit_w, _scale(combined * inv_step - w_length, unit_w)


def _agent_velocity(
    i: int,
    positions: Array,
    velocities: Array,
    preferred: Array,
    radii: Array,
    max_speed: Array,
    responsibility: Array,
    neighbors: Array,
    obstacle_centres: Array,
    obstacle_radii: Array,
    obstacle_responsibility: float,
    neighbor_dist: float,
    inv_horizon: Any,
    inv_step: Any,
    head_on: int,
    planes: Array,
    proj: Array,
) -> tuple[Vec, int]:
    """New velocity of robot i and its LP status (0 feasible, 1 fallback)."""
    p_a = (positions[i, 0], positions[i, 1], positions[i, 2])
    v_a = (velocities[i, 0], velocities[i, 1], velocities[i, 2])
    r_a = radii[i]
    n_planes = 0
    for k in range(obstacle_radii.shape[0]):
        c = (obstacle_centres[i, k, 0], obstacle_centres[i, k, 1], obstacle_centres[i, k, 2])
        p = _sub(c, p_a)
        reach = neighbor_dist + obstacle_radii[k]
        if _dot(p, p) >= reach * reach:
            continue
        ok, normal, u = _half_space(p, v_a, r_a + obstacle_radii[k], inv_horizon, inv_step, head_on)
        if ok:
            _set_row(planes, n_planes, _add(v_a, _scale(obstacle_responsibility, u)), normal)
            n_planes += 1
    for k in range(neighbors.shape[1]):
        j = neighbors[i, k]
        if j < 0:
            break
        p = _sub((positions[j, 0], positions[j, 1], positions[j, 2]), p_a)
        v = _sub(v_a, (velocities[j, 0], velocities[j, 1], velocities[j, 2]))
        ok, normal, u = _half_space(p, v, r_a + radii[j], inv_horizon, inv_step, head_on)
        if ok:
            _set_row(planes, n_planes, _add(v_a, _scale(responsibility[i, j], u)), normal)
            n_planes += 1
    opt = (preferred[i, 0], preferred[i, 1], preferred[i, 2])
    fail, result = _lp3(planes, n_planes, max_speed[i], opt, False)
    if fail < n_planes:
        return _lp4(planes, n_planes, fail, max_speed[i], result, proj), 1
    return result, 0


def _team(
    positions: Array,
    velocities: Array,
    preferred: Array,
    radii: Array,
    max_speed: Array,
    responsibility: Array,
    neighbors: Array,
    obstacle_centres: Array,
    obstacle_radii: Array,
    obstacle_responsibility: float,
    neighbor_dist: float,
    time_horizon: float,
    time_step: float,
    head_on: int,
    out: Array,
    status: Array,
) -> None:
    """Every robot's new velocity from the same sample (synchronous), into ``out`` and ``status``."""
    inv_horizon = 1.0 / time_horizon  # in the scalars' precision (float32 in the parity mode), as the reference
    inv_step = 1.0 / time_step
    size = neighbors.shape[1] + obstacle_radii.shape[0]
    planes = np.empty((size, 6), dtype=positions.dtype)
    proj = np.empty((size, 6), dtype=positions.dtype)
    for i in range(positions.shape[0]):
        result, flag = _agent_velocity(
            i, positions, velocities, preferred, radii, max_speed, responsibility, neighbors, obstacle_centres, obstacle_radii,
            obstacle_responsibility, neighbor_dist, inv_horizon, inv_step, head_on, planes, proj,
        )  # fmt: skip
        out[i, 0], out[i, 1], out[i, 2] = result
        status[i] = flag


def _knn(positions: Array, neighbor_dist: float, out: Array) -> None:
    """All-pairs neighbour table: per row the K nearest with centre distance < neighbor_dist, ascending, -1 pads.

    The reference's insertion rule (strictly closer displaces; ties keep index order).
    """
    n, k_max = out.shape
    dist = np.empty(k_max, dtype=positions.dtype)
    range0 = neighbor_dist * neighbor_dist
    for i in range(n):
        count = 0
        range_sq = range0
        for j in range(n):
            if j == i:
                continue
            dx = positions[i, 0] - positions[j, 0]
            dy = positions[i, 1] - positions[j, 1]
            dz = positions[i, 2] - positions[j, 2]
            d = dx * dx + dy * dy + dz * dz
            if d < range_sq:
                if count < k_max:
                    count += 1
                slot = count - 1
                while slot != 0 and d < dist[slot - 1]:
                    dist[slot] = dist[slot - 1]
                    out[i, slot] = out[i, slot - 1]
                    slot -= 1
                dist[slot] = d
                out[i, slot] = j
                if count == k_max:
                    range_sq = dist[count - 1]
        for slot in range(count, k_max):
            out[i, slot] = -1


_HELPERS = "_dot _add _sub _scale _div _cross _normalize _row _set_row _lp1 _lp2 _lp3 _lp4 _half_space _agent_velocity".split()


def _compile() -> tuple[Callable[..., None], Callable[..., None]] | None:
    """Compiled (numba) copies of ``_team`` and ``_knn`` whose helper names resolve to compiled copies; None without numba."""
    if not accel.AVAILABLE:
        return None
    namespace = dict(globals())
    for name in (*_HELPERS, "_team", "_knn"):
        fn = cast(types.FunctionType, globals()[name])
        clone = types.FunctionType(fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__)
        clone.__qualname__ = fn.__qualname__
        namespace[name] = accel.njit(clone)  # compiled lazily: by then every helper name is bound
    return namespace["_team"], namespace["_knn"]


_COMPILED = _compile()
_ENTRIES = None if _COMPILED is None else tuple(accel.ahead_of_time("control.orca_lp", n, k) for n, k in zip(("_team", "_knn"), _COMPILED, strict=True))
"""What Python calls on the compiled path: the ahead-of-time exports of ``_team`` and ``_knn`` when the
extension has them (they do not check their arguments: every array is passed C-contiguous with the
declared dtype), else the just-in-time kernels."""


def neighbor_table(positions: Array, neighbor_dist: float, max_neighbors: int, *, compiled: bool = True) -> Array:
    """(N, max_neighbors) int64: each robot's nearest robots closer than neighbor_dist (centres), ascending, -1 pads.

    All pairs up to :data:`KD_TREE_ABOVE` robots (the reference's insertion rule), scipy's cKDTree above.
    """
    n = positions.shape[0]
    out = np.full((n, max_neighbors), -1, dtype=np.int64)
    if max_neighbors == 0 or n < 2:
        return out
    if n > KD_TREE_ABOVE:
        from scipy.spatial import cKDTree

        k = min(max_neighbors + 1, n)
        dist, idx = cKDTree(positions).query(positions, k=k, distance_upper_bound=neighbor_dist)
        for i in range(n):
            row = [int(j) for d, j in zip(dist[i], idx[i], strict=True) if j != i and j < n and d < neighbor_dist]
            out[i, : min(len(row), max_neighbors)] = row[:max_neighbors]
        return out
    if compiled and _ENTRIES is not None and positions.dtype == np.float64:
        _ENTRIES[1](accel.float64_c(positions), float(neighbor_dist), out)
    else:
        _knn(positions, positions.dtype.type(neighbor_dist), out)
    return out


def team_velocities(
    positions: Array,
    velocities: Array,
    preferred: Array,
    radii: Array,
    max_speed: Array,
    responsibility: Array,
    *,
    neighbor_dist: float,
    max_neighbors: int,
    time_horizon: float,
    time_step: float,
    obstacle_centres: Array | None = None,
    obstacle_radii: Array | None = None,
    obstacle_responsibility: float = 1.0,
    head_on: int = 1,
    compiled: bool = True,
) -> tuple[Array, Array]:
    """One synchronous ORCA step of the team: (new velocities (N, 3), status (N,) int8); see the module docstring.

    float64 arrays run the compiled kernel when numba is available and ``compiled``; any other
    case (or float32 arrays, the parity mode) runs :func:`team_velocities_reference`'s Python code
    in the arrays' precision.
    """
    dtype = positions.dtype
    if obstacle_centres is None or obstacle_radii is None:
        obstacle_centres, obstacle_radii = np.zeros((positions.shape[0], 0, 3), dtype=dtype), np.zeros(0, dtype=dtype)
    neighbors = neighbor_table(positions, neighbor_dist, max_neighbors, compiled=compiled)
    out = np.empty(positions.shape, dtype=dtype)
    status = np.zeros(positions.shape[0], dtype=np.int8)
    if compiled and _ENTRIES is not None and dtype == np.float64:
        c = accel.float64_c
        _ENTRIES[0](
            c(positions), c(velocities), c(preferred), c(radii), c(max_speed), c(responsibility), neighbors, c(obstacle_centres), c(obstacle_radii),
            float(obstacle_responsibility), float(neighbor_dist), float(time_horizon), float(time_step), int(head_on), out, status,
        )  # fmt: skip
    else:
        scalar = dtype.type
        _team(
            positions, velocities, preferred, radii, max_speed, responsibility, neighbors, obstacle_centres, obstacle_radii,
            scalar(obstacle_responsibility), scalar(neighbor_dist), scalar(time_horizon), scalar(time_step), int(head_on), out, status,
        )  # fmt: skip
    return out, status


def team_velocities_reference(
    positions: Array,
    velocities: Array,
    preferred: Array,
    radii: Array,
    max_speed: Array,
    responsibility: Array,
    **options: Any,
) -> tuple[Array, Array]:
    """:func:`team_velocities` on the uncompiled Python code (float32 arrays: float32 arithmetic, as RVO2-3D)."""
    return team_velocities(positions, velocities, preferred, radii, max_speed, responsibility, compiled=False, **options)
