"""One self-contained HTML page of a run: the template, the three.js bundle, the script and the data inlined.

The page fetches nothing: no ``src`` or ``href`` attribute points anywhere, the data document is
a ``<script type="application/json">`` block and the scripts are inline (``</`` is escaped in
every inlined text, so no inlined ``</script>`` can end a block early).
"""

from __future__ import annotations

import html
import json
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from ..._version import __version__
from ...errors import InputError
from ...results.files import LoadedRun, atomic_write_text, load_results, require_results_folder
from .data import MAX_FRAMES, MAX_VALUES, page_data

PAGE_NAME = "view.html"
"""File name of a run's page inside its results folder (the default of :func:`write_page`)."""

THREE_ASSET = "three-viewer.min.js"
"""The vendored three.js bundle (see ``assets/README.md``)."""


@cache
def asset(name: str) -> str:
    """Text of a packaged asset of the viewer."""
    return resources.files(__package__).joinpath("assets", name).read_text(encoding="utf-8")


def _inline(text: str) -> str:
    """Text that is safe inside a ``<script>`` element (an inlined ``</script>`` would end it)."""
    return text.replace("</", "<\\/")


def render_page(document: dict[str, Any]) -> str:
    """The HTML of a page for a data document (:func:`sdreapf.viz.viewer.data.page_data`)."""
    data = json.dumps(document, separators=(",", ":"), allow_nan=False)
    fills = {
        "__TITLE__": html.escape(str(document.get("title", "run"))),
        "__VERSION__": html.escape(__version__),
        "__FRAMES__": str(document.get("frames", 0)),
        "__SAMPLES__": str(document.get("samples", 0)),
    }
    page = asset("page.html")
    for key, value in fills.items():
        page = page.replace(key, value)
    # the large parts last, so that no placeholder is looked for inside them
    head, _, rest = page.partition("__DATA__")
    middle, _, rest = rest.partition("__THREE__")
    before_app, _, tail = rest.partition("__APP__")
    return "".join([head, _inline(data), middle, _inline(asset(THREE_ASSET)), before_app, _inline(asset("viewer.js")), tail])


def run_page(run: LoadedRun, *, max_frames: int = MAX_FRAMES, max_values: int = MAX_VALUES) -> str:
    """The HTML page of a loaded run."""
    return render_page(page_data(run, max_frames=max_frames, max_values=max_values))


def write_page(
    folder: Path | str,
    out: Path | str | None = None,
    *,
    max_frames: int = MAX_FRAMES,
    max_values: int = MAX_VALUES,
    run: LoadedRun | None = None,
) -> Path:
    """Write the viewer page of the results folder ``folder`` to ``out`` (default ``folder/view.html``).

    ``run`` is the folder already loaded (:func:`~sdreapf.results.files.load_results`), so
    that a caller drawing figures too reads ``timeseries.csv`` once.

    Raises
    ------
    InputError
        ``folder`` is not a results folder, or ``max_frames`` / ``max_values`` are not positive integers.
    """
    folder = Path(folder)
    require_results_folder(folder)
    for name, value in (("max_frames", max_frames), ("max_values", max_values)):
        if not (isinstance(value, int) and value >= 2):
            raise InputError(name, value, "must be an integer >= 2")
    path = Path(out) if out is not None else folder / PAGE_NAME
    text = run_page(run if run is not None else load_results(folder), max_frames=max_frames, max_values=max_values)
    atomic_write_text(path, text)
    return path
