"""Offline interactive 3-D pages of runs, and index pages of sweeps and studies.

:func:`write_page` turns a results folder into one HTML file (``view.html``) that plays the run
in 3-D with three.js: robots' bodies, obstacles, goals and paths so far, a time slider, play
and speed, camera presets, and linked plots of the distances and diagnostic channels with a
cursor on the slider's time. Everything is inlined (the three.js bundle, the script, the data),
so the page opens from disk and makes no network request. :func:`write_index` lists the runs
of a sweep, a study or any folder holding run folders, with status and key metrics, linking
each run's page. What the page carries and how the frames are thinned (and, for teams of more
than :data:`THIN_AGENTS` robots, the robots: :data:`DETAIL_AGENTS` in full, the rest as dots): :mod:`.data`.
"""

from __future__ import annotations

from .data import DETAIL_AGENTS, MAX_FRAMES, MAX_VALUES, THIN_AGENTS, decode, page_data
from .index import INDEX_NAME, find_runs, write_index
from .page import PAGE_NAME, render_page, run_page, write_page

__all__ = [
    "DETAIL_AGENTS",
    "INDEX_NAME",
    "MAX_FRAMES",
    "MAX_VALUES",
    "PAGE_NAME",
    "THIN_AGENTS",
    "decode",
    "find_runs",
    "page_data",
    "render_page",
    "run_page",
    "write_index",
    "write_page",
]
