"""Index page of a folder of runs: a sweep, a study, or any folder holding run folders.

What is listed:

* a sweep folder (marker of kind ``sweep``, or ``sweep.csv``): one row per grid point in grid
  order, with the swept values (``sweep.json``), also for points never run (``unfinished``);
* a study folder: one row per ``runs/*.json`` record (its scalar fields), linked to a run folder
  when one belongs to it (``runs/<stem>/``, or a field naming a folder);
* any other run folder below ``folder`` (a ``.sdreapf-run`` marker of kind ``run``, at most
  :data:`MAX_DEPTH` levels down).

Status and key metrics come from each run's ``summary.json``. With ``pages`` (the default) every
listed run folder gets its viewer page (``view.html``) when it has none or it is older than the
run's ``summary.json``; each row links its page. The index is one static HTML file (a few lines
of inline script sort the table by a clicked column); it fetches nothing.
"""

from __future__ import annotations

import csv
import html
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..._version import __version__
from ...errors import InputError
from ...results.files import MARKER, atomic_write_text, folder_kind, is_results_folder
from .data import MAX_FRAMES
from .page import PAGE_NAME, write_page

INDEX_NAME = "index.html"
"""File name of the index page inside the folder (the default of :func:`write_index`)."""

MAX_DEPTH = 3
"""How deep below the folder run folders are looked for."""

MAX_RECORD_COLUMNS = 16
"""A study record shows at most this many of its scalar fields."""

LINK_KEYS = ("folder", "run_folder", "run_dir", "out", "path", "results")
"""Fields of a study record that may name its run folder."""

STUDY_FIRST = (
    "generator",
    "method",
    "N",
    "seed",
    "status",
    "success",
    "collision",
    "min_separation_m",
    "deadlock",
    "makespan_s",
    "safe_rate",
    "finish_rate",
    "path_length_ratio",
    "control_effort",
    "compute_us_per_agent_step",
)
"""Fields of a study row shown first, in this order (what a reader compares); the seed plumbing is left out."""

STUDY_HIDDEN = ("study", "run_id", "seed_root", "seed_entropy", "seed_spawn_key", "generator_seed", "sdreapf_version", "row_version")
"""Fields of a study row not shown (the run id is the row's label; the rest identify the seed, see rows.csv)."""


@dataclass
class Row:
    """One line of the index: where the run is, what it is called, its fields."""

    label: str
    folder: Path | None
    fields: dict[str, Any] = field(default_factory=dict)
    page: Path | None = None


def _natural(path: Path) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path.as_posix())]


def find_runs(folder: Path | str, max_depth: int = MAX_DEPTH) -> list[Path]:
    """Run folders (marker of kind ``run`` and a ``summary.json``) below ``folder``, in natural order."""
    root = Path(folder)
    found: list[Path] = []
    for marker in root.rglob(MARKER):
        sub = marker.parent
        depth = len(sub.relative_to(root).parts)
        if 0 < depth <= max_depth and folder_kind(sub) == "run" and (sub / "summary.json").is_file():
            found.append(sub)
    return sorted(found, key=_natural)


def _summary(folder: Path | None) -> dict[str, Any]:
    if folder is None:
        return {}
    try:
        return dict(json.loads((folder / "summary.json").read_text(encoding="utf-8")))
    except (OSError, ValueError):
        return {}


def metrics(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The key figures of a run's ``summary.json`` shown in the index."""
    agents = summary.get("agents", {}) or {}
    arrived = sum(1 for a in agents.values() if a.get("arrived"))
    kinds = sorted({str(a.get("controller", {}).get("kind", "")) for a in agents.values()} - {""})
    return {
        "scenario": summary.get("scenario"),
        "status": summary.get("status"),
        "outcome": summary.get("outcome"),
        "controller": ", ".join(kinds) or None,
        "robots": summary.get("n_agents"),
        "collision": summary.get("collision"),
        "contacts": summary.get("contacts"),
        "min surface d [m]": summary.get("min_distance_m"),
        "min centre d [m]": summary.get("min_centre_distance_m"),
        "arrived": f"{arrived}/{len(agents)}" if agents else None,
        "t_end [s]": summary.get("t_end_s"),
        "wall [s]": summary.get("wall_time_s"),
    }


def _sweep_rows(folder: Path) -> list[Row]:
    table = folder / "sweep.csv"
    keys: list[str] = []
    try:
        record = json.loads((folder / "sweep.json").read_text(encoding="utf-8"))
        keys = [str(axis["key"]) for axis in record.get("grid", [])]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    rows: list[Row] = []
    with table.open(encoding="utf-8", newline="") as fh:
        for line in csv.DictReader(fh):
            name = line.get("run") or ""
            sub = folder / name if name else None
            summary = _summary(sub) if sub is not None and sub.is_dir() else {}
            grid = {k: line.get(k) for k in keys}
            shown = metrics(summary) if summary else {"status": line.get("status"), "outcome": line.get("outcome")}
            rows.append(Row(name, sub if summary else None, grid | shown))
    return rows


def _record_link(folder: Path, path: Path, record: Mapping[str, Any]) -> Path | None:
    candidates = [path.with_suffix("")]
    for key in LINK_KEYS:
        value = record.get(key)
        if isinstance(value, str) and value:
            p = Path(value)
            candidates += [p] if p.is_absolute() else [folder / p, path.parent / p]
    return next((c for c in candidates if c.is_dir() and not is_results_folder(c)), None)


def _scalar(value: Any) -> bool:
    return value is None or isinstance(value, str | int | float | bool)


def _study_rows(folder: Path) -> list[Row]:
    rows: list[Row] = []
    for path in sorted((folder / "runs").glob("*.json"), key=_natural):
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if not isinstance(record, Mapping):
            continue
        link = _record_link(folder, path, record)
        shown = {str(k): v for k, v in record.items() if _scalar(v) and k not in LINK_KEYS and k not in STUDY_HIDDEN}
        fields = {k: shown.pop(k) for k in STUDY_FIRST if k in shown} | shown
        if link is not None:
            fields = {k: v for k, v in metrics(_summary(link)).items() if v is not None} | fields
        rows.append(Row(path.stem, link, dict(list(fields.items())[:MAX_RECORD_COLUMNS])))
    return rows


def collect_rows(folder: Path) -> tuple[str, list[Row]]:
    """The kind of ``folder`` (``sweep``, ``study``, ``runs``) and its rows."""
    rows: list[Row] = []
    kind = "runs"
    if folder_kind(folder) == "sweep" or (folder / "sweep.csv").is_file():
        kind = "sweep"
        rows = _sweep_rows(folder)
    elif (folder / "runs").is_dir() and any((folder / "runs").glob("*.json")):
        kind = "study"
        rows = _study_rows(folder)
    linked = {r.folder.resolve() for r in rows if r.folder is not None}
    for sub in find_runs(folder):
        if sub.resolve() not in linked:
            rows.append(Row(sub.relative_to(folder).as_posix(), sub, metrics(_summary(sub))))
    return kind, rows


def _cell(value: Any) -> tuple[str, str]:
    """(text, sort key) of a table cell."""
    if value is None or value == "":
        return "", ""
    if isinstance(value, bool):
        return ("yes" if value else "no"), str(int(value))
    if isinstance(value, int | float) and not isinstance(value, bool):
        v = float(value)
        if not math.isfinite(v):
            return str(v), ""
        return (f"{v:.4g}" if isinstance(value, float) else str(value)), repr(v)
    text = str(value)
    try:
        return text, repr(float(text))
    except ValueError:
        return text, text


_STATUS_CLASS = {"success": "ok", "completed": "ok", "collision": "bad", "collided": "bad", "not-arrived": "warn", "unfinished": "muted", "interrupted": "warn"}

_SORT_SCRIPT = """
document.querySelectorAll("th").forEach((th, i) => th.addEventListener("click", () => {
  const body = th.closest("table").tBodies[0], rows = [...body.rows], up = th.dataset.dir !== "up";
  th.closest("tr").querySelectorAll("th").forEach((h) => delete h.dataset.dir);
  th.dataset.dir = up ? "up" : "down";
  const key = (r) => r.cells[i].dataset.sort, num = (s) => s !== "" && !isNaN(parseFloat(s));
  rows.sort((a, b) => { const x = key(a), y = key(b); const c = num(x) && num(y) ? parseFloat(x) - parseFloat(y) : x.localeCompare(y); return up ? c : -c; });
  rows.forEach((r) => body.appendChild(r));
}));
"""


def _links_note(rows: Sequence[Row]) -> str:
    unlinked = sum(1 for r in rows if r.page is None and r.folder is None)
    if not unlinked:
        return "Each run links its interactive 3-D page (view.html)."
    if unlinked == len(rows):
        return "The runs' folders were not kept, so there are no pages to link (<code>sdreapf study --keep-runs</code> keeps them)."
    return f"Each run links its interactive 3-D page (view.html); {unlinked} run(s) have no folder to link."


def render_index(title: str, kind: str, rows: Sequence[Row], out_dir: Path) -> str:
    """The HTML of an index page (links relative to ``out_dir``)."""
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row.fields if k not in columns]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ["run", *columns])
    body: list[str] = []
    for row in rows:
        label = html.escape(row.label)
        if row.page is not None:
            label = f'<a href="{html.escape(_relative(row.page, out_dir))}">{label}</a>'
        elif row.folder is not None:
            label = f'<a href="{html.escape(_relative(row.folder, out_dir))}/">{label}</a>'
        cells = [f'<td data-sort="{html.escape(row.label)}">{label}</td>']
        for c in columns:
            text, key = _cell(row.fields.get(c))
            css = f' class="{_STATUS_CLASS[text]}"' if c in ("status", "outcome") and text in _STATUS_CLASS else ""
            cells.append(f'<td data-sort="{html.escape(key)}"{css}>{html.escape(text)}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    counts: dict[str, int] = {}
    for row in rows:
        outcome = str(row.fields.get("outcome") or row.fields.get("status") or "unknown")
        counts[outcome] = counts.get(outcome, 0) + 1
    tally = ", ".join(f"{n} {html.escape(k)}" for k, n in sorted(counts.items()))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><meta name="generator" content="sdreapf {html.escape(__version__)}">
<title>{html.escape(title)} - sdreapf index</title>
<style>
body {{ font: 13px/1.4 system-ui, sans-serif; margin: 1.2em; color: #1d2330; }}
table {{ border-collapse: collapse; font-variant-numeric: tabular-nums; }}
th, td {{ border-bottom: 1px solid #e3e5ea; padding: 3px 8px; text-align: left; white-space: nowrap; }}
th {{ cursor: pointer; background: #f4f5f7; position: sticky; top: 0; }}
th[data-dir="up"]::after {{ content: " \\25B2"; }} th[data-dir="down"]::after {{ content: " \\25BC"; }}
td.ok {{ color: #1a7f37; }} td.bad {{ color: #c62828; font-weight: 600; }} td.warn {{ color: #b35c00; }} td.muted {{ color: #888; }}
</style></head><body>
<h1 style="font-size: 17px">{html.escape(title)} <small style="color:#5b6475">({html.escape(kind)}, {len(rows)} runs: {tally})</small></h1>
<p style="color:#5b6475">{_links_note(rows)} Click a column to sort.</p>
<table><thead><tr>{head}</tr></thead><tbody>
{chr(10).join(body)}
</tbody></table>
<script>{_SORT_SCRIPT}</script>
</body></html>
"""


def _relative(target: Path, start: Path) -> str:
    return Path(os.path.relpath(target.resolve(), start.resolve())).as_posix()


def _stale(page: Path, folder: Path) -> bool:
    try:
        return page.stat().st_mtime < (folder / "summary.json").stat().st_mtime
    except OSError:
        return True


def write_index(folder: Path | str, out: Path | str | None = None, *, pages: bool = True, max_frames: int = MAX_FRAMES) -> Path:
    """Write the index page of ``folder`` (a sweep, a study, or a folder with run folders) to ``out``.

    ``out`` defaults to ``folder/index.html``. With ``pages``, each listed run folder gets its
    viewer page first when it has none or an older one than its ``summary.json``.

    Raises
    ------
    InputError
        ``folder`` is not a folder, or it holds no run (no sweep table, study record or run folder).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("folder", str(folder), "is not a folder")
    kind, rows = collect_rows(folder)
    if not rows:
        raise InputError("folder", str(folder), "holds no runs (no sweep.csv, no runs/*.json, no run folder below it)")
    for row in rows:
        if row.folder is None:
            continue
        page = row.folder / PAGE_NAME
        if pages and _stale(page, row.folder):
            write_page(row.folder, page, max_frames=max_frames)
        row.page = page if page.is_file() else None
    path = Path(out) if out is not None else folder / INDEX_NAME
    title = folder.resolve().name
    atomic_write_text(path, render_index(title, kind, rows, path.parent))
    return path
