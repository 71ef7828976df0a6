"""How a scenario file names a model: built-in names and ``module:callable`` import paths.

A :class:`ModelSpec` turns an agent's ``params`` table and ``plant`` choice into a
:class:`ModelBundle` (plant, design model, optional extra outputs). Users add their own robot
without touching sdreapf by writing ``model = "mypackage.mymodule:make_bundle"`` in the scenario,
where ``make_bundle(params: dict, plant: str | None) -> ModelBundle``.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from types import MappingProxyType
from typing import Any

import numpy as np

from ..errors import InputError, SdreapfError
from .base import Array, OutputMap, Plant, SDCModel
from .geometry import Capsules, Geometry, SphereAtPoint
from .hexarotor import HexarotorHover, HexarotorParams, HexarotorRigidBody, RotorAllocation
from .planar_arm import GravityTreatment, PlanarArm, PlanarArmParams, inverse_kinematics, link_points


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
        uses instead of its generic one (``"hexarotor-hover"``: the hover model's LQR, see
        :mod:`sdreapf.control.orca`); None (the default): ORCA tracks its command through the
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


BundleFactory = Callable[[Mapping[str, Any], "str | None"], ModelBundle]


def _split_options(params: Mapping[str, Any], options: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    physical = {k: v for k, v in params.items() if k not in options}
    chosen = {k: params.get(k, default) for k, default in options.items()}
    return physical, chosen


def _dataclass_params(cls: type, physical: Mapping[str, Any]) -> Any:
    known = {f.name for f in dataclasses.fields(cls)}
    for key in physical:
        if key not in known:
            raise InputError(f"params.{key}", physical[key], f"unknown parameter; known: {', '.join(sorted(known))}")
    converted = {k: tuple(v) if isinstance(v, list) else v for k, v in physical.items()}
    try:
        return cls(**converted)
    except InputError as err:
        raise InputError(f"params.{err.field}", err.value, err.reason) from None
    except TypeError as err:
        raise InputError("params", dict(physical), str(err)) from None


def hexarotor_bundle(params: Mapping[str, Any], plant: str | None) -> ModelBundle:
    """Tilted hexarotor: plant ``hover`` (the paper's model, default) or ``rigid-body``.

    ``params`` holds :class:`HexarotorParams` fields plus the option ``rotor_allocation``
    (bool, default false) that records per-rotor thrusts.
    """
    physical, options = _split_options(params, {"rotor_allocation": False})
    if not isinstance(options["rotor_allocation"], bool):
        raise InputError("params.rotor_allocation", options["rotor_allocation"], "must be true or false")
    hp: HexarotorParams = _dataclass_params(HexarotorParams, physical)
    design = HexarotorHover(hp)
    plants: dict[str, Plant] = {"hover": design, "rigid-body": HexarotorRigidBody(hp)}
    choice = plant or "hover"
    if choice not in plants:
        raise InputError("plant", choice, f"hexarotor plants are {', '.join(plants)}")

    def at_rest(point: Array) -> Array:
        x = np.zeros(12)
        x[0:3] = point
        return x

    # the protective sphere: arm plus propeller radius (0.325 m with the paper's values)
    geometry = SphereAtPoint(hp.collision_radius_m)
    outputs = RotorAllocation(hp) if options["rotor_allocation"] else None
    return ModelBundle(plants[choice], design, outputs, at_rest, geometry=geometry, velocity_tracker="hexarotor-hover")


def _arm_chain(params: PlanarArmParams, x: Array) -> Array:
    """Base, elbow and tip of an arm at state x, (3, 2), m."""
    return link_points(params, x[:2])


PLANAR_ARM_OPTIONS = {
    "gravity_treatment": "compensate",
    "sdc_guard_rad": 0.05,
    "elbow_sign": None,
    "theta1_min_rad": -math.pi,
    "collision_geometry": "links",
    "link_radius_m": 0.02,
    "tool_radius_m": 0.025,
}
ARM_GEOMETRIES = ("links", "end-effector")


def planar_arm_bundle(params: Mapping[str, Any], plant: str | None) -> ModelBundle:
    """Planar 2-link arm (plant ``rigid-body``, the only one): plant and SDC design share the physics.

    ``params`` holds :class:`~sdreapf.models.planar_arm.PlanarArmParams` fields plus the options

    * ``gravity_treatment``: ``"compensate"`` (default, exact feed-forward) or ``"sdc"`` (the
      paper's gravity-in-A form with the guard ``sdc_guard_rad``, default 0.05 rad, near
      theta_1 = 0);
    * ``elbow_sign``: +1 or -1, the inverse-kinematics branch (sign of theta_2) used to turn
      ``initial_point`` / ``goal_point`` into joint angles at rest; required for points;
    * ``theta1_min_rad``: inverse kinematics returns theta_1 in [theta1_min_rad, theta1_min_rad + 2 pi)
      (default -pi); choose it so that start and goal lie on the same turn;
    * ``collision_geometry``: ``"links"`` (default: both links as capsules of ``link_radius_m``,
      default 0.02 m, plus the end-effector as a sphere of ``tool_radius_m``, default 0.025 m) or
      ``"end-effector"`` (the tool sphere only: the paper's model, where only end-effectors count).
    """
    physical, options = _split_options(params, PLANAR_ARM_OPTIONS)
    treatment = options["gravity_treatment"]
    allowed = [g.value for g in GravityTreatment]
    if treatment not in allowed:
        raise InputError("params.gravity_treatment", treatment, f"must be one of {', '.join(allowed)}")
    ap: PlanarArmParams = _dataclass_params(PlanarArmParams, physical)
    if (plant or "rigid-body") != "rigid-body":
        raise InputError("plant", plant, "planar-arm plants are rigid-body")
    try:
        design = PlanarArm(ap, GravityTreatment(treatment), options["sdc_guard_rad"])
    except InputError as err:
        raise InputError(f"params.{err.field}", err.value, err.reason) from None
    elbow = options["elbow_sign"]

    def at_rest(point: Array) -> Array:
        if elbow is None:
            raise InputError("params.elbow_sign", None, "required to turn a point into joint angles: +1 (theta2 >= 0) or -1 (theta2 <= 0)")
        try:
            q = inverse_kinematics(ap, point, elbow, options["theta1_min_rad"])
        except InputError as err:
            raise InputError(f"params.{err.field}" if err.field != "point" else err.field, err.value, err.reason) from None
        return np.concatenate([q, np.zeros(2)])

    kind = options["collision_geometry"]
    if kind not in ARM_GEOMETRIES:
        raise InputError("params.collision_geometry", kind, f"must be one of {', '.join(ARM_GEOMETRIES)}")
    for key in ("link_radius_m", "tool_radius_m"):
        value = options[key]
        if not (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
            raise InputError(f"params.{key}", value, "must be a finite number >= 0 (m)")
    if kind == "links":
        chain = partial(_arm_chain, ap)
        geometry: Geometry = Capsules(chain, float(options["link_radius_m"]), float(options["tool_radius_m"]), ("base-elbow", "elbow-tip"))
    else:
        geometry = SphereAtPoint(float(options["tool_radius_m"]))
    return ModelBundle(PlanarArm(ap), design, None, at_rest, design.regulated_to, geometry)


BUILTIN_MODELS: Mapping[str, BundleFactory] = MappingProxyType({"hexarotor": hexarotor_bundle, "planar-arm": planar_arm_bundle})


def resolve_factory(name: str) -> BundleFactory:
    """Return the factory for a built-in name or a ``module:callable`` path."""
    if name in BUILTIN_MODELS:
        return BUILTIN_MODELS[name]
    if ":" not in name:
        raise InputError("model", name, f"unknown model; built-in: {', '.join(BUILTIN_MODELS)}, or 'module:callable'")
    module_name, _, attr = name.partition(":")
    try:
        module = importlib.import_module(module_name)
        factory = getattr(module, attr)
    except (ImportError, AttributeError) as err:
        raise InputError(
            "model",
            name,
            f"cannot import: {err} ('module:callable' imports the module as Python does: from the working directory, PYTHONPATH or the installed packages)",
        ) from None
    except Exception as err:  # the user's module failed while it was imported: its own error, one line
        raise InputError("model", name, f"importing {module_name!r} raised {_one_line(err)}") from None
    if not callable(factory):
        raise InputError("model", name, "is not callable")
    return factory


def _one_line(err: BaseException) -> str:
    """``TypeName: message`` of an exception on one line."""
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def build_bundle(name: str, params: Mapping[str, Any], plant: str | None) -> ModelBundle:
    """Build the bundle for a model name; errors are :class:`InputError` with a dotted field.

    An :class:`~sdreapf.errors.SdreapfError` of the factory passes through (the built-in factories
    name their ``params.<field>``); any other exception of a user's factory (a ``RuntimeError``, a
    ``TypeError`` from a bad signature, ...) becomes an :class:`InputError` at ``model`` that names
    the factory and the exception, on one line.
    """
    factory = resolve_factory(name)
    try:
        bundle = factory(params, plant)
    except SdreapfError:
        raise
    except Exception as err:  # the user's code: whatever it raises is reported, not a traceback
        raise InputError("model", name, f"the factory raised {_one_line(err)}") from None
    if not isinstance(bundle, ModelBundle):
        raise InputError("model", name, f"factory returned {type(bundle).__name__}, expected ModelBundle")
    return bundle
