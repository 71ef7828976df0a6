"""Commands of the ``sdreapf`` CLI that live in their own modules; :func:`register` adds them to the app."""

from __future__ import annotations

import importlib

import typer

COMMAND_MODULES = ("view", "study")
"""Modules of this package with a ``register(app)`` function (added in this order, if present)."""


def register(app: typer.Typer) -> None:
    """Add every command module's commands to ``app``."""
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as err:
            if err.name != f"{__name__}.{name}":
                raise
            continue
        module.register(app)
