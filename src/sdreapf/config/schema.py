"""The scenario schema: strict pydantic sections, each field with its unit and default.

Unknown keys and bad values are rejected, every error reported at once with its dotted path
(:func:`sdreapf.config.loading.validate_document`). Defaults are read from the domain objects
(e.g. :class:`~sdreapf.avoidance.potentials.AvoidanceLaw`), never written twice.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ModelWrapValidatorHandler, ValidationError, model_validator

from ..avoidance.potentials import AvoidanceLaw
from ..riccati.core import RiccatiChecks
from ..sim.config import SimulationConfig
from ..sim.realism import PROFILES
from ..sim.trajectory import Recording

_LAW = AvoidanceLaw()
_SIM = SimulationConfig(t_final_s=1.0)
_CHECKS = RiccatiChecks()

REALISTIC_DELAY_S = 0.01
"""The realistic profile's measurement delay (s): a project choice below the 26 ms that Crazyswarm (Preiss et al.,
ICRA 2017) measured end to end (motion capture, radio, 49 vehicles), see docs/realism.md."""
REALISTIC_CONTROL_PERIOD_S = 0.005
"""The realistic profile's control period (s), 200 Hz: between the position (100 Hz) and attitude (500 Hz) loops of
the Crazyflie firmware (bitcraze/crazyflie-firmware ``stabilizer_types.h``; its original stabilizer ran attitude at
250 Hz), the two loops a full-state regulator replaces; and a whole number of periods in ORCA's 50 ms replanning
period and the 10 ms delay (docs/realism.md)."""

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegativeFloat = Annotated[float, Field(ge=0)]
Matrix = list[float] | list[list[float]]


class FieldIssue(ValueError):
    """A problem that a section's own check finds in one of its fields.

    pydantic reports it at the section's path; :func:`sdreapf.config.loading.validate_document`
    adds ``field`` to that path and shows ``message`` as it is.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class SimulationSection(_Strict):
    """``[simulation]``: time stepping (s) and collision detection (m)."""

    t_final_s: PositiveFloat
    dt_s: PositiveFloat = _SIM.dt_s
    substeps: Annotated[int, Field(ge=1, le=1000)] = _SIM.substeps
    integrator: Literal["rk4", "solve_ivp"] = "rk4"
    safety_margin_m: NonNegativeFloat = _SIM.safety_margin_m
    """A collision is a surface distance below this (m): 0 is contact of the robots' shapes."""
    stop_on_collision: bool = _SIM.stop_on_collision
    failure_policy: Literal["stop", "hold"] = "stop"

    @model_validator(mode="wrap")
    @classmethod
    def _one_step_at_least(cls, data: Any, handler: ModelWrapValidatorHandler[SimulationSection]) -> SimulationSection:
        """``t_final_s >= dt_s``, reported once, with the numbers as written."""
        section = handler(data)
        if section.t_final_s < section.dt_s:
            written = data if isinstance(data, dict) else {}
            t_final, dt = (written.get(key, getattr(section, key)) for key in ("t_final_s", "dt_s"))
            raise FieldIssue("t_final_s", f"{t_final} is shorter than dt_s = {dt}")
        return section


class RecordingSection(_Strict):
    """``[recording]``: what the run records (:class:`~sdreapf.sim.trajectory.Recording`); omitted: everything at full rate where it fits.

    ``every = k`` keeps every k-th sample (and the last one reached); ``contacts = true`` also logs,
    at every sample, each pair of robots whose surface distance is below ``contact_distance_m``
    (default: ``simulation.safety_margin_m``): a thinned record that keeps every collision.
    """

    every: Annotated[int, Field(ge=1)] | None = None
    """Record every ``every``-th sample; omitted: every sample when the record fits in 1 GB, else the smallest rate that does."""
    contacts: bool = False
    """Log every pair closer than ``contact_distance_m`` at every sample (``contacts.csv``)."""
    contact_distance_m: float | None = None
    """The contact log's surface distance (m); omitted: ``simulation.safety_margin_m``. Needs ``contacts = true``."""

    @model_validator(mode="after")
    def _distance_needs_contacts(self) -> RecordingSection:
        """``contact_distance_m`` only with ``contacts = true``."""
        if self.contact_distance_m is not None and not self.contacts:
            raise FieldIssue("contact_distance_m", f"{self.contact_distance_m} is given but contacts are not logged (set recording.contacts = true)")
        return self

    def recording(self) -> Recording:
        """The :class:`~sdreapf.sim.trajectory.Recording` this section asks for."""
        return Recording(every=self.every, contacts=self.contacts, contact_distance_m=self.contact_distance_m)


class LawSection(_Strict):
    """An APF law (see :mod:`sdreapf.avoidance.potentials`); defaults from :class:`AvoidanceLaw`."""

    power: PositiveFloat = _LAW.power
    gain: NonNegativeFloat = _LAW.gain
    d_ref_m: PositiveFloat = _LAW.d_ref_m
    switched: bool = _LAW.switched
    d_floor_m: PositiveFloat = _LAW.d_floor_m
    q_max: Annotated[float, Field(ge=1)] = _LAW.q_max
    velocity_gain_s_per_m: NonNegativeFloat = _LAW.velocity_gain_s_per_m
    """k_v (s/m): q is multiplied by 1 + k_v max(0, closing speed); 0 is the paper's law."""


class AvoidanceSection(LawSection):
    """``[avoidance]``: the law of the term over other robots, what it measures, who carries it.

    ``responsible`` lists the robots of the ``static`` rule; ``[avoidance.obstacles]`` is the law of
    the obstacle term (default: this law).
    """

    responsible: list[str] = []
    distance: Literal["surface", "centre"] = "surface"
    """``centre``: between reference points (the paper's d); ``surface``: between the nearest shapes."""
    obstacles: LawSection | None = None


class ResponsibilitySection(_Strict):
    """``[responsibility]``: the rule that decides who yields (see :mod:`sdreapf.avoidance.responsibility`)."""

    rule: Literal["static", "priority", "farther-yields"] = "static"
    order: list[str] = []
    """``priority``: robot names, highest priority first."""
    range_m: PositiveFloat | None = None
    """Pairs closer than this (m, the avoidance distance) are decided; omitted: every pair, always."""
    hysteresis_m: NonNegativeFloat = 0.05


class _ObstacleBase(_Strict):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")]


class SphereObstacleSection(_ObstacleBase):
    """``kind = "sphere"``: ``centre_m`` (2 or 3 numbers), ``radius_m``."""

    kind: Literal["sphere"]
    centre_m: list[float]
    radius_m: PositiveFloat


class CylinderObstacleSection(_ObstacleBase):
    """``kind = "cylinder"``: vertical axis through ``centre_m = [x, y]``, ``radius_m``, ``z_min_m`` to ``z_max_m``."""

    kind: Literal["cylinder"]
    centre_m: Annotated[list[float], Field(min_length=2, max_length=2)]
    radius_m: PositiveFloat
    z_min_m: float = 0.0
    z_max_m: float = 3.0


class BoxObstacleSection(_ObstacleBase):
    """``kind = "box"``: axis-aligned, corners ``min_m`` and ``max_m``."""

    kind: Literal["box"]
    min_m: list[float]
    max_m: list[float]


class GroundObstacleSection(_ObstacleBase):
    """``kind = "ground"``: the half-space below ``z_m``."""

    kind: Literal["ground"]
    z_m: float = 0.0


ObstacleSection = Annotated[SphereObstacleSection | CylinderObstacleSection | BoxObstacleSection | GroundObstacleSection, Field(discriminator="kind")]


class SolverSection(_Strict):
    """``[solver]``: the CARE method and its acceptance thresholds."""

    method: Literal["auto", "scipy"] = "auto"
    """``auto``: warm-started, block-aware fast solver (:mod:`sdreapf.riccati`); ``scipy``: the reference."""
    residual_tol: PositiveFloat = _CHECKS.residual_tol
    stability_margin: NonNegativeFloat = _CHECKS.stability_margin
    accuracy_tol: PositiveFloat = _CHECKS.accuracy_tol
    """Largest accepted estimate of the relative forward error of K (see :class:`~sdreapf.riccati.RiccatiChecks`)."""


InfFloat = Annotated[float, Field(allow_inf_nan=True)]
"""A number that may be ``inf`` or ``-inf`` (an unlimited side); nan is rejected when built."""
ParamsTable = dict[str, float | int | bool | str | list[float]]
"""A table of a method's parameters, checked at build against its params dataclass (names, defaults, ranges)."""


class LimitsSection(_Strict):
    """``[controller.limits]``: input limits, one entry per model input (units of the inputs, e.g. N, N m).

    An omitted side is unlimited (``-inf`` / ``inf``); TOML writes them ``-inf`` and ``inf``.
    """

    lower: list[InfFloat] | None = None
    upper: list[InfFloat] | None = None


class ControllerSection(_Strict):
    """``[controller]`` (every robot) or an agent's ``controller`` table (that robot; it replaces the scenario's as a whole).

    ``kind`` is a registered method (:data:`sdreapf.control.registry.METHODS`: ``sdre``, ``lqr``,
    ``apf-force``, ``cbf-qp``, ``orca`` and any a user registers). A method's parameters are the
    table named by its section key (``apf_force``, ``cbf``, ``orca``, ...), checked at build against
    its parameter class (e.g. :class:`~sdreapf.control.apf_force.APFForceParams`; their defaults
    apply to every field left out); a section for another kind than ``kind`` is an error.
    ``nominal_avoidance`` (apf-force, cbf-qp): the nominal SDRE keeps the scenario's APF term in Q
    (default false: the plain SDRE regulator with Q = q, so that the method's own avoidance is
    what is compared).
    """

    # the parameter tables of the registered methods are extra keys, checked against the registry below
    model_config = ConfigDict(extra="allow", frozen=True, strict=True, allow_inf_nan=False)

    kind: str = "sdre"
    limits: LimitsSection | None = None
    nominal_avoidance: bool = False

    @model_validator(mode="after")
    def _registered(self) -> ControllerSection:
        """``kind`` is a registered method; every other key is a registered method's parameter table."""
        from ..control import registry
        from ..errors import InputError

        try:
            registry.method(self.kind)  # a "module:attribute" method is imported and registered here
        except InputError as err:
            raise FieldIssue("kind", f"{self.kind!r}: {err.reason}") from None
        sections = registry.parameter_sections()
        known = ("kind", "limits", "nominal_avoidance", *sections.values())
        for key, value in (self.model_extra or {}).items():
            if key not in sections.values():
                raise FieldIssue(key, f"unknown key; known: {', '.join(known)}")
            if not isinstance(value, dict) or not all(isinstance(k, str) and _is_param_value(v) for k, v in value.items()):
                raise FieldIssue(key, f"must be a table of numbers, booleans, strings or lists of numbers (got {value!r})")
        return self


def _is_param_value(value: object) -> bool:
    """What a :data:`ParamsTable` entry may be."""
    if isinstance(value, list):
        return all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    return isinstance(value, bool | int | float | str)


def section_table(section: ControllerSection, key: str) -> dict[str, Any] | None:
    """The parameter table ``key`` of a controller section, or None when it has none."""
    value = (section.model_extra or {}).get(key)
    return dict(value) if value is not None else None


Bound = float | list[float]
"""One number for every actuator, or one per actuator (the actuators' units)."""
PerAxis = Annotated[float, Field(ge=0)] | Annotated[list[Annotated[float, Field(ge=0)]], Field(min_length=3, max_length=3)]
"""One number >= 0 for the three world axes, or three."""
PerAxisPositive = PositiveFloat | Annotated[list[PositiveFloat], Field(min_length=3, max_length=3)]
"""One number > 0 for the three world axes, or three."""


class RealismActuatorsSection(_Strict):
    """``[realism.actuators]``: overrides of each robot kind's sourced actuator defaults (:meth:`~sdreapf.models.kind.RobotKind.actuators`).

    Omitted: the kind's value. ``time_constant_s`` sets both motor-lag constants (s);
    ``time_constant_up_s`` / ``time_constant_down_s`` set one each and win over it.
    """

    enabled: bool | None = None
    """Simulate the plant through its actuators; omitted: on under ``realistic``, off under ``ideal``."""
    lower: Bound | None = None
    upper: Bound | None = None
    time_constant_s: NonNegativeFloat | None = None
    time_constant_up_s: NonNegativeFloat | None = None
    time_constant_down_s: NonNegativeFloat | None = None


class RealismWindSection(_Strict):
    """``[realism.wind]``: a mean wind and Dryden gusts (world frame); omitted values from :class:`~sdreapf.sim.realism.WindSettings`."""

    enabled: bool | None = None
    """Blow; omitted: on under ``realistic``, off under ``ideal``."""
    mean_m_s: Annotated[list[float], Field(min_length=3, max_length=3)] | None = None
    """The mean wind (world x, y, z), m/s."""
    sigma_m_s: PerAxis | None = None
    """The gusts' standard deviation, one for every axis or three, m/s."""
    length_scale_m: PerAxisPositive | None = None
    """The Dryden length scales (L_u, L_v, L_w), one for every axis or three, m."""
    altitude_m: PositiveFloat | None = None
    """Instead of ``length_scale_m``: MIL-F-8785C's low-altitude length scales at this altitude (m)."""
    airspeed_m_s: PositiveFloat | None = None
    """The airspeed that carries the frozen turbulence past the robot, m/s (correlation time L / V)."""

    @model_validator(mode="after")
    def _one_length(self) -> RealismWindSection:
        """``length_scale_m`` or ``altitude_m``, not both."""
        if self.length_scale_m is not None and self.altitude_m is not None:
            raise FieldIssue("altitude_m", f"{self.altitude_m}: give length_scale_m or altitude_m, not both (length_scale_m = {self.length_scale_m})")
        return self


class SensorSection(_Strict):
    """``[realism.noise.<group>]``: one layout group's sensor (:class:`~sdreapf.models.actuators.SensorNoise`); omitted: the kind's value."""

    std: NonNegativeFloat | None = None
    """White noise per sample (units of the group)."""
    density: NonNegativeFloat | None = None
    """White noise density (units / sqrt(Hz))."""
    bias_walk: NonNegativeFloat | None = None
    """Bias random-walk intensity (units / sqrt(s))."""


class RealismNoiseSection(_Strict):
    """``[realism.noise]``: sensor noise on what the controllers see; one table per layout group overrides that group's sensor.

    The group tables are the layout group names of the robots' kinds (``position``, ``attitude``,
    ``velocity``, ``angular_velocity`` of a hexarotor; ``joints``, ``joint_rates`` of a planar
    arm), each a :class:`SensorSection`.
    """

    # the group tables are extra keys, each checked against SensorSection below
    model_config = ConfigDict(extra="allow", frozen=True, strict=True, allow_inf_nan=False)

    enabled: bool | None = None
    """Add the sensors' noise; omitted: on under ``realistic``, off under ``ideal``."""

    @model_validator(mode="after")
    def _groups(self) -> RealismNoiseSection:
        """Every other key is a table of :class:`SensorSection`."""
        for key, value in (self.model_extra or {}).items():
            if not isinstance(value, dict):
                raise FieldIssue(key, f"must be a table of std, density, bias_walk (a layout group's sensor; got {value!r})")
            try:
                SensorSection.model_validate(value)
            except ValidationError as err:
                first = err.errors()[0]
                inner = ".".join(str(p) for p in first["loc"])
                raise FieldIssue(f"{key}.{inner}" if inner else key, f"{first['msg']} (got {first.get('input')!r})") from None
        return self

    def groups(self) -> dict[str, SensorSection]:
        """The group tables, validated."""
        return {key: SensorSection.model_validate(value) for key, value in (self.model_extra or {}).items()}


class RealismSection(_Strict):
    """``[realism]``: what a run adds to the ideal loop (see docs/realism.md and :mod:`sdreapf.sim.realism`).

    ``profile`` picks the defaults: ``ideal`` adds nothing (the paper's setting); ``realistic``
    simulates each robot through its kind's actuators, blows the Dryden wind, adds each kind's
    sensor noise, delays the measurements by :data:`REALISTIC_DELAY_S` and steps the controllers
    every :data:`REALISTIC_CONTROL_PERIOD_S`. Every value left out is the profile's; every value
    given overrides it (``--set realism.delay_s=0.02``).
    """

    profile: str = "ideal"
    seed: Annotated[int, Field(ge=0)] | None = None
    """The seed of the wind and the noise; omitted: the generator's seed (``generator.seed``), else 0."""
    control_period_s: PositiveFloat | None = None
    """The period at which the controllers are stepped (s), a multiple of ``simulation.dt_s``; omitted: the profile's."""
    delay_s: NonNegativeFloat | None = None
    """The measurement delay (s), a multiple of ``simulation.dt_s``; omitted: the profile's."""
    actuators: RealismActuatorsSection | None = None
    wind: RealismWindSection | None = None
    noise: RealismNoiseSection | None = None

    @model_validator(mode="after")
    def _known_profile(self) -> RealismSection:
        """``profile`` is one of :data:`sdreapf.sim.realism.PROFILES`."""
        if self.profile not in PROFILES:
            raise FieldIssue("profile", f"{self.profile!r}: unknown profile; known: {', '.join(PROFILES)}")
        return self


class AgentSection(_Strict):
    """``[[agents]]``: one robot. States are given in full or, where the model allows, as points."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_-]*$")]
    model: str
    plant: str | None = None
    params: dict[str, Any] = {}
    initial_state: list[float] | None = None
    initial_point: list[float] | None = None
    goal: list[float] | None = None
    goal_point: list[float] | None = None
    q: Matrix
    r: Matrix
    avoidance_entries: list[float] | None = None
    obstacle_entries: list[float] | None = None
    """w of the obstacle term; default: ``avoidance_entries``."""
    controller: ControllerSection | None = None
    """This robot's method; omitted: the scenario's ``[controller]``."""


class Scenario(_Strict):
    """A whole scenario document."""

    name: str
    description: str = ""
    simulation: SimulationSection
    avoidance: AvoidanceSection = AvoidanceSection()
    solver: SolverSection = SolverSection()
    responsibility: ResponsibilitySection = ResponsibilitySection()
    obstacles: list[ObstacleSection] = []
    controller: ControllerSection = ControllerSection()
    agents: Annotated[list[AgentSection], Field(min_length=1)]
    realism: RealismSection | None = None
    """``[realism]``; omitted: the ideal profile (nothing added)."""
    recording: RecordingSection | None = None
    """``[recording]``; omitted: the default record (:class:`~sdreapf.sim.trajectory.Recording`)."""
    generated: dict[str, Any] = {}
    """What a ``[generator]`` expanded into this document (recorded, not read; ``seed`` seeds the realism)."""
