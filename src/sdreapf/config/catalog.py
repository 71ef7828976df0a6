"""The scenarios shipped with the package, read without the schema (``sdreapf list`` stays light)."""

from __future__ import annotations

import tomllib
from importlib import resources


def builtin_scenarios() -> dict[str, str]:
    """Return ``{name: description}`` of the scenarios shipped with the package."""
    out = {}
    for entry in sorted(resources.files("sdreapf.scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            doc = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = str(doc.get("description", ""))
    return out
