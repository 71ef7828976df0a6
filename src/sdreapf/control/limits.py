r"""Input limits: a box :math:`u_{lo} \le u \le u_{hi}` per input, and a wrapper that clips any controller.

:class:`InputLimits` is what every method is given (``[controller.limits]`` in a scenario, units of
the model's inputs, e.g. N and N m for the hexarotor's :math:`[F_B, \tau_B]`). The team methods
(CBF-QP, ORCA) put it inside their optimisation; the others (SDRE, LQR, APF-force) are wrapped in a
:class:`LimitedController`, which applies the saturation

.. math::

    u = \min(\max(u_{c}, u_{lo}), u_{hi}) \quad \text{(entry by entry)}

to the wrapped controller's input :math:`u_c` and counts the samples where it changed anything
(channel ``limits.saturated``: 1 at such a sample, else 0; report count ``saturated_samples``).
Clipping after the fact can break what the wrapped controller promised (stability, avoidance):
that is the point of counting it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ControlFailure, InputError
from ..models.base import Array
from .base import Controller, ControllerReport, ControlOutput

if TYPE_CHECKING:
    from ..avoidance.scene import Scene


@dataclass(frozen=True)
class InputLimits:
    """Box limits of the inputs, (m,) each; -inf / +inf for an unlimited side.

    Raises :class:`~sdreapf.errors.InputError` for shapes that differ or are not 1-D, nan, a lower
    bound of +inf or an upper bound of -inf, or ``lower > upper`` anywhere.
    """

    lower: Array
    upper: Array

    def __post_init__(self) -> None:
        lower = np.array(self.lower, dtype=np.float64)
        upper = np.array(self.upper, dtype=np.float64)
        if lower.ndim != 1:
            raise InputError("lower", lower.tolist(), "must be a list of numbers, one per input")
        if upper.shape != lower.shape:
            raise InputError("upper", upper.tolist(), f"must have {lower.shape[0]} entries like lower")
        for name, values in (("lower", lower), ("upper", upper)):
            if np.any(np.isnan(values)):
                raise InputError(name, values.tolist(), "must not contain nan")
        if np.any(lower == np.inf) or np.any(upper == -np.inf):
            raise InputError("lower" if np.any(lower == np.inf) else "upper", (lower.tolist(), upper.tolist()), "a bound excludes every input")
        bad = np.flatnonzero(lower > upper)
        if bad.size:
            j = int(bad[0])
            raise InputError(f"lower[{j}]", float(lower[j]), f"must be <= upper[{j}] = {float(upper[j])}")
        lower.flags.writeable = False
        upper.flags.writeable = False
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @classmethod
    def symmetric(cls, bound: Array) -> InputLimits:
        """Limits ``-bound <= u <= bound``, (m,)."""
        b = np.asarray(bound, dtype=np.float64)
        return cls(-b, b)

    @property
    def size(self) -> int:
        """Number of inputs m."""
        return int(self.lower.shape[0])

    def clip(self, u: Array) -> Array:
        """``u`` (m,) clipped into the box (a new array)."""
        return np.minimum(np.maximum(u, self.lower), self.upper)

    def contains(self, u: Array, tol: float = 0.0) -> bool:
        """Whether ``lower - tol <= u <= upper + tol`` entry by entry."""
        return bool(np.all(u >= self.lower - tol) and np.all(u <= self.upper + tol))


class LimitedController:
    """Any :class:`~sdreapf.control.base.Controller` with its input clipped by :class:`InputLimits`.

    ``kind`` and ``goal`` are the inner controller's; the channels are the inner ones plus
    ``limits.saturated``. ``u_ff`` is passed through unchanged (the feed-forward the inner
    controller meant), so ``u - u_ff`` is the feedback actually applied. Limits of another size
    than the input end the run at the first sample (:class:`~sdreapf.errors.ControlFailure`;
    :func:`sdreapf.config.build.build` refuses them before).
    """

    def __init__(self, inner: Controller, limits: InputLimits) -> None:
        self.inner = inner
        self.limits = limits
        self.kind = inner.kind
        self.goal = inner.goal
        self.channel_names = (*inner.channel_names, "limits.saturated")
        self._slot = len(inner.channel_names)
        self._saturated = 0
        self._first: float | None = None

    def reset(self) -> None:
        """Reset the inner controller and the saturation count."""
        self.inner.reset()
        self._saturated = 0
        self._first = None

    def step(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """The inner controller's input, clipped; ``limits.saturated`` is 1 where clipping changed it."""
        out = self.inner.step(i, x, scene, channels[: self._slot])
        if out.u.shape != (self.limits.size,):
            raise ControlFailure("control_failure", f"the input limits have {self.limits.size} entries, the controller's input {out.u.shape[0]}")
        u = self.limits.clip(out.u)
        saturated = bool(np.any(u != out.u))
        channels[self._slot] = 1.0 if saturated else 0.0
        if saturated:
            if self._first is None:
                self._first = scene.t
            self._saturated += 1
        return ControlOutput(u, out.u_ff)

    def report(self) -> ControllerReport:
        """The inner report with ``saturated_samples`` added (and the first saturation as an event)."""
        inner = self.inner.report()
        events = inner.events if self._first is None else (*inner.events, f"input limits first clipped the input at t = {self._first:.6g} s")
        return replace(inner, counts={**inner.counts, "saturated_samples": self._saturated}, events=events)
