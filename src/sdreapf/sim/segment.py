r"""Fused segments of the team loop: many samples of an SDRE team in one compiled call, the per-sample loop as its reference twin.

For a team the loop can run without Python at every sample, :class:`~.simulate.FusedSegments` runs the
samples :math:`k_0 \le k < k_1` of :func:`~sdreapf.sim.simulate.run_loop` in one call of
``<design>_<plant>_team_segment`` (:func:`segment_kernel_of`, generated once per pair of kinds from
their compiled kernels). At each sample it does what the loop's steps do, with the same compiled
functions in the same order:

1. **measure**: every robot's collision point :math:`h(x_i)` (the plant kind's ``point`` kernel),
   the pair matrices and the closest pairs (:func:`~sdreapf.avoidance.measure._pair_matrices`),
   who yields to whom (:func:`_assign_rule`, the rule's assignment on every pair), the nearest
   robot each one yields to (:func:`~sdreapf.avoidance.measure._masked_row_minima`) and,
   when a weight reads it, that pair's closing speed :math:`-(d^k - d^{k-1})/\Delta t`;
2. **control**: the coefficients :math:`c_{k,t} = L_t q_t` (:func:`~sdreapf.avoidance.potentials.team_q`)
   and each robot's compiled SDRE step (the design kind's ``<prefix>_sdre_step``, as the group's
   call runs it); then, for a policy that filters the group's inputs (``SegmentParts.filter``:
   the CBF-QP filter around its nominal SDRE group, :func:`~sdreapf.control.cbf_kernels._fused_filter`;
   APF-force's forces, :func:`~sdreapf.control.apf_force_kernels._fused_force`), its compiled
   stage 1, which replaces the inputs by the filtered ones (its stage 0 ran after the pair
   matrices: the forces' demands and their robots' :math:`B_p`); the ``apf.*``,
   ``riccati.residual`` (and the filter's) channels and the controllers' tallies;
3. **record** (every ``every``-th sample) the states, inputs, feed-forwards, channels, points and the
   pair distances (or each robot's nearest), and **track** the closest approach;
4. **advance** every robot with the plant kind's team RK4 period (the loop's own call), :math:`u_k` held.

The call returns at the end of the segment, or early, at the first sample that needs the loop's
Python: a reference point not finite, a pair closer than the contact distance (it is logged), a
collision not yet reported, a filter's stage 0 that leaves the sample to Python (APF-force: a
pushed robot's :math:`B_p` not finite), a compiled step that declined or a sampling ratio above
its limit (the group settles that sample: :meth:`~sdreapf.control.sdre_group.SDREGroup.finish_control`),
a filter's stage 1 that leaves its sample to Python (the CBF-QP filter: a QP without a hard
solution, new QP columns, pair rows beyond its buffers; the group settles the sample, then the
filter runs), a new state not finite. Python then does that sample as the loop does (``stop`` says which part is
left), and the next segment starts after it. Segments end at the loop's progress samples, so
progress and Ctrl-C behave as sample by sample.

Where it runs (:meth:`~.simulate.FusedSegments.of`): the team is one :class:`~sdreapf.control.sdre_group.SDREGroup`
of every robot, in order, ready for its compiled call (:meth:`~sdreapf.control.group.Policy.segment_parts`),
or a CBF-QP filter around one (:meth:`~sdreapf.control.cbf.CBFPolicy.segment_parts`: DAQP's C entry,
one compiled team point reader, no actuator polytope, a diagonal H), or APF-force's group around
one (:meth:`~sdreapf.control.apf_force.APFForceGroup.segment_parts`: one compiled team point
reader, no obstacle demands);
one compiled plant kind advances every robot (:attr:`~.integrators.TeamStepper.whole`) and
declares its collision point (:attr:`~sdreapf.models.compiled.ModelKernels.point`); ideal flight
(no actuators, wind, sensing or delay; control at every step); every robot one sphere, no
obstacles, every pair measured (not culled); a responsibility rule with a compiled form
(:attr:`~sdreapf.avoidance.responsibility.ResponsibilityRule.fused_kind`: static, priority,
farther-yields); no output maps. Everything else runs sample by sample. The run is the same bit for bit either way
(``tests/test_segment.py`` runs both).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .. import accel
from ..avoidance.measure import _masked_row_minima as _scene_row_minima
from ..avoidance.measure import _pair_matrices as _scene_pair_matrices
from ..avoidance.potentials import team_q as _team_coefficients
from ..control.compiled_step import sdre_step_of
from ..models.base import Array
from ..models.compiled import ModelKernels
from .integrators import team_rk4_kernel_of

__all__ = ["ADVANCE", "CONTROL", "END", "MEASURE", "RECORD_NEAREST", "RECORD_NONE", "RECORD_PAIRS", "RETRY_AFTER", "segment_kernel_of"]

END, MEASURE, CONTROL, ADVANCE = 0, 1, 2, 3
"""Why a segment returned: it ran to its end; or at sample k0 + done, Python must do the whole sample
(``MEASURE``: nothing of it was kept), the rest of its control and what follows (``CONTROL``: the
scene and every robot's compiled step are done), or only its advance (``ADVANCE``: all the rest is done)."""

RETRY_AFTER = 8
"""Samples run in Python after a segment that stopped at its first sample, before the next segment is tried (the results are the same either way)."""

RECORD_PAIRS, RECORD_NEAREST, RECORD_NONE = 0, 1, 2
"""What a recorded sample keeps of the distances: every pair's series, each robot's nearest, nothing (one robot)."""


def _member_step(*args: object) -> int:
    """Stands for the design kind's compiled SDRE step in :func:`_segment`; :func:`segment_kernel_of` binds the real one."""
    raise NotImplementedError("a fused segment is made by segment_kernel_of(design, plant)")


def _team_rk4(X: Array, U: Array, dt: float, substeps: int, P: Array, out: Array) -> int:
    """Stands for the plant kind's team RK4 period (:func:`~.integrators.team_rk4_kernel_of`) in :func:`_segment`."""
    raise NotImplementedError("a fused segment is made by segment_kernel_of(design, plant)")


def _model_point(x: Array, p: Array, out: Array) -> None:
    """Stands for the plant kind's collision point kernel in :func:`_segment`."""
    raise NotImplementedError("a fused segment is made by segment_kernel_of(design, plant)")


def _pair_matrices(points: Array, radius_sum: Array, centre: Array, surface: Array, closest: Array) -> None:
    """Stands for :func:`sdreapf.avoidance.measure._pair_matrices`."""
    raise NotImplementedError("a fused segment is made by segment_kernel_of(design, plant)")


def _masked_row_minima(avoidance: Array, mask: Array, masked: Array, nearest: Array) -> None:
    """Stands for :func:`sdreapf.avoidance.measure._masked_row_minima`."""
    raise NotImplementedError("a fused segment is made by segment_kernel_of(design, plant)")


def _assign(*args: object) -> None:
    """Stands for :func:`_assign_rule` (compiled) in :func:`_segment`."""
    raise NotImplementedError("a fused segment is made by segment_kernel_of(design, plant)")


def _team_q(*args: object) -> int:
    """Stands for :func:`sdreapf.avoidance.potentials.team_q`."""
    raise NotImplementedError("a fused segment is made by segment_kernel_of(design, plant)")


def _filter(stage: int, X: Array, u: Array, points: Array, surface: Array, channel_rows: Array, args: tuple[object, ...]) -> int:
    """Stands for the policy's filter of the group's inputs in :func:`_segment` (:attr:`~sdreapf.control.group.SegmentParts.filter`); 0: done."""
    raise NotImplementedError("a fused segment is made by segment_kernel_of(design, plant)")


def _no_filter(stage: int, X: Array, u: Array, points: Array, surface: Array, channel_rows: Array, args: tuple[object, ...]) -> int:
    """The filter of a team without one: the SDRE's inputs as they are."""
    return 0


def _assign_rule(
    kind: int,
    avoidance: Array,
    points: Array,
    goal_points: Array,
    close: np.ndarray,
    lower: np.ndarray,
    r: float,
    h: float,
    yields: np.ndarray,
    g: Array,
    mask: Array,
) -> None:
    """The responsibility rule's :meth:`~sdreapf.avoidance.responsibility.ResponsibilityRule.assign` on every pair, in place, and the yield mask.

    ``close`` (N, N) holds the close pairs of the previous sample and receives this sample's:
    :math:`c_{ij} = d_{ij} < r + h` if the pair was close, else :math:`d_{ij} < r` (never on the
    diagonal). Farther-yields: with :math:`G_{ij} = g_i - g_j` (distances to the goals), a pair that
    just became close yields i to j when :math:`G_{ij} > 0` (or :math:`G_{ij} = 0` and i > j), a
    held pair switches only beyond the hysteresis. Priority: i yields when it ranks lower
    (``lower``). ``mask`` receives 0 where i yields to j, inf elsewhere. The operations of the
    NumPy rule, entry by entry.
    """
    n = avoidance.shape[0]
    wide = r + h
    if kind == 1:
        for i in range(n):
            acc = (points[i, 0] - goal_points[i, 0]) * (points[i, 0] - goal_points[i, 0])
            for c in range(1, points.shape[1]):
                acc += (points[i, c] - goal_points[i, c]) * (points[i, c] - goal_points[i, c])
            g[i] = math.sqrt(acc)
    for i in range(n):
        for j in range(n):
            was = close[i, j]
            d = avoidance[i, j]
            near = (d < wide) if was else (d < r)
            if i == j:
                near = False
            close[i, j] = near
            if kind == 1:
                G = g[i] - g[j]
                if was:
                    y = True if G > h else (False if G < -h else yields[i, j])
                else:
                    y = G > 0 or (G == 0 and i > j)
                yields[i, j] = near and y
            else:
                yields[i, j] = near and lower[i, j]
            mask[i, j] = 0.0 if yields[i, j] else math.inf


def _first_argmin(row: Array) -> int:
    """``np.argmin`` of a row: the first minimum, or the first NaN."""
    best = row[0]
    at = 0
    if best != best:
        return 0
    for j in range(1, row.shape[0]):
        v = row[j]
        if v != v:
            return j
        if v < best:
            best = v
            at = j
    return at


def _segment(
    k0: int,
    k_end: int,
    every: int,
    r0: int,
    dt: float,
    inv_dt: float,
    substeps: int,
    X: Array,
    W0: Array,
    W1: Array,
    P: Array,
    points_a: Array,
    centre_a: Array,
    surface_a: Array,
    points_b: Array,
    centre_b: Array,
    surface_b: Array,
    radius_sum: Array,
    mask: Array,
    masked: Array,
    nearest: Array,
    nearest_closing: Array,
    obstacle: Array,
    obstacle_closing: Array,
    closest: Array,
    rule_kind: int,
    goal_points: Array,
    close: np.ndarray,
    lower: np.ndarray,
    close_range: float,
    hysteresis: float,
    yields: np.ndarray,
    goal_distance: Array,
    avoid_centre: bool,
    uses_closing: bool,
    contact_m: float,
    collision_m: float,
    track: bool,
    record_mode: int,
    gp: Array,
    goals: Array,
    Q0: Array,
    weights: Array,
    coefs: Array,
    ctrl_dt: float,
    ix: np.ndarray,
    Rinv: Array,
    Kst: Array,
    Cst: np.ndarray,
    wstates: Array,
    settings: Array,
    wout: Array,
    K_out: Array,
    gain_out: Array,
    rows: np.ndarray,
    laws: Array,
    against: np.ndarray,
    q: Array,
    guards: np.ndarray,
    u: Array,
    u_ff: Array,
    info: Array,
    codes: np.ndarray,
    residual_slot: np.ndarray,
    ratio_limit: Array,
    maxima: Array,
    guard_sum: np.ndarray,
    channel_rows: Array,
    rec_t: Array,
    rec_points: Array,
    rec_channels: Array,
    rec_x: Array,
    rec_u: Array,
    rec_uff: Array,
    pair_i: np.ndarray,
    pair_j: np.ndarray,
    rec_surface: Array,
    rec_centre: Array,
    rec_yields: np.ndarray,
    rec_nearest: Array,
    rec_nearest_centre: Array,
    rec_nearest_robot: np.ndarray,
    rec_yielded_to: np.ndarray,
    best: Array,
    filter_args: tuple[object, ...],
    result: np.ndarray,
) -> None:
    r"""Samples ``k0 <= k < k_end`` of the team loop (module docstring); ``result`` = [done, stop, rows recorded].

    States: ``X`` (N, n) at sample k0 (read only); sample j of the segment writes its new states
    into ``W0`` if j is even, ``W1`` if odd. Scene: the ``a`` buffers hold sample k0 - 1, the ``b``
    buffers k0 - 2; sample j writes into ``b`` if j is even, ``a`` if odd (the loop's swap). The
    group's arrays are :class:`~sdreapf.control.group.SegmentParts`; ``maxima`` (N, 2) and
    ``guard_sum`` (N, 2) are carried over the committed samples; the record's rows start at ``r0``.
    ``filter_args``: the arguments of the policy's filter (``SegmentParts.filter_args``; ``()``
    without one). The filter's stage 0 runs after the scene's pair matrices, before the rule (it
    reads the points and surface distances; nonzero: Python does the whole sample); its stage 1
    after the group's steps replaces the inputs ``u`` (nonzero: the rest of the control is Python's).
    """
    N = X.shape[0]
    n_pairs = pair_i.shape[0]
    dim = points_a.shape[1]
    cur = X
    done = 0
    r = r0
    stop = 0
    k = k0
    while k < k_end:
        odd = done % 2 == 1
        points = points_a if odd else points_b
        centre = centre_a if odd else centre_b
        surface = surface_a if odd else surface_b
        previous_centre = centre_b if odd else centre_a
        previous_surface = surface_b if odd else surface_a
        t = k * dt
        # 1. measure
        acc = 0.0
        for i in range(N):
            _model_point(cur[i], P[i], points[i])
            for c in range(dim):
                acc += points[i, c]
        if not math.isfinite(acc):
            stop = 1
            break
        _pair_matrices(points, radius_sum, centre, surface, closest)
        if closest[0] < contact_m or closest[0] < collision_m:  # before the rule: a stop here leaves the rule's state as it was
            stop = 1
            break
        if _filter(0, cur, u, points, surface, channel_rows, filter_args) != 0:  # the filter's scene stage: Python does the whole sample
            stop = 1
            break
        avoidance = centre if avoid_centre else surface
        if rule_kind != 0:
            _assign(rule_kind, avoidance, points, goal_points, close, lower, close_range, hysteresis, yields, goal_distance, mask)
        _masked_row_minima(avoidance, mask, masked, nearest)
        # 2. control
        if uses_closing:
            previous = previous_centre if avoid_centre else previous_surface
            for i in range(N):
                if nearest[i] == math.inf:
                    nearest_closing[i] = 0.0
                else:
                    j = _first_argmin(masked[i])
                    rate = 0.0 if i == j else previous[i, j] - avoidance[i, j]
                    nearest_closing[i] = rate * inv_dt
            _team_q(rows, nearest, nearest_closing, obstacle, obstacle_closing, laws, against, coefs, q, guards)
        else:
            _team_q(rows, nearest, nearest, obstacle, nearest, laws, against, coefs, q, guards)
        declined = False
        for i in range(N):
            codes[i] = _member_step(
                cur[i],
                gp[i],
                goals[i],
                Q0[i],
                weights[i],
                coefs[i],
                ctrl_dt,
                ix,
                Rinv[i],
                Kst[i],
                Cst[i],
                wstates[i],
                settings[i],
                wout[i],
                K_out[i],
                gain_out[i],
                u[i],
                u_ff[i],
                info[i],
            )
            if codes[i] != 0 or info[i, 4] > ratio_limit[i]:
                declined = True
        if declined:
            stop = 2
            break
        if _filter(1, cur, u, points, surface, channel_rows, filter_args) != 0:  # left to Python: the group settles its control, then the filter
            stop = 2
            break
        for i in range(N):
            row = channel_rows[i]
            slot = residual_slot[i]
            row[0] = q[i, 0]
            if slot > 1:
                row[1] = q[i, 1]
            residual = info[i, 0]
            row[slot] = residual
            if residual > maxima[i, 0]:
                maxima[i, 0] = residual
            if ratio_limit[i] < math.inf and info[i, 4] > maxima[i, 1]:
                maxima[i, 1] = info[i, 4]
            guard_sum[i, 0] += guards[i, 0]
            guard_sum[i, 1] += guards[i, 1]
        # 3. record and track
        if every == 1 or k % every == 0:
            rec_t[r] = t
            rec_points[r] = points
            for i in range(N):
                rec_channels[i, r] = channel_rows[i]
                rec_x[i, r] = cur[i]
                rec_u[i, r] = u[i]
                rec_uff[i, r] = u_ff[i]
            if record_mode == 0:
                for p in range(n_pairs):
                    rec_surface[r, p] = surface[pair_i[p], pair_j[p]]
                    rec_centre[r, p] = centre[pair_i[p], pair_j[p]]
                    if rule_kind != 0:  # a fixed rule's codes are sample 0's: the result copies them
                        rec_yields[r, p] = yields[pair_i[p], pair_j[p]] + 2 * yields[pair_j[p], pair_i[p]]
            elif record_mode == 1:
                for i in range(N):  # finite points: every distance is a number (inf on the diagonal), so min is NumPy's min
                    s_min = surface[i, 0]
                    c_min = centre[i, 0]
                    for j in range(1, N):
                        s_min = min(s_min, surface[i, j])
                        c_min = min(c_min, centre[i, j])
                    rec_nearest[r, i] = s_min
                    rec_nearest_centre[r, i] = c_min
                    rec_nearest_robot[r, i] = _first_argmin(surface[i]) if math.isfinite(s_min) else -1
                    rec_yielded_to[r, i] = _first_argmin(masked[i]) if math.isfinite(nearest[i]) else -1
            r += 1
        if track:
            if closest[0] < best[0]:
                best[0], best[1], best[2], best[3] = closest[0], t, closest[1], closest[2]
            if closest[3] < best[4]:
                best[4], best[5], best[6], best[7] = closest[3], t, closest[4], closest[5]
        # 4. advance (the inputs held are the robots' u: the loop's team RK4 call with its finiteness count)
        new = W1 if odd else W0
        if _team_rk4(cur, u, dt, substeps, P, new) != 0:
            stop = 3
            break
        cur = new
        done += 1
        k += 1
    result[0], result[1], result[2] = done, stop, r - r0


_generated: dict[tuple[ModelKernels, ModelKernels, object], Callable[..., None]] = {}


def segment_kernel_of(design: ModelKernels, plant: ModelKernels, filter_kernel: object = None, filter_name: str = "") -> Callable[..., None]:
    """The fused segment of an SDRE team whose controllers' design kind is ``design`` and whose plants are of kind ``plant`` (made once per pair, kept).

    ``filter_kernel``: the compiled filter of the SDRE's inputs (``SegmentParts.filter``, named
    ``filter_name`` in the segment's name ``<design>_<plant>_<filter>_team_segment``), None: none.

    Raises
    ------
    ValueError
        ``plant`` declares no collision point kernel.
    """
    made = _generated.get((design, plant, filter_kernel))
    if made is None:
        if plant.point is None:
            raise ValueError(f"the {plant.prefix} kernels declare no collision point")
        name = f"{design.prefix}_{plant.prefix}_{filter_name + '_' if filter_kernel is not None else ''}team_segment"
        kernel = accel.njit_specialized(
            _segment,
            __name__,
            name,
            _member_step=sdre_step_of(design).kernel,
            _team_rk4=team_rk4_kernel_of(plant),
            _model_point=plant.point,
            _pair_matrices=_scene_pair_matrices,
            _masked_row_minima=_scene_row_minima,
            _team_q=_team_coefficients,
            _first_argmin=_first_argmin_kernel,
            _assign=_assign_rule_kernel,
            _filter=_no_filter_kernel if filter_kernel is None else filter_kernel,
        )
        # the package's own kinds without a filter: the ahead-of-time export when the extension has it (sdreapf.aot_build)
        own = design.module.startswith("sdreapf.") and plant.module.startswith("sdreapf.") and filter_kernel is None
        entry = accel.ahead_of_time("sim.segment", name, kernel) if own else kernel
        made = _generated[(design, plant, filter_kernel)] = accel.dispatcher(entry)
    return made


_first_argmin_kernel = accel.njit(_first_argmin)
_assign_rule_kernel = accel.njit(_assign_rule)
_no_filter_kernel = accel.njit(_no_filter)
