r"""The scalar APF law q(d) of the paper, with its guards and the optional velocity factor.

.. math::

    q(d) = \begin{cases} (d_{ref}/d)^p & d < d_{ref} \\ (d/d_{ref})^p & d \ge d_{ref}\ (\text{switched}) \end{cases}
    \qquad
    q_v(d, \dot s) = q(d)\,\big(1 + k_v \max(0, \dot s)\big)

with power :math:`p > 0`, switch distance :math:`d_{ref}` (m; the paper's 1 m), closing speed
:math:`\dot s = -\dot d` (m/s, positive while approaching) and velocity gain :math:`k_v \ge 0`
(s/m; 0, the default, is the paper's law). With :math:`d_{ref} = 1` m and :math:`k_v = 0` this is
exactly the paper's switched law (eqs. 7 and 12): 1/d^p inside, d^p outside, 1 at the switch.

Guards, both parameters, every activation counted: ``d_floor_m`` (d is raised to it before the
power; it also stands for every non-positive d, i.e. contact) and ``q_max`` (q saturates there).
The power is evaluated only when :math:`p\,|\ln(d/d_{ref})| \le \ln q_{max}`, so no finite input
overflows (any power, any distance from 1e-300 to 1e300): beyond that q is ``q_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import accel
from ..errors import InputError

LAW_FIELDS = 8
"""Entries of a law's row in a team's law table (:meth:`AvoidanceLaw.table_row`, :func:`team_q`)."""


@dataclass(frozen=True, slots=True)
class AvoidanceLaw:
    """The scalar APF law q(d) with its guards.

    Attributes
    ----------
    power
        Exponent p > 0 (dimensionless).
    gain
        Gain L >= 0 (dimensionless); 0 turns the term off.
    d_ref_m
        Switch distance d_ref (m), default 1 m as in the paper.
    switched
        If False, q = (d_ref/d)^p everywhere (the paper's small-workspace law, eq. 7).
    d_floor_m
        Distances below this (m) are raised to it before the power; keeps q finite at d <= 0.
    q_max
        Upper cap on q (dimensionless); keeps Q finite for close, or far (switched), robots.
    velocity_gain_s_per_m
        k_v >= 0 (s/m): q is multiplied by 1 + k_v max(0, closing speed); 0 is the paper's law.
    """

    power: float = 7.0
    gain: float = 1.0
    d_ref_m: float = 1.0
    switched: bool = True
    d_floor_m: float = 1e-2
    q_max: float = 1e8
    velocity_gain_s_per_m: float = 0.0
    log_q_max: float = field(init=False, repr=False, compare=False)
    """ln(q_max), kept: q(d) runs at every sample."""

    def __post_init__(self) -> None:
        checks = (
            ("power", self.power, self.power > 0),
            ("gain", self.gain, self.gain >= 0),
            ("d_ref_m", self.d_ref_m, self.d_ref_m > 0),
            ("d_floor_m", self.d_floor_m, 0 < self.d_floor_m < self.d_ref_m),
            ("q_max", self.q_max, self.q_max >= 1),
            ("velocity_gain_s_per_m", self.velocity_gain_s_per_m, self.velocity_gain_s_per_m >= 0),
        )
        for name, value, ok in checks:
            if not (isinstance(value, int | float) and math.isfinite(value) and ok):
                raise InputError(name, value, "out of range (power > 0, gain >= 0, 0 < d_floor_m < d_ref_m, q_max >= 1, velocity_gain_s_per_m >= 0)")
        if not math.isfinite(self.gain * self.q_max):
            raise InputError("gain", self.gain, f"gain x q_max = {self.gain:g} x {self.q_max:g} overflows")
        object.__setattr__(self, "log_q_max", math.log(self.q_max))

    @property
    def uses_velocity(self) -> bool:
        """Whether the closing speed enters q."""
        return self.velocity_gain_s_per_m > 0

    def table_row(self) -> tuple[float, ...]:
        """The law as :data:`LAW_FIELDS` numbers, for :func:`team_q`.

        ``(power, gain, d_ref_m, switched, d_floor_m, q_max, velocity_gain_s_per_m, log_q_max)``, switched as 1 or 0.
        """
        return (
            float(self.power),
            float(self.gain),
            float(self.d_ref_m),
            1.0 if self.switched else 0.0,
            float(self.d_floor_m),
            float(self.q_max),
            float(self.velocity_gain_s_per_m),
            self.log_q_max,
        )

    def q(self, d: float, closing_speed: float = 0.0) -> tuple[float, bool, bool]:
        """Return ``(q, floor_active, cap_active)`` for a distance d (m) and closing speed (m/s)."""
        floor_active = not d >= self.d_floor_m  # also NaN-safe: NaN counts as contact
        ratio = (self.d_floor_m if floor_active else d) / self.d_ref_m
        exponent = self.power if (self.switched and ratio >= 1.0) else -self.power
        cap_active = exponent * math.log(ratio) > self.log_q_max
        value = self.q_max if cap_active else ratio**exponent
        if self.velocity_gain_s_per_m > 0 and closing_speed > 0:
            factor = 1.0 + self.velocity_gain_s_per_m * closing_speed
            if not factor * value <= self.q_max:  # also catches an inf factor
                return self.q_max, floor_active, True
            value *= factor
        return value, floor_active, cap_active


@accel.njit
def team_q(
    rows: np.ndarray,
    nearest: np.ndarray,
    closing: np.ndarray,
    obstacle: np.ndarray,
    obstacle_closing: np.ndarray,
    laws: np.ndarray,
    against: np.ndarray,
    coefs: np.ndarray,
    q: np.ndarray,
    guards: np.ndarray,
) -> int:
    r"""The coefficients :math:`c_{k,t} = L_t q_t(d, \dot s)` of many robots' weight terms at once, as :meth:`AvoidanceLaw.q` computes each.

    Robot k reads row ``rows[k]`` of the scene's (N_team,) distances (m) and closing speeds (m/s):
    ``nearest``/``closing`` for a term against robots, ``obstacle``/``obstacle_closing`` for one
    against obstacles. ``laws`` (N, T, :data:`LAW_FIELDS`) holds each term's
    :meth:`AvoidanceLaw.table_row`, ``against`` (N, T) its set (0 robots, 1 obstacles, -1 no term).
    Writes ``coefs`` (N, T) (0 for an inactive term: infinite distance), ``q`` (N, 2) the
    channels ``apf.q``, ``apf.obstacles`` (1 when inactive or absent) and ``guards`` (N, 2) the
    floor and cap activations of this sample; returns their total. The same operations in the
    same order as the scalar law, so the same bits.
    """
    total = 0
    for k in range(rows.shape[0]):
        i = rows[k]
        q[k, 0] = 1.0
        q[k, 1] = 1.0
        floors = 0
        caps = 0
        for t in range(against.shape[1]):
            slot = against[k, t]
            if slot < 0:
                continue
            if slot == 0:
                d = nearest[i]
                speed = closing[i]
            else:
                d = obstacle[i]
                speed = obstacle_closing[i]
            if d == math.inf:
                coefs[k, t] = 0.0
                continue
            power, gain, d_ref, switched, d_floor, q_max, velocity_gain, log_q_max = laws[k, t]
            floor_active = not d >= d_floor
            ratio = (d_floor if floor_active else d) / d_ref
            exponent = power if (switched != 0.0 and ratio >= 1.0) else -power
            cap_active = exponent * math.log(ratio) > log_q_max
            value = q_max if cap_active else ratio**exponent
            if velocity_gain > 0 and speed > 0:
                factor = 1.0 + velocity_gain * speed
                if not factor * value <= q_max:
                    value = q_max
                    cap_active = True
                else:
                    value *= factor
            floors += floor_active
            caps += cap_active
            q[k, slot] = value
            coefs[k, t] = gain * value
        guards[k, 0] = floors
        guards[k, 1] = caps
        total += floors + caps
    return total
