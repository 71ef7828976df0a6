"""A user's code named in a scenario (``"module:attribute"``), and its exceptions told in one line.

Models (``model = "mypkg.robots:make"``) and methods (``controller.kind = "mypkg.methods:method"``)
are found the same way, and whatever the user's code raises is reported as ``TypeName: message``
on one line at the field that named it, never as a traceback.
"""

from __future__ import annotations

import importlib

from .errors import InputError


def one_line(err: BaseException) -> str:
    """``TypeName: message`` of an exception on one line."""
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def import_attribute(field: str, spec: str) -> object:
    """The attribute named by ``spec = "module:attribute"``, the module imported as Python does.

    Raises
    ------
    InputError
        At ``field``: ``spec`` has no ``:``, the module or attribute cannot be found, or importing
        the module raised (its exception in one line).
    """
    module_name, colon, attribute = spec.partition(":")
    if not colon or not module_name or not attribute:
        raise InputError(field, spec, "expected 'module:attribute'")
    try:
        return getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError) as err:
        why = "'module:attribute' imports the module as Python does: from the working directory, PYTHONPATH or the installed packages"
        raise InputError(field, spec, f"cannot import: {err} ({why})") from None
    except Exception as err:  # the user's module failed while it was imported: its own error, one line
        raise InputError(field, spec, f"importing {module_name!r} raised {one_line(err)}") from None
