"""What a run produced: per-robot traces, pair and obstacle distances, the status, and the recorder.

Every array is time-major: row r is the r-th recorded sample at time ``t[r]``; at full rate
(the default) row k is sample k at ``t[k] = k dt``, and ``u[k]`` is applied over
``[t_k, t_k+1)``. Distances in metres (surface: negative on overlap), speeds in m/s.

What is recorded (:class:`Recording`):

* **rate**: every sample by default when the record fits in ``budget_bytes`` (1 GB; estimated
  before the run by :func:`record_bytes`); else, or when asked (``every``), every ``every``-th
  sample plus the last one the run reached (``SimulationResult.record_every``);
* **pairs**: teams of at most :data:`PAIR_SERIES_MAX_AGENTS` robots record every pair's surface
  and centre distance and responsibility code (``distances``, ``centre_distances``, ``yields``; the
  results' ``d.a-b`` columns). Larger teams record per robot instead (``pairs`` is then empty):
  the surface and centre distance to its nearest other robot and which one
  (``nearest_distances``, ``nearest_centre_distances``, ``nearest_robot``), and the robot its
  avoidance term measured (``yielded_to``, -1: none). With culling (``cull_range_m`` finite) a
  robot with no other robot measured within range records inf and -1: its nearest robot is then
  farther than ``cull_centre_m`` between centres (at least ``cull_range_m`` in avoidance distance).
* **contacts** (``contacts=True``): every sample, not only the recorded ones, each pair of robots
  whose surface distance is below the contact distance (``contact_distance_m``; default the run's
  ``safety_margin_m``, so the rows are exactly the collisions) is a row of the contact log
  (:class:`ContactLog`: time, the two robots, surface and centre distance), whatever the rate and
  the pair series. Culled runs measure every pair that can be that close (the scene's margin is
  widened to the contact distance), so the log is exact either way. A thinned record of a large
  team keeps every collision this way at the cost of its rows (32 bytes each);
* **closest approach**: whenever the record is not every pair at every sample, the loop also
  keeps the exact closest approach over every sample (``closest``): the smallest surface
  distance of any measured pair and the smallest centre distance, with times and robots. With
  culling a pair is measured whenever its surface distance is below the collision margin, so the
  minimum is exact when it is below the margin or within range; inf means no pair ever came
  within range.
"""

from __future__ import annotations

import enum
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..control.base import ControllerReport
from ..errors import InputError
from ..models.base import Array, StateGroup
from ..models.kind import RobotKind
from .config import Agent, SimulationConfig

PAIR_SERIES_MAX_AGENTS = 32
"""Largest team whose every pair's distance series is recorded by default (N (N - 1) / 2 series)."""

RECORD_BUDGET_BYTES = 1e9
"""Default largest recorded-series size (bytes) at which a run is recorded at full rate."""


@dataclass(frozen=True)
class Recording:
    """What the loop records (see the module docstring).

    Attributes
    ----------
    every
        Record every ``every``-th sample (and the last one reached); None: 1 if the record fits in
        ``budget_bytes``, else the smallest rate that does.
    pairs
        Record every pair's series (True) or per-robot nearest distances (False); None: pairs
        for teams of at most :data:`PAIR_SERIES_MAX_AGENTS` robots.
    budget_bytes
        Size (bytes) the automatic choice of ``every`` keeps the record under (the contact log is
        not counted: its size is the number of contacts).
    contacts
        Log every pair closer than the contact distance at every sample (:class:`ContactLog`,
        ``SimulationResult.contacts``); False: no log (``contacts`` is None).
    contact_distance_m
        The contact distance (m, surface distance; the log keeps pairs strictly below it); None:
        the run's ``safety_margin_m`` (the log is then the collisions). Needs ``contacts``.
    """

    every: int | None = None
    pairs: bool | None = None
    budget_bytes: float = RECORD_BUDGET_BYTES
    contacts: bool = False
    contact_distance_m: float | None = None

    def __post_init__(self) -> None:
        if self.every is not None and not (isinstance(self.every, int) and not isinstance(self.every, bool) and self.every >= 1):
            raise InputError("record_every", self.every, "must be an integer >= 1 (1: every sample)")
        if not (self.budget_bytes > 0):
            raise InputError("record_budget_bytes", self.budget_bytes, "must be > 0")
        if not isinstance(self.contacts, bool):
            raise InputError("record_contacts", self.contacts, "must be true or false (log every pair closer than the contact distance)")
        c = self.contact_distance_m
        if c is not None:
            if isinstance(c, bool) or not isinstance(c, numbers.Real) or not math.isfinite(c):
                raise InputError("contact_distance_m", c, "must be a finite number (m, surface distance; omitted: the safety margin)")
            if not self.contacts:
                raise InputError("contact_distance_m", c, "is given but contacts are not logged (set contacts = true)")

    def contact_distance(self, safety_margin_m: float) -> float | None:
        """The surface distance (m) below which a pair is logged at every sample; None: no contact log."""
        if not self.contacts:
            return None
        return float(self.contact_distance_m) if self.contact_distance_m is not None else float(safety_margin_m)

    def resolve(self, agents: Sequence[Agent], channel_counts: Sequence[int], n_samples: int, dim: int, n_obstacles: int) -> tuple[int, bool, int, int]:
        """``(every, pairs, estimated bytes, bytes at full rate)`` for this team and run length."""
        n = len(agents)
        pairs = n <= PAIR_SERIES_MAX_AGENTS if self.pairs is None else self.pairs
        full = record_bytes(agents, channel_counts, n_samples, dim, n_obstacles, pairs=pairs)
        every = self.every if self.every is not None else max(1, math.ceil(full / self.budget_bytes))
        return every, pairs, record_bytes(agents, channel_counts, recorded_samples(n_samples, every), dim, n_obstacles, pairs=pairs), full


def recorded_samples(n_samples: int, every: int) -> int:
    """Rows needed for ``n_samples`` samples recorded every ``every``-th (plus the last one reached)."""
    return (n_samples - 1) // every + 2 if every > 1 else n_samples


def record_bytes(agents: Sequence[Agent], channel_counts: Sequence[int], n_samples: int, dim: int, n_obstacles: int, *, pairs: bool) -> int:
    """Bytes of a record of ``n_samples`` rows (float64 series, int8 yields codes, int32 robot indices)."""
    n = len(agents)
    per_row = 1  # t
    for a, channels in zip(agents, channel_counts, strict=True):
        m = len(a.plant.input_names)
        per_row += len(a.x0) + 2 * m + dim + channels + (len(a.outputs.output_names) if a.outputs is not None else 0)
    per_row += n * n_obstacles
    size = 8 * per_row
    n_pairs = n * (n - 1) // 2
    size += n_pairs * (8 + 8 + 1) if pairs else n * (8 + 8 + 4 + 4)
    return int(size * n_samples)


@dataclass(frozen=True)
class ContactLog:
    """Every sample and pair of robots closer than ``distance_m`` (surface distance), over every sample the run reached.

    Row r: at time ``t[r]`` (s) robots ``i[r] < j[r]`` (indices into ``SimulationResult.agents``)
    were at surface distance ``surface[r] < distance_m`` and centre distance ``centre[r]`` (m).
    Rows are in time order, then by i, then j. Sample k is at ``t = k dt``: the log is at the
    loop's full rate whatever ``record_every`` is.
    """

    distance_m: float
    t: Array  # (R,) s
    i: NDArray[np.int32]  # (R,)
    j: NDArray[np.int32]  # (R,)
    surface: Array  # (R,) m
    centre: Array  # (R,) m

    @property
    def n_rows(self) -> int:
        """Number of (sample, pair) rows."""
        return int(self.t.shape[0])

    def pairs(self) -> list[tuple[int, int]]:
        """The distinct pairs (i, j) of the log, sorted."""
        if not self.n_rows:
            return []
        both = np.unique(np.stack((self.i, self.j), axis=1), axis=0)
        return [(int(a), int(b)) for a, b in both]


class ContactRecorder:
    """Collects the contact log sample by sample (chunks of rows, joined once at the end)."""

    def __init__(self, distance_m: float) -> None:
        self.distance_m = distance_m
        self._t: list[Array] = []
        self._i: list[NDArray[np.int32]] = []
        self._j: list[NDArray[np.int32]] = []
        self._surface: list[Array] = []
        self._centre: list[Array] = []

    def add(self, t: float, i: NDArray[np.intp], j: NDArray[np.intp], surface: Array, centre: Array) -> None:
        """Add one sample's rows (pairs i < j, already in order)."""
        self._t.append(np.full(i.shape[0], t))
        self._i.append(i.astype(np.int32))
        self._j.append(j.astype(np.int32))
        self._surface.append(np.array(surface, dtype=np.float64))
        self._centre.append(np.array(centre, dtype=np.float64))

    def log(self) -> ContactLog:
        """The rows so far."""

        def floats(chunks: list[Array]) -> Array:
            return np.concatenate(chunks) if chunks else np.zeros(0)

        def indices(chunks: list[NDArray[np.int32]]) -> NDArray[np.int32]:
            return np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int32)

        return ContactLog(self.distance_m, floats(self._t), indices(self._i), indices(self._j), floats(self._surface), floats(self._centre))


@dataclass(frozen=True)
class ClosestApproach:
    """Exact closest approach over every sample of a run (inf / None: no pair measured within range)."""

    surface_m: float = math.inf
    t_surface_s: float = math.nan
    surface_pair: tuple[int, int] | None = None
    centre_m: float = math.inf
    t_centre_s: float = math.nan
    centre_pair: tuple[int, int] | None = None


class RunStatus(enum.Enum):
    """How a run ended."""

    COMPLETED = "completed"
    COLLIDED = "collided"
    DIVERGED = "diverged"
    RICCATI_FAILURE = "riccati_failure"
    CONTROL_FAILURE = "control_failure"
    NUMERICAL_FAILURE = "numerical_failure"
    INTERRUPTED = "interrupted"


@dataclass(frozen=True)
class AgentTrace:
    """Time series of one robot; row k is sample k."""

    name: str
    model: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    state_groups: tuple[StateGroup, ...]
    goal: Array
    goal_point: Array  # reference point of the goal state
    states: Array  # (N, n)
    inputs: Array  # (N, m)
    feedforward: Array  # (N, m)
    points: Array  # (N, dim) reference (collision) point
    channel_names: tuple[str, ...]
    channels: Array  # (N, c) the controller's diagnostic channels
    report: ControllerReport
    shapes: tuple[dict[str, object], ...] = ()
    output_names: tuple[str, ...] = ()
    outputs: Array | None = None  # (N, k)
    input_units: tuple[str | None, ...] = ()  # the kind's declared unit per input (models.kind.RobotKind.input_units); None: undeclared
    drawing: Mapping[str, object] | None = None  # how the robot is drawn (models.kind.Drawing.record); None: unknown
    arrival_tolerance_m: float | None = None  # the kind's arrival tolerance of the reference point; None: unknown
    actuators_idealized: bool = True  # the kind declares no actuator limits (models.actuators.Actuation.idealized)
    actuator_names: tuple[str, ...] = ()  # the kind's actuators (models.actuators.Actuation.names), k
    actuator_units: tuple[str | None, ...] = ()  # one unit per actuator
    actuator_mixer: Array | None = None  # M (m, k): u = M a; None: the actuators are the inputs
    actuator_commands: Array | None = None  # (N, k) what the allocator commanded (columns <robot>.act_cmd.<actuator>); None: no actuators simulated
    actuator_values: Array | None = None  # (N, k) the lagged, realized actuator values at each sample (<robot>.act.<actuator>)
    actuation: Mapping[str, object] | None = None  # the simulated actuators (models.actuators.ActuatorModel.record); None: idealized
    # under an idealized plant: the kind's realistic actuators (their record), to say what a run asked beyond them; None: none declared
    realistic_actuation: Mapping[str, object] | None = None
    demand: str | None = None  # the kind's phrase on the run's largest input (models.kind.RobotKind.describe_demand)

    def channel(self, name: str) -> Array:
        """One diagnostic channel, (N,); KeyError naming the known ones."""
        try:
            return self.channels[:, self.channel_names.index(name)]
        except ValueError:
            raise KeyError(f"{self.name} has no channel {name!r}; channels: {', '.join(self.channel_names)}") from None

    @property
    def q(self) -> Array:
        """The APF scalar of the term over other robots (channel ``apf.q``), (N,)."""
        return self.channel("apf.q")

    @property
    def residual(self) -> Array:
        """Normalized Riccati residual per sample (channel ``riccati.residual``), (N,)."""
        return self.channel("riccati.residual")


@dataclass(frozen=True)
class RiccatiStats:
    """Counts of Riccati solves and of what went wrong, summed over the robots."""

    solves: int
    failures: int
    held_gains: int
    max_residual: float
    methods: dict[str, int]
    failure_reasons: dict[str, int]


def _merge(maps: Sequence[Mapping[str, int]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in maps:
        for k, v in m.items():
            out[k] = out.get(k, 0) + v
    return out


@dataclass(frozen=True)
class SimulationResult:
    """What a run produced, whatever ended it. ``status`` says how; ``message`` why and when.

    ``distances`` are surface distances of the robot pairs ``pairs`` (contact below 0),
    ``centre_distances`` the distances of their reference points (the paper's d), ``yields`` the
    responsibility per pair and sample (bit code: 1 = i yields to j, 2 = j yields to i, 3 = both).
    """

    status: RunStatus
    message: str
    t: Array  # (N,)
    agents: tuple[AgentTrace, ...]
    pairs: tuple[tuple[int, int], ...]
    distances: Array  # (N, n_pairs) surface
    centre_distances: Array  # (N, n_pairs)
    yields: NDArray[np.int8]  # (N, n_pairs)
    obstacle_names: tuple[str, ...]
    obstacle_distances: Array  # (N, n_agents, n_obstacles) surface
    obstacles: tuple[dict[str, object], ...]
    first_collision_s: float | None
    wall_time_s: float
    config: SimulationConfig
    events: tuple[str, ...] = field(default=())
    rule: str = ""
    distance_kind: str = "centre"
    record_every: int = 1
    """Every how many samples a row was recorded (1: every sample; the last sample reached is always a row)."""
    pair_series: bool = True
    """Whether every pair's series was recorded (else ``pairs`` is empty and the nearest series hold the distances)."""
    nearest_distances: Array | None = None  # (N, n_agents) surface distance to the nearest other robot
    nearest_centre_distances: Array | None = None  # (N, n_agents) centre distance to the nearest other robot
    nearest_robot: NDArray[np.int32] | None = None  # (N, n_agents) index of that robot (surface), -1 none within range
    yielded_to: NDArray[np.int32] | None = None  # (N, n_agents) the robot the avoidance term measured, -1 none
    closest: ClosestApproach | None = None
    """Exact closest approach over every sample (None when every pair's series is recorded at full rate)."""
    cull_range_m: float = math.inf
    """Avoidance distance (m) within which every pair was measured (inf: every pair, no culling)."""
    cull_centre_m: float = math.inf
    """Centre distance (m) within which pairs were measured (inf: every pair)."""
    realism: Mapping[str, object] | None = None
    """The run's realism profile and every parameter of it (:meth:`sdreapf.sim.realism.Realism.record`); None: ideal, nothing added."""
    contacts: ContactLog | None = None
    """Every sample's pairs closer than the contact distance (``Recording(contacts=True)``); None: not logged."""

    @property
    def n_samples(self) -> int:
        """Number of recorded samples."""
        return int(self.t.shape[0])

    def _count(self, name: str) -> int:
        return sum(int(a.report.counts.get(name, 0)) for a in self.agents)

    def _max(self, name: str) -> float:
        return max((float(a.report.maxima.get(name, 0.0)) for a in self.agents), default=0.0)

    @property
    def riccati(self) -> RiccatiStats:
        """Riccati counts summed over the robots (zero for controllers that solve none)."""
        return RiccatiStats(
            self._count("solves"),
            self._count("failures"),
            self._count("held_gains"),
            self._max("max_residual"),
            _merge([a.report.breakdown.get("methods", {}) for a in self.agents]),
            _merge([a.report.breakdown.get("failure_reasons", {}) for a in self.agents]),
        )

    @property
    def floor_activations(self) -> int:
        """Activations of the APF distance floor, all robots."""
        return self._count("d_floor_activations")

    @property
    def cap_activations(self) -> int:
        """Activations of the APF q cap, all robots."""
        return self._count("q_max_activations")

    @property
    def max_sampling_ratio(self) -> float:
        """Largest ``||G_K B||_F dt`` over robots and samples."""
        return self._max("max_sampling_ratio")

    @property
    def undersampled_samples(self) -> int:
        """Robot-samples whose sampling ratio exceeded the limit."""
        return self._count("undersampled_samples")


class Recorder:
    """Preallocated per-sample buffers, truncated to what was filled.

    ``pairs=False`` keeps per-robot nearest series instead of the per-pair ones (which get
    zero columns); see the module docstring.
    """

    def __init__(
        self, agents: Sequence[Agent], channel_names: Sequence[tuple[str, ...]], n_samples: int, dim: int, n_pairs: int, n_obstacles: int, *, pairs: bool = True
    ) -> None:
        self.pairs = pairs
        n_pairs = n_pairs if pairs else 0
        shape = (0 if pairs else n_samples, len(agents))
        self.nearest = np.full(shape, np.inf)
        self.nearest_centre = np.full(shape, np.inf)
        self.nearest_robot = np.full(shape, -1, dtype=np.int32)
        self.yielded_to = np.full(shape, -1, dtype=np.int32)
        self.t = np.full(n_samples, np.nan)
        n_states, n_inputs, n_channels = ({len(a.x0) for a in agents}, {len(a.plant.input_names) for a in agents}, {len(c) for c in channel_names})
        self.blocks = len(n_states) == len(n_inputs) == len(n_channels) == 1
        """Every robot has as many states, inputs and channels as the others: each series is one block (robot, row, entry)."""
        if self.blocks:
            # robot-major: every robot's series stays one contiguous (rows, k) array, a sample of the team one strided write
            self.x_block = np.full((len(agents), n_samples, len(agents[0].x0)), np.nan)
            self.u_block = np.full((len(agents), n_samples, len(agents[0].plant.input_names)), np.nan)
            self.uff_block = np.full_like(self.u_block, np.nan)
            self.channel_block = np.full((len(agents), n_samples, len(channel_names[0])), np.nan)
            self.x, self.u, self.uff = list(self.x_block), list(self.u_block), list(self.uff_block)
        else:
            self.x = [np.full((n_samples, len(a.x0)), np.nan) for a in agents]
            self.u = [np.full((n_samples, len(a.plant.input_names)), np.nan) for a in agents]
            self.uff = [np.full((n_samples, len(a.plant.input_names)), np.nan) for a in agents]
        self.all_points = np.full((n_samples, len(agents), dim), np.nan)  # one assignment per sample
        self.points = [self.all_points[:, i] for i in range(len(agents))]
        self.channels = list(self.channel_block) if self.blocks else [np.full((n_samples, len(names)), np.nan) for names in channel_names]
        self.outputs = [None if a.outputs is None else np.full((n_samples, len(a.outputs.output_names)), np.nan) for a in agents]
        self.surface = np.full((n_samples, n_pairs), np.nan)
        self.centre = np.full((n_samples, n_pairs), np.nan)
        self.yields = np.zeros((n_samples, n_pairs), dtype=np.int8)
        self.obstacles = np.full((n_samples, len(agents), n_obstacles), np.nan)
        # the actuators' commands and realized values, for robots simulated through actuators
        models = [a.robot.actuator_model for a in agents]
        self.act_cmd = [None if m is None else np.full((n_samples, len(m.actuation.names)), np.nan) for m in models]
        self.act = [None if m is None else np.full((n_samples, len(m.actuation.names)), np.nan) for m in models]
        self.filled = 0

    def traces(self, agents: Sequence[Agent], goal_points: Array) -> tuple[AgentTrace, ...]:
        """The filled part of every robot's buffers."""
        n = self.filled
        return tuple(
            AgentTrace(
                name=a.name,
                model=a.model,
                state_names=tuple(a.plant.state_names),
                input_names=tuple(a.plant.input_names),
                state_groups=tuple(a.plant.state_groups),
                goal=np.array(a.controller.goal, dtype=np.float64),
                goal_point=goal_points[i].copy(),
                states=self.x[i][:n],
                inputs=self.u[i][:n],
                feedforward=self.uff[i][:n],
                points=self.points[i][:n],
                channel_names=tuple(a.controller.channel_names),
                channels=self.channels[i][:n],
                report=a.controller.report(),
                shapes=a.geometry.describe(),
                output_names=tuple(a.outputs.output_names) if a.outputs is not None else (),
                outputs=None if (out := self.outputs[i]) is None else out[:n],
                input_units=a.robot.input_units,
                drawing=a.robot.drawing.record(),
                arrival_tolerance_m=a.robot.arrival_tolerance_m,
                actuators_idealized=a.robot.actuation.idealized,
                actuator_names=tuple(a.robot.actuation.names),
                actuator_units=tuple(a.robot.actuation.units),
                actuator_mixer=a.robot.actuation.mixer,
                actuator_commands=None if (cmd := self.act_cmd[i]) is None else cmd[:n],
                actuator_values=None if (act := self.act[i]) is None else act[:n],
                actuation=None if (model := a.robot.actuator_model) is None else model.record(),
                realistic_actuation=_realistic_actuation(a.robot) if a.robot.actuator_model is None else None,
                demand=a.robot.describe_demand(self.u[i][:n]),
            )
            for i, a in enumerate(agents)
        )


def _realistic_actuation(kind: RobotKind) -> Mapping[str, object] | None:
    """The record of the actuators the kind declares for the realistic profile, or None when it declares none."""
    try:
        return kind.actuators().record()
    except InputError:
        return None
