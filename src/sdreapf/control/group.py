r"""Policies: what steps a group of robots at each sample, with the run's context given once.

The team loop holds a list of policies; each owns some robots of the scene (its **rows**, in the
scene's order) and, at sample k,

    policy.step(scene, states, channels, outputs)

computes the inputs of all its robots at once: ``states[i]`` (n_i,) is robot i's state,
``channels[i]`` the row of its diagnostic channels for this sample (filled in place), and the
policy writes :class:`~.base.ControlOutput` ``outputs[i]`` for each of its rows i. A policy that
cannot produce an input raises :class:`~sdreapf.errors.ControlFailure`.

* :class:`PerRobot` adapts one robot's :class:`~.base.Controller` (the SDRE regulator, LQR,
  APF-force, the limits wrapper, a user's controller) unchanged: its step is the controller's step.
* A **group policy** (CBF-QP's centralized filter, ORCA) decides for all its robots in one call.
  Each of its robots carries a :class:`GroupMember` as its ``Agent.controller`` (goal, channel
  names, report) and the policy as its ``Agent.policy``.

:class:`RunContext` carries what every policy may need once, at :meth:`Policy.reset`: the control
period and duration, the robots' names, kinds and goals. ``range_m`` declares how far the policy
reads other robots (m of avoidance distance): the loop measures only the pairs within the largest
declared range (and the responsibility rule's), see :mod:`sdreapf.sim.simulate`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..errors import ControlFailure, InputError
from ..models.base import Array
from ..models.compiled import ModelKernels
from ..models.kind import RobotKind
from .base import Controller, ControllerReport, ControlOutput

if TYPE_CHECKING:
    from ..avoidance.scene import Scene


@dataclass(frozen=True)
class RunContext:
    """What a run gives every policy once: time stepping, and who the robots are.

    Attributes
    ----------
    dt_s
        The control period (s): inputs are held over it.
    t_final_s
        The run's duration (s).
    names
        Every robot's name, in the scene's order (N,).
    kinds
        Every robot's :class:`~sdreapf.models.kind.RobotKind` (N,).
    goals
        Every robot's goal state, (n_i,) each.
    """

    dt_s: float
    t_final_s: float
    names: tuple[str, ...]
    kinds: tuple[RobotKind, ...]
    goals: tuple[Array, ...]


class SegmentOwner(Protocol):
    """The policy behind :class:`SegmentParts`: it takes a fused segment's outcome back."""

    def settle_segment(self, parts: SegmentParts, count: int, guards: np.ndarray) -> None:
        """The bookkeeping of ``count`` samples the segment ran whole (``guards`` (N, 2): their guard activations, summed)."""

    def finish_control(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput], u: Array, u_ff: Array) -> None:
        """The rest of a sample's control after the segment stopped in it (``u``, ``u_ff`` (N, m): the compiled step's outputs)."""


@dataclass(frozen=True, eq=False)
class SegmentParts:
    """An SDRE group's arrays (:class:`~.sdre_group.SDREGroup`) for a fused segment of the team loop (:mod:`sdreapf.sim.segment`); the group's own, not copies.

    Attributes
    ----------
    kernels
        The design model's kind: its compiled step is the one the group calls.
    fixed
        The group step's arguments after the states, in its order: ``p, goal, Q0, weights, coefs``
        (stacked), ``dt``, and the stacked warm state ``ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out``.
    laws, against, q, guards
        The team's coefficient tables and outputs (:class:`~sdreapf.avoidance.weights.TeamCoefficients`).
    info, codes
        (N, STEP_INFO) and (N,): each robot's step info and code of the last compiled call.
    rows
        (N,) int64: the scene rows of the robots (0..N-1).
    residual_slot
        (N,) int64: where ``riccati.residual`` goes in each robot's channels.
    ratio_limit
        (N,): the sampling ratio above which a sample is reported (inf: the robot has no control period).
    maxima
        (N, 2): each robot's largest residual and sampling ratio so far; the segment carries them on.
    uses_closing
        Whether a weight reads closing speeds.
    group
        The policy (:class:`~.sdre_group.SDREGroup`, or a filter around one): :meth:`settle` and
        :meth:`finish` hand the segment's outcome back to it.
    filter, filter_name, filter_args
        A compiled filter of the group's inputs at every sample, ``filter(stage, X, u, points,
        surface, channel_rows, filter_args) -> int``, its name in the segment's, and its arguments
        (the filter's own arrays); None: the group's inputs are the robots'. Stage 0 comes after
        the scene's points (N, dim) and surface distances (N, N), before the rule and the group's
        steps (nonzero: the loop's Python does the whole sample); stage 1 after the group's steps,
        with ``u`` (N, m) their inputs, which it replaces by the filtered ones (nonzero: the group
        settles its control and the policy finishes the sample in Python, :meth:`finish`).
    """

    kernels: ModelKernels
    fixed: tuple[object, ...]
    laws: Array
    against: np.ndarray
    q: Array
    guards: np.ndarray
    info: Array
    codes: np.ndarray
    rows: np.ndarray
    residual_slot: np.ndarray
    ratio_limit: Array
    maxima: Array
    uses_closing: bool
    group: SegmentOwner
    filter: object = None
    filter_name: str = ""
    filter_args: tuple[object, ...] = ()

    def settle(self, count: int, guards: np.ndarray) -> None:
        """:meth:`SegmentOwner.settle_segment` of these parts."""
        self.group.settle_segment(self, count, guards)

    def finish(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput], u: Array, u_ff: Array) -> None:
        """:meth:`SegmentOwner.finish_control`."""
        self.group.finish_control(scene, states, channels, outputs, u, u_ff)


class Policy(ABC):
    """Steps a group of robots together (module docstring).

    Attributes
    ----------
    kind
        The method's name (``"sdre"``, ``"cbf-qp"``, ...).
    range_m
        How far the policy reads other robots, m of avoidance distance: 0 when it reads only what
        the responsibility rule gives (``scene.nearest``), inf when it needs every pair.
    group_key
        Declared by the method that made a per-robot policy: robots whose policies share a key (not
        None) may be stepped together by one group policy of that method (the SDRE's
        :class:`~sdreapf.control.sdre_group.SDREGroup`); None: never.
    """

    kind: str
    range_m: float = math.inf
    group_key: Hashable | None = None

    @property
    @abstractmethod
    def controllers(self) -> tuple[Controller, ...]:
        """Each robot's ``Agent.controller``, in the policy's order (goal, channel names, report)."""

    @abstractmethod
    def reset(self, context: RunContext, rows: tuple[int, ...]) -> None:
        """Start a run: ``rows`` are the scene indices of the policy's robots, in its own order."""

    @abstractmethod
    def step(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput]) -> None:
        """Write ``outputs[i]`` for each of the policy's rows i; fill ``channels[i]`` in place."""

    def blame(self) -> str:
        """Who a numerical failure inside :meth:`step` is reported against."""
        return f"the {self.kind} policy"

    def segment_parts(self) -> SegmentParts | None:
        """What the team loop's fused segments (:mod:`sdreapf.sim.segment`) run this policy's next samples with; None (the default): sample by sample."""
        return None


class PerRobot(Policy):
    """One robot stepped by its own :class:`~.base.Controller` (any of them, unchanged).

    ``range_m`` is the controller's reach (see :class:`Policy`); the default, inf, measures every
    pair, which is always right. ``group_key`` as in :class:`Policy`.
    """

    def __init__(self, controller: Controller, range_m: float = math.inf, group_key: Hashable | None = None) -> None:
        if not (range_m >= 0):
            raise InputError("range_m", range_m, "must be >= 0 (m; inf: every pair)")
        self.controller = controller
        self.kind = controller.kind
        self.range_m = float(range_m)
        self.group_key = group_key
        self.row = -1
        self.name = ""

    @property
    def controllers(self) -> tuple[Controller, ...]:
        """The one controller."""
        return (self.controller,)

    def reset(self, context: RunContext, rows: tuple[int, ...]) -> None:
        """Reset the controller and remember the robot's row."""
        if len(rows) != 1:
            raise InputError("rows", list(rows), "a per-robot policy steps exactly one robot")
        self.row = rows[0]
        self.name = context.names[self.row]
        self.controller.reset()

    def step(self, scene: Scene, states: Sequence[Array], channels: Sequence[Array], outputs: list[ControlOutput]) -> None:
        """The controller's step for its robot."""
        i = self.row
        outputs[i] = self.controller.step(i, states[i], scene, channels[i])

    def blame(self) -> str:
        """The robot's controller."""
        return f"the controller of {self.name}"


class GroupPolicy(Policy):
    """A policy of several robots; each robot's ``Agent.controller`` is one of :attr:`members`.

    Subclasses implement :meth:`step`, :meth:`start` (the per-run reset) and :meth:`report`; the
    members give the loop each robot's goal, channel names and report.
    """

    def __init__(self, kind: str, goals: Sequence[Array], channel_names: Sequence[tuple[str, ...]]) -> None:
        if len(goals) != len(channel_names) or not goals:
            raise InputError("goals", len(goals), "need one goal and one channel-name tuple per robot (and at least one robot)")
        self.kind = kind
        self.rows: tuple[int, ...] = ()
        self.names: tuple[str, ...] = ()
        self.members = tuple(GroupMember(self, k, goal, names) for k, (goal, names) in enumerate(zip(goals, channel_names, strict=True)))

    @property
    def controllers(self) -> tuple[Controller, ...]:
        """The members."""
        return self.members

    def reset(self, context: RunContext, rows: tuple[int, ...]) -> None:
        """Remember the rows (one per member, in the members' order), then :meth:`start`."""
        if len(rows) != len(self.members):
            raise InputError("rows", list(rows), f"the {self.kind} policy has {len(self.members)} robots")
        self.rows = rows
        self.names = tuple(context.names[i] for i in rows)
        self.start(context)

    @abstractmethod
    def start(self, context: RunContext) -> None:
        """Forget everything from a previous run; ``context.dt_s`` is the control period."""

    @abstractmethod
    def report(self, member: int) -> ControllerReport:
        """What the policy did for member ``member`` over the run."""

    def blame(self) -> str:
        """The group and its robots."""
        shown = ", ".join(self.names[:3]) + (", ..." if len(self.names) > 3 else "")
        return f"the {self.kind} policy of {shown}"


class GroupMember:
    """One robot of a :class:`GroupPolicy`, as the loop and the results see a controller (:class:`~.base.Controller`).

    It has the robot's goal, channel names and report; its inputs come from its policy, which the
    loop steps (``Agent.policy``), so calling :meth:`step` directly is an error.
    """

    def __init__(self, policy: GroupPolicy, index: int, goal: Array, channel_names: tuple[str, ...]) -> None:
        self.policy = policy
        self.index = index
        self.kind = policy.kind
        self.goal = goal
        self.channel_names = channel_names

    def reset(self) -> None:
        """Nothing: the policy is reset by the loop."""

    def step(self, i: int, x: Array, scene: Scene, channels: Array) -> ControlOutput:
        """Refused: a member is stepped by its policy."""
        why = f"robot {i} is a member of a {self.kind} group policy: give its Agent the policy (Agent(..., policy=member.policy))"
        raise ControlFailure("control_failure", why)

    def report(self) -> ControllerReport:
        """The policy's report for this robot."""
        return self.policy.report(self.index)
