"""What marks a folder as sdreapf's: the marker file and the files of a run's results folder.

Kept apart from :mod:`sdreapf.results.files` (which writes and reads the folders) so that the
configuration layer can tell a results folder from a scenario without importing the results layer.
"""

from __future__ import annotations

import json
from pathlib import Path

MARKER = ".sdreapf-run"
"""The marker file of every folder sdreapf writes: JSON with the folder's ``kind`` (``"run"``, ``"sweep"``, ``"study"``)."""

REQUIRED_FILES = ("summary.json", "timeseries.csv")
"""The files without which a folder is not a results folder."""


def folder_kind(folder: Path) -> str | None:
    """The kind recorded in ``folder``'s marker (``"run"``, ``"sweep"``), or None without one."""
    try:
        return str(json.loads((folder / MARKER).read_text(encoding="utf-8"))["kind"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def is_results_folder(folder: Path) -> list[str]:
    """The missing files that keep ``folder`` from being a results folder (empty: it is one)."""
    return [name for name in REQUIRED_FILES if not (folder / name).is_file()]
