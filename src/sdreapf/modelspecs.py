"""How a scenario file names a model: built-in names and ``module:callable`` import paths.

A :class:`ModelSpec` turns an agent's ``params`` table and ``plant`` choice into a
:class:`ModelBundle` (plant, design model, optional extra outputs). Users add their own robot
without touching sdreapf by writing ``model = "mypackage.mymodule:make_bundle"`` in the scenario,
where ``make_bundle(params: dict, plant: str | None) -> ModelBundle``.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from .errors import InputError
from .models.base import Array, Plant, SDCModel
from .models.hexarotor import HexarotorHover, HexarotorParams, HexarotorRigidBody, RotorAllocation
from .simulation import OutputMap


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
    """

    plant: Plant
    design: SDCModel
    outputs: OutputMap | None = None
    state_from_point: Callable[[Array], Array] | None = None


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

    return ModelBundle(plants[choice], design, RotorAllocation(hp) if options["rotor_allocation"] else None, at_rest)


BUILTIN_MODELS: Mapping[str, BundleFactory] = MappingProxyType({"hexarotor": hexarotor_bundle})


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
        raise InputError("model", name, f"cannot import: {err}") from None
    if not callable(factory):
        raise InputError("model", name, "is not callable")
    return factory  # type: ignore[no-any-return]


def build_bundle(name: str, params: Mapping[str, Any], plant: str | None) -> ModelBundle:
    """Build the bundle for a model name; errors are :class:`InputError` with a dotted field."""
    bundle = resolve_factory(name)(params, plant)
    if not isinstance(bundle, ModelBundle):
        raise InputError("model", name, f"factory returned {type(bundle).__name__}, expected ModelBundle")
    return bundle
