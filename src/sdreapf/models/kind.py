r"""Robot kinds: everything the rest of sdreapf knows about one robot, declared in one place.

A :class:`RobotKind` is what a model name in a scenario stands for. It declares what other parts
of the package would otherwise find out (by the model's class, a capability probe or its name):

* the **plant** (what is simulated, :math:`\dot x = f(x, u)`) and the **design model** (the SDC
  form the controller believes, :math:`f(x, u_{ff}(x) + u) = A(x) x + B(x) u`), with their names
  and dimensions n (states) and m (generalized inputs);
* a **layout**: named slices of the state (``"position"``, ``"attitude"``, ``"velocity"``,
  ``"joints"``, ...);
* one or more named **reference points** :math:`p = h(x)` (shape (dim,), m), each with its point
  dynamics :math:`\ddot p = a_0(x) + B_p(x) u` (analytic where the kind knows it, the checked
  numerical default of :mod:`.kinematics` otherwise), optionally with a compiled team twin
  (:class:`TeamPointReader`: many robots' point dynamics in one call, read by a
  :class:`StackedPointReader`). The first point is the one the avoidance measures (the plant's
  ``collision_point``);
* the **collision shapes** (:class:`~.geometry.Geometry`) on those points or on links;
* the **actuation** (:class:`~.actuators.Actuation`): the map from the plant's actuator commands a (k,)
  (rotor thrusts, joint torques) to the generalized inputs :math:`u = M a` (m,) of the SDC model,
  with the actuators' limits and units. A kind with no declared limits is *idealized*, and the
  results say so;
* the units of the inputs, the arrival tolerance of its reference point, how it is drawn
  (:class:`Drawing`, written with the results so that figures never rebuild a model from the
  scenario text), an optional state-at-a-point map (inverse kinematics), and optional compiled
  kernels.

Concrete kinds are final classes in their model's own module (:class:`~.hexarotor.HexarotorKind`,
:class:`~.planar_arm.PlanarArmKind`); :class:`BundleKind` adapts a user's
:class:`ModelBundle` of plain :class:`~.base.Plant` / :class:`~.base.SDCModel`
objects, so that every user model keeps working unchanged.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from types import MappingProxyType
from typing import Any, final

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from .actuators import Actuation, ActuatorModel, ActuatorSettings, SensorNoise
from .base import Array, OutputMap, Plant, SDCModel, StateGroup
from .geometry import Geometry, SphereAtPoint
from .kinematics import PointDynamics, point_dynamics
from .mechanism import Mechanism

PointReader = Callable[[Array], PointDynamics]
"""``x -> PointDynamics``: a reference point's position, velocity and input-affine acceleration at state x."""

TeamPoints = Callable[[Array], tuple[Array, Array]]
"""``X (N, n) -> (positions (N, dim) m, velocities (N, dim) m/s)``: one reference point of N robots of one kind at once."""

TeamPointKernel = Callable[[NDArray[np.int64], Array, Array, Array, Array, Array, Array], None]
"""``(which (K,) int64, X (N, n), params (N, p), P (N, dim), V (N, dim), A0 (N, dim), Bp (N, dim, >= m)) -> None``: a compiled kernel
that writes the point dynamics of the robots ``which`` into their rows of the outputs (:class:`TeamPointReader`)."""

DEFAULT_ARRIVAL_TOLERANCE_M = 0.05
"""Arrival tolerance of a kind that declares none (m): a robot has arrived when its reference point stays within it of the goal point."""


def input_units_of(model: Plant) -> tuple[str | None, ...]:
    """The model's optional ``input_units``, one per input; None for each input when it declares none.

    Raises
    ------
    InputError
        ``input_units`` is not one non-empty string per input.
    """
    m = len(model.input_names)
    declared = getattr(model, "input_units", None)
    if declared is None:
        return (None,) * m
    # a bare string would otherwise be read one character per input
    if isinstance(declared, str) or not isinstance(declared, tuple | list) or len(declared) != m or not all(isinstance(u, str) and u.strip() for u in declared):
        shown = list(declared) if isinstance(declared, tuple | list) else declared
        raise InputError("input_units", shown, f"must be {m} non-empty unit strings, one per input {list(model.input_names)}")
    return tuple(u.strip() for u in declared)


@dataclass(frozen=True)
class ReferencePoint:
    """A named point of the robot, :math:`p = h(x)` (dim,) m, and how its acceleration depends on u.

    Attributes
    ----------
    name
        ``"body"``, ``"tool"``, ...
    position
        ``x -> p`` (dim,), m.
    dynamics
        ``design -> (x -> PointDynamics)``: the analytic point dynamics of the design model, or None
        for the checked numerical default (:func:`~.kinematics.point_dynamics`).
    team
        ``design -> TeamPoints``: positions and velocities of many robots of this kind at once (the
        same numbers as ``dynamics`` row by row), or None.
    team_dynamics
        ``design -> TeamPointReader | None``: the compiled team twin of ``dynamics`` (the same
        numbers, bit for bit, for many robots in one call), None for a design without it; None:
        the kind has none.
    """

    name: str
    position: Callable[[Array], Array]
    dynamics: Callable[[SDCModel], PointReader] | None = None
    team: Callable[[SDCModel], TeamPoints] | None = None
    team_dynamics: Callable[[SDCModel], TeamPointReader | None] | None = None


@dataclass(frozen=True, eq=False)
class TeamPointReader:
    r"""A reference point's dynamics :math:`\ddot p = a_0(x) + B_p(x) u` of many robots in one compiled call: the team twin of a :data:`PointReader`.

    Robots whose readers share ``kernel`` (and so its sizes) are read together by a
    :class:`StackedPointReader`: their states stacked into X (N, n), their ``params`` into (N, p).
    Row k of the outputs is, bit for bit, what robot k's :meth:`RobotKind.point_reader` gives at ``X[k]``.

    Attributes
    ----------
    kernel
        The compiled :data:`TeamPointKernel`.
    params
        This design's parameter vector (p,) float64, as the kernel reads it.
    state_size, dim, inputs
        n, the point's dimension dim and m (``Bp``'s columns that the kernel writes).
    callee
        The numba kernel behind ``kernel`` (which may be its ahead-of-time export, callable from
        Python only), for compiled callers such as the CBF-QP filter's fused sample; None: none.
    """

    kernel: TeamPointKernel
    params: Array
    state_size: int
    dim: int
    inputs: int
    callee: TeamPointKernel | None = None


def _one_kernel(readers: Sequence[TeamPointReader]) -> bool:
    """Whether every reader has the first one's kernel and sizes."""
    first = readers[0]
    return all(r.kernel is first.kernel and (r.state_size, r.dim, r.inputs) == (first.state_size, first.dim, first.inputs) for r in readers)


@final
class StackedPointReader:
    """The point dynamics of a team whose robots' :class:`TeamPointReader` share one kernel: one compiled call per sample.

    Fill the rows of :attr:`X` (N, n) with the robots' states (its rows are the readers' order),
    then :meth:`read`.

    Raises
    ------
    ValueError
        No readers, or readers of different kernels or sizes.
    """

    def __init__(self, readers: Sequence[TeamPointReader]) -> None:
        if not readers:
            raise ValueError("a stacked point reader needs at least one robot")
        if not _one_kernel(readers):
            raise ValueError("the robots' team point readers differ: they cannot be read in one call")
        first = readers[0]
        self.kernel, self.callee = first.kernel, first.callee
        self.state_size, self.dim, self.inputs = first.state_size, first.dim, first.inputs
        self.params = np.ascontiguousarray(np.stack([np.asarray(r.params, dtype=np.float64) for r in readers]))
        self.X = np.zeros((len(readers), first.state_size))
        self.everyone = np.arange(len(readers), dtype=np.int64)

    @staticmethod
    def of(readers: Sequence[TeamPointReader | None]) -> StackedPointReader | None:
        """The stacked reader of ``readers`` when every robot has a team reader and they share one kernel and sizes; else None."""
        given = [r for r in readers if r is not None]
        if not given or len(given) != len(readers) or not _one_kernel(given):
            return None
        return StackedPointReader(given)

    def read(self, which: NDArray[np.int64], P: Array, V: Array, A0: Array, Bp: Array) -> None:
        """Rows ``which`` (K,) int64 of P, V, A0 (N, dim) and of ``Bp[:, :, :m]`` (N, dim, >= m), C-contiguous float64, from the rows of :attr:`X`."""
        self.kernel(which, self.X, self.params, P, V, A0, Bp)


@dataclass(frozen=True)
class Drawing:
    """How a robot is drawn, written into ``geometry.json`` so that figures read what was recorded.

    ``body`` names a drawing, not a model: ``"sphere"`` (a ball of ``radius_m`` at the reference
    point), ``"rotorcraft"`` (``rotors`` arms of ``arm_length_m`` with rotor discs of
    ``rotor_radius_m``, posed by the ``position`` and ``attitude`` states, roll-pitch-yaw ZYX),
    ``"planar-chain"`` (links of ``link_lengths_m`` from ``base_m``, joint angles the ``joints``
    states, absolute angle = sum of the joint angles; ``link_radius_m``, ``tool_radius_m``).
    ``parameters`` hold those numbers and state names (JSON values).
    """

    body: str
    parameters: Mapping[str, Any] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        """The JSON form: ``{"body": ..., **parameters}``."""
        return {"body": self.body, **{k: (list(v) if isinstance(v, tuple) else v) for k, v in self.parameters.items()}}


def sphere_drawing(geometry: Geometry) -> Drawing:
    """A ball of the geometry's sphere radius (0 when it is not one sphere)."""
    radius = geometry.sphere_radius()
    return Drawing("sphere", MappingProxyType({"radius_m": float(radius) if radius is not None else 0.0}))


class RobotKind(ABC):
    """What sdreapf knows about one robot, declared (see the module docstring).

    Subclasses implement the abstract members; the others have defaults that a kind overrides
    where it knows better. Concrete kinds are ``@final``.
    """

    @property
    @abstractmethod
    def label(self) -> str:
        """The model's name as written with the results (``"hexarotor"``, ``"mypkg.mod:make"``)."""

    @property
    @abstractmethod
    def plant(self) -> Plant:
        """What is simulated."""

    @property
    @abstractmethod
    def design(self) -> SDCModel:
        """The controller's SDC model for goals it serves as is (see :meth:`design_regulating_to`)."""

    @property
    def geometry(self) -> Geometry:
        """Collision shapes (default: a point at the first reference point)."""
        return SphereAtPoint()

    @property
    def outputs(self) -> OutputMap | None:
        """Extra per-sample outputs (e.g. rotor thrusts), or None."""
        return None

    @property
    def layout(self) -> Mapping[str, StateGroup]:
        """Named slices of the state (default: the plant's state groups by name)."""
        return MappingProxyType({g.name: g for g in self.plant.state_groups})

    @property
    def points(self) -> tuple[ReferencePoint, ...]:
        """The reference points; the first is the one the avoidance measures (default: the plant's collision point, numerical dynamics)."""
        return (ReferencePoint("reference", self.plant.collision_point),)

    @property
    def actuation(self) -> Actuation:
        """The plant's actuators (default: the inputs themselves, no limits)."""
        return Actuation(tuple(self.plant.input_names), input_units_of(self.plant))

    @property
    def input_units(self) -> tuple[str | None, ...]:
        """One unit per generalized input (None where undeclared)."""
        return input_units_of(self.plant)

    @property
    def arrival_tolerance_m(self) -> float:
        """Distance of the reference point from the goal point that counts as arrived (m)."""
        return DEFAULT_ARRIVAL_TOLERANCE_M

    @property
    def drawing(self) -> Drawing:
        """How the robot is drawn (default: a ball of the geometry's sphere radius)."""
        return sphere_drawing(self.geometry)

    @property
    def velocity_tracker(self) -> str | None:
        """A velocity tracker written for this design's layout (ORCA: ``"hexarotor-hover"``, ``"floating-base-lqr"``), or None: the point tracker."""
        return None

    def design_regulating_to(self, goal: Array) -> SDCModel:
        """The design model of a controller that regulates to ``goal`` (default: :attr:`design`)."""
        return self.design

    def state_at_point(self, point: Array) -> Array:
        """A full state at rest whose first reference point is ``point``; InputError when the kind has no such map."""
        raise InputError("initial_point", np.asarray(point).tolist(), f"{self.label} has no map from a point to a state: give initial_state and goal")

    @property
    def has_state_at_point(self) -> bool:
        """Whether :meth:`state_at_point` is available."""
        return False

    def point_reader(self, design: SDCModel, point: int = 0) -> PointReader:
        """``x -> PointDynamics`` of reference point ``point`` for a controller designed with ``design``."""
        declared = self.points[point].dynamics
        return declared(design) if declared is not None else partial(point_dynamics, design)

    def team_points(self, design: SDCModel, point: int = 0) -> TeamPoints | None:
        """The vectorized positions and velocities of reference point ``point``, or None."""
        declared = self.points[point].team
        return declared(design) if declared is not None else None

    def team_point_reader(self, design: SDCModel, point: int = 0) -> TeamPointReader | None:
        """The compiled team twin of :meth:`point_reader` (:class:`TeamPointReader`), or None: the kind (or this design) has none."""
        declared = self.points[point].team_dynamics
        return declared(design) if declared is not None else None

    # --- real flight (sdreapf.models.actuators, sdreapf.sim.realism) ---------------------------

    def actuators(self, settings: ActuatorSettings | None = None) -> ActuatorModel:
        """The plant's actuators under the realistic profile (the kind's sourced defaults, ``settings`` overriding them).

        Raises
        ------
        InputError
            The kind declares no actuators (default), or a setting is out of range.
        """
        raise InputError(
            "realism", self.label or "this model", "declares no actuators (limits, lag): a realism profile other than 'ideal' needs a model that does"
        )

    @property
    def actuator_model(self) -> ActuatorModel | None:
        """The actuators the plant is simulated with, or None: the generalized inputs are applied as commanded (idealized)."""
        return None

    def with_actuators(self, model: ActuatorModel) -> RobotKind:
        """The kind with its plant simulated through ``model`` (:class:`ActuatedKind`)."""
        return ActuatedKind(self, model)

    @property
    def sensors(self) -> Mapping[str, SensorNoise]:
        """The realistic profile's sensor noise per layout group (default: none declared, the states are seen exactly)."""
        return MappingProxyType({})

    def wind_inputs(self, x: Array, wind_m_s: Array) -> Array | None:
        r"""The generalized input :math:`\Delta u_{wind}` (m,) by which a wind of world velocity ``wind_m_s`` (3,) m/s changes the drag at state x.

        The plant then integrates :math:`f(x, u + \Delta u_{wind})`. None (the default): the kind
        has no aerodynamic model, and the wind does not act on it.
        """
        return None

    def describe_demand(self, inputs: Array) -> str | None:
        """One phrase on the largest generalized input of a run, (T, m), against the robot (e.g. "322 N, 27x its weight"); None: nothing to say."""
        return None

    # --- an independent engine (sdreapf.sim.mujoco_plant) -------------------------------------

    @property
    def mechanism(self) -> Mechanism | None:
        """The kind's rigid-body plant as a multibody system (:class:`~.mechanism.Mechanism`), or None (default: none declared)."""
        return None

    @property
    def plant_is_mechanism(self) -> bool:
        """Whether the plant simulated is the one :attr:`mechanism` describes (False: e.g. the hexarotor's hover model)."""
        return self.mechanism is not None


@dataclass(frozen=True)
class ModelBundle:
    """What a model name stands for in a scenario.

    Attributes
    ----------
    plant
        The simulated model.
    design
        The controller's SDC model (same state and input layout).
    outputs
        Extra per-sample outputs, or None.
    state_from_point
        Maps a collision-point position (``initial_point`` / ``goal_point`` in a scenario) to a
        full state at rest, or None if the model has no such map.
    design_for_goal
        For models whose exact SDC error form depends on the goal (gravity inside the SDC), maps
        the goal state to the design model that regulates to it; None if ``design`` serves all.
    geometry
        The robot's collision shapes (default: a point at the collision point).
    velocity_tracker
        The name of a velocity tracker written for this design model's state layout, which ORCA
        uses instead of its generic one (``"hexarotor-hover"``: the hover model's LQR;
        ``"floating-base-lqr"``: the goal LQR with ORCA's velocity as its reference, for the
        floating-base convention of :mod:`.mechanism`; see :mod:`sdreapf.control.orca`); None (the default): ORCA tracks its command through the
        point dynamics p'' = a0(x) + Bp(x) u, which serves any model whose point has
        relative degree 2.
    """

    plant: Plant
    design: SDCModel
    outputs: OutputMap | None = None
    state_from_point: Callable[[Array], Array] | None = None
    design_for_goal: Callable[[Array], SDCModel] | None = None
    geometry: Geometry = field(default_factory=SphereAtPoint)
    velocity_tracker: str | None = None

    def design_regulating_to(self, goal: Array) -> SDCModel:
        """Return the design model for a controller that regulates to ``goal``."""
        return self.design if self.design_for_goal is None else self.design_for_goal(goal)


@final
class BundleKind(RobotKind):
    """The kind of a user's :class:`ModelBundle` (plain Plant / SDCModel objects): the defaults, plus what the bundle states.

    This adapter is the one place where a model's optional attributes (``input_units``) are read.
    """

    def __init__(self, label: str, bundle: ModelBundle) -> None:
        self._label = label
        self._bundle = bundle

    @property
    def label(self) -> str:
        """The model name of the scenario."""
        return self._label

    @property
    def plant(self) -> Plant:
        """The bundle's plant."""
        return self._bundle.plant

    @property
    def design(self) -> SDCModel:
        """The bundle's design model."""
        return self._bundle.design

    @property
    def geometry(self) -> Geometry:
        """The bundle's geometry."""
        return self._bundle.geometry

    @property
    def outputs(self) -> OutputMap | None:
        """The bundle's outputs."""
        return self._bundle.outputs

    @property
    def velocity_tracker(self) -> str | None:
        """The bundle's declared tracker."""
        return self._bundle.velocity_tracker

    def design_regulating_to(self, goal: Array) -> SDCModel:
        """The bundle's design for the goal."""
        return self._bundle.design_regulating_to(goal)

    def state_at_point(self, point: Array) -> Array:
        """The bundle's ``state_from_point``."""
        if self._bundle.state_from_point is None:
            return super().state_at_point(point)
        return self._bundle.state_from_point(point)

    @property
    def has_state_at_point(self) -> bool:
        """Whether the bundle gives ``state_from_point``."""
        return self._bundle.state_from_point is not None


@final
class PlantKind(RobotKind):
    """The kind of a bare plant (a library user's :class:`~sdreapf.sim.config.Agent` without one): every default."""

    def __init__(self, plant: Plant, geometry: Geometry | None = None, outputs: OutputMap | None = None, label: str = "") -> None:
        self._plant = plant
        self._geometry = geometry if geometry is not None else SphereAtPoint()
        self._outputs = outputs
        self._label = label

    @property
    def label(self) -> str:
        """The label given (may be empty)."""
        return self._label

    @property
    def plant(self) -> Plant:
        """The plant."""
        return self._plant

    @property
    def design(self) -> SDCModel:
        """The plant itself when it is an SDC model; InputError otherwise."""
        if not isinstance(self._plant, SDCModel):
            raise InputError("plant", type(self._plant).__name__, "is not an SDC model: this kind has no design model")
        return self._plant

    @property
    def geometry(self) -> Geometry:
        """The geometry given."""
        return self._geometry

    @property
    def outputs(self) -> OutputMap | None:
        """The outputs given."""
        return self._outputs


@final
class ActuatedKind(RobotKind):
    """A kind whose plant is simulated through actuators (:class:`~.actuators.ActuatorModel`).

    Its ``actuation`` (with finite limits) and ``actuator_model`` are the model's; everything else is the base kind's.
    """

    def __init__(self, base: RobotKind, model: ActuatorModel) -> None:
        self.base = base
        self._model = model

    @property
    def label(self) -> str:
        """The base kind's."""
        return self.base.label

    @property
    def plant(self) -> Plant:
        """The base kind's."""
        return self.base.plant

    @property
    def design(self) -> SDCModel:
        """The base kind's."""
        return self.base.design

    @property
    def geometry(self) -> Geometry:
        """The base kind's."""
        return self.base.geometry

    @property
    def outputs(self) -> OutputMap | None:
        """The base kind's."""
        return self.base.outputs

    @property
    def layout(self) -> Mapping[str, StateGroup]:
        """The base kind's."""
        return self.base.layout

    @property
    def points(self) -> tuple[ReferencePoint, ...]:
        """The base kind's."""
        return self.base.points

    @property
    def actuation(self) -> Actuation:
        """The actuator model's: with finite limits."""
        return self._model.actuation

    @property
    def input_units(self) -> tuple[str | None, ...]:
        """The base kind's."""
        return self.base.input_units

    @property
    def arrival_tolerance_m(self) -> float:
        """The base kind's."""
        return self.base.arrival_tolerance_m

    @property
    def drawing(self) -> Drawing:
        """The base kind's."""
        return self.base.drawing

    @property
    def velocity_tracker(self) -> str | None:
        """The base kind's."""
        return self.base.velocity_tracker

    def design_regulating_to(self, goal: Array) -> SDCModel:
        """The base kind's."""
        return self.base.design_regulating_to(goal)

    def state_at_point(self, point: Array) -> Array:
        """The base kind's."""
        return self.base.state_at_point(point)

    @property
    def has_state_at_point(self) -> bool:
        """The base kind's."""
        return self.base.has_state_at_point

    def point_reader(self, design: SDCModel, point: int = 0) -> PointReader:
        """The base kind's."""
        return self.base.point_reader(design, point)

    def team_points(self, design: SDCModel, point: int = 0) -> TeamPoints | None:
        """The base kind's."""
        return self.base.team_points(design, point)

    def team_point_reader(self, design: SDCModel, point: int = 0) -> TeamPointReader | None:
        """The base kind's."""
        return self.base.team_point_reader(design, point)

    def actuators(self, settings: ActuatorSettings | None = None) -> ActuatorModel:
        """The base kind's."""
        return self.base.actuators(settings)

    @property
    def actuator_model(self) -> ActuatorModel | None:
        """The model given."""
        return self._model

    def with_actuators(self, model: ActuatorModel) -> RobotKind:
        """The base kind with ``model`` instead."""
        return ActuatedKind(self.base, model)

    @property
    def sensors(self) -> Mapping[str, SensorNoise]:
        """The base kind's."""
        return self.base.sensors

    def wind_inputs(self, x: Array, wind_m_s: Array) -> Array | None:
        """The base kind's."""
        return self.base.wind_inputs(x, wind_m_s)

    def describe_demand(self, inputs: Array) -> str | None:
        """The base kind's."""
        return self.base.describe_demand(inputs)

    @property
    def mechanism(self) -> Mechanism | None:
        """The base kind's."""
        return self.base.mechanism

    @property
    def plant_is_mechanism(self) -> bool:
        """The base kind's."""
        return self.base.plant_is_mechanism
