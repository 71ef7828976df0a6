"""The typed summary of a run (``summary.json``): :class:`RunSummary`.

Built from a :class:`~sdreapf.sim.simulate.SimulationResult` by :func:`summarize`, written by
:func:`sdreapf.results.files.write_results` and read back with :meth:`RunSummary.from_json`.
The CLI and the sweep read it typed; the JSON keys are the field names (definitions of the
numbers in :mod:`sdreapf.results.metrics`). Non-finite numbers are written as ``null``.

Top-level keys of ``summary.json``::

    scenario, status, message, complete, n_agents, outcome, collision, first_collision_s,
    safety_margin_m, contacts, max_penetration_m, [contact_distance_m, contact_log_rows,
    collision_source,] min_distance_m, t_min_distance_s,
    min_distance_pair, min_centre_distance_m, t_min_centre_distance_s, min_centre_distance_pair,
    arrived_all, pairs, obstacles, agents, riccati, avoidance_guards, sampling, events,
    samples, t_end_s, wall_time_s, real_time_factor, kernel_warm_up_s, dt_s, t_final_s,
    substeps, integrator, distance_kind, responsibility_rule, arrival_tolerance_m, realism,
    unwritten, sdreapf_version

``realism`` is the run's realism profile and every parameter of it
(:meth:`sdreapf.sim.realism.Realism.record`; ``{"profile": "ideal"}`` for the ideal loop), read
for tables by :func:`realism_settings`. Per robot (``agents.<robot>``) the figures of
:class:`~sdreapf.results.metrics.AgentSummary`, among them what the robot did and asked of its
actuators: ``path_length_m``, ``path_length_ratio``, ``peak_speed_m_s``,
``peak_acceleration_m_s2``, ``peak_abs_input``, ``peak_actuator`` (``{name, value, unit}``),
``peak_actuator_use``, ``actuator_extent``, ``saturated_fraction``, ``actuation`` (the simulated
actuators: ``names``, ``lower``, ``upper``, ``unit``, ...; null when idealized),
``realistic_actuation`` (under an idealized plant, the realistic actuators the kind declares) and
``demand``.

``closest_shapes`` (present when some robot's shapes are recorded, a multibody robot's links): the
run's closest shape pair, ``{agents, shapes, distance_m, t_s, spheres, exact}``
(:class:`sdreapf.results.shapes.ClosestShapes`; per sample: ``closest_shapes.csv``).

``enclosing_spheres`` (present when some robot's collision shape is one sphere that stands for its
shapes, e.g. the aerial manipulator's ``collision_geometry = "sphere"``): robot name ->
``{radius_m, encloses}``, read from the ``encloses`` of the robot's recorded shape; the console
says so in one line per robot.

``contact_distance_m``, ``contact_log_rows`` and ``collision_source`` (present when the run kept a contact
log, ``Recording(contacts=True)``): the log's contact distance (m), its (sample, pair) rows, and where the
robot pairs' collision figures (``pairs``' ``contacts``, ``first_contact_s``, ``max_penetration_m``,
``min_distance_m``, and from them ``collision``, ``first_collision_s``, ``contacts``,
``max_penetration_m``, ``min_distance_m``) come from: ``contact-log`` when its distance is at least the
safety margin (exact at the loop's full rate, :func:`sdreapf.results.metrics.contact_episodes`), else
``recorded-samples``. Without a log they come from the recorded samples, where a contact shorter than
the recording interval can fall between two of them. Obstacle contacts always come from the recorded samples.

``unwritten`` maps the result files that could not be written (a full disk) to the reason; it is
empty for a whole folder.

``outcome`` is one word for tables: ``success`` (completed, no collision, every agent arrived),
``collision``, ``not-arrived``, ``failed`` (diverged, numerical, control or Riccati failure),
``interrupted``; a sweep adds ``unfinished`` for a grid point that was never run.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, cast

import numpy as np

from .._version import __version__
from ..sim.trajectory import AgentTrace, ContactLog, SimulationResult
from . import metrics, shapes
from .shapes import ClosestShapes, ShapeTable

FAILED_STATUSES = frozenset({"diverged", "riccati_failure", "numerical_failure", "control_failure"})
"""Statuses of a run that ended on an error of the computation (exit code 1)."""


ARRIVAL_ORDER_SHOWN = 10
"""The arrival-order line of the summary text names at most this many robots (the first and the last half); every arrival time is in summary.json."""


def _num(x: Any) -> float | None:
    """A float, or None for a missing or non-finite number (JSON has no NaN)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float as None (JSON has no NaN), NumPy scalars as Python ones, tuples as lists."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return json_safe(value.item())
    return value


@dataclass(frozen=True)
class PairSummary:
    """Closest approach and contacts of one pair of agents."""

    pair: tuple[str, str]
    min_distance_m: float | None
    """Smallest surface distance (m)."""
    t_min_distance_s: float | None
    min_centre_distance_m: float | None
    """Smallest distance between the reference points (m), the paper's figure."""
    t_min_centre_distance_s: float | None
    contacts: int
    """Contact episodes: maximal runs of samples with surface distance < safety margin (every sample with a contact log, else the recorded ones)."""
    first_contact_s: float | None
    max_penetration_m: float
    """``max(0, -min surface distance)`` (m)."""

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PairSummary:
        """Read the JSON form (:meth:`RunSummary.to_dict`)."""
        return cls(
            pair=(d["pair"][0], d["pair"][1]),
            min_distance_m=d["min_distance_m"],
            t_min_distance_s=d["t_min_distance_s"],
            min_centre_distance_m=d["min_centre_distance_m"],
            t_min_centre_distance_s=d["t_min_centre_distance_s"],
            contacts=int(d["contacts"]),
            first_contact_s=d["first_contact_s"],
            max_penetration_m=float(d["max_penetration_m"]),
        )


@dataclass(frozen=True)
class ObstacleSummary:
    """Closest approach and contacts of one agent with one obstacle (surface distance)."""

    agent: str
    obstacle: str
    min_distance_m: float | None
    t_min_distance_s: float | None
    contacts: int
    first_contact_s: float | None
    max_penetration_m: float

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ObstacleSummary:
        """Read the JSON form (:meth:`RunSummary.to_dict`)."""
        return cls(**{k: d[k] for k in ("agent", "obstacle", "min_distance_m", "t_min_distance_s", "contacts", "first_contact_s", "max_penetration_m")})


@dataclass(frozen=True)
class ControllerSummary:
    """One agent's controller report: counts, maxima and breakdowns (e.g. Riccati methods)."""

    kind: str
    counts: dict[str, int]
    maxima: dict[str, float | None]
    breakdown: dict[str, dict[str, int]]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ControllerSummary:
        """Read the JSON form (:meth:`RunSummary.to_dict`)."""
        return cls(str(d["kind"]), dict(d["counts"]), dict(d["maxima"]), {k: dict(v) for k, v in d["breakdown"].items()})


@dataclass(frozen=True)
class AgentResult(metrics.AgentSummary):
    """Figures of merit of one agent (:class:`~sdreapf.results.metrics.AgentSummary`), and the names of its recorded series."""

    goal_point: tuple[float, ...]
    goal_state: dict[str, float]
    state_groups: tuple[dict[str, Any], ...]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    channel_names: tuple[str, ...]
    point_dim: int
    controller: ControllerSummary | None = None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> AgentResult:
        """Read the JSON form (:meth:`RunSummary.to_dict`)."""
        controller = d.get("controller")
        return cls(
            name=d["name"],
            model=d["model"],
            arrived=bool(d["arrived"]),
            arrival_time_s=d["arrival_time_s"],
            arrival_tolerance_m=float(d["arrival_tolerance_m"]),
            final_position_error_m=d["final_position_error_m"],
            final_attitude_error_rad=d["final_attitude_error_rad"],
            final_error=d["final_error"],
            settling_time_s=d["settling_time_s"],
            control_effort=math.inf if d["control_effort"] is None else float(d["control_effort"]),  # JSON null: an effort beyond the float range
            control_effort_unit=d["control_effort_unit"],
            control_effort_by_input=dict(d["control_effort_by_input"]),
            control_effort_by_unit=dict(d["control_effort_by_unit"]),
            max_q=d["max_q"],
            path_length_m=d.get("path_length_m"),  # absent in folders written before these were recorded
            peak_speed_m_s=d.get("peak_speed_m_s"),
            peak_abs_input=dict(d.get("peak_abs_input", {})),
            input_units=tuple(d.get("input_units", (None,) * len(d["input_names"]))),
            actuators_idealized=d.get("actuators_idealized"),  # absent in folders written before kinds declared actuators
            # absent in folders written before real flight was recorded
            peak_acceleration_m_s2=d.get("peak_acceleration_m_s2"),
            path_length_ratio=d.get("path_length_ratio"),
            peak_actuator=None if d.get("peak_actuator") is None else dict(d["peak_actuator"]),
            peak_actuator_use=d.get("peak_actuator_use"),
            actuator_extent=None if d.get("actuator_extent") is None else (d["actuator_extent"][0], d["actuator_extent"][1]),
            saturated_fraction=d.get("saturated_fraction"),
            actuation=None if d.get("actuation") is None else dict(d["actuation"]),
            realistic_actuation=None if d.get("realistic_actuation") is None else dict(d["realistic_actuation"]),
            demand=d.get("demand"),
            goal_point=tuple(d["goal_point"]),
            goal_state=dict(d["goal_state"]),
            state_groups=tuple(dict(g) for g in d["state_groups"]),
            state_names=tuple(d["state_names"]),
            input_names=tuple(d["input_names"]),
            output_names=tuple(d["output_names"]),
            channel_names=tuple(d["channel_names"]),
            point_dim=int(d["point_dim"]),
            controller=None if controller is None else ControllerSummary.from_dict(controller),
        )


@dataclass(frozen=True)
class RiccatiSummary:
    """Riccati solves of the whole team."""

    solves: int
    failures: int
    held_gains: int
    max_residual: float | None
    methods: dict[str, int]
    failure_reasons: dict[str, int]


@dataclass(frozen=True)
class RunSummary:
    """Status and figures of merit of one run (the content of ``summary.json``)."""

    scenario: str
    status: str
    message: str
    n_agents: int
    safety_margin_m: float
    min_distance_m: float | None
    t_min_distance_s: float | None
    min_distance_pair: tuple[str, str] | None
    min_centre_distance_m: float | None
    t_min_centre_distance_s: float | None
    min_centre_distance_pair: tuple[str, str] | None
    first_collision_s: float | None
    pairs: tuple[PairSummary, ...]
    obstacles: tuple[ObstacleSummary, ...]
    agents: dict[str, AgentResult]
    riccati: RiccatiSummary
    avoidance_guards: dict[str, int]
    sampling: dict[str, Any]
    events: tuple[str, ...]
    samples: int
    t_end_s: float | None
    wall_time_s: float
    dt_s: float
    t_final_s: float
    substeps: int
    integrator: str
    distance_kind: str = "centre"
    """What the avoidance measured: ``centre`` or ``surface`` distances."""
    responsibility_rule: str = ""
    arrival_tolerance_m: float | None = None
    """The ``arrival_tolerance_m`` option the run was summarized with (None: model defaults)."""
    kernel_warm_up_s: float | None = None
    realism: dict[str, Any] = field(default_factory=lambda: {"profile": "ideal"})
    """The realism profile and its parameters (:meth:`sdreapf.sim.realism.Realism.record`); ``{"profile": "ideal"}``: the ideal loop."""
    closest_shapes: ClosestShapes | None = None
    """The run's closest shape pair when some robot's shapes are recorded (:mod:`sdreapf.results.shapes`); None otherwise."""
    enclosing_spheres: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Robot name -> ``{radius_m, encloses}`` of a robot whose collision shape is one sphere standing for its shapes (``encloses``); empty: none."""
    contact_distance_m: float | None = None
    """The contact log's distance (m, surface distance; :class:`~sdreapf.sim.trajectory.ContactLog`); None: the run kept no log."""
    contact_log_rows: int | None = None
    """The contact log's (sample, pair) rows; None: the run kept no log."""
    unwritten: dict[str, str] = field(default_factory=dict)
    """Result files that could not be written (file name -> why, e.g. ``No space left on device``); empty: all were."""
    sdreapf_version: str = field(default=__version__)

    # --- derived -------------------------------------------------------------------------------

    @property
    def complete(self) -> bool:
        """The run reached t_final."""
        return self.status == "completed"

    @property
    def failed(self) -> bool:
        """The run ended on a computation error (diverged, numerical or Riccati failure)."""
        return self.status in FAILED_STATUSES

    @property
    def interrupted(self) -> bool:
        """The run was stopped by SIGINT or SIGTERM."""
        return self.status == "interrupted"

    @property
    def contacts(self) -> int:
        """Contact episodes summed over pairs and obstacles."""
        return sum(p.contacts for p in self.pairs) + sum(o.contacts for o in self.obstacles)

    @property
    def collisions_from_contact_log(self) -> bool:
        """The robot pairs' collision figures come from the full-rate contact log (kept at a distance >= the safety margin)."""
        return self.contact_distance_m is not None and self.contact_distance_m >= self.safety_margin_m

    @property
    def collision_source(self) -> str | None:
        """``contact-log`` or ``recorded-samples`` when the run kept a contact log (module docstring); None without one."""
        if self.contact_distance_m is None:
            return None
        return "contact-log" if self.collisions_from_contact_log else "recorded-samples"

    @property
    def collision(self) -> bool:
        """Some pair or obstacle came closer than the safety margin (at any sample with a contact log, else in the recorded samples)."""
        return self.contacts > 0 or self.status == "collided"

    @property
    def max_penetration_m(self) -> float:
        """Deepest overlap of any pair or obstacle (m), 0 without contact."""
        return max([0.0, *(p.max_penetration_m for p in self.pairs), *(o.max_penetration_m for o in self.obstacles)])

    @property
    def arrived_all(self) -> bool:
        """Every agent arrived (and stayed) at its goal."""
        return all(a.arrived for a in self.agents.values())

    @property
    def real_time_factor(self) -> float | None:
        """Simulated seconds per wall-clock second."""
        if self.t_end_s is None or self.wall_time_s <= 0:
            return None
        return self.t_end_s / self.wall_time_s

    @property
    def outcome(self) -> str:
        """One word: success, collision, not-arrived, failed, interrupted (see the module docstring)."""
        if self.failed:
            return "failed"
        if self.interrupted:
            return "interrupted"
        if self.collision:
            return "collision"
        if not self.arrived_all:
            return "not-arrived"
        return "success"

    # --- JSON ----------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (plain types, non-finite numbers as None), keys in a stable order."""
        raw = asdict(self)
        doc: dict[str, Any] = {k: raw[k] for k in ("scenario", "status", "message")}
        doc |= {"complete": self.complete, "n_agents": self.n_agents, "outcome": self.outcome}
        doc |= {"collision": self.collision, "first_collision_s": self.first_collision_s, "safety_margin_m": self.safety_margin_m}
        doc |= {"contacts": self.contacts, "max_penetration_m": self.max_penetration_m}
        if self.contact_distance_m is not None:  # only runs with a contact log: other summaries keep their keys
            doc |= {"contact_distance_m": self.contact_distance_m, "contact_log_rows": self.contact_log_rows, "collision_source": self.collision_source}
        for key in ("min_distance_m", "t_min_distance_s", "min_distance_pair", "min_centre_distance_m", "t_min_centre_distance_s", "min_centre_distance_pair"):
            doc[key] = raw[key]
        if self.closest_shapes is not None:  # only runs with recorded shapes: other summaries keep their keys
            doc["closest_shapes"] = raw["closest_shapes"]
        if self.enclosing_spheres:  # only runs with an enclosing sphere: other summaries keep their keys
            doc["enclosing_spheres"] = raw["enclosing_spheres"]
        doc["arrived_all"] = self.arrived_all
        for key in ("pairs", "obstacles", "agents", "riccati", "avoidance_guards", "sampling", "events", "samples", "t_end_s", "wall_time_s"):
            doc[key] = raw[key]
        doc["real_time_factor"] = self.real_time_factor
        for key in ("kernel_warm_up_s", "dt_s", "t_final_s", "substeps", "integrator", "distance_kind", "responsibility_rule", "arrival_tolerance_m"):
            doc[key] = raw[key]
        doc["realism"] = raw["realism"]
        for key in ("unwritten", "sdreapf_version"):
            doc[key] = raw[key]
        return json_safe(doc)

    def to_json(self) -> str:
        """``summary.json`` text (indented, strict JSON)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RunSummary:
        """Read a document written by :meth:`to_dict` (derived keys are recomputed, not read)."""

        def pair(value: Any) -> tuple[str, str] | None:
            return None if value is None else (value[0], value[1])

        return cls(
            scenario=d["scenario"],
            status=d["status"],
            message=d["message"],
            n_agents=int(d["n_agents"]),
            safety_margin_m=float(d["safety_margin_m"]),
            min_distance_m=d["min_distance_m"],
            t_min_distance_s=d["t_min_distance_s"],
            min_distance_pair=pair(d["min_distance_pair"]),
            min_centre_distance_m=d["min_centre_distance_m"],
            t_min_centre_distance_s=d["t_min_centre_distance_s"],
            min_centre_distance_pair=pair(d["min_centre_distance_pair"]),
            first_collision_s=d["first_collision_s"],
            pairs=tuple(PairSummary.from_dict(p) for p in d["pairs"]),
            obstacles=tuple(ObstacleSummary.from_dict(o) for o in d["obstacles"]),
            agents={name: AgentResult.from_dict(a) for name, a in d["agents"].items()},
            riccati=RiccatiSummary(**d["riccati"]),
            avoidance_guards=dict(d["avoidance_guards"]),
            sampling=dict(d["sampling"]),
            events=tuple(d["events"]),
            samples=int(d["samples"]),
            t_end_s=d["t_end_s"],
            wall_time_s=float(d["wall_time_s"]),
            dt_s=float(d["dt_s"]),
            t_final_s=float(d["t_final_s"]),
            substeps=int(d["substeps"]),
            integrator=d["integrator"],
            distance_kind=d.get("distance_kind", "centre"),
            responsibility_rule=d.get("responsibility_rule", ""),
            arrival_tolerance_m=d.get("arrival_tolerance_m"),
            kernel_warm_up_s=d.get("kernel_warm_up_s"),
            realism=dict(d.get("realism") or {"profile": "ideal"}),  # absent in folders written before profiles
            closest_shapes=ClosestShapes.from_dict(d["closest_shapes"]) if d.get("closest_shapes") else None,
            enclosing_spheres={name: dict(e) for name, e in (d.get("enclosing_spheres") or {}).items()},
            contact_distance_m=_num(d.get("contact_distance_m")),  # absent without a contact log
            contact_log_rows=None if d.get("contact_log_rows") is None else int(d["contact_log_rows"]),
            unwritten=dict(d.get("unwritten") or {}),
            sdreapf_version=d.get("sdreapf_version", "unknown"),
        )

    @classmethod
    def from_json(cls, text: str | bytes | Mapping[str, Any]) -> RunSummary:
        """Parse ``summary.json`` text (or an already parsed document)."""
        return cls.from_dict(text if isinstance(text, Mapping) else json.loads(text))

    def with_updates(self, **changes: Any) -> RunSummary:
        """A copy with some fields replaced (e.g. ``kernel_warm_up_s``)."""
        return replace(self, **changes)


def _controller(trace: AgentTrace) -> ControllerSummary:
    report = trace.report
    return ControllerSummary(
        kind=str(report.kind),
        counts={k: int(v) for k, v in report.counts.items()},
        maxima={k: _num(v) for k, v in report.maxima.items()},
        breakdown={k: {kk: int(vv) for kk, vv in v.items()} for k, v in report.breakdown.items()},
    )


def summarize(
    result: SimulationResult,
    scenario_name: str,
    *,
    models: Mapping[str, str] | None = None,
    arrival_tolerance_m: float | None = None,
    kernel_warm_up_s: float | None = None,
    shape_table: ShapeTable | None = None,
) -> RunSummary:
    """Compute the :class:`RunSummary` of a result.

    ``models`` maps agent names to model names where the trace does not carry one;
    ``arrival_tolerance_m`` replaces every model's default arrival tolerance
    (:data:`sdreapf.results.metrics.ARRIVAL_TOLERANCE_M`); ``shape_table`` is the result's
    :func:`sdreapf.results.shapes.from_result` when the caller has it already (else computed here).
    """
    if arrival_tolerance_m is not None and not (math.isfinite(arrival_tolerance_m) and arrival_tolerance_m > 0):
        from ..errors import InputError

        raise InputError("arrival_tolerance_m", arrival_tolerance_m, "must be a finite number > 0")
    cfg = result.config
    t = result.t
    margin = metrics.safety_margin_m(result)
    surface = metrics.surface_distances(result)
    centre = metrics.centre_distances(result)
    names = [tr.name for tr in result.agents]
    sep = metrics.separation(result, surface)
    csep = metrics.separation(result, centre)
    pairs = []
    for p, (i, j) in enumerate(result.pairs):
        ep = metrics.episodes(t, surface[:, p], margin)
        cp = metrics.episodes(t, centre[:, p], -math.inf)
        pairs.append(
            PairSummary(
                (names[i], names[j]), ep.min_distance_m, ep.t_min_distance_s, cp.min_distance_m, cp.t_min_distance_s, ep.count, ep.first_s, ep.max_penetration_m
            )
        )
    if not result.pairs and result.closest is not None:
        # a large team records each robot's nearest distance, not every pair's: the pairs that came
        # closer than the margin are found there, and the exact closest approach is the loop's own
        pairs = _pairs_in_contact_from_nearest(result, names, margin)
        c = result.closest
        if c.surface_pair is not None and math.isfinite(c.surface_m):
            sep = metrics.Separation(c.surface_m, c.t_surface_s, (names[c.surface_pair[0]], names[c.surface_pair[1]]))
        if c.centre_pair is not None and math.isfinite(c.centre_m):
            csep = metrics.Separation(c.centre_m, c.t_centre_s, (names[c.centre_pair[0]], names[c.centre_pair[1]]))
    log = metrics.collision_log(result)
    if log is not None:
        pairs, sep = _pairs_from_contact_log(result, log, names, margin, pairs, sep)
    obstacles = []
    obstacle_names, od = metrics.obstacle_distances(result)
    if od is not None:
        for a, name in enumerate(names):
            for o, obstacle in enumerate(obstacle_names):
                ep = metrics.episodes(t, od[:, a, o], margin)
                obstacles.append(ObstacleSummary(name, obstacle, ep.min_distance_m, ep.t_min_distance_s, ep.count, ep.first_s, ep.max_penetration_m))
    firsts = [p.first_contact_s for p in pairs if p.first_contact_s is not None] + [o.first_contact_s for o in obstacles if o.first_contact_s is not None]
    agents = {}
    for tr in result.agents:
        s = metrics.agent_summary(tr, t, cfg.dt_s, arrival_tolerance=arrival_tolerance_m, model=(models or {}).get(tr.name))
        channel_names, _ = metrics.trace_channels(tr)
        agents[tr.name] = AgentResult(
            **{f.name: getattr(s, f.name) for f in fields(s)},
            goal_point=tuple(float(v) for v in tr.goal_point),
            goal_state=dict(zip(tr.state_names, (float(v) for v in tr.goal), strict=True)),
            state_groups=tuple({"name": g.name, "states": [tr.state_names[i] for i in g.indices], "unit": g.unit} for g in tr.state_groups),
            state_names=tuple(tr.state_names),
            input_names=tuple(tr.input_names),
            output_names=tuple(tr.output_names) if tr.outputs is not None else (),
            channel_names=channel_names,
            point_dim=int(tr.points.shape[1]),
            controller=_controller(tr),
        )
    r = result.riccati
    n = result.n_samples
    rule, distance_kind = metrics.run_labels(result)
    table = shape_table if shape_table is not None else shapes.from_result(result)
    return RunSummary(
        scenario=scenario_name,
        status=result.status.value,
        message=result.message,
        n_agents=len(result.agents),
        safety_margin_m=margin,
        min_distance_m=_num(sep.min_distance_m),
        t_min_distance_s=_num(sep.t_min_distance_s),
        min_distance_pair=sep.pair,
        min_centre_distance_m=_num(csep.min_distance_m),
        t_min_centre_distance_s=_num(csep.t_min_distance_s),
        min_centre_distance_pair=csep.pair,
        first_collision_s=min(firsts) if firsts else None,
        pairs=tuple(pairs),
        obstacles=tuple(obstacles),
        agents=agents,
        riccati=RiccatiSummary(r.solves, r.failures, r.held_gains, _num(r.max_residual), dict(r.methods), dict(r.failure_reasons)),
        avoidance_guards={"d_floor_activations": int(result.floor_activations), "q_max_activations": int(result.cap_activations)},
        sampling={"max_ratio": _num(result.max_sampling_ratio), "undersampled_samples": int(result.undersampled_samples)},
        events=tuple(result.events),
        samples=n,
        t_end_s=float(t[-1]) if n else None,
        wall_time_s=float(result.wall_time_s),
        dt_s=float(cfg.dt_s),
        t_final_s=float(cfg.t_final_s),
        substeps=int(cfg.substeps),
        integrator=cfg.integrator.value,
        distance_kind=distance_kind,
        responsibility_rule=rule,
        arrival_tolerance_m=arrival_tolerance_m,
        kernel_warm_up_s=kernel_warm_up_s,
        realism=metrics.plain(result.realism) if result.realism is not None else {"profile": "ideal"},
        closest_shapes=table.closest() if table is not None else None,
        enclosing_spheres=_enclosing_spheres(result),
        contact_distance_m=None if result.contacts is None else float(result.contacts.distance_m),
        contact_log_rows=None if result.contacts is None else result.contacts.n_rows,
    )


def _pairs_from_contact_log(
    result: SimulationResult, log: ContactLog, names: Sequence[str], margin: float, recorded: list[PairSummary], sep: metrics.Separation
) -> tuple[list[PairSummary], metrics.Separation]:
    """The pairs' collision figures, and the smallest surface distance, from a contact log that holds every collision.

    With every pair's series recorded, each pair keeps its centre figures (from the record); its
    episodes, first contact and penetration are the log's (none when it has no row), and its
    smallest surface distance the log's when it has a row (the full-rate minimum, below the
    log's distance), else the record's (then at least that distance). Without pair series the
    pairs are those the log has below the margin, as the nearest series give them otherwise. The
    run's smallest surface distance is the log's when it has a row (exact), else ``sep``.
    """
    found = metrics.contact_episodes(log, margin, float(result.config.dt_s))
    pairs: list[PairSummary] = []
    if result.pairs:
        for (i, j), p in zip(result.pairs, recorded, strict=True):
            ep = found.get((min(i, j), max(i, j)))
            if ep is None:
                pairs.append(replace(p, contacts=0, first_contact_s=None, max_penetration_m=0.0 if p.min_distance_m is None else max(0.0, -p.min_distance_m)))
            else:
                pairs.append(
                    replace(
                        p,
                        min_distance_m=ep.min_distance_m,
                        t_min_distance_s=ep.t_min_distance_s,
                        contacts=ep.count,
                        first_contact_s=ep.first_s,
                        max_penetration_m=ep.max_penetration_m,
                    )
                )
    else:
        for (i, j), ep in sorted(found.items()):
            if ep.count:
                pairs.append(PairSummary((names[i], names[j]), ep.min_distance_m, ep.t_min_distance_s, None, None, ep.count, ep.first_s, ep.max_penetration_m))
    if found:
        # the first of the smallest, in sample then pair order (as :func:`metrics.separation` breaks ties)
        (i, j), ep = min(found.items(), key=lambda item: (item[1].min_distance_m, item[1].t_min_distance_s, item[0]))
        sep = metrics.Separation(cast(float, ep.min_distance_m), cast(float, ep.t_min_distance_s), (names[i], names[j]))
    return pairs, sep


def _enclosing_spheres(result: SimulationResult) -> dict[str, dict[str, Any]]:
    """Robot name -> ``{radius_m, encloses}`` of each robot whose recorded collision shape is a sphere that encloses named shapes."""
    found: dict[str, dict[str, Any]] = {}
    for tr in result.agents:
        for shape in metrics.trace_shapes(tr):
            encloses = shape.get("encloses")
            if shape.get("kind") == "sphere" and isinstance(encloses, list | tuple) and encloses:
                found[tr.name] = {"radius_m": float(cast(float, shape["radius_m"])), "encloses": [str(label) for label in encloses]}
    return found


# --- realism -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class RealismSettings:
    """The main parameters of a run's realism record, for a console line and a table row (None: not recorded).

    Attributes
    ----------
    profile
        ``ideal``, ``realistic``, ...
    seed
        The seed of the wind and the noise.
    delay_s
        Measurement delay (s).
    control_period_s
        Period at which the controllers are stepped (s).
    wind_sigma_m_s
        The largest per-axis gust standard deviation (m/s); 0 without wind.
    wind_mean_m_s
        The speed of the mean wind, ``||mean||`` (m/s); 0 without wind.
    noise
        Whether the controllers see sensor noise.
    """

    profile: str
    seed: int | None
    delay_s: float | None
    control_period_s: float | None
    wind_sigma_m_s: float | None
    wind_mean_m_s: float | None
    noise: bool | None


def _largest(value: Any) -> float | None:
    """The largest magnitude of a number or a list of numbers (None if it is neither)."""
    try:
        a = np.abs(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError):
        return None
    largest = float(np.max(a)) if a.size else math.nan
    return largest if math.isfinite(largest) else None


def realism_settings(record: Mapping[str, Any] | None, dt_s: float | None = None) -> RealismSettings:
    """The main parameters of a realism record (``summary.json``'s ``realism``).

    The ideal loop (no record, or ``{"profile": "ideal"}`` alone) has no delay, no wind, no noise,
    and steps its controllers every integration step ``dt_s``. A ``control_period_s`` of None in
    a record is the integration step too.
    """
    rec = dict(record or {"profile": "ideal"})
    profile = str(rec.get("profile", "ideal"))
    ideal = profile == "ideal" and set(rec) <= {"profile"}
    seed = rec.get("seed")
    delay = rec.get("delay_s", 0.0 if ideal else None)
    period = rec.get("control_period_s", dt_s if ideal else None) or dt_s
    wind = rec.get("wind", None if not ideal else {"enabled": False})
    sigma: float | None
    mean: float | None
    if "wind" not in rec and not ideal:
        sigma = mean = None
    elif not isinstance(wind, Mapping) or wind.get("enabled") is False:
        sigma = mean = 0.0
    else:
        sigma = _largest(wind.get("sigma_m_s"))
        mean_vector = wind.get("mean_m_s")
        mean = float(np.linalg.norm(np.asarray(mean_vector, dtype=np.float64))) if isinstance(mean_vector, list | tuple) else _largest(mean_vector)
    noise = rec.get("noise", False if ideal else None)
    if isinstance(noise, Mapping):
        noise = bool(noise.get("enabled", True))
    return RealismSettings(
        profile=profile,
        seed=int(seed) if isinstance(seed, int) and not isinstance(seed, bool) else None,
        delay_s=_num(delay) if isinstance(delay, int | float) else None,
        control_period_s=_num(period) if isinstance(period, int | float) else None,
        wind_sigma_m_s=sigma,
        wind_mean_m_s=mean,
        noise=noise if isinstance(noise, bool) else None,
    )


def realism_line(record: Mapping[str, Any] | None, dt_s: float | None = None) -> str:
    """One line on the run's profile, e.g. ``realism: realistic (delay 10 ms, control 200 Hz, wind sigma 1 m/s, noise on, seed 3)``."""
    r = realism_settings(record, dt_s)
    if r.profile == "ideal" and set(record or {}) <= {"profile"}:
        return "realism: ideal (no motor lag, wind, sensor noise or measurement delay: every controller sees the true state at every step)"
    parts = []
    if r.delay_s is not None:
        parts.append(f"delay {1e3 * r.delay_s:.3g} ms")
    if r.control_period_s is not None and r.control_period_s > 0:
        parts.append(f"control {1.0 / r.control_period_s:.4g} Hz")
    if r.wind_sigma_m_s is not None:
        wind = f"wind sigma {r.wind_sigma_m_s:.3g} m/s" if r.wind_sigma_m_s or r.wind_mean_m_s else "no wind"
        if r.wind_mean_m_s:
            wind += f", mean {r.wind_mean_m_s:.3g} m/s"
        parts.append(wind)
    if r.noise is not None:
        parts.append(f"noise {'on' if r.noise else 'off'}")
    if r.seed is not None:
        parts.append(f"seed {r.seed}")
    return f"realism: {r.profile}" + (f" ({', '.join(parts)})" if parts else "")


# --- console -----------------------------------------------------------------------------------


def _f(x: float | None, fmt: str, none: str = "n/a") -> str:
    return none if x is None else format(x, fmt)


MAX_LISTED = 24
"""Above this many robots (or colliding pairs, or obstacle contacts) the console gives them in aggregate;
every one is in summary.json."""


def _pairs_in_contact_from_nearest(result: SimulationResult, names: Sequence[str], margin: float) -> list[PairSummary]:
    """The pairs that came closer than ``margin``, from the per-robot nearest series of a large team.

    Pair (i, j) is measured at sample k when j is i's nearest robot or i is j's (surface distance
    ``nearest_distances[k, i]``); a pair in contact at a sample is in contact with its nearest
    robot there, so no colliding robot is missed (a robot touching two others at once counts
    the nearer one). Where the record keeps every k-th sample, the loop's exact closest approach
    adds its pair when it went below the margin between recorded samples.
    """
    d, near, t = result.nearest_distances, result.nearest_robot, result.t
    series: dict[tuple[int, int], np.ndarray] = {}
    if d is not None and near is not None and d.size:
        below = np.isfinite(d) & (d < margin) & (near >= 0)
        for k, i in zip(*np.nonzero(below), strict=True):
            pair = (min(int(i), int(near[k, i])), max(int(i), int(near[k, i])))
            if pair not in series:
                series[pair] = np.full(len(t), np.nan)
        for (i, j), values in series.items():
            for a, b in ((i, j), (j, i)):
                mine = near[:, a] == b
                values[mine] = np.fmin(values[mine], d[mine, a])
    pairs = []
    for (i, j), values in sorted(series.items()):
        ep = metrics.episodes(t, values, margin)
        pairs.append(PairSummary((names[i], names[j]), ep.min_distance_m, ep.t_min_distance_s, None, None, ep.count, ep.first_s, ep.max_penetration_m))
    c = result.closest
    if c is not None and c.surface_pair is not None and c.surface_m < margin and tuple(sorted(c.surface_pair)) not in series:
        i, j = sorted(c.surface_pair)
        pairs.append(PairSummary((names[i], names[j]), c.surface_m, c.t_surface_s, None, None, 1, c.t_surface_s, max(0.0, -c.surface_m)))
    return pairs


def _closest_shapes_line(c: ClosestShapes) -> str:
    """E.g. ``closest shapes: left.forearm - right.tool 0.031 m at 2.41 s``."""
    line = f"  closest shapes: {c.label} {c.distance_m:.4g} m at {c.t_s:.4g} s"
    if not c.exact:
        line += f" (approximate: {', '.join(c.spheres)} counted as the sphere at the reference point, their other shapes not recorded)"
    return line


def _collision_source_line(s: RunSummary) -> str | None:
    """Where the robot pairs' collision figures come from, for a run that kept a contact log (None without one)."""
    if s.contact_distance_m is None:
        return None
    if s.collisions_from_contact_log:
        return f"  robot collisions: from the full-rate contact log ({s.contact_log_rows} rows below {s.contact_distance_m:g} m, every sample)"
    return (
        f"  robot collisions: from the recorded samples (the contact log's distance {s.contact_distance_m:g} m "
        f"is below the safety margin {s.safety_margin_m:g} m)"
    )


def console_lines(s: RunSummary) -> list[str]:
    """The run's summary as printed by ``sdreapf run`` (one fact a line; large teams in aggregate, :data:`MAX_LISTED`)."""
    lines = [f"{s.scenario}: {s.status} ({s.message})"]
    if s.failed or s.interrupted:
        lines.append(f"  RUN {'FAILED' if s.failed else 'INTERRUPTED'} at t = {_f(s.t_end_s, '.4g')} s: the figures below cover the recorded samples only")
    if not s.pairs and s.closest_shapes is not None:  # a large team without pair series
        lines.append(_closest_shapes_line(s.closest_shapes))
    if s.pairs:
        if s.min_centre_distance_m is not None and s.min_distance_pair is not None and s.min_centre_distance_pair is not None:
            pair = "-".join(s.min_centre_distance_pair)
            closest = f"  closest approach: {pair} at t = {s.t_min_centre_distance_s:.3f} s, centre distance {s.min_centre_distance_m:.4f} m"
            same = s.min_distance_pair == s.min_centre_distance_pair and s.t_min_distance_s == s.t_min_centre_distance_s
            if same:
                closest += f", surface distance {s.min_distance_m:.4f} m"
            else:
                closest += f"; smallest surface distance {s.min_distance_m:.4f} m ({'-'.join(s.min_distance_pair)} at t = {s.t_min_distance_s:.3f} s)"
            lines.append(closest)
        if s.closest_shapes is not None:
            lines.append(_closest_shapes_line(s.closest_shapes))
        colliding = [p for p in s.pairs if p.contacts]
        if len(colliding) > MAX_LISTED:
            earliest = min((p.first_contact_s for p in colliding if p.first_contact_s is not None), default=None)
            deepest = max(p.max_penetration_m for p in colliding)
            lines.append(
                f"  COLLISION: {len(colliding)} pairs in contact, the first at t = {_f(earliest, '.3f')} s, "
                f"deepest penetration {deepest:.4g} m (every pair: summary.json)"
            )
        for p in colliding if len(colliding) <= MAX_LISTED else ():
            lines.append(
                f"  COLLISION {'-'.join(p.pair)}: {p.contacts} contact episode(s), first at t = {_f(p.first_contact_s, '.3f')} s, "
                f"deepest penetration {p.max_penetration_m:.4g} m"
            )
        if not colliding:
            verdict = f"no collision (surface distance never below the safety margin {s.safety_margin_m:g} m)"
            if not s.complete:
                verdict = f"no collision in the recorded {_f(s.t_end_s, '.4g')} s (the run did not complete)"
            elif not s.arrived_all:
                late = [n for n, a in s.agents.items() if not a.arrived]
                who = ", ".join(late) if len(late) <= MAX_LISTED else f"{len(late)} of {len(s.agents)} robots"
                verdict += f", but not a success: {who} did not arrive"
            lines.append(f"  {verdict}")
    source = _collision_source_line(s)
    if source is not None:
        lines.append(source)
    hits = [o for o in s.obstacles if o.contacts]
    if len(hits) > MAX_LISTED:
        first_hit = min((o.first_contact_s for o in hits if o.first_contact_s is not None), default=None)
        lines.append(f"  COLLISION with obstacles: {len(hits)} robot-obstacle pairs, the first at t = {_f(first_hit, '.3f')} s (every pair: summary.json)")
    for o in hits if len(hits) <= MAX_LISTED else ():
        if o.contacts:
            first = _f(o.first_contact_s, ".3f")
            lines.append(
                f"  COLLISION {o.agent} with obstacle {o.obstacle}: {o.contacts} episode(s), first at t = {first} s, deepest {o.max_penetration_m:.4g} m"
            )
    if s.obstacles:
        measured = [(o.min_distance_m, o) for o in s.obstacles if o.min_distance_m is not None]
        if measured:
            distance, nearest = min(measured, key=lambda m: m[0])
            lines.append(f"  closest obstacle: {nearest.agent} to {nearest.obstacle} {distance:.4f} m at t = {nearest.t_min_distance_s:.3f} s")
    if len(s.agents) > MAX_LISTED:
        lines += _team_lines(s)
    for name, a in s.agents.items() if len(s.agents) <= MAX_LISTED else ():
        if a.final_position_error_m is None:
            lines.append(f"  {name}: no sample recorded")
            continue
        if a.arrived:
            where = f"arrived at t = {a.arrival_time_s:.3f} s (within {a.arrival_tolerance_m:g} m)"
        else:
            where = f"NOT ARRIVED (not within {a.arrival_tolerance_m:g} m at the end)"
        errors = f"final error {a.final_position_error_m:.3g} m"
        if a.final_attitude_error_rad is not None:
            errors += f", {a.final_attitude_error_rad:.3g} rad"
        effort = " + ".join(f"{v:.4g} {unit}" for unit, v in a.control_effort_by_unit.items()) or "0"
        lines.append(f"  {name}: {where}; {errors}; effort {effort}")
        sphere = s.enclosing_spheres.get(name)
        if sphere is not None:
            lines.append(f"  {name}: collision shape: the enclosing sphere ({sphere['radius_m']:.2f} m) of {', '.join(sphere['encloses'])}, not its shapes")
        did = _what_it_did(a)
        if did:
            lines.append(f"  {name}: {did}")
        asked = _what_it_asked(name, a)
        if asked:
            lines.append(f"  {asked}")
        beyond = _beyond_actuators(name, a)
        if beyond:
            lines.append(f"  {beyond}")
        saturated = _saturated_samples(a)
        if saturated is not None:
            lines.append(f"  {name}: inputs saturated in {saturated} of {_control_samples(s)} samples (controller.limits)")
    arrived = [(a.arrival_time_s, n) for n, a in s.agents.items() if a.arrived and a.arrival_time_s is not None]
    if len(s.agents) > 1 and arrived:
        ranked = [f"{n} ({t:.3f} s)" for t, n in sorted(arrived)]
        if len(ranked) > ARRIVAL_ORDER_SHOWN:  # a swarm's order is in summary.json; one line stays readable
            shown = ARRIVAL_ORDER_SHOWN // 2
            ranked = [*ranked[:shown], f"... {len(ranked) - 2 * shown} more ...", *ranked[-shown:]]
        lines.append(f"  arrival order: {', '.join(ranked)}")
    lines.append(f"  {realism_line(s.realism, s.dt_s)}")
    # a robot whose plant simulates actuators is not idealized, whatever its kind declares alone
    idealized = [n for n, a in s.agents.items() if a.actuators_idealized is not False and a.actuation is None]
    if idealized:
        who = "every robot" if len(idealized) == len(s.agents) else _who(idealized)
        lines.append(f"  idealized actuators ({who}): the inputs are the models' generalized forces, applied as commanded (bounded only by controller.limits)")
    lines += _actuators_lines(s)
    r = s.riccati
    lines.append(f"  Riccati: {r.solves} solves, {r.failures} failures, max residual {_f(r.max_residual, '.2g')}")
    if s.sampling.get("undersampled_samples"):
        worst = f"max ||G_K B|| dt = {s.sampling['max_ratio']:.3g} > 1"
        period = s.realism.get("control_period_s")
        knob = "realism.control_period_s" if isinstance(period, int | float) and s.dt_s is not None and period > s.dt_s * (1 + 1e-9) else "simulation.dt_s"
        lines.append(f"  WARNING: control period too long in {s.sampling['undersampled_samples']} agent-samples ({worst}): reduce {knob}")
    lines.append(f"  {s.samples} samples in {s.wall_time_s:.2f} s wall (real-time factor {s.real_time_factor or 0:.2f})")
    warm = s.kernel_warm_up_s
    if warm is not None and warm > 2.0:
        # the warm-up is 20 control periods of the whole team: a first just-in-time compile, or a large team's own work
        lines.append(f"  warm-up before the run: {warm:.1f} s (20 control periods: compiling just-in-time kernels on a first run, else the team's own work)")
    for name, why in s.unwritten.items():
        lines.append(f"  NOT WRITTEN: {name} ({why})")
    return lines


def _team_lines(s: RunSummary) -> list[str]:
    """A large team in aggregate: arrivals, and the robot with the largest of each figure."""
    agents = s.agents
    arrived = [a.arrival_time_s for a in agents.values() if a.arrived and a.arrival_time_s is not None]
    line = f"  {len(agents)} robots: {len(arrived)} arrived" + (f" (the last at t = {max(arrived):.3f} s)" if arrived else "")
    lines = [line + "; every robot's figures are in summary.json (agents)"]

    def largest(label: str, unit: str, value: Callable[[AgentResult], float | None]) -> str | None:
        known = [(v, n) for n, a in agents.items() if (v := value(a)) is not None and math.isfinite(v)]
        if not known:
            return None
        v, n = max(known)
        return f"{label} {v:.3g} {unit} ({n})"

    worst = [
        largest("final error", "m", lambda a: a.final_position_error_m),
        largest("path", "m", lambda a: a.path_length_m),
        largest("peak speed", "m/s", lambda a: a.peak_speed_m_s),
        largest("peak acceleration", "m/s^2", lambda a: a.peak_acceleration_m_s2),
    ]

    def peak_of(unit: str) -> Callable[[AgentResult], float | None]:
        def peak(a: AgentResult) -> float | None:
            values = [a.peak_abs_input[n] for n, u in zip(a.input_names, a.input_units, strict=True) if (u or "(u)") == unit and n in a.peak_abs_input]
            return max(values, default=None)

        return peak

    for unit in sorted({u or "(u)" for a in agents.values() for u in a.input_units}):
        worst.append(largest("peak |u|", unit, peak_of(unit)))
    given = [w for w in worst if w is not None]
    if given:
        lines.append("  largest: " + ", ".join(given))
    saturated = [n for n, a in agents.items() if _saturated_samples(a)]
    if saturated:
        lines.append(f"  inputs saturated (controller.limits) for {len(saturated)} of {len(agents)} robots")
    beyond = [(a.peak_actuator_use or 0.0, n) for n, a in agents.items() if a.actuation is None and a.realistic_actuation is not None and a.saturated_fraction]
    if beyond:
        use, worst_robot = max(beyond)
        lines.append(
            f"  {len(beyond)} of {len(agents)} robots asked for more than the realistic actuators' limits "
            f"(the most: {worst_robot}, {use:.3g}x its limit; every robot: summary.json)"
        )
    on_limit = [(a.saturated_fraction, n) for n, a in agents.items() if a.actuation is not None and a.saturated_fraction is not None]
    if on_limit:
        share, worst_robot = max(on_limit)
        lines.append(f"  actuator commands on a limit: at most {_percent(share)} of a robot's samples ({worst_robot})")
    return lines


def _who(names: Sequence[str]) -> str:
    return ", ".join(names) if len(names) <= MAX_LISTED else f"{len(names)} robots"


def _percent(fraction: float) -> str:
    return f"{100.0 * fraction:.3g} %"


def _names(names: Sequence[str]) -> str:
    """``rotor1..rotor6`` for several actuators, the name for one."""
    return names[0] if len(names) == 1 else f"{names[0]}..{names[-1]}"


def _record_unit(record: Mapping[str, Any]) -> str:
    unit = record.get("unit")
    return f" {unit}" if isinstance(unit, str) and unit else ""


def _limit_groups(record: Mapping[str, Any]) -> list[tuple[list[str], float, float, str]] | None:
    """Runs of consecutive actuators with the same limits and unit, ``(names, lower, upper, unit)``; None without limits.

    The record's ``lower`` / ``upper`` are one number for every actuator or one per actuator (``names``), its ``unit``
    one string or one per actuator (a mixed set: rotors in N, joints in N m).
    """
    names = [str(n) for n in record.get("names", [])]
    try:
        lower = np.atleast_1d(np.asarray(record.get("lower", []), dtype=np.float64))
        upper = np.atleast_1d(np.asarray(record.get("upper", []), dtype=np.float64))
        k = max(lower.size, upper.size, len(names))
        lower, upper = np.broadcast_to(lower, (k,)), np.broadcast_to(upper, (k,))
    except (TypeError, ValueError):
        return None
    if not lower.size:
        return None
    unit = record.get("unit")
    units = [str(u) if u else "" for u in unit] if isinstance(unit, list) and len(unit) == k else [_record_unit(record).strip()] * k
    if len(names) != k:
        names = [""] * k
    groups: list[tuple[list[str], float, float, str]] = []
    for name, lo, hi, u in zip(names, lower.tolist(), upper.tolist(), units, strict=True):
        if groups and (groups[-1][1], groups[-1][2], groups[-1][3]) == (lo, hi, u):
            groups[-1][0].append(name)
        else:
            groups.append(([name], lo, hi, u))
    return groups


def _span(record: Mapping[str, Any]) -> str:
    """The limits of an actuation record: ``0..8 N`` when every actuator has them, else each run of actuators with its own.

    E.g. ``tau_yaw -20..20, tau_shoulder -30..30, tau_elbow -15..15 N m`` (a unit after the last range in it) or
    ``rotor1..rotor6 0..8 N, tau_shoulder..tau_elbow -2..2 N m``.
    """
    groups = _limit_groups(record)
    if groups is None:
        return "limits unknown"
    if len(groups) == 1:
        _, lo, hi, unit = groups[0]
        return f"{lo:.4g}..{hi:.4g}" + (f" {unit}" if unit else "")
    parts = []
    for i, (names, lo, hi, unit) in enumerate(groups):
        who = f"{_names(names)} " if all(names) else ""
        # one unit for each run of ranges that share it, after its last range
        last_of_unit = i + 1 == len(groups) or groups[i + 1][3] != unit
        parts.append(f"{who}{lo:.4g}..{hi:.4g}" + (f" {unit}" if unit and last_of_unit else ""))
    return ", ".join(parts)


def _actuators_text(record: Mapping[str, Any]) -> str:
    """The actuators and their limits: ``rotor1..rotor6 0..8 N`` when they share them, else :func:`_span` (which names each run)."""
    names = [str(n) for n in record.get("names", [])]
    groups = _limit_groups(record)
    if not names or (groups is not None and len(groups) > 1):
        return _span(record)
    return f"{_names(names)} {_span(record)}"


def _lag(record: Mapping[str, Any]) -> str:
    up, down = record.get("time_constant_up_s"), record.get("time_constant_down_s")
    if not isinstance(up, int | float) or not isinstance(down, int | float):
        return ""
    if up == down:
        return ", no motor lag" if up == 0 else f", motor lag {1e3 * up:.3g} ms"
    return f", motor lag {1e3 * up:.3g} ms up / {1e3 * down:.3g} ms down"


def _actuators_lines(s: RunSummary) -> list[str]:
    """The simulated actuators, one line per distinct set, e.g. ``actuators (every robot): rotor1..rotor6 0..8 N, motor lag 30 ms (realistic profile)``."""
    by_record: dict[str, list[str]] = {}
    for name, a in s.agents.items():
        if a.actuation is not None:
            by_record.setdefault(_actuators_text(a.actuation) + _lag(a.actuation), []).append(name)
    profile = str(s.realism.get("profile", "ideal"))
    lines = []
    for what, robots in by_record.items():
        who = "every robot" if len(robots) == len(s.agents) else _who(robots)
        lines.append(f"  actuators ({who}): {what} ({profile} profile)")
    return lines


def _beyond_actuators(name: str, a: AgentResult) -> str | None:
    """A warning when a robot's point accelerated more than its simulated actuators can give (the kind's bound), with the kind's reason."""
    bound = a.actuation.get("acceleration_bound_m_s2") if a.actuation is not None else None
    peak = a.peak_acceleration_m_s2
    if not isinstance(bound, int | float) or peak is None or peak <= 1.05 * bound:
        return None
    why = a.actuation.get("beyond_bound") if a.actuation is not None else ""
    return f"WARNING: {name}'s peak acceleration {peak:.3g} m/s^2 is more than its actuators give ({bound:.3g} m/s^2)" + (f": {why}" if why else "")


def _what_it_asked(name: str, a: AgentResult) -> str | None:
    """What a robot asked of its actuators, when that says more than its peak inputs (a mixer, or known limits).

    Under an idealized plant whose kind declares realistic actuators, this says plainly whether the
    run asked more than they give, e.g. ``uav2 asked for rotor1..rotor6 between -251 and 195 N (peak
    rotor5), beyond the realistic 0..8 N in 15.3 % of its samples (peak body force 322 N, 27x its weight)``.
    """
    peak = a.peak_actuator
    if peak is None:
        return None
    unit = f" {peak['unit']}" if peak.get("unit") else ""
    peak_text = f"peak actuator {peak['name']} {float(peak['value']):.3g}{unit}"
    if a.actuation is not None:
        line = f"{name}: {peak_text} (limits {_span(a.actuation)})"
        if a.saturated_fraction is not None:
            line += f"; commands on a limit in {_percent(a.saturated_fraction)} of samples"
        return line
    realistic = a.realistic_actuation
    if realistic is not None:
        if a.saturated_fraction and a.actuator_extent is not None:
            names = [str(n) for n in realistic.get("names", [])] or [str(peak["name"])]
            low, high = a.actuator_extent
            line = (
                f"{name} asked for {_names(names)} between {low:.3g} and {high:.3g}{_record_unit(realistic)} (peak {peak['name']}), "
                f"beyond the realistic {_span(realistic)} in {_percent(a.saturated_fraction)} of its samples"
            )
            return line + (f" ({a.demand})" if a.demand else "")
        return f"{name}: {peak_text} demanded, within the realistic {_span(realistic)}"
    if peak["name"] in a.input_names:  # the actuators are the inputs, without limits: the peak |u| says it already
        return None
    return f"{name}: {peak_text} demanded (its kind declares no actuators for the realistic profile)"


def _what_it_did(a: AgentResult) -> str:
    """Path length and ratio, peak speed and acceleration, the largest input of each unit.

    E.g. ``path 2.8 m (1.01x straight), peak speed 8.99 m/s, peak acceleration 87.1 m/s^2, peak |u| 226 N, 1.41 N m``.
    """
    parts = []
    if a.path_length_m is not None:
        ratio = f" ({a.path_length_ratio:.3g}x straight)" if a.path_length_ratio is not None else ""
        parts.append(f"path {a.path_length_m:.3g} m{ratio}")
    if a.peak_speed_m_s is not None:
        parts.append(f"peak speed {a.peak_speed_m_s:.3g} m/s")
    if a.peak_acceleration_m_s2 is not None:
        parts.append(f"peak acceleration {a.peak_acceleration_m_s2:.3g} m/s^2")
    peaks: dict[str, float] = {}
    for name, unit in zip(a.input_names, a.input_units, strict=True):
        value = a.peak_abs_input.get(name)
        if value is not None and math.isfinite(value):
            key = unit or "(u)"
            peaks[key] = max(peaks.get(key, 0.0), value)
    if peaks:
        parts.append("peak |u| " + ", ".join(f"{v:.3g} {unit}" for unit, v in peaks.items()))
    return ", ".join(parts)


def _control_samples(s: RunSummary) -> int:
    """Control samples the run went through (every one, also where the record keeps every k-th only)."""
    return s.samples if s.t_end_s is None or s.dt_s <= 0 else round(s.t_end_s / s.dt_s) + 1


def _saturated_samples(a: AgentResult) -> int | None:
    """Samples at which the agent's inputs were clipped to ``controller.limits``; None without limits.

    Clipped methods (sdre, lqr, apf-force) record the channel ``limits.saturated`` exactly when limits
    are set; ORCA counts clipping in its report whether or not limits are set (0 without them).
    """
    count = None if a.controller is None else a.controller.counts.get("saturated_samples")
    if count is None or not (count or "limits.saturated" in a.channel_names):
        return None
    return int(count)
