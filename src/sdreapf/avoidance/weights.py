r"""State weights Q(x) as a sum of named terms: the base weight plus one APF term per set.

.. math::

    Q(x) = Q_0 + \sum_t L_t\, q_t(d_t, \dot s_t)\, \mathrm{diag}(w_t)

with :math:`Q_0` (n, n) symmetric PSD and, per term t, the law :math:`q_t` of
:mod:`sdreapf.avoidance.potentials` (gain :math:`L_t \ge 0`, power, :math:`d_{ref}`, guards,
velocity factor), entry weights :math:`w_t \ge 0` (n,) choosing which diagonal entries carry it,
and the distance :math:`d_t` (m) it measures:

* the term ``q`` (channel ``apf.q``): the distance to the nearest robot this robot *yields to*
  (see :mod:`sdreapf.avoidance.responsibility`); inactive (nothing added, q recorded as 1) while
  it yields to nobody. With one responsible robot this is the paper's term;
* the term ``obstacles`` (channel ``apf.obstacles``): the distance to the nearest static obstacle
  (a robot is always responsible for obstacles).

The paper's replacement form :math:`Q_{ii} = q` is :math:`Q_{0,ii} = 0,\ w_i = 1,\ L = 1`; its
additive form :math:`10(L q + 1)` is :math:`Q_{0,ii} = 10,\ w_i = 10`. Q stays symmetric PSD
because :math:`Q_0 \succeq 0` and :math:`L_t q_t w_{t,i} \ge 0`. Guard activations of every term
are counted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .. import accel
from ..errors import InputError
from ..models.base import Array
from ..riccati.core import check_weights
from .potentials import LAW_FIELDS, AvoidanceLaw, team_q


@dataclass(frozen=True, slots=True)
class WeightSample:
    """Q at one state with the APF scalar and guard flags (q = 1, flags False when no term)."""

    Q: Array
    q: float
    floor_active: bool
    cap_active: bool


def weight_matrix(value: object) -> Array:
    """A weight as a float64 matrix: ``(n,)`` diagonal entries become ``diag``, ``(n, n)`` stays.

    Raises ValueError for rows of different lengths.
    """
    M = np.asarray(value, dtype=np.float64)
    return np.diag(M) if M.ndim == 1 else M


@dataclass(frozen=True)
class RepulsiveTerm:
    """One named APF term: ``L q(d) diag(w)`` over the robots yielded to, or over the obstacles.

    Attributes
    ----------
    name
        Term name; its scalar is recorded as channel ``apf.<name>``.
    law
        The scalar law q(d) with gain L (:class:`AvoidanceLaw`).
    entry_weights
        w, (n,), >= 0.
    against
        ``"agents"`` (the robots this one yields to) or ``"obstacles"``.
    """

    name: str
    law: AvoidanceLaw
    entry_weights: Array
    against: Literal["agents", "obstacles"] = "agents"
    _flat_diagonal: np.ndarray = field(init=False, repr=False)
    _w: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        w = np.asarray(self.entry_weights, dtype=np.float64)
        if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise InputError("entry_weights", w.tolist(), "must be finite numbers >= 0")
        if self.against not in ("agents", "obstacles"):
            raise InputError("against", self.against, "must be 'agents' or 'obstacles'")
        entries = np.flatnonzero(w)
        object.__setattr__(self, "entry_weights", w)
        object.__setattr__(self, "_flat_diagonal", entries * (w.shape[0] + 1))  # positions of Q[i, i] in Q.ravel()
        object.__setattr__(self, "_w", w[entries])


class StateWeight:
    """Q(x) = Q0 + the sum of the APF terms (see the module docstring).

    Parameters
    ----------
    Q0
        Base weight, (n, n) symmetric PSD, or (n,) for a diagonal.
    law, entry_weights
        The term ``q`` over the robots this one yields to; ``law=None`` for none.
    obstacle_law, obstacle_entries
        The term ``obstacles``; ``obstacle_entries`` defaults to ``entry_weights``.
    """

    def __init__(
        self,
        Q0: Array,
        law: AvoidanceLaw | None = None,
        entry_weights: Array | None = None,
        *,
        obstacle_law: AvoidanceLaw | None = None,
        obstacle_entries: Array | None = None,
    ) -> None:
        Q0 = weight_matrix(Q0)
        n = Q0.shape[0]
        check_weights(Q0, np.eye(1), field="weights")
        terms: list[RepulsiveTerm] = []
        obstacle_w = obstacle_entries if obstacle_entries is not None else entry_weights
        specs = (("q", law, entry_weights, "agents"), ("obstacles", obstacle_law, obstacle_w, "obstacles"))
        for name, the_law, w, against in specs:
            if the_law is None:
                continue
            if w is None:
                raise InputError("entry_weights" if against == "agents" else "obstacle_entries", None, "required when an avoidance law is given")
            w = np.asarray(w, dtype=np.float64)
            if w.shape != (n,):
                raise InputError("entry_weights" if against == "agents" else "obstacle_entries", w.tolist(), f"must be {n} finite numbers >= 0")
            terms.append(RepulsiveTerm(name, the_law, w, against))  # type: ignore[arg-type]
        self.Q0 = Q0
        self.n = n
        self.terms: tuple[RepulsiveTerm, ...] = tuple(terms)
        self.law = law
        self.has_obstacle_term = obstacle_law is not None
        self.channel_names = ("apf.q",) + (("apf.obstacles",) if self.has_obstacle_term else ())
        self.uses_closing_speed = any(term.law.uses_velocity for term in terms)
        self.diagonal_weights = np.zeros((len(terms), n))
        """Row t: the entries w of term t on Q's diagonal, (terms, n) (for compiled Q assembly)."""
        for t, term in enumerate(terms):
            self.diagonal_weights[t] = term.entry_weights
        self.diagonal_weights.setflags(write=False)
        self.floor_activations = 0
        self.cap_activations = 0

    @property
    def responsible(self) -> bool:
        """Whether this weight can carry the term over other robots."""
        return self.law is not None and self.law.gain > 0

    def reset(self) -> None:
        """Zero the guard counters."""
        self.floor_activations = self.cap_activations = 0

    def evaluate(self, nearest_m: float, closing_m_s: float, obstacle_m: float, obstacle_closing_m_s: float, channels: Array) -> Array:
        """Return Q for these distances (m) and closing speeds (m/s); write each term's q into ``channels``.

        ``channels[0]`` is ``apf.q``, ``channels[1]`` ``apf.obstacles`` when present; an
        inactive term (infinite distance: nobody to yield to) adds nothing and records 1.
        """
        channels[0] = 1.0
        if not self.terms:
            return self.Q0
        Q = self.Q0.copy()
        for term in self.terms:
            if term.against == "agents":
                d, closing, slot = nearest_m, closing_m_s, 0
            else:
                d, closing, slot = obstacle_m, obstacle_closing_m_s, 1
            if d == math.inf:
                channels[slot] = 1.0
                continue
            q, floor_active, cap_active = term.law.q(d, closing)
            self.floor_activations += floor_active
            self.cap_activations += cap_active
            channels[slot] = q
            Q.flat[term._flat_diagonal] += (term.law.gain * q) * term._w
        return Q

    def coefficients(self, nearest_m: float, closing_m_s: float, obstacle_m: float, obstacle_closing_m_s: float, channels: Array, out: Array) -> None:
        """Like :meth:`evaluate` without forming Q: ``out[t]`` = L_t q_t for each term (0 when inactive).

        Then Q = Q0 + sum_t out[t] diag(diagonal_weights[t]) on the entries where w_t > 0, which
        is what :meth:`evaluate` returns (same operations, so the same bits); guards are counted
        and ``channels`` filled the same way.
        """
        channels[0] = 1.0
        for t, term in enumerate(self.terms):
            if term.against == "agents":
                d, closing, slot = nearest_m, closing_m_s, 0
            else:
                d, closing, slot = obstacle_m, obstacle_closing_m_s, 1
            if d == math.inf:
                channels[slot] = 1.0
                out[t] = 0.0
                continue
            q, floor_active, cap_active = term.law.q(d, closing)
            self.floor_activations += floor_active
            self.cap_activations += cap_active
            channels[slot] = q
            out[t] = term.law.gain * q

    def assemble(self, coefficients: Array) -> Array:
        """Q from the coefficients of :meth:`coefficients`, (n, n) (a new array)."""
        Q = self.Q0.copy()
        for term, c in zip(self.terms, coefficients, strict=True):
            if c != 0.0:
                Q.flat[term._flat_diagonal] += c * term._w
        return Q

    def __call__(self, nearest_distance_m: float, obstacle_distance_m: float = math.inf) -> WeightSample:
        """Q for a distance to the nearest robot yielded to (and to the nearest obstacle), m."""
        channels = np.ones(len(self.channel_names))
        floor, cap = self.floor_activations, self.cap_activations
        Q = self.evaluate(nearest_distance_m, 0.0, obstacle_distance_m, 0.0, channels)
        return WeightSample(Q if Q is not self.Q0 else Q.copy(), float(channels[0]), self.floor_activations > floor, self.cap_activations > cap)


class TeamCoefficients:
    """:meth:`StateWeight.coefficients` of many weights in one call (:func:`~sdreapf.avoidance.potentials.team_q`): a team's twin of the per-robot method.

    Parameters
    ----------
    weights
        The robots' weights, in the team's order.
    out
        The coefficients' table (N, T), C-contiguous float64, T at least every weight's term count:
        row k, entry t receives weight k's ``L_t q_t``; entries past a weight's terms are not written.

    After :meth:`compute`, :attr:`q` (N, 2) holds each robot's ``apf.q`` and ``apf.obstacles``
    (the first :attr:`channel_counts` [k] of them are its channels) and the weights' guard
    counters include this sample's activations, as after each weight's :meth:`StateWeight.coefficients`.
    """

    def __init__(self, weights: Sequence[StateWeight], out: Array) -> None:
        self.weights = tuple(weights)
        N, T = len(self.weights), out.shape[1]
        if out.shape[0] != N or out.dtype != np.float64 or not out.flags.c_contiguous or any(len(w.terms) > T for w in self.weights):
            raise InputError("out", list(out.shape), f"must be a C-contiguous float64 table of {N} rows and at least every weight's term count")
        laws = np.zeros((N, T, LAW_FIELDS))
        against = np.full((N, T), -1, dtype=np.int64)
        for k, weight in enumerate(self.weights):
            for t, term in enumerate(weight.terms):
                laws[k, t] = term.law.table_row()
                against[k, t] = 0 if term.against == "agents" else 1
        self._laws, self._against, self._out = laws, against, out
        # the ahead-of-time export (every argument here and in compute is a C-contiguous array the package made), else the
        # dispatcher itself: no stand-in's Python call at every sample
        self._team_q = accel.dispatcher(accel.ahead_of_time("avoidance.potentials", "team_q", team_q))
        self.q = np.ones((N, 2))
        self.guards = np.zeros((N, 2), dtype=np.int64)
        self.channel_counts = tuple(len(w.channel_names) for w in self.weights)
        """Robot k's ``apf.*`` channels: the first ``channel_counts[k]`` entries of ``q[k]``."""

    def compute(self, rows: np.ndarray, nearest: Array, closing: Array, obstacle: Array, obstacle_closing: Array) -> None:
        """The coefficients of this sample into ``out``, the ``apf.*`` values into :attr:`q`, the guard activations onto each weight's counters.

        Robot k reads entry ``rows[k]`` (int64) of the scene's (N_team,) distances (m) and closing
        speeds (m/s); ``closing`` and ``obstacle_closing`` are read only by laws that use the closing speed.
        """
        if self._team_q(rows, nearest, closing, obstacle, obstacle_closing, self._laws, self._against, self._out, self.q, self.guards):
            self.credit(self.guards)

    @property
    def tables(self) -> tuple[Array, np.ndarray]:
        """``(laws (N, T, LAW_FIELDS), against (N, T))``: what :func:`~sdreapf.avoidance.potentials.team_q` reads besides the distances."""
        return self._laws, self._against

    def credit(self, guards: np.ndarray) -> None:
        """Add ``guards`` (N, 2) int64, floor and cap activations per robot (of one sample or summed over several), onto each weight's counters."""
        for weight, (floors, caps) in zip(self.weights, guards.tolist(), strict=True):  # Python ints, as the scalar law's flags add up
            if floors or caps:
                weight.floor_activations += floors
                weight.cap_activations += caps


def describe_terms(weight: StateWeight) -> Sequence[dict[str, object]]:
    """JSON-ready description of the terms (name, against, gain, power, entries)."""
    return [
        {"name": t.name, "against": t.against, "gain": t.law.gain, "power": t.law.power, "d_ref_m": t.law.d_ref_m, "entries": t.entry_weights.tolist()}
        for t in weight.terms
    ]
