"""Results on disk, in open formats, written atomically.

A results folder holds

* ``summary.json``: status and figures of merit (:class:`sdreapf.results.summary.RunSummary`);
* ``timeseries.csv``: one row per sample, one named column per series (names below);
* ``scenario.toml``: the resolved scenario (after ``--set`` overrides), which reruns the run
  (absent for a result saved from a library call without a scenario);
* ``geometry.json``: per agent the model and collision shapes, and the obstacles (when the
  result carries them);
* ``closest_shapes.csv``: per sample the closest shape pair of the team and of each robot pair,
  when some robot's shapes are recorded (multibody robots; :mod:`sdreapf.results.shapes`);
* ``contacts.csv``: the contact log, when the run kept one (``Recording(contacts=True)``,
  :class:`~sdreapf.sim.trajectory.ContactLog`): a first line ``# contact_distance_m = <m>``, then
  columns ``t,i,j,surface,centre``, one row per sample and pair of robots closer than that
  surface distance, at every sample of the run (``i < j`` index the robots in the order of
  ``summary.json``'s ``agents``); read back as :attr:`LoadedRun.contacts`;
* ``.sdreapf-run``: the ownership marker (``{"kind": "run"}``; a sweep folder has ``"sweep"``).

Column names of ``timeseries.csv`` are namespaced, so that nothing can clash::

    t
    <agent>.x.<state>      states            <agent>.u.<input>   applied inputs
    <agent>.uff.<input>    feed-forward      <agent>.y.<output>  model outputs (rotor thrusts)
    <agent>.act_cmd.<actuator>  actuator commands of the allocator   <agent>.act.<actuator>  realized (lagged) actuator values
                           (both only when the plant simulates actuators: rotor1..rotor6 (N), tau1, tau2 (N m))
    <agent>.p.<k>          collision point coordinate k (0, 1[, 2])
    <agent>.<channel>      diagnostic channels, whose names contain a dot ("apf.q", "riccati.residual")
    d.<a>-<b>              surface distance of a pair (m)
    dc.<a>-<b>             centre distance of a pair (m)
    yields.<a>-<b>         responsibility code of the pair
    do.<agent>.<obstacle>  surface distance agent-obstacle (m)

The writer refuses a clash (:class:`ColumnClash`). Read a folder back with :func:`load_results`
and use the :class:`LoadedRun` accessors instead of parsing column names.

A folder belongs to the run that wrote it (the marker): writing a run into it again replaces
its result files; a non-empty folder without the marker (or of another kind) is refused unless
``overwrite`` is given (:func:`claim_folder`). Every file is written to a temporary name in the
same folder and renamed into place, so a killed process never leaves a half-written file that
loads as if whole; ``summary.json`` is written last. A file that cannot be written (a full disk)
does not stop the others: ``summary.json`` lists it under ``unwritten`` and the writer raises
:class:`ResultsNotWritten`.

:func:`load_results` checks what it reads: a folder of another tool or a damaged file raises
:class:`ResultsFolderError` (one sentence naming the folder and what is wrong).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .._version import __version__
from ..errors import InputError, SdreapfError
from ..folders import MARKER, folder_kind, is_results_folder
from ..sim.trajectory import AgentTrace, ContactLog, SimulationResult
from . import metrics, shapes
from .summary import RunSummary, summarize

CONTACTS_CSV = "contacts.csv"
"""The contact log's file (see the module docstring)."""

RESULT_FILES = ("summary.json", "timeseries.csv", "scenario.toml", "geometry.json", "overrides.json", shapes.CSV_NAME, CONTACTS_CSV)
"""Files a run writes (removed before a rerun writes the folder again)."""

RESULT_PATTERNS = ("fig_*.png", "fig_*.pdf", "fig_*.svg", "arms.gif", "arms.mp4", ".*.tmp")
"""Other files a run, its figures or its animation leave (removed before a rerun as well)."""


class ColumnClash(InputError):
    """Two series of a result would get the same column name in ``timeseries.csv``."""


class FolderInUse(InputError):
    """The output folder holds something else than a run of this kind (``--overwrite`` to replace)."""


class ResultsFolderError(InputError):
    """A folder that :func:`load_results` cannot read: not a results folder of ``sdreapf run``, or a damaged one.

    ``field`` is ``"folder"``, ``value`` the folder; the message is one sentence that names the
    folder and what is wrong (``DIR is not a results folder of sdreapf (...)``,
    ``DIR: timeseries.csv ends at row N of M (truncated?)``).
    """

    def __init__(self, folder: Path, message: str) -> None:
        super().__init__("folder", str(folder), message)
        self.args = (message,)


class ResultsNotWritten(SdreapfError):
    """Some result files of a run could not be written (e.g. a full disk); the others were.

    Attributes
    ----------
    out_dir
        The results folder.
    unwritten
        File name -> why it was not written (``"No space left on device"``).
    summary
        The run's summary (its ``unwritten`` says the same; it is in ``summary.json`` unless
        ``summary.json`` itself is one of the unwritten files).
    """

    def __init__(self, out_dir: Path, unwritten: Mapping[str, str], summary: RunSummary) -> None:
        self.out_dir = out_dir
        self.unwritten = dict(unwritten)
        self.summary = summary
        what = "; ".join(f"{name}: {why}" for name, why in self.unwritten.items())
        recorded = "summary.json not written either" if "summary.json" in self.unwritten else "summary.json records it"
        super().__init__(f"cannot write the results in {out_dir}: {what} (the other files are written; {recorded})")

    def __reduce__(self) -> tuple[Any, ...]:  # pickled from a sweep's worker process
        return (type(self), (self.out_dir, self.unwritten, self.summary))


# --- atomic files --------------------------------------------------------------------------------


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    """Write text to ``path`` through a temporary file and ``os.replace``.

    The file gets the usual permissions (0666 less the umask), not mkstemp's private 0600.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --- folder ownership ----------------------------------------------------------------------------


def check_writable(folder: Path, option: str = "--out", value: object = None) -> None:
    """Raise :class:`~sdreapf.errors.InputError` unless files can be made in ``folder`` (or, if it is missing, ``folder`` can be made); creates nothing.

    ``option`` and ``value`` (default: the folder) name what the user gave in the error.
    """
    shown = str(folder) if value is None else value
    if folder.exists() and not folder.is_dir():
        raise InputError(option, shown, f"{folder} exists and is not a folder")
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(option, shown, f"cannot write there ({probe} is not a writable folder)")
    try:  # os.access says yes to root everywhere (even /proc): make and remove a folder there
        os.rmdir(tempfile.mkdtemp(prefix=".sdreapf-probe-", dir=probe))
    except OSError as err:
        what = "create the folder" if probe != folder else f"write in {folder}"
        raise InputError(option, shown, f"cannot {what}: {err.strerror or err}") from None


def check_folder(folder: Path, kind: str, *, overwrite: bool = False, option: str = "--out") -> None:
    """Raise if ``folder`` cannot take a ``kind`` results folder; creates nothing.

    Accepted: a missing or empty folder, a folder whose marker has this ``kind``, anything with
    ``overwrite``. The folder (or its nearest existing parent) must be writable (:func:`check_writable`).
    """
    check_writable(folder, option)
    if not folder.is_dir() or overwrite:
        return
    found = folder_kind(folder)
    if found == kind:
        return
    if found is not None:
        raise FolderInUse(option, str(folder), f"holds a {found} folder, not a {kind}; choose another folder or pass --overwrite")
    if any(folder.iterdir()):
        raise FolderInUse(option, str(folder), "is not empty and was not written by sdreapf; choose another folder or pass --overwrite")


def _remove_result_files(folder: Path, kind: str) -> None:
    for name in RESULT_FILES:
        (folder / name).unlink(missing_ok=True)
    for pattern in RESULT_PATTERNS:
        for path in folder.glob(pattern):
            path.unlink(missing_ok=True)
    if kind == "sweep":
        for name in ("sweep.csv", "sweep.json", "fig_sweep.png", "fig_sweep.pdf"):
            (folder / name).unlink(missing_ok=True)
        for sub in folder.glob("run-*"):
            if sub.is_dir() and folder_kind(sub) == "run":
                shutil.rmtree(sub)


def claim_folder(folder: Path, kind: str, *, overwrite: bool = False, clear: bool = True, option: str = "--out") -> None:
    """Make ``folder`` a results folder of ``kind`` (after :func:`check_folder`) and write its marker.

    ``clear`` removes what an earlier run left there (result files, figures, and for a sweep its
    run folders): only files sdreapf writes, never anything else the folder holds.
    """
    check_folder(folder, kind, overwrite=overwrite, option=option)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:  # e.g. under /proc, or no permission: the user's input, one line
        raise InputError(option, str(folder), f"cannot create the folder: {err.strerror or err}") from None
    previous = folder_kind(folder)
    if clear or previous != kind:
        _remove_result_files(folder, previous or kind)
        if previous is not None and previous != kind:
            _remove_result_files(folder, kind)
    if previous != kind:
        atomic_write_text(folder / MARKER, json.dumps({"kind": kind, "sdreapf_version": __version__}) + "\n")


# --- columns -------------------------------------------------------------------------------------


def _pair_key(a: str, b: str) -> str:
    return f"{a}-{b}"


def column_blocks(result: SimulationResult) -> list[tuple[list[str], np.ndarray]]:
    """(names, (N, k) values) blocks of ``timeseries.csv``, in file order."""
    n = result.n_samples
    blocks: list[tuple[list[str], np.ndarray]] = [(["t"], result.t[:, None])]
    for tr in result.agents:
        a = tr.name
        blocks.append(([f"{a}.x.{s}" for s in tr.state_names], tr.states))
        blocks.append(([f"{a}.u.{s}" for s in tr.input_names], tr.inputs))
        blocks.append(([f"{a}.uff.{s}" for s in tr.input_names], tr.feedforward))
        if tr.outputs is not None:
            blocks.append(([f"{a}.y.{s}" for s in tr.output_names], tr.outputs))
        if tr.actuator_commands is not None:
            blocks.append(([f"{a}.act_cmd.{s}" for s in tr.actuator_names], tr.actuator_commands))
        if tr.actuator_values is not None:
            blocks.append(([f"{a}.act.{s}" for s in tr.actuator_names], tr.actuator_values))
        blocks.append(([f"{a}.p.{k}" for k in range(tr.points.shape[1])], tr.points))
        channel_names, channels = metrics.trace_channels(tr)
        for c in channel_names:
            if "." not in c:
                raise ColumnClash(f"{a} channel", c, "channel names must contain a dot (e.g. 'apf.q')")
        blocks.append(([f"{a}.{c}" for c in channel_names], channels.reshape(n, len(channel_names))))
    names = [tr.name for tr in result.agents]
    keys = [_pair_key(names[i], names[j]) for i, j in result.pairs]
    if result.pairs:
        blocks.append(([f"d.{k}" for k in keys], metrics.surface_distances(result)))
        blocks.append(([f"dc.{k}" for k in keys], metrics.centre_distances(result)))
        yields = metrics.pair_yields(result)
        if yields is not None:
            blocks.append(([f"yields.{k}" for k in keys], np.asarray(yields, dtype=np.float64)))
    obstacle_names, od = metrics.obstacle_distances(result)
    if od is not None:
        for i, a in enumerate(names):
            blocks.append(([f"do.{a}.{o}" for o in obstacle_names], od[:, i, :]))
    return blocks


def check_unique(names: Iterable[str]) -> None:
    """Raise :class:`ColumnClash` if a column name repeats."""
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise ColumnClash("timeseries.csv column", name, "two series get this name (rename an agent, state, input, output or obstacle)")
        seen.add(name)


def timeseries_columns(result: SimulationResult) -> tuple[list[str], np.ndarray]:
    """Return (column names, (N, columns) array) of the whole run; raises on a name clash."""
    blocks = column_blocks(result)
    names = [name for block_names, _ in blocks for name in block_names]
    check_unique(names)
    data = np.hstack([values.reshape(result.n_samples, len(block_names)) for block_names, values in blocks])
    return names, data


def _agent_geometry(trace: AgentTrace, models: Mapping[str, str]) -> dict[str, Any]:
    entry: dict[str, Any] = {"model": metrics.trace_model(trace, models.get(trace.name, "unknown")), "shapes": list(metrics.trace_shapes(trace))}
    if trace.drawing is not None:
        entry["drawing"] = dict(trace.drawing)
    return entry


def geometry_document(result: SimulationResult, scenario_document: Mapping[str, Any] | None, models: Mapping[str, str]) -> dict[str, Any] | None:
    """``geometry.json`` content: per agent model, shapes and drawing (:class:`~sdreapf.models.kind.Drawing`); obstacles. None when there is none."""
    agents = {tr.name: _agent_geometry(tr, models) for tr in result.agents}
    obstacles = list(metrics.obstacle_descriptions(result)) or list((scenario_document or {}).get("obstacles", []))
    if not obstacles and not any(a["shapes"] or "drawing" in a for a in agents.values()):
        return None
    return {"agents": agents, "obstacles": obstacles}


# --- writing -------------------------------------------------------------------------------------


_CONTACT_COLUMNS = ("t", "i", "j", "surface", "centre")
_CONTACT_DISTANCE = "# contact_distance_m = "


def contacts_csv_text(log: ContactLog) -> str:
    """``contacts.csv`` of a contact log (times and distances to 10 significant digits, as ``timeseries.csv``)."""
    buf = io.StringIO()
    buf.write(f"{_CONTACT_DISTANCE}{log.distance_m!r}\n{','.join(_CONTACT_COLUMNS)}\n")
    for t, i, j, surface, centre in zip(log.t.tolist(), log.i.tolist(), log.j.tolist(), log.surface.tolist(), log.centre.tolist(), strict=True):
        buf.write(f"{t:.10g},{i},{j},{surface:.10g},{centre:.10g}\n")
    return buf.getvalue()


def _models_from(scenario_document: Mapping[str, Any] | None) -> dict[str, str]:
    specs = (scenario_document or {}).get("agents", [])
    return {str(a["name"]): str(a["model"]) for a in specs if isinstance(a, Mapping) and "name" in a and "model" in a}


def write_results(
    out_dir: Path,
    result: SimulationResult,
    scenario_document: Mapping[str, Any] | None,
    scenario_name: str,
    *,
    kernel_warm_up_s: float | None = None,
    arrival_tolerance_m: float | None = None,
) -> RunSummary:
    """Write the result files into ``out_dir`` and return the summary.

    ``scenario.toml`` is written when ``scenario_document`` is given. The column names are
    checked before anything is written. ``summary.json`` is the commit marker: a stale one is
    removed first and the new one is written last, so a folder interrupted while writing never
    pairs old and new files. The folder's ownership is the caller's business
    (:func:`claim_folder`); :func:`save_run` does both.

    Raises
    ------
    ResultsNotWritten
        A file could not be written (a full disk, ...): the others are, an old copy of it is
        removed, and ``summary.json`` lists it under ``unwritten``.
    """
    names, data = timeseries_columns(result)
    models = _models_from(scenario_document)
    shape_table = shapes.from_result(result)
    summary = summarize(
        result, scenario_name, models=models, arrival_tolerance_m=arrival_tolerance_m, kernel_warm_up_s=kernel_warm_up_s, shape_table=shape_table
    )
    geometry = geometry_document(result, scenario_document, models)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").unlink(missing_ok=True)
    unwritten: dict[str, str] = {}

    def put(name: str, text: str) -> None:
        try:
            atomic_write_text(out_dir / name, text)
        except OSError as err:
            unwritten[name] = err.strerror or str(err)
            (out_dir / name).unlink(missing_ok=True)  # never an old copy next to the new summary

    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    put("timeseries.csv", buf.getvalue())
    del buf
    if scenario_document is not None:
        put("scenario.toml", tomli_w.dumps(dict(scenario_document)))
    if geometry is not None:
        put("geometry.json", json.dumps(geometry, indent=2, default=float) + "\n")
    else:
        (out_dir / "geometry.json").unlink(missing_ok=True)
    if shape_table is not None:
        put(shapes.CSV_NAME, shape_table.csv_text())
    else:
        (out_dir / shapes.CSV_NAME).unlink(missing_ok=True)
    if result.contacts is not None:
        put(CONTACTS_CSV, contacts_csv_text(result.contacts))
    else:
        (out_dir / CONTACTS_CSV).unlink(missing_ok=True)
    if unwritten:
        summary = summary.with_updates(unwritten=dict(unwritten))
    put("summary.json", summary.to_json())
    if unwritten:
        raise ResultsNotWritten(out_dir, unwritten, summary.with_updates(unwritten=dict(unwritten)))
    return summary


def save_run(
    result: SimulationResult, out_dir: Path | str, scenario: Any = None, *, overwrite: bool = False, arrival_tolerance_m: float | None = None
) -> RunSummary:
    """Save a result from a library call as a results folder that ``sdreapf plot`` reads.

    ``scenario`` is the :class:`~sdreapf.config.scenario.Scenario` (or its document) the result
    came from, written as ``scenario.toml`` so the run can be redone; without it the folder has
    no ``scenario.toml`` and the model names come from the result. The folder is claimed like
    ``sdreapf run --out`` does (:func:`claim_folder`).
    """
    folder = Path(out_dir)
    document: dict[str, Any] | None
    if scenario is None:
        document = None
    elif isinstance(scenario, Mapping):
        document = dict(scenario)
    else:
        document = scenario.model_dump(mode="json", exclude_none=True)
    name = str(document.get("name", "run")) if document else "run"
    claim_folder(folder, "run", overwrite=overwrite, option="out_dir")
    return write_results(folder, result, document, name, arrival_tolerance_m=arrival_tolerance_m)


# --- reading -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LoadedRun:
    """A results folder read back: summary, named columns, resolved scenario, geometry.

    Use the accessors (``states``, ``inputs``, ``channels``, ``pair_distances`` ...) rather than
    column names. ``summary`` is the raw ``summary.json`` document; :attr:`run_summary` is typed.
    """

    summary: dict[str, Any]
    columns: dict[str, np.ndarray]
    scenario: dict[str, Any]
    geometry: dict[str, Any] = field(default_factory=dict)
    contacts: ContactLog | None = None
    """The contact log (``contacts.csv``); None: the run kept none."""

    @property
    def run_summary(self) -> RunSummary:
        """The typed summary."""
        return RunSummary.from_dict(self.summary)

    @property
    def t(self) -> np.ndarray:
        """Sample times (s)."""
        return self.columns["t"]

    def agent_names(self) -> list[str]:
        """Agent names in scenario order."""
        return list(self.summary["agents"])

    def _agent(self, agent: str) -> dict[str, Any]:
        try:
            return self.summary["agents"][agent]
        except KeyError:
            raise KeyError(f"no agent {agent!r} in this run (agents: {', '.join(self.agent_names())})") from None

    def _pick(self, prefix: str, names: Iterable[str]) -> dict[str, np.ndarray]:
        return {n: self.columns[f"{prefix}{n}"] for n in names}

    def series(self, prefix: str) -> dict[str, np.ndarray]:
        """Columns whose name starts with ``prefix.``, keyed by the rest of the name (prefer the accessors)."""
        cut = len(prefix) + 1
        return {k[cut:]: v for k, v in self.columns.items() if k.startswith(prefix + ".")}

    def model(self, agent: str) -> str:
        """The agent's model name (``hexarotor``, ``planar-arm``, or a ``module:callable``)."""
        return str(self._agent(agent)["model"])

    def states(self, agent: str) -> dict[str, np.ndarray]:
        """State name -> (N,) series."""
        return self._pick(f"{agent}.x.", self._agent(agent)["state_names"])

    def inputs(self, agent: str) -> dict[str, np.ndarray]:
        """Input name -> (N,) applied input (feed-forward included)."""
        return self._pick(f"{agent}.u.", self._agent(agent)["input_names"])

    def feedforward(self, agent: str) -> dict[str, np.ndarray]:
        """Input name -> (N,) feed-forward part."""
        return self._pick(f"{agent}.uff.", self._agent(agent)["input_names"])

    def outputs(self, agent: str) -> dict[str, np.ndarray]:
        """Output name -> (N,) model output (e.g. rotor thrusts); empty when the model has none."""
        return self._pick(f"{agent}.y.", self._agent(agent)["output_names"])

    @cached_property
    def closest_shapes(self) -> shapes.ShapeTable | None:
        """The closest pair of shapes per sample (:func:`.shapes.table`) from the recorded shapes, outputs and points; None without recorded shapes.

        Computed once per folder read: the figures and the 3-D page each read it.
        """
        found = (self.geometry or {}).get("agents", {})
        # geometry.json keys its agents by name (older folders: a list of entries with a name)
        entries = found if isinstance(found, Mapping) else {str(e.get("name")): e for e in found if isinstance(e, Mapping)}
        robots = []
        for name in self.agent_names():
            entry = entries.get(name, {})
            described = [dict(s) for s in entry.get("shapes", []) if isinstance(s, Mapping)]
            robots.append(shapes.robot_shapes(name, described, self.outputs(name), self.points(name)))
        return shapes.table(self.t, robots)

    def _actuator_series(self, agent: str, prefix: str) -> dict[str, np.ndarray]:
        actuation = self._agent(agent).get("actuation")
        if not actuation:  # the plant did not simulate actuators
            return {}
        return {n: self.columns[f"{agent}.{prefix}.{n}"] for n in actuation.get("names", []) if f"{agent}.{prefix}.{n}" in self.columns}

    def actuator_commands(self, agent: str) -> dict[str, np.ndarray]:
        """Actuator name (``rotor1`` ...) -> (N,) command of the allocator; empty when the plant did not simulate actuators."""
        return self._actuator_series(agent, "act_cmd")

    def actuator_values(self, agent: str) -> dict[str, np.ndarray]:
        """Actuator name -> (N,) realized (lagged) actuator value; empty when the plant did not simulate actuators."""
        return self._actuator_series(agent, "act")

    def channels(self, agent: str) -> dict[str, np.ndarray]:
        """Channel name (``apf.q``, ``riccati.residual`` ...) -> (N,) series."""
        return self._pick(f"{agent}.", self._agent(agent)["channel_names"])

    def points(self, agent: str) -> np.ndarray:
        """(N, dim) collision point."""
        dim = int(self._agent(agent)["point_dim"])
        return np.column_stack([self.columns[f"{agent}.p.{k}"] for k in range(dim)]) if dim else np.zeros((self.t.size, 0))

    def _pair_series(self, prefix: str) -> dict[str, np.ndarray]:
        out = {}
        for pair in self.summary.get("pairs", []):
            key = _pair_key(*pair["pair"])
            if f"{prefix}.{key}" in self.columns:
                out[key] = self.columns[f"{prefix}.{key}"]
        return out

    def pair_distances(self) -> dict[str, np.ndarray]:
        """``"a-b"`` -> (N,) surface distance (m)."""
        return self._pair_series("d")

    def centre_distances(self) -> dict[str, np.ndarray]:
        """``"a-b"`` -> (N,) centre distance (m)."""
        return self._pair_series("dc")

    def yields(self) -> dict[str, np.ndarray]:
        """``"a-b"`` -> (N,) responsibility code of the pair (see ``SimulationResult.yields``); empty if not recorded."""
        return self._pair_series("yields")

    def obstacle_names(self) -> list[str]:
        """Obstacle names in scenario order."""
        names = dict.fromkeys(o["obstacle"] for o in self.summary.get("obstacles", []))
        return list(names)

    def obstacle_distances(self, agent: str) -> dict[str, np.ndarray]:
        """Obstacle name -> (N,) surface distance of ``agent`` to it (m)."""
        return {o: self.columns[f"do.{agent}.{o}"] for o in self.obstacle_names() if f"do.{agent}.{o}" in self.columns}


def _foreign(folder: Path, why: str) -> ResultsFolderError:
    return ResultsFolderError(folder, f"{folder} is not a results folder of sdreapf ({why})")


def require_results_folder(folder: Path) -> None:
    """Raise :class:`ResultsFolderError` if ``folder`` lacks the files of a results folder (:func:`is_results_folder`)."""
    missing = is_results_folder(folder)
    if missing:
        raise _foreign(folder, f"missing {', '.join(missing)}")


def _read_json(folder: Path, name: str) -> Any:
    try:
        return json.loads((folder / name).read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise _foreign(folder, f"{name} is not text") from None
    except json.JSONDecodeError as err:
        raise _foreign(folder, f"{name} is not JSON: {err}") from None


def _read_summary(folder: Path) -> dict[str, Any]:
    """``summary.json``, checked to be one that :class:`RunSummary` reads."""
    summary = _read_json(folder, "summary.json")
    if not isinstance(summary, dict):
        raise _foreign(folder, "summary.json is not a JSON object")
    try:
        RunSummary.from_dict(summary)
    except KeyError as err:
        raise _foreign(folder, f"summary.json has no {err}") from None
    except (TypeError, ValueError, AttributeError, IndexError) as err:
        raise _foreign(folder, f"summary.json does not read as a run summary: {err}") from None
    return summary


def _damage(folder: Path, body: str, width: int, samples: int) -> ResultsFolderError | None:
    """What is wrong with a ``timeseries.csv`` body that should hold ``samples`` rows of ``width`` values, or None."""
    lines = body.split("\n")
    cut = lines.pop() != ""  # savetxt ends every row with a newline: text after the last one is a row cut short
    for k, line in enumerate(lines):
        if line.count(",") != width - 1:
            return ResultsFolderError(folder, f"{folder}: timeseries.csv row {k + 1} has {line.count(',') + 1} values, its header {width} (damaged?)")
    if cut or len(lines) < samples:
        return ResultsFolderError(folder, f"{folder}: timeseries.csv ends at row {len(lines)} of {samples} (truncated?)")
    if len(lines) != samples:
        return ResultsFolderError(folder, f"{folder}: timeseries.csv has {len(lines)} rows, its summary.json says {samples} samples")
    return None


def _read_timeseries(folder: Path, summary: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """``timeseries.csv`` as named columns; a foreign, damaged or cut-short file raises :class:`ResultsFolderError`."""
    try:
        with (folder / "timeseries.csv").open(encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
            body = fh.read()
    except UnicodeDecodeError:
        raise _foreign(folder, "timeseries.csv is not text") from None
    agents = summary["agents"]
    needed = ["t", *(f"{a}.x.{s}" for a in agents for s in agents[a]["state_names"])]
    missing = [name for name in needed if name not in header]
    if missing:
        raise _foreign(folder, f"timeseries.csv has no column {missing[0]!r}")
    samples = int(summary["samples"])
    cut = bool(body) and not body.endswith("\n")
    found = _damage(folder, body, len(header), samples) if cut or body.count("\n") != samples else None
    if found is not None:
        raise found
    # A run that failed before its first sample has a header only (loadtxt would warn).
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2) if body.strip() else np.zeros((0, len(header)))
    except ValueError as err:
        raise _damage(folder, body, len(header), samples) or ResultsFolderError(folder, f"{folder}: timeseries.csv is damaged: {err}") from None
    return {name: data[:, i] for i, name in enumerate(header)} if data.size else {name: np.zeros(0) for name in header}


def _read_contacts(folder: Path, n_agents: int) -> ContactLog | None:
    """``contacts.csv`` as a :class:`ContactLog`; None when absent; a damaged file raises :class:`ResultsFolderError`."""
    path = folder / CONTACTS_CSV
    if not path.is_file():
        return None
    try:
        first, header, *lines = path.read_text(encoding="utf-8").split("\n")
    except UnicodeDecodeError:
        raise _foreign(folder, f"{CONTACTS_CSV} is not text") from None
    except ValueError:  # fewer than two lines
        raise ResultsFolderError(folder, f"{folder}: {CONTACTS_CSV} has no header (truncated?)") from None
    try:
        if not first.startswith(_CONTACT_DISTANCE):
            raise ValueError(f"its first line is not '{_CONTACT_DISTANCE}<m>'")
        distance = float(first[len(_CONTACT_DISTANCE) :])
        if header != ",".join(_CONTACT_COLUMNS):
            raise ValueError(f"its header is not {','.join(_CONTACT_COLUMNS)}")
        if lines.pop() != "":
            raise ValueError("its last row is cut short (truncated?)")
        data = np.loadtxt(lines, delimiter=",", ndmin=2) if lines else np.zeros((0, len(_CONTACT_COLUMNS)))
        if data.shape[1] != len(_CONTACT_COLUMNS):
            raise ValueError(f"a row has {data.shape[1]} values, not {len(_CONTACT_COLUMNS)}")
        i, j = data[:, 1].astype(np.int32), data[:, 2].astype(np.int32)
        if not (np.array_equal(i, data[:, 1]) and np.array_equal(j, data[:, 2]) and np.all((0 <= i) & (i < j) & (j < n_agents))):
            raise ValueError(f"a row's robots are not indices 0 <= i < j < {n_agents}")
    except ValueError as err:
        raise ResultsFolderError(folder, f"{folder}: {CONTACTS_CSV} is damaged: {err}") from None
    return ContactLog(distance, data[:, 0].copy(), i, j, data[:, 3].copy(), data[:, 4].copy())


def load_results(out_dir: Path | str) -> LoadedRun:
    """Read a results folder written by :func:`write_results` or :func:`save_run`.

    Without ``scenario.toml`` (a library save), ``scenario`` holds the name and the agents'
    names and models only.

    Raises
    ------
    ResultsFolderError
        ``out_dir`` holds files of another tool or damaged ones (``timeseries.csv`` cut short,
        unreadable TOML or JSON).
    OSError
        A file could not be read; ``FileNotFoundError`` for a missing ``summary.json`` or
        ``timeseries.csv`` (:func:`require_results_folder` says it in one sentence).
    """
    out_dir = Path(out_dir)
    summary = _read_summary(out_dir)
    scenario_path = out_dir / "scenario.toml"
    if scenario_path.is_file():
        try:
            scenario = tomllib.loads(scenario_path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise _foreign(out_dir, f"scenario.toml is not valid TOML: {err}") from None
    else:
        agents = [{"name": name, "model": a.get("model", "unknown")} for name, a in summary.get("agents", {}).items()]
        scenario = {"name": summary.get("scenario", "run"), "agents": agents}
    geometry = _read_json(out_dir, "geometry.json") if (out_dir / "geometry.json").is_file() else {}
    columns = _read_timeseries(out_dir, summary)
    return LoadedRun(summary, columns, scenario, geometry, _read_contacts(out_dir, len(summary["agents"])))
