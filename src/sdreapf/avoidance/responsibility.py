r"""Who yields to whom: the paper's "switch" that assigns responsibility for collision avoidance.

A rule fills the boolean matrix :math:`Y` of the scene at every sample: :math:`Y_{ij}` = robot i
carries the avoidance term for robot j (i *yields* to j). Robot i's term then measures
:math:`d_i = \min_{j: Y_{ij}} d_{ij}`. Rules, with :math:`d_{ij}` the scene's avoidance distance:

``static``
    :math:`Y_{ij} = [i \in S]` for :math:`j \ne i`, with S the scenario's ``responsible`` list:
    the paper's set-up (one responsible robot), fixed for the whole run.

``priority``
    A total order (``order``: first = highest priority). For a *close* pair the lower-priority
    robot yields: :math:`Y_{ij} = c_{ij}\,[\mathrm{rank}_i > \mathrm{rank}_j]`. Robots not named in the
    order come after the named ones, by their position in the scenario.

``farther-yields``
    From the state: of a close pair, the robot farther from its goal yields (the one nearer its
    goal keeps its course and arrives), with :math:`g_i = \|h_i - h_{g,i}\|`:
    a pair that becomes close gets :math:`Y_{ij} = [g_i > g_j]` (ties: the later robot yields);
    while it stays close the assignment changes only when the other robot is farther by more
    than ``hysteresis_m``: :math:`Y_{ij} \leftarrow [g_i - g_j > h]` or
    :math:`\leftarrow \neg [g_j - g_i > h]`, else kept.

Closeness has hysteresis too: a pair becomes close when :math:`d_{ij} < r` (``range_m``, default
inf: every pair is always close) and stops being close when :math:`d_{ij} \ge r + h`.

Range: :attr:`ResponsibilityRule.range_m` is the avoidance distance beyond which a rule never
sets :math:`Y_{ij}` (``priority`` and ``farther-yields``: :math:`r + h`, where a held close pair
stops being close; ``static``: inf when some robot is responsible, 0 when none is). Since a
robot's avoidance term measures only the robots it yields to, the scene needs to measure only
the pairs within that range (culling, :mod:`.scene`); :meth:`ResponsibilityRule.assign_pairs`
is the same rule on the measured pairs, :math:`O(P)` instead of :math:`O(N^2)`.

Three or more robots close at once: rules decide pair by pair and :math:`Y` is antisymmetric.
``priority`` and (outside the hysteresis band) ``farther-yields`` order the robots strictly, so in a
cluster of k robots the highest-standing one yields to nobody, the next to one, ..., the lowest to
all k - 1, and every robot but one carries a term (over the nearest robot it yields to). Inside the
hysteresis band a held decision may disagree with the order; each pair still has exactly one
robot yielding.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from .scene import _squared_norms

if TYPE_CHECKING:  # a rule only reads and fills the scene's arrays
    from .scene import Scene

RULES = ("static", "priority", "farther-yields")

FUSED_FIXED, FUSED_FARTHER_YIELDS, FUSED_PRIORITY = 0, 1, 2
"""The rules a fused segment of the team loop (:mod:`sdreapf.sim.segment`) assigns in compiled code, as each
rule's :meth:`~ResponsibilityRule.assign` does on every pair (:attr:`ResponsibilityRule.fused_kind`)."""


class ResponsibilityRule(abc.ABC):
    """Fills ``scene.yields`` at every sample."""

    name: str = ""
    fixed: bool = False
    """True when the assignment never changes during a run (the loop then records it once)."""

    supports_pairs: bool = False
    """True when :meth:`assign_pairs` is implemented (the scene may then cull far pairs)."""

    fused_kind: int = -1
    """How a fused segment of the team loop assigns this rule in compiled code (:data:`FUSED_FIXED`, ...; -1: it cannot)."""

    def fused_state(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """``(close (N, N) bool, lower (N, N) bool, range_m, hysteresis_m)``: the arrays a fused segment updates in place and reads.

        The default (a fixed rule) has nothing to update: empty arrays and zeros.
        """
        empty = np.zeros((0, 0), dtype=bool)
        return empty, empty, 0.0, 0.0

    @property
    def range_m(self) -> float:
        """Avoidance distance (m) at and beyond which this rule never sets ``Y_ij`` (inf: no such bound)."""
        return math.inf

    def reset(self, n_agents: int) -> None:  # noqa: B027 - stateless rules need no reset
        """Forget what was assigned before (a run starts)."""

    @abc.abstractmethod
    def assign(self, scene: Scene) -> None:
        """Fill ``scene.yields`` (N, N) in place from the scene's measurements."""

    def assign_pairs(self, scene: Scene) -> None:
        """The same as :meth:`assign` from the measured pairs only (``scene.pair_i``, ``pair_j``, ``pair_avoidance``).

        Entries of ``scene.yields`` outside the measured pairs must end False; the scene guarantees
        that every pair within :attr:`range_m` is measured.
        """
        raise NotImplementedError(f"{type(self).__name__} has no pairwise form")


class StaticRule(ResponsibilityRule):
    """The listed robots yield to every other robot, always (the paper)."""

    name = "static"
    fixed = True
    fused_kind = FUSED_FIXED

    def __init__(self, responsible: Sequence[int], n_agents: int) -> None:
        self.matrix = np.zeros((n_agents, n_agents), dtype=bool)
        for i in responsible:
            self.matrix[i, :] = True
        np.fill_diagonal(self.matrix, False)
        self.supports_pairs = not self.matrix.any()  # a responsible robot measures every other one: no range

    @property
    def range_m(self) -> float:
        """Infinite when some robot is responsible (it yields to every other one, at any distance), else 0."""
        return math.inf if self.matrix.any() else 0.0

    def assign(self, scene: Scene) -> None:
        """Copy the fixed assignment."""
        np.copyto(scene.yields, self.matrix)

    def assign_pairs(self, scene: Scene) -> None:
        """Nobody is responsible (the only case with a range): nothing to assign."""
        if self.matrix.any():
            raise NotImplementedError("a static rule with responsible robots has no range")


class _CloseRule(ResponsibilityRule):
    """A pairwise rule applied to close pairs, with hysteresis on closeness."""

    supports_pairs = True

    def __init__(self, range_m: float, hysteresis_m: float) -> None:
        if not (range_m > 0):
            raise InputError("responsibility.range_m", range_m, "must be > 0 (m; inf: every pair)")
        if not (math.isfinite(hysteresis_m) and hysteresis_m >= 0):
            raise InputError("responsibility.hysteresis_m", hysteresis_m, "must be a finite number >= 0 (m)")
        self.close_range_m = range_m
        self.hysteresis_m = hysteresis_m
        self._close: np.ndarray | None = None
        self._close_i = self._close_j = np.zeros(0, dtype=np.intp)  # the close pairs (i < j) of the last pairwise sample
        self._set_i = self._set_j = np.zeros(0, dtype=np.intp)  # the entries of Y set True by the last pairwise sample

    @property
    def range_m(self) -> float:
        """The close range plus the hysteresis (m): a pair this far apart is not close, whatever it was."""
        return self.close_range_m + self.hysteresis_m

    def reset(self, n_agents: int) -> None:
        """No pair is close before the first sample."""
        self._close = np.zeros((n_agents, n_agents), dtype=bool)
        self._close_i = self._close_j = self._set_i = self._set_j = np.zeros(0, dtype=np.intp)

    def fused_state(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """``(close, lower, range_m, hysteresis_m)``: the last sample's close pairs (a fused segment updates them in place), who ranks lower, the distances."""
        if self._close is None:
            raise RuntimeError("the rule has not been reset for a run")
        return self._close, self._lower_rank(), self.close_range_m, self.hysteresis_m

    def _lower_rank(self) -> np.ndarray:
        """(N, N) bool: i ranks lower than j (:class:`PriorityRule`); others: not read."""
        return np.zeros((0, 0), dtype=bool)

    def _update_close(self, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
        """Return (close now, close at the previous sample)."""
        was = self._close if self._close is not None else np.zeros_like(scene.yields)
        d = scene.avoidance
        close = np.where(was, d < self.close_range_m + self.hysteresis_m, d < self.close_range_m)
        np.fill_diagonal(close, False)
        self._close = close
        return close, was

    def _update_close_pairs(self, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
        """Pairwise :meth:`_update_close`: (close now, close before) per measured pair; only [i, j], i < j, is kept."""
        if self._close is None:
            self.reset(scene.n_agents)
        matrix: np.ndarray = self._close  # type: ignore[assignment]  # set by reset
        i, j, d = scene.pair_i, scene.pair_j, scene.pair_avoidance
        was = matrix[i, j]
        close = np.where(was, d < self.close_range_m + self.hysteresis_m, d < self.close_range_m)
        matrix[self._close_i, self._close_j] = False  # pairs not measured now are beyond r + h: not close
        self._close_i, self._close_j = i[close], j[close]
        matrix[self._close_i, self._close_j] = True
        return close, was

    def _set_pairs(self, scene: Scene, ij: np.ndarray, ji: np.ndarray) -> None:
        """Write Y for the measured pairs: i yields to j where ``ij``, j to i where ``ji``; clear the last sample's."""
        Y = scene.yields
        Y[self._set_i, self._set_j] = False
        i, j = scene.pair_i, scene.pair_j
        self._set_i = np.concatenate((i[ij], j[ji]))
        self._set_j = np.concatenate((j[ij], i[ji]))
        Y[self._set_i, self._set_j] = True


class PriorityRule(_CloseRule):
    """Of a close pair, the robot of lower priority yields."""

    name = "priority"
    fused_kind = FUSED_PRIORITY

    def __init__(self, rank: Sequence[int], range_m: float = math.inf, hysteresis_m: float = 0.05) -> None:
        super().__init__(range_m, hysteresis_m)
        r = np.asarray(rank)
        self._lower = np.ascontiguousarray(r[:, None] > r[None, :])

    def _lower_rank(self) -> np.ndarray:
        return self._lower

    def assign(self, scene: Scene) -> None:
        """Y = close and lower rank."""
        close, _ = self._update_close(scene)
        np.logical_and(close, self._lower, out=scene.yields)

    def assign_pairs(self, scene: Scene) -> None:
        """Y = close and lower rank, on the measured pairs."""
        close, _ = self._update_close_pairs(scene)
        i, j = scene.pair_i, scene.pair_j
        self._set_pairs(scene, close & self._lower[i, j], close & self._lower[j, i])


class FartherYieldsRule(_CloseRule):
    """Of a close pair, the robot farther from its goal yields (with hysteresis)."""

    name = "farther-yields"
    fused_kind = FUSED_FARTHER_YIELDS

    def reset(self, n_agents: int) -> None:
        """No pair is close, nothing assigned."""
        super().reset(n_agents)
        self._later = np.arange(n_agents)[:, None] > np.arange(n_agents)[None, :]

    def assign(self, scene: Scene) -> None:
        """New close pairs: the farther yields; held pairs switch beyond the hysteresis."""
        close, was = self._update_close(scene)
        g = _goal_distances(scene)
        G = g[:, None] - g[None, :]
        fresh = (G > 0) | ((G == 0) & self._later)
        held = np.where(G > self.hysteresis_m, True, np.where(G < -self.hysteresis_m, False, scene.yields))
        np.logical_and(close, np.where(was, held, fresh), out=scene.yields)

    def assign_pairs(self, scene: Scene) -> None:
        """The same decisions on the measured pairs (i < j: "i later than j" never holds, "j later" always)."""
        close, was = self._update_close_pairs(scene)
        i, j = scene.pair_i, scene.pair_j
        g = _goal_distances(scene)
        G = g[i] - g[j]  # G_ji = -G exactly (IEEE subtraction is antisymmetric)
        h = self.hysteresis_m
        Y = scene.yields
        held_ij = np.where(G > h, True, np.where(G < -h, False, Y[i, j]))
        held_ji = np.where(-G > h, True, np.where(-G < -h, False, Y[j, i]))
        fresh_ij, fresh_ji = G > 0, G <= 0
        self._set_pairs(scene, close & np.where(was, held_ij, fresh_ij), close & np.where(was, held_ji, fresh_ji))


def _goal_distances(scene: Scene) -> np.ndarray:
    """(N,) each robot's distance to its goal point (m): the entries' squares summed left to right (as a compiled loop sums them), then the root."""
    return np.sqrt(_squared_norms(scene.points - scene.goal_points))


def make_rule(
    rule: str, names: Sequence[str], *, responsible: Sequence[str] = (), order: Sequence[str] = (), range_m: float = math.inf, hysteresis_m: float = 0.05
) -> ResponsibilityRule:
    """Build a rule from scenario values; unknown names are :class:`InputError` with the field."""
    index = {name: i for i, name in enumerate(names)}
    for field, listed in (("avoidance.responsible", responsible), ("responsibility.order", order)):
        for k, who in enumerate(listed):
            if who not in index:
                raise InputError(f"{field}.{k}", who, f"is not a robot of this scenario ({', '.join(names)})")
    if rule == "static":
        return StaticRule([index[w] for w in responsible], len(names))
    if rule == "priority":
        if len(set(order)) != len(order):
            raise InputError("responsibility.order", list(order), "names a robot twice")
        ranked = list(order) + [n for n in names if n not in order]
        rank = [ranked.index(n) for n in names]
        return PriorityRule(rank, range_m, hysteresis_m)
    if rule == "farther-yields":
        return FartherYieldsRule(range_m, hysteresis_m)
    raise InputError("responsibility.rule", rule, f"unknown rule; known: {', '.join(RULES)}")
