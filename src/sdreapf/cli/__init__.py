"""The ``sdreapf`` command line: :mod:`.commands` holds the app and most commands, the other modules the longer ones."""

from .commands import app, main

__all__ = ["app", "main"]
