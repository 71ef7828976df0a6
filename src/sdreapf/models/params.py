"""A model's ``params`` table of a scenario, as its parameters dataclass and its options."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from ..errors import InputError


def split_options(params: Mapping[str, Any], options: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(physical parameters, options with their defaults) of a ``params`` table; ``options`` maps each option to its default."""
    physical = {k: v for k, v in params.items() if k not in options}
    chosen = {k: params.get(k, default) for k, default in options.items()}
    return physical, chosen


def dataclass_params(cls: type, physical: Mapping[str, Any]) -> Any:
    """``cls(**physical)`` (lists as tuples); an unknown key or the dataclass's own error as an InputError at ``params.<field>``."""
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
