"""Numbers that summarize a run: separation, contacts, arrival, errors, effort.

Definitions (units in the names):

* surface distance ``d`` of a pair: between the two robots' nearest collision shapes (m);
  contact is ``d < 0``, a collision is ``d < safety_margin_m``. The centre distance ``dc`` is
  between the robots' reference (collision) points, which is what the paper reports.
* ``min_distance_m`` / ``t_min_distance_s``: the smallest surface distance over every pair and
  every recorded sample, and when (:func:`separation`; the same over centre distances).
* contact episodes of a pair (:func:`episodes`): maximal runs of consecutive samples with
  ``d < safety_margin_m``; ``max_penetration_m = max(0, -min d)``. Where the run kept a contact
  log at a contact distance ``>= safety_margin_m`` (:func:`collision_log`), the pairs' episodes,
  first contact, smallest surface distance and penetration are read from it (:func:`contact_episodes`):
  it holds every sample ``k = rint(t / dt)`` of every pair closer than that distance, so they are
  exact at the loop's full rate whatever the record keeps; else from the recorded samples, where a
  contact shorter than the recording interval can fall between two of them.
* ``arrived`` / ``arrival_time_s`` (:func:`arrival_time`): the first sample time from which the
  collision point stays within the arrival tolerance of its goal point for the rest of the
  recorded run; not arrived (None) when the last sample is outside. The tolerance is
  ``arrival_tolerance_m`` when given, else the one the robot's kind declares
  (:attr:`sdreapf.models.kind.RobotKind.arrival_tolerance_m`, recorded with the trace), else
  :data:`~sdreapf.models.kind.DEFAULT_ARRIVAL_TOLERANCE_M`.
* ``final_position_error_m``: ``||p(t_end) - p_goal||`` of the collision point (m);
  ``final_attitude_error_rad``: ``||wrap(x_att(t_end) - x_att_goal)||`` over the state group
  named ``"attitude"`` (each angle difference wrapped to (-pi, pi]; None without that group).
* ``final_error``: ``||x(t_end) - x_goal||_2`` of the full state (mixed units, as the SDRE
  regulates it); ``settling_time_s``: first time after which that norm stays within 2 % of its
  initial value. Mixed units: prefer the arrival figures above.
* ``control_effort``: ``integral ||u - u_ff||^2 dt``, the feedback part (hover thrust excluded),
  with ``control_effort_unit``; ``control_effort_by_input`` splits it per input
  and ``control_effort_by_unit`` per unit, e.g. ``{"N^2 s": ..., "(N m)^2 s": ...}``. The units
  are the kind's declaration (:attr:`sdreapf.models.kind.RobotKind.input_units`, recorded with
  the trace); ``(u)^2 s`` stands
  for the square of an input of undeclared unit. An effort beyond the float range is ``inf``.

* what the robot did, so that a result can be judged against its actuators:
  ``path_length_m``, the length of the collision point's recorded path, ``sum ||p_{k+1} - p_k||``
  (m); ``peak_speed_m_s``, the largest ``||p_{k+1} - p_k|| / (t_{k+1} - t_k)`` between recorded
  samples (m/s; where the record keeps every k-th sample, an average over those k periods);
  ``peak_abs_input``, ``max_k |u_k|`` of each applied input (its own unit; the hexarotor's body
  force and torque, not rotor thrusts). None (or empty) with fewer than two samples.
  ``peak_acceleration_m_s2``, the largest ``||a_k||`` of the second difference of the recorded
  points, ``a_k = (v_k - v_{k-1}) / ((t_{k+1} - t_{k-1}) / 2)`` with ``v_k = (p_{k+1} - p_k) /
  (t_{k+1} - t_k)``, at the inner samples k = 1 .. N-2 (m/s^2; None with fewer than three samples);
  ``path_length_ratio``, ``path_length_m / ||p_goal - p_0||`` (None when that straight distance is
  below :data:`STRAIGHT_DISTANCE_FLOOR_M`). Rows with a NaN (a failed run's last sample) are left
  out of every peak and of the path length.

* what the robot asked of its actuators (:func:`actuator_use`; the kind's actuators a (k,), with
  ``u = M a``, M the trace's ``actuator_mixer``, or a = u without one):

  - when the plant simulates actuators (the trace records ``actuator_values``): ``peak_actuator``
    is the realized actuator value of largest ``|a_i|`` (``{name, value, unit}``, value signed),
    ``saturated_fraction`` the share of samples at which some commanded actuator
    (``actuator_commands``) sits on one of its limits, within ``1e-9 max(|a_min,i|, |a_max,i|)``;
  - under an idealized plant, the actuator commands the run demanded, ``a = M^+ u`` (least squares,
    the minimum-norm solution; the applied inputs u): ``peak_actuator`` of those, and, when the
    kind declares realistic actuators (the trace's ``realistic_actuation``), ``saturated_fraction``
    the share of samples with some demanded ``a_i`` outside ``[a_min,i, a_max,i]`` by more than
    that tolerance;
  - ``peak_actuator_use``: ``max_{k,i} |a_i,k| / max(|a_min,i|, |a_max,i|)`` against the same
    limits (the fraction of the upper limit for rotors in ``[0, f_max]`` and joints in
    ``+-tau_max``; above 1 beyond them), None without known limits; ``actuator_extent`` the smallest
    and largest ``a_i,k`` over every actuator and sample.

  The share is over the recorded samples whose values are all finite.

Norms and sums never overflow on the way to a representable answer (a norm is computed scaled by
its largest entry); a figure that is itself beyond the float range is ``inf`` (``None`` in the
summary's JSON for the final errors), without a floating-point warning.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..models.kind import DEFAULT_ARRIVAL_TOLERANCE_M
from ..sim.trajectory import AgentTrace, ContactLog, SimulationResult

STRAIGHT_DISTANCE_FLOOR_M = 1e-9
"""A straight start-goal distance (m) below which a path has no length ratio (its start is its goal)."""

LIMIT_TOLERANCE = 1e-9
"""Relative tolerance of "on a limit": within ``LIMIT_TOLERANCE max(|a_min|, |a_max|)`` of it."""


def arrival_tolerance_m(trace: AgentTrace, override: float | None = None) -> float:
    """The arrival tolerance (m) of one robot: ``override`` if given, else its kind's (recorded with the trace)."""
    if override is not None:
        return override
    return trace.arrival_tolerance_m if trace.arrival_tolerance_m is not None else DEFAULT_ARRIVAL_TOLERANCE_M


# --- views of a result (kept in one place: results and summaries never reach into fields) -----


def surface_distances(result: SimulationResult) -> np.ndarray:
    """(N, n_pairs) surface distances (m)."""
    return result.distances


def centre_distances(result: SimulationResult) -> np.ndarray:
    """(N, n_pairs) centre distances (m) between the robots' reference points."""
    return result.centre_distances


def pair_yields(result: SimulationResult) -> np.ndarray | None:
    """(N, n_pairs) responsibility codes, or None when the result has none."""
    return result.yields if result.pairs else None


def obstacle_distances(result: SimulationResult) -> tuple[tuple[str, ...], np.ndarray | None]:
    """Obstacle names and the (N, n_agents, n_obstacles) surface distances (None without obstacles)."""
    names = tuple(result.obstacle_names)
    return names, (result.obstacle_distances if names else None)


def obstacle_descriptions(result: SimulationResult) -> tuple[dict[str, object], ...]:
    """JSON-ready obstacle descriptions of the run (for ``geometry.json``)."""
    return tuple(dict(o) for o in result.obstacles)


def run_labels(result: SimulationResult) -> tuple[str, str]:
    """The responsibility rule and the distance the avoidance measured (``centre``/``surface``)."""
    return str(result.rule), str(result.distance_kind)


def safety_margin_m(result: SimulationResult) -> float:
    """The collision margin of the run (m): a collision is a surface distance below it."""
    return float(result.config.safety_margin_m)


def trace_channels(trace: AgentTrace) -> tuple[tuple[str, ...], np.ndarray]:
    """Channel names and the (N, n_channels) values of one agent."""
    return tuple(trace.channel_names), trace.channels


def trace_model(trace: AgentTrace, default: str = "unknown") -> str:
    """The model name of one agent (``default`` when the trace has none)."""
    return trace.model or default


def trace_input_units(trace: AgentTrace) -> tuple[str | None, ...]:
    """The unit of each input of one agent as its model declared it (None: undeclared).

    The recorder stores the plant's :attr:`~sdreapf.models.kind.RobotKind.input_units` with the trace; a
    trace without them (recorded before units were recorded, or built by hand) has none declared.
    """
    recorded = trace.input_units
    return tuple(recorded) if len(recorded) == len(trace.input_names) else (None,) * len(trace.input_names)


def trace_shapes(trace: AgentTrace) -> tuple[dict[str, object], ...]:
    """The collision shapes of one agent."""
    return tuple(dict(s) for s in trace.shapes)


def plain(value: Any) -> Any:
    """``value`` in plain JSON types: mappings as dicts, arrays and tuples as lists, NumPy scalars as Python ones."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def trace_actuation(trace: AgentTrace) -> dict[str, Any] | None:
    """The simulated actuators of one agent (their record: names, lower, upper, unit, ...), None when the plant is idealized."""
    return None if trace.actuation is None else plain(trace.actuation)


def trace_realistic_actuation(trace: AgentTrace) -> dict[str, Any] | None:
    """Under an idealized plant, the realistic actuators its kind declares (their record), None otherwise."""
    return None if trace.realistic_actuation is None or trace.actuation is not None else plain(trace.realistic_actuation)


# --- figures of merit ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Separation:
    """Closest approach over the run (one kind of distance)."""

    min_distance_m: float
    t_min_distance_s: float
    pair: tuple[str, str] | None


def separation(result: SimulationResult, distances: np.ndarray | None = None) -> Separation:
    """Closest approach over every pair and sample (inf for a single agent).

    ``distances`` defaults to the surface distances; pass :func:`centre_distances` for the other.
    """
    d = surface_distances(result) if distances is None else distances
    if not result.pairs or d.size == 0 or np.all(np.isnan(d)):
        return Separation(float("inf"), float("nan"), None)
    k, p = np.unravel_index(int(np.nanargmin(d)), d.shape)
    i, j = result.pairs[p]
    return Separation(float(d[k, p]), float(result.t[k]), (result.agents[i].name, result.agents[j].name))


@dataclass(frozen=True, slots=True)
class Episodes:
    """Episodes of one distance series below a margin."""

    count: int
    first_s: float | None
    max_penetration_m: float
    """``max(0, -min d)``: 0 unless the shapes overlapped."""
    min_distance_m: float | None
    t_min_distance_s: float | None


def episodes(t: np.ndarray, d: np.ndarray, margin_m: float) -> Episodes:
    """Count the maximal runs of samples with ``d < margin_m``; first start time; deepest penetration."""
    finite = np.isfinite(d)
    if not finite.any():
        return Episodes(0, None, 0.0, None, None)
    below = np.where(finite, d < margin_m, False)
    starts = np.flatnonzero(below & ~np.concatenate(([False], below[:-1])))
    k = int(np.nanargmin(d))
    d_min = float(d[k])
    return Episodes(int(starts.size), float(t[starts[0]]) if starts.size else None, max(0.0, -d_min), d_min, float(t[k]))


def collision_log(result: SimulationResult) -> ContactLog | None:
    """The run's contact log when it holds every collision of robot pairs: kept at a contact distance ``>= safety_margin_m``; else None."""
    log = result.contacts
    return log if log is not None and log.distance_m >= safety_margin_m(result) else None


def contact_episodes(log: ContactLog, margin_m: float, dt_s: float) -> dict[tuple[int, int], Episodes]:
    """The :class:`Episodes` of every pair of the log (robot indices ``(i, j)``, i < j), at the loop's full rate.

    A row of the log is sample ``k = rint(t / dt_s)`` of its pair. An episode is a maximal run of
    consecutive ``k`` with ``surface < margin_m`` (the log holds every sample of the pair below its
    ``distance_m >= margin_m``, so a sample missing from the log is not below the margin);
    ``first_s`` is the time of the first sample below the margin; ``min_distance_m`` the smallest
    logged surface distance, at its first sample, and ``max_penetration_m = max(0, -min_distance_m)``.
    A pair with rows at or above the margin only has no episode but its closest approach.
    """
    if not log.n_rows:
        return {}
    k = np.rint(log.t / dt_s).astype(np.int64)
    # by pair, then sample; ties of the smallest distance go to the earliest sample, as in :func:`episodes`
    order = np.lexsort((k, log.j, log.i))
    i, j, k, t, d = log.i[order], log.j[order], k[order], log.t[order], log.surface[order]
    first_row = np.concatenate(([True], (i[1:] != i[:-1]) | (j[1:] != j[:-1])))
    starts = np.flatnonzero(first_row)
    below = d < margin_m
    follows = np.concatenate(([False], below[:-1] & (k[1:] == k[:-1] + 1))) & ~first_row
    episode_starts = np.add.reduceat((below & ~follows).astype(np.int64), starts)
    first_below = np.minimum.reduceat(np.where(below, t, np.inf), starts)
    pair_of_row = np.cumsum(first_row) - 1
    nearest = np.lexsort((k, d, pair_of_row))[starts]  # each pair's first row in (distance, sample) order
    found: dict[tuple[int, int], Episodes] = {}
    for p, row in enumerate(starts):
        d_min = float(d[nearest[p]])
        first = float(first_below[p])
        found[(int(i[row]), int(j[row]))] = Episodes(
            int(episode_starts[p]), first if math.isfinite(first) else None, max(0.0, -d_min), d_min, float(t[nearest[p]])
        )
    return found


def settling_time(t: np.ndarray, error_norm: np.ndarray, settle_fraction: float = 0.02) -> float | None:
    """First time after which ``error_norm`` stays within ``settle_fraction * error_norm[0]``."""
    if error_norm.size == 0:
        return None
    band = settle_fraction * error_norm[0]
    outside = np.flatnonzero(error_norm > band)
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return None if last + 1 >= t.size else float(t[last + 1])


def arrival_time(t: np.ndarray, error_m: np.ndarray, tolerance_m: float) -> float | None:
    """First time from which ``error_m <= tolerance_m`` holds to the last sample; None if it does not hold there."""
    if error_m.size == 0:
        return None
    outside = np.flatnonzero(~(error_m <= tolerance_m))  # NaN counts as outside
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return None if last + 1 >= t.size else float(t[last + 1])


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2 * np.pi)


def effort_unit(units: list[str | None]) -> str:
    """Unit of ``integral ||u||^2 dt`` for inputs of the given units (``"mixed: ..."`` if they differ)."""

    def squared(u: str | None) -> str:
        if u is None:
            return "(u)^2 s"
        return f"{u}^2 s" if " " not in u else f"({u})^2 s"

    distinct = list(dict.fromkeys(units))
    if len(distinct) == 1:
        return squared(distinct[0])
    return "mixed: " + " + ".join(squared(u) for u in distinct)


def record_limits(record: Mapping[str, Any] | None, k: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The ``lower`` and ``upper`` limits (k,) of an actuation record (one number or one per actuator), None when it has none for k actuators."""
    if record is None:
        return None
    try:
        lower = np.broadcast_to(np.asarray(record["lower"], dtype=np.float64), (k,))
        upper = np.broadcast_to(np.asarray(record["upper"], dtype=np.float64), (k,))
    except (KeyError, TypeError, ValueError):
        return None
    return lower, upper


@dataclass(frozen=True, slots=True)
class ActuatorUse:
    """What one robot asked of its actuators (module docstring, :func:`actuator_use`)."""

    peak: dict[str, Any] | None
    """``{"name", "value", "unit"}`` of the actuator value of largest magnitude (value signed)."""
    use: float | None
    """``max |a_i| / max(|a_min,i|, |a_max,i|)`` against the known limits; None without any."""
    extent: tuple[float, float] | None
    """The smallest and largest actuator value over every actuator and sample."""
    saturated_fraction: float | None
    """Share of samples on a limit (simulated) or beyond the realistic limits (idealized); None without known limits."""
    demanded: bool
    """The values are the commands an idealized plant demanded (``M^+ u``), not realized ones."""


def demanded_actuators(trace: AgentTrace) -> tuple[tuple[str, ...], np.ndarray] | None:
    """The actuator names and the commands ``a = M^+ u`` (N, k) the applied inputs demand (least squares), None when the trace cannot say.

    Without a mixer the actuators are the inputs themselves (named as the trace's actuators, else
    as its inputs). Rows with a non-finite input are NaN.
    """
    u = trace.inputs
    n, m = u.shape
    mixer = trace.actuator_mixer
    if mixer is None:
        names = tuple(trace.actuator_names) or tuple(trace.input_names)
        return (names, u) if len(names) == m else None
    mixer = np.asarray(mixer, dtype=np.float64)
    names = tuple(trace.actuator_names)
    if mixer.shape[0] != m or mixer.shape[1] != len(names):
        return None
    demanded = np.full((n, len(names)), np.nan)
    finite = np.all(np.isfinite(u), axis=1)
    if finite.any():
        demanded[finite] = np.linalg.lstsq(mixer, u[finite].T, rcond=None)[0].T
    return names, demanded


def actuator_use(trace: AgentTrace) -> ActuatorUse:
    """What the robot asked of its actuators: realized when its plant simulates them, else demanded (module docstring)."""
    none = ActuatorUse(None, None, None, None, demanded=trace.actuator_values is None)
    simulated = trace.actuator_values is not None
    if simulated:
        names = tuple(trace.actuator_names)
        values = np.asarray(trace.actuator_values, dtype=np.float64)
        commands = values if trace.actuator_commands is None else np.asarray(trace.actuator_commands, dtype=np.float64)
        record = trace.actuation
    else:
        found = demanded_actuators(trace)
        if found is None:
            return none
        names, values = found
        commands = values
        record = trace.realistic_actuation
    k = len(names)
    if values.ndim != 2 or values.shape[1] != k or commands.shape != values.shape or k == 0:
        return none
    units: tuple[str | None, ...]
    if len(trace.actuator_units) == k:
        units = tuple(trace.actuator_units)
    elif trace.actuator_mixer is None and len(trace.input_names) == k:
        units = trace_input_units(trace)
    else:
        units = (None,) * k
    rows = np.all(np.isfinite(values), axis=1)
    if not rows.any():
        return none
    good = values[rows]
    flat = int(np.argmax(np.abs(good)))
    sample, which = divmod(flat, k)
    peak = {"name": names[which], "value": float(good[sample, which]), "unit": units[which]}
    extent = (float(np.min(good)), float(np.max(good)))
    limits = record_limits(record, k)
    use: float | None = None
    fraction: float | None = None
    if limits is not None:
        lower, upper = limits
        scale = np.fmax(np.abs(lower), np.abs(upper))
        known = np.isfinite(scale) & (scale > 0)
        if known.any():
            use = float(np.max(np.abs(good[:, known]) / scale[known]))
        tol = LIMIT_TOLERANCE * np.where(np.isfinite(scale), scale, 0.0)
        checked = np.all(np.isfinite(commands), axis=1)
        if checked.any():
            a = commands[checked]
            if simulated:  # the allocator keeps its commands inside the limits: count those on one
                hit = (a <= lower + tol) | (a >= upper - tol)
            else:  # what an idealized plant demanded beyond the realistic limits
                hit = (a < lower - tol) | (a > upper + tol)
            fraction = float(np.count_nonzero(np.any(hit, axis=1))) / int(a.shape[0])
    return ActuatorUse(peak, use, extent, fraction, demanded=not simulated)


@dataclass(frozen=True, slots=True)
class AgentSummary:
    """Per-agent figures of merit (see the module docstring for the definitions)."""

    name: str
    model: str
    arrived: bool
    arrival_time_s: float | None
    arrival_tolerance_m: float
    final_position_error_m: float | None
    final_attitude_error_rad: float | None
    final_error: float | None
    settling_time_s: float | None
    control_effort: float
    control_effort_unit: str
    control_effort_by_input: dict[str, float]
    control_effort_by_unit: dict[str, float]
    max_q: float | None
    path_length_m: float | None
    peak_speed_m_s: float | None
    peak_abs_input: dict[str, float]
    input_units: tuple[str | None, ...]
    actuators_idealized: bool | None  # the kind declares no actuator limits (None: not recorded)
    peak_acceleration_m_s2: float | None
    path_length_ratio: float | None
    peak_actuator: dict[str, Any] | None  # {name, value, unit} (ActuatorUse.peak)
    peak_actuator_use: float | None
    actuator_extent: tuple[float, float] | None
    saturated_fraction: float | None
    actuation: dict[str, Any] | None  # the simulated actuators' record; None: idealized
    realistic_actuation: dict[str, Any] | None  # under an idealized plant: the realistic actuators' record its kind declares
    demand: str | None  # the kind's phrase on the run's largest input (e.g. "peak body force 322 N, 27x its weight")


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _pow2_scale(a: np.ndarray, axis: int) -> np.ndarray:
    """A power of two per row (axis=1) or column (axis=0) with the largest finite ``|a|`` / it in [1, 2).

    Dividing by a power of two is exact, so squares and sums of the scaled values round exactly as
    the unscaled ones would (their exponents shifted): the scaled results carry the same bits.
    """
    peak = np.max(np.where(np.isfinite(a), a, 0.0), axis=axis, initial=0.0)
    _, exponent = np.frexp(peak)
    return np.ldexp(1.0, exponent - 1)  # at most 2^1023: finite


def row_norms(v: np.ndarray) -> np.ndarray:
    """The 2-norm of each row of ``v``, (N,): ``np.linalg.norm(v, axis=1)`` without the overflow of the squares.

    Computed on the rows scaled by a power of two, so the result has the same bits wherever the
    squares stay in range; a norm beyond the float range (or of a row with an inf) is inf, a row
    with a NaN is NaN, without a floating-point warning.
    """
    a = np.abs(v)
    scale = _pow2_scale(a, axis=1)
    with np.errstate(over="ignore"):  # only a norm beyond the float range itself overflows (to inf)
        return scale * np.sqrt(np.sum((a / scale[:, None]) ** 2, axis=1))


def square_integrals(u: np.ndarray, dt: float) -> np.ndarray:
    """``sum_k u[k, j]^2 dt`` of each column j, (m,): ``np.sum(u ** 2, axis=0) * dt`` without the overflow of the squares.

    Scaled by a power of two per column as :func:`row_norms`; an integral beyond the float range
    is inf, without a floating-point warning.
    """
    a = np.abs(u)
    scale = _pow2_scale(a, axis=0)
    with np.errstate(over="ignore"):  # only an integral beyond the float range itself overflows (to inf)
        return np.sum((a / scale[None, :]) ** 2, axis=0) * dt * scale * scale


def agent_summary(
    trace: AgentTrace,
    t: np.ndarray,
    dt: float,
    *,
    arrival_tolerance: float | None = None,
    model: str | None = None,
    input_units: Sequence[str | None] | None = None,
) -> AgentSummary:
    """Compute one agent's figures of merit from its trace.

    ``arrival_tolerance`` (m) overrides the kind's (:func:`arrival_tolerance_m`);
    ``model`` is the model name when the trace has none; ``input_units`` (one per input, None
    for an undeclared unit) replaces the units recorded with the trace (:func:`trace_input_units`).
    """
    model = trace_model(trace, model or "unknown")
    tol = arrival_tolerance_m(trace, arrival_tolerance)
    units = tuple(input_units) if input_units is not None else trace_input_units(trace)
    if len(units) != len(trace.input_names):
        raise InputError("input_units", list(units), f"must be one unit (or None) per input {list(trace.input_names)}")
    n = trace.states.shape[0]
    # a difference beyond the float range is honestly inf (its norm is then inf, reported as None),
    # and inf - inf (an inf input and feed-forward) honestly NaN
    with np.errstate(over="ignore", invalid="ignore"):
        state_diff = trace.states - trace.goal
        point_diff = trace.points - trace.goal_point
        feedback = trace.inputs - trace.feedforward
    err = row_norms(state_diff)
    pos_err = row_norms(point_diff)
    arrival = arrival_time(t, pos_err, tol)
    attitude = next((g for g in trace.state_groups if g.name == "attitude"), None)
    att_err: float | None = None
    if attitude is not None and n:
        idx = list(attitude.indices)
        last = state_diff[-1, idx]
        # an angle difference that is not finite has no wrapped value: NaN (reported as None)
        att_err = float(np.linalg.norm(_wrap(last))) if np.all(np.isfinite(last)) else math.nan
    # u_k is held over [t_k, t_k + dt): a rectangle rule is exact for the applied input.
    by_input = square_integrals(feedback[:-1], dt) if n > 1 else np.zeros(len(trace.input_names))
    by_unit: dict[str, float] = {}
    for unit, value in zip(units, by_input, strict=True):
        key = effort_unit([unit])
        by_unit[key] = by_unit.get(key, 0.0) + float(value)  # Python floats: a sum beyond the range is inf, no warning
    with np.errstate(over="ignore"):  # a total beyond the float range is inf
        total_effort = float(np.sum(by_input))
    names, values = trace_channels(trace)
    max_q: float | None = None
    if "apf.q" in names and n:
        column = values[:, names.index("apf.q")]
        max_q = _finite_or_none(float(np.nanmax(column))) if np.any(np.isfinite(column)) else None
    path_length: float | None = None
    peak_speed: float | None = None
    peak_acceleration: float | None = None
    ratio: float | None = None
    peak_input: dict[str, float] = {}
    if n > 1:
        # NaN rows (a failed run's last sample) are left out; a step beyond the float range is inf
        with np.errstate(over="ignore", invalid="ignore"):
            step_times = np.diff(t[:n])
            moves = np.diff(trace.points, axis=0)
            steps = row_norms(moves)
            path_length = _finite_or_none(float(np.nansum(steps)))
            peak_speed = _finite_or_none(float(np.fmax.reduce(steps / step_times)))
            if n > 2:
                velocities = moves / step_times[:, None]
                accelerations = np.diff(velocities, axis=0) / (0.5 * (step_times[1:] + step_times[:-1]))[:, None]
                peak_acceleration = _finite_or_none(float(np.fmax.reduce(row_norms(accelerations))))
            straight = float(row_norms((trace.goal_point - trace.points[0])[None, :])[0])
        if path_length is not None and math.isfinite(straight) and straight > STRAIGHT_DISTANCE_FLOOR_M:
            ratio = path_length / straight
        peak_input = {name: float(v) for name, v in zip(trace.input_names, np.fmax.reduce(np.abs(trace.inputs), axis=0), strict=True)}
    used = actuator_use(trace)
    return AgentSummary(
        name=trace.name,
        model=model,
        arrived=arrival is not None,
        arrival_time_s=arrival,
        arrival_tolerance_m=tol,
        final_position_error_m=_finite_or_none(float(pos_err[-1])) if n else None,
        final_attitude_error_rad=_finite_or_none(att_err) if att_err is not None else None,
        final_error=_finite_or_none(float(err[-1])) if n else None,
        settling_time_s=settling_time(t, err),
        control_effort=total_effort,
        control_effort_unit=effort_unit(list(units)),
        control_effort_by_unit=by_unit,
        control_effort_by_input={name: float(v) for name, v in zip(trace.input_names, by_input, strict=True)},
        max_q=max_q,
        path_length_m=path_length,
        peak_speed_m_s=peak_speed,
        peak_abs_input=peak_input,
        input_units=units,
        actuators_idealized=trace.actuators_idealized,
        peak_acceleration_m_s2=peak_acceleration,
        path_length_ratio=ratio,
        peak_actuator=used.peak,
        peak_actuator_use=used.use,
        actuator_extent=used.extent,
        saturated_fraction=used.saturated_fraction,
        actuation=trace_actuation(trace),
        realistic_actuation=trace_realistic_actuation(trace),
        demand=trace.demand,
    )
